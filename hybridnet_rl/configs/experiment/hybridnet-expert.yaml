# @package _global_
# Candidate generalist, phase 2 (issue 14): expert iteration from experiment=hybridnet. The
# same self-imitation on the same six task ranges and teams, but each problem's best sample is
# first improved by 50 iterations of 32 local-search moves (trainer.search;
# hybridnet_rl/trainers/search_target.py), so the policy fits schedules better than its own.
#   hybridnet-rl train experiment=hybridnet-expert
defaults:
  - hybridnet

name: hybridnet-expert
trainer:
  init_checkpoint: hybridnet
  search:
    iterations: 50
    neighbours: 32
  steps: 600
