# Stochastic human proficiency on the medium scale.
defaults:
  - medium
  - _self_

stochastic: true
estimator_noise: true
