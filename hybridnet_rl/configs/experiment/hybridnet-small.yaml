# @package _global_
# Recipe of the shipped hybridnet-small checkpoint (its best.pt):
#   hybridnet-rl train experiment=hybridnet-small            (25.6 min on the shared 2-core CPU)
# The shipped run predates the seeding of the initial weights (trainer seed now seeds them) and
# the denormal flush: a rerun trains an equivalent model, not a bit-identical one.
# Trained under the reference semantics, which the paper's tables use. There the rounds of an
# episode are identical re-solves (the reference never records human learning), so one round
# per episode and more problems per step carry the same signal at a quarter of the cost.
defaults:
  - override /env: small
  - override /policy: hybridnet

name: hybridnet-small
env:
  semantics: reference
  rounds: 1
policy:
  num_heads: 4
  deadline_mask: true
trainer:
  num_problems: 32
  num_samples: 16
  steps: 3000
  lr_decay_every: 1000
  val_every: 250
  checkpoint_every: 500
  validation:
    num_problems: 100
    gantt: false
