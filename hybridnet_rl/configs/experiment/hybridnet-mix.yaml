# @package _global_
# Recipe of the shipped `hybridnet-mix` checkpoint (issue 14; its best.pt): the second phase of
# the generalist `hybridnet` (experiment=hybridnet adds the dynamic features to it), and the
# generalist itself until 2026-12-17 #4 (it was shipped as hybridnet.pt; same file, renamed):
#   hybridnet-rl train experiment=hybridnet-mix  (42.3 min on the shared 2-core CPU, beside
#                                                another training run; it ran as runs/hybridnet-mix
#                                                under the recipe name hybridnet)
# Self-imitation on six task ranges and teams (10-110 tasks, 1-4 robots, 2-4 humans), starting
# from the shipped RL checkpoint hybridnet-medium-greedy-rollout (its network: 4 heads, LSTM
# 64, selectors 128, deadline mask, no scale-invariant features): every step draws one
# component, samples K = 32 schedules of each of 16 fresh problems and fits the best one.
# Under the reference semantics (the paper's prefix rule; its feasible schedules are feasible
# under the exact rule too), one round as every shipped recipe. The best.pt is step 900's.
# Validated on 48 generated problems of the six components (seed 1234; greedy and best of 16);
# never on the paper's test sets. The first generalist (CP-SAT imitation, then self-imitation:
# experiment=hybridnet-from-imitation) validated worse: 64.58 % / 1601 against 70.83 / 1259.
defaults:
  - hybridnet-medium-greedy-rollout
  - override /env: mix

name: hybridnet-mix
env:
  semantics: reference
  rounds: 1
  generator:
    components:
      - small
      - medium
      - large
      - {num_tasks: [20, 60], num_robots: 1, num_humans: 2}
      - {num_tasks: [20, 60], num_robots: 3, num_humans: 3}
      - xl
trainer:
  objective: self_imitation
  baseline: batch_mean
  init_checkpoint: hybridnet-medium-greedy-rollout
  entropy_coef: 0.0
  num_problems: 16
  num_samples: 32
  steps: 900
  lr: 3.0e-4
  lr_decay_every: 300
  val_every: 100
  checkpoint_every: 25
  validation:
    num_problems: 48
    optimum: false
    gantt: false
