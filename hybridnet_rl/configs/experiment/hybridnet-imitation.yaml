# @package _global_
# Phase 1 of the first generalist (issue 14; experiment=hybridnet-from-imitation; neither is
# shipped any more: experiment=hybridnet replaced them): a supervised warm start on CP-SAT's
# schedules of generated problems of six task ranges and teams (10-110 tasks, 1-4 robots, 2-4
# humans), teacher-forced in the labels' canonical order (earliest start under the exact
# evaluator, then finish, then task id; hybridnet_rl/labels.py). The label sets take turns by
# step (trainer.labels is a list); the loss is per scheduled pair, so every size weighs alike.
# The policy has the scale-invariant features, so one set of weights serves every task count.
# Label first (each command resumable: rerun it after a kill; 20.5 min for all six with 2
# workers), then train (resumable with
# `hybridnet-rl train --resume runs/hybridnet-imitation`):
#   hybridnet-rl label --preset small --num 1024 --seed 1 --time-limit 1 --workers 2 --out labels/small
#   hybridnet-rl label --preset medium --num 1024 --seed 1 --time-limit 2 --workers 2 --out labels/medium
#   hybridnet-rl label --preset large --num 768 --seed 1 --time-limit 2 --workers 2 --out labels/large
#   hybridnet-rl label --tasks 20:60 --robots 1 --humans 2 --num 256 --seed 1 --time-limit 2 --workers 2 --out labels/n20-60-r1-h2
#   hybridnet-rl label --tasks 20:60 --robots 3 --humans 3 --num 256 --seed 1 --time-limit 2 --workers 2 --out labels/n20-60-r3-h3
#   hybridnet-rl label --preset xl --num 256 --seed 1 --time-limit 4 --workers 2 --out labels/xl
#   hybridnet-rl train experiment=hybridnet-imitation     (22.0 min on the shared 2-core CPU)
# Validation: 48 generated problems of the same six components (seed 1234, not the labels'
# stream), greedy and best of 16, exact semantics, one round; never the paper's test sets.
defaults:
  - override /env: mix
  - override /policy: hybridnet

name: hybridnet-imitation
env:
  semantics: exact
  rounds: 1
  generator:
    components:
      - small
      - medium
      - large
      - {num_tasks: [20, 60], num_robots: 1, num_humans: 2}
      - {num_tasks: [20, 60], num_robots: 3, num_humans: 3}
      - xl
policy:
  deadline_mask: true
  scale_invariant: true
trainer:
  objective: imitation
  labels:
    - labels/small
    - labels/medium
    - labels/large
    - labels/n20-60-r1-h2
    - labels/n20-60-r3-h3
    - labels/xl
  num_problems: 32
  steps: 1200
  lr: 1.0e-3
  lr_decay_every: 800
  val_every: 250
  checkpoint_every: 50
  validation:
    num_problems: 48
    optimum: false
    gantt: false
