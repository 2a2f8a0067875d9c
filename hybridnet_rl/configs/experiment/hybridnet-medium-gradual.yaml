# @package _global_
# Recipe of the shipped hybridnet-medium-gradual checkpoint (its best.pt), the learning
# benchmark's policy (benchmarks/learning_rounds.py):
#   hybridnet-rl train experiment=hybridnet-medium-gradual    (28.6 min)
# Humans who really learn (generator learning="gradual"), exact semantics, episodes of 4 rounds
# whose returns are discounted over rounds, so a schedule that gives a human practice is paid
# by the faster rounds after it. Starts from the shipped hybridnet-medium weights.
defaults:
  - hybridnet-medium-reinforce

name: hybridnet-medium-gradual
env:
  semantics: exact
  rounds: 4
  generator:
    learning: gradual
trainer:
  init_checkpoint: hybridnet-medium
  num_problems: 16
  steps: 400
  lr_decay_every: 200
  val_every: 100
  checkpoint_every: 100
  validation:
    num_problems: 64
