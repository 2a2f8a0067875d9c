# @package _global_
# Recipe of the shipped hybridnet-medium checkpoint (its best.pt), phase 2 after
# experiment=hybridnet-medium-reinforce, run from the same folder:
#   hybridnet-rl train experiment=hybridnet-medium              (20.0 min on the shared 2-core CPU)
# hybridnet-small's self-imitation phase on medium problems: fit the best of 128 samples.
defaults:
  - hybridnet-medium-reinforce

name: hybridnet-medium
trainer:
  objective: self_imitation
  init_checkpoint: runs/hybridnet-medium-reinforce/best.pt
  num_samples: 128
  steps: 300
  lr_decay_every: 150
  val_every: 100
  checkpoint_every: 100
  entropy_coef: 0.0
