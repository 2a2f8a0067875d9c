# @package _global_
# Phase 1 of hybridnet-medium-greedy-rollout: hybridnet-medium-reinforce with the greedy-rollout
# baseline, from the greedy-rollout small checkpoint:
#   hybridnet-rl train experiment=hybridnet-medium-greedy-rollout-reinforce   (MINUTES min)
defaults:
  - hybridnet-medium-reinforce

name: hybridnet-medium-greedy-rollout-reinforce
trainer:
  baseline: greedy_rollout
  init_checkpoint: hybridnet-small-greedy-rollout
