# @package _global_
# Recipe of the shipped hybridnet-small-greedy-rollout checkpoint (its best.pt), phase 2 after
# experiment=hybridnet-small-greedy-rollout-reinforce, run from the same folder:
#   hybridnet-rl train experiment=hybridnet-small-greedy-rollout             (11.3 min)
# The same self-imitation phase as hybridnet-small (which uses no baseline), so the two
# checkpoints differ only in phase 1's baseline.
defaults:
  - hybridnet-small

name: hybridnet-small-greedy-rollout
trainer:
  baseline: greedy_rollout
  init_checkpoint: runs/hybridnet-small-greedy-rollout-reinforce/best.pt
