# @package _global_
# A tried and rejected phase 2 of the generalist (issue 14; not shipped): expert iteration from
# the shipped `hybridnet`. The same self-imitation on the same six task ranges and teams, but
# each problem's best sample is first improved by 50 iterations of 32 local-search moves
# (trainer.search; hybridnet_rl/trainers/search_target.py), so the policy fits schedules better
# than its own.
#   hybridnet-rl train experiment=hybridnet-expert
# Measured 2026-12-17 (at nice 19 beside benchmarks, stopped at step 237 of 600; resumable):
# the search replaced 31 % of the targets, and the validation of experiment=hybridnet's 48
# problems (best of 16) fell from 70.83 % / 1258.94 at step 0 to 64.58 / 1554.10 at step 100
# and 41.67 / 2196.04 at step 200. Fitting better schedules than the policy's own made it worse;
# why is not known yet (the targets score better under the run's rule on the true durations).
defaults:
  - hybridnet

name: hybridnet-expert
trainer:
  init_checkpoint: hybridnet
  search:
    iterations: 50
    neighbours: 32
  steps: 600
