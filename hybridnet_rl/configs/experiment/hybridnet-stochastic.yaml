# @package _global_
# Recipe of the shipped stochastic-trained generalist `hybridnet-stochastic` (issue 14, Table
# II; its best.pt, step 400 of 600):
#   hybridnet-rl train experiment=hybridnet-stochastic   (30.4 min on the shared 2-core CPU,
#                                                          beside another training run)
# experiment=hybridnet's self-imitation on the same six task ranges and teams, with stochastic
# human proficiency (durations drawn every round), from hybridnet-medium-stochastic (trained
# with the noisy Learning Curve Estimator too). The estimator is noise-free here: with noise
# every episode sees its own estimates, so each of the K episodes of a problem is encoded on
# its own, and a step cost 10 s instead of 3 s. Validated on the same 48 generated problems
# under the same stochastic durations; never on the paper's test sets.
defaults:
  - hybridnet

name: hybridnet-stochastic
env:
  stochastic: true
  estimator_noise: false
trainer:
  init_checkpoint: hybridnet-medium-stochastic
  steps: 600
