# @package _global_
# Recipe of the shipped hybridnet-medium-greedy-rollout checkpoint (its best.pt):
#   hybridnet-rl train experiment=hybridnet-medium-greedy-rollout   (20.0 min)
# hybridnet-medium-reinforce with the greedy-rollout baseline, from the greedy-rollout small
# checkpoint. Unlike hybridnet-medium it has no self-imitation phase (it did not fit this
# session's CPU budget), so the two medium rows of Table I differ in more than the baseline.
defaults:
  - hybridnet-medium-reinforce

name: hybridnet-medium-greedy-rollout
trainer:
  baseline: greedy_rollout
  init_checkpoint: hybridnet-small-greedy-rollout
