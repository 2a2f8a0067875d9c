# @package _global_
# Recipe of the shipped hybridnet-medium-greedy-rollout checkpoint (its best.pt):
#   hybridnet-rl train experiment=hybridnet-medium-greedy-rollout   (MINUTES min)
# hybridnet-medium's curriculum with the greedy-rollout baseline, from the greedy-rollout
# small checkpoint.
defaults:
  - hybridnet-medium

name: hybridnet-medium-greedy-rollout
trainer:
  baseline: greedy_rollout
  init_checkpoint: hybridnet-small-greedy-rollout
