# @package _global_
# Recipe of the shipped hetgat-small-batch-mean checkpoint (its best.pt), Table I's step-based
# HetGAT baseline:
#   hybridnet-rl train experiment=hetgat-small-batch-mean     (MINUTES min)
# The step-based scheduler re-encodes the graph after every pick, so a step costs several
# times a HybridNet step (Table III): fewer problems per step and fewer steps fit the budget.
defaults:
  - override /env: small
  - override /policy: hetgat

name: hetgat-small-batch-mean
env:
  semantics: reference
  rounds: 1
policy:
  num_heads: 4
trainer:
  num_problems: 16
  num_samples: 8
  steps: 250
  lr_decay_every: 125
  val_every: 50
  checkpoint_every: 50
  validation:
    num_problems: 100
    gantt: false
