# @package _global_
# Phase 1 of hybridnet-small-greedy-rollout: hybridnet-small-reinforce with the greedy-rollout
# baseline instead of the batch mean (Table I's second HybridNet baseline):
#   hybridnet-rl train experiment=hybridnet-small-greedy-rollout-reinforce   (28.6 min)
defaults:
  - hybridnet-small-reinforce

name: hybridnet-small-greedy-rollout-reinforce
trainer:
  baseline: greedy_rollout
