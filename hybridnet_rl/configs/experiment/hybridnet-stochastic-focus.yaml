# @package _global_
# Trial (issue 14, Table II): hybridnet-focus under stochastic humans, from the shipped
# hybridnet-stochastic, validated on twice as many problems (its validation is noisier).
# Stopped after 300 steps: validation 2136.55 -> 2138.35 / 2049.23 / 2257.54 at steps 100-300.
defaults:
  - hybridnet-focus

name: hybridnet-stochastic-focus
env:
  stochastic: true
  estimator_noise: false
trainer:
  init_checkpoint: hybridnet-stochastic
  validation:
    num_problems: 96
