# @package _global_
# Recipe of the shipped hetgat-small-batch-mean checkpoint (its best.pt), Table I's step-based
# HetGAT baseline:
#   hybridnet-rl train experiment=hetgat-small-batch-mean     (9.2 min)
# The step-based scheduler re-encodes the graph after every pick, so a step costs several
# times a HybridNet step (Table III): fewer problems per step and fewer steps fit the budget.
# The deadline-aware mask and entropy bonus of the HybridNet recipes: without them its training
# feasibility fell from 84 % to 50 % within 50 steps (at lr 2e-3 and at 5e-4).
defaults:
  - override /env: small
  - override /policy: hetgat

name: hetgat-small-batch-mean
env:
  semantics: reference
  rounds: 1
policy:
  num_heads: 4
  deadline_mask: true
trainer:
  num_problems: 16
  num_samples: 8
  lr: 5.0e-4
  entropy_coef: 0.01
  steps: 250
  lr_decay_every: 125
  val_every: 50
  checkpoint_every: 50
  validation:
    num_problems: 100
    gantt: false
