# @package _global_
# Phase 1 of hybridnet-small (REINFORCE, batch-mean baseline):
#   hybridnet-rl train experiment=hybridnet-small-reinforce     (24.3 min on the shared 2-core CPU)
# Trained under the reference semantics, which the paper's tables use. There the rounds of an
# episode are identical re-solves (the reference never records human learning), so one round
# per episode and more problems per step carry the same signal at a quarter of the cost.
# 4 heads (the reference's choice), a wider decoder (LSTM 64, selectors 128: better at equal
# steps in trials), the deadline-aware mask and a small entropy bonus.
defaults:
  - override /env: small
  - override /policy: hybridnet

name: hybridnet-small-reinforce
env:
  semantics: reference
  rounds: 1
policy:
  num_heads: 4
  lstm_dim: 64
  selector_hidden: 128
  deadline_mask: true
trainer:
  num_problems: 32
  num_samples: 16
  steps: 3500
  entropy_coef: 0.01
  lr_decay_every: 1200
  val_every: 250
  checkpoint_every: 500
  validation:
    num_problems: 200
    gantt: false
