# @package _global_
# Recipe of the shipped hybridnet-small checkpoint (its best.pt), phase 2 after
# experiment=hybridnet-small-reinforce, run from the same folder:
#   hybridnet-rl train experiment=hybridnet-small               (10.3 min on the shared 2-core CPU)
# Self-imitation: fit the best of 128 samples per problem, starting from phase 1's best.pt.
# Best-of-K decoding keeps the best sample; REINFORCE alone sharpens the policy until its
# samples stop differing and its best-of-16 stalls (validation gap ~19 % from step 1000 on).
defaults:
  - hybridnet-small-reinforce

name: hybridnet-small
trainer:
  objective: self_imitation
  init_checkpoint: runs/hybridnet-small-reinforce/best.pt
  num_samples: 128
  lr: 5.0e-4
  steps: 500
  lr_decay_every: 250
  val_every: 100
  entropy_coef: 0.0
