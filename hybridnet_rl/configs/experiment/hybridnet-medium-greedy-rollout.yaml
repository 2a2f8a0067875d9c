# @package _global_
# Recipe of the shipped hybridnet-medium-greedy-rollout checkpoint (its best.pt), phase 2 after
# experiment=hybridnet-medium-greedy-rollout-reinforce, run from the same folder:
#   hybridnet-rl train experiment=hybridnet-medium-greedy-rollout             (MINUTES min)
# hybridnet-medium's self-imitation phase (which uses no baseline).
defaults:
  - hybridnet-medium

name: hybridnet-medium-greedy-rollout
trainer:
  baseline: greedy_rollout
  init_checkpoint: runs/hybridnet-medium-greedy-rollout-reinforce/best.pt
