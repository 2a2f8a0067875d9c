# @package _global_
# Recipe of the shipped hybridnet-medium-stochastic checkpoint (its best.pt):
#   hybridnet-rl train experiment=hybridnet-medium-stochastic   (26.9 min on the shared 2-core CPU)
# hybridnet-medium's curriculum with stochastic human proficiency (durations drawn every
# round) and a noisy Learning Curve Estimator: the policy ranks its samples on estimates only.
defaults:
  - hybridnet-medium-reinforce
  - override /env: medium_stochastic

name: hybridnet-medium-stochastic
trainer:
  steps: 600
  lr_decay_every: 300
