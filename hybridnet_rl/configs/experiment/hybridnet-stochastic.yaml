# @package _global_
# Recipe of the shipped stochastic-trained generalist `hybridnet-stochastic` (issue 14, Table
# II; its best.pt):
#   hybridnet-rl train experiment=hybridnet-stochastic
#   (42.7 min on the shared 2-core CPU, beside experiment=hybridnet-dynamic; best.pt = step 500 of 600)
# experiment=hybridnet-dynamic (dynamic features, lr 1e-3) with stochastic human proficiency (durations
# drawn every round), from the shipped hybridnet-stochastic-mix. As there, the estimator is
# noise-free in training (with noise each of the K episodes is encoded on its own, 3x slower).
# Validated on the same 48 generated problems under the same stochastic durations; never on
# the paper's test sets.
defaults:
  - hybridnet-dynamic

name: hybridnet-stochastic
env:
  stochastic: true
  estimator_noise: false
trainer:
  init_checkpoint: hybridnet-stochastic-mix
