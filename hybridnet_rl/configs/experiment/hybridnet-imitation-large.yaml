# @package _global_
# Supervised warm start (issue 14): fit CP-SAT's schedules of generated large problems
# (36-44 tasks, 2 robots + 2 humans), teacher-forced in the labels' canonical order (earliest
# start under the exact evaluator, then finish, then task id; see hybridnet_rl/labels.py).
# Label first (resumable: rerun the same command after a kill), then train:
#   hybridnet-rl label --preset large --num 1024 --time-limit 2 --workers 2 --out labels/large
#   hybridnet-rl train experiment=hybridnet-imitation-large
# Labelling throughput on the shared 2-core CPU: benchmarks/results/label_speed.md. The
# result is a start for REINFORCE or self-imitation (trainer.init_checkpoint=
# runs/hybridnet-imitation-large/best.pt); it has not been trained to completion here.
defaults:
  - override /env: large
  - override /policy: hybridnet

name: hybridnet-imitation-large
env:
  semantics: exact
  rounds: 1
policy:
  num_heads: 4
  lstm_dim: 64
  selector_hidden: 128
  deadline_mask: true
trainer:
  objective: imitation
  labels: labels/large
  num_problems: 32
  steps: 1000
  lr: 1.0e-3
  lr_decay_every: 500
  val_every: 100
  checkpoint_every: 100
  validation:
    num_problems: 64
    gantt: false
