# Stochastic human proficiency: durations drawn every round, noisy Learning Curve Estimator.
defaults:
  - small
  - _self_

stochastic: true
estimator_noise: true
