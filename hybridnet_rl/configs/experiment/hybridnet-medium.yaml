# @package _global_
# Recipe of the shipped hybridnet-medium checkpoint (its best.pt, validation at step 400):
#   hybridnet-rl train experiment=hybridnet-medium           (24 min on the shared 2-core CPU)
# Curriculum: starts from the shipped hybridnet-small weights and trains on medium problems with
# a lower learning rate (2e-3 collapsed on medium at step ~700 in a trial).
defaults:
  - hybridnet-small
  - override /env: medium

name: hybridnet-medium
trainer:
  flush_denormal: false   # the shipped run predates the flush: keep its arithmetic
  init_checkpoint: hybridnet-small
  lr: 5.0e-4
  steps: 1000
  lr_decay_every: 500
  val_every: 200
  checkpoint_every: 200
  validation:
    num_problems: 64
