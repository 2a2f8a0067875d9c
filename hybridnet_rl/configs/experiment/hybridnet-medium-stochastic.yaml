# @package _global_
# Recipe of the shipped hybridnet-medium-stochastic checkpoint:
#   hybridnet-rl train experiment=hybridnet-medium-stochastic
# Stochastic human proficiency (durations drawn every round) and a noisy Learning Curve
# Estimator, fine-tuned from the shipped hybridnet-medium weights. Every episode sees its own
# estimates, so no encoding is shared between the K episodes: fewer episodes per step.
defaults:
  - hybridnet-small
  - override /env: medium_stochastic

name: hybridnet-medium-stochastic
trainer:
  init_checkpoint: hybridnet-medium
  num_samples: 8
  lr: 5.0e-4
  steps: 1000
  lr_decay_every: 500
