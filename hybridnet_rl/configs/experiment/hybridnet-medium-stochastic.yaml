# @package _global_
# Recipe of the shipped hybridnet-medium-stochastic checkpoint:
#   hybridnet-rl train experiment=hybridnet-medium-stochastic
# Stochastic human proficiency (durations drawn every round) and a noisy Learning Curve
# Estimator, from the shipped hybridnet-small weights. The shipped file is the best validation
# (step 500) of this run, stopped with SIGTERM at step 522 after 33 min on the shared CPU.
defaults:
  - hybridnet-small
  - override /env: medium_stochastic

name: hybridnet-medium-stochastic
trainer:
  flush_denormal: false   # the shipped run predates the flush: keep its arithmetic
  init_checkpoint: hybridnet-small
  steps: 1000
  lr_decay_every: 500
  val_every: 250
  checkpoint_every: 250
  validation:
    num_problems: 64
