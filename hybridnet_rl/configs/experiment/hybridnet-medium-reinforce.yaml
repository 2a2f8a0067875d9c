# @package _global_
# Phase 1 of hybridnet-medium (REINFORCE, batch-mean baseline):
#   hybridnet-rl train experiment=hybridnet-medium-reinforce   (20.8 min on the shared 2-core CPU)
# Curriculum: starts from the shipped hybridnet-small weights and trains on medium problems with
# REINFORCE at a lower learning rate (2e-3 collapsed on medium at step ~700 in a trial).
defaults:
  - hybridnet-small-reinforce
  - override /env: medium

name: hybridnet-medium-reinforce
trainer:
  init_checkpoint: hybridnet-small
  lr: 5.0e-4
  steps: 1200
  lr_decay_every: 500
  val_every: 200
  checkpoint_every: 200
  validation:
    num_problems: 128
