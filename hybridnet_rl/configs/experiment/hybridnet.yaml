# @package _global_
# Recipe of the shipped generalist `hybridnet` checkpoint (issue 14; its best.pt), the default
# of `--checkpoint` for the hybridnet method, hybridnet-search and demo:
#   hybridnet-rl train experiment=hybridnet
#   (31.1 min on the shared 2-core CPU, beside another training run and benchmarks; best.pt =
#   step 500 of 500; it ran as runs/hybridnet-assign under the recipe name hybridnet-assign)
# The fourth phase of the generalist: experiment=hybridnet-dynamic's self-imitation on the same
# six task ranges and teams, from the shipped hybridnet-dynamic, with policy.assignment_features
# switched on (the task selector also sees each task's finish on the chosen agent beyond the
# earliest finish on any agent and beyond the current makespan; zero-initialised, so step 0
# decodes exactly as hybridnet-dynamic), lr 1e-3 halved every 200 steps. Validated on the same
# 48 generated problems: 1163.15 (feasible makespan 365.91) -> 1158.85 (359.85) at step 500;
# never on the paper's test sets.
defaults:
  - hybridnet-dynamic

name: hybridnet
policy:
  assignment_features: true
trainer:
  init_checkpoint: hybridnet-dynamic
  steps: 500
  lr: 1.0e-3
  lr_decay_every: 200
