# @package _global_
# Recipe of the shipped `hybridnet-stochastic-mix` checkpoint (issue 14; its best.pt, step 400
# of 600): the stochastic-trained generalist until 2026-12-17 #4 (shipped as
# hybridnet-stochastic.pt; same file, renamed), now the start of experiment=hybridnet-stochastic:
#   hybridnet-rl train experiment=hybridnet-stochastic-mix   (30.4 min on the shared 2-core CPU,
#                                                          beside another training run)
# experiment=hybridnet-mix's self-imitation on the same six task ranges and teams, with stochastic
# human proficiency (durations drawn every round), from hybridnet-medium-stochastic (trained
# with the noisy Learning Curve Estimator too). The estimator is noise-free here: with noise
# every episode sees its own estimates, so each of the K episodes of a problem is encoded on
# its own, and a step cost 10 s instead of 3 s. Validated on the same 48 generated problems
# under the same stochastic durations; never on the paper's test sets.
defaults:
  - hybridnet-mix

name: hybridnet-stochastic-mix
env:
  stochastic: true
  estimator_noise: false
trainer:
  init_checkpoint: hybridnet-medium-stochastic
  steps: 600
