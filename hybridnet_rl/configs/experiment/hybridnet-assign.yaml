# @package _global_
# Trial (issue 14): a fourth phase of the generalist, experiment=hybridnet's self-imitation on
# the same six components with policy.assignment_features switched on (zero-initialised), from
# the shipped hybridnet, at the lr the dynamic features needed.
defaults:
  - hybridnet

name: hybridnet-assign
policy:
  assignment_features: true
trainer:
  init_checkpoint: hybridnet
  steps: 500
  lr: 1.0e-3
  lr_decay_every: 200
