# @package _global_
# Recipe of the shipped hybridnet-medium checkpoint:  hybridnet-rl train experiment=hybridnet-medium
# Curriculum: starts from the shipped hybridnet-small weights (same architecture) and trains on
# medium problems with a lower learning rate (2e-3 diverged on medium in trials).
defaults:
  - hybridnet-small
  - override /env: medium

name: hybridnet-medium
trainer:
  init_checkpoint: hybridnet-small
  lr: 1.0e-3
  steps: 2000
  lr_decay_every: 800
