# @package _global_
# A tried and rejected phase of the generalist (issue 14; not shipped): expert iteration from
# the shipped `hybridnet-mix` (then shipped as `hybridnet`). The same self-imitation on the same
# six task ranges and teams, but each problem's best sample is first improved by 50 iterations
# of 32 local-search moves (trainer.search; hybridnet_rl/trainers/search_target.py), so the
# policy fits schedules better than its own.
#   hybridnet-rl train experiment=hybridnet-expert
# Measured 2026-12-17 (at nice 19 beside benchmarks, stopped at step 237 of 600; resumable):
# the search replaced 31 % of the targets, and the validation of experiment=hybridnet's 48
# problems (best of 16) fell from 70.83 % / 1258.94 at step 0 to 64.58 / 1554.10 at step 100
# and 41.67 / 2196.04 at step 200. Fitting better schedules than the policy's own made it worse.
# The likely cause, measured on 16 medium and 16 large problems: the search's schedules are 5-16 %
# shorter, but the policy gives their list order a teacher-forced NLL of 5.6-51 per pair (6 of 9
# changed large ones not decodable at all), against 1.1-2.2 for its own best samples, so a few
# near-impossible picks dominate the gradient. Re-listing the found schedule in an order the
# decoder would produce, or a bound on the NLL of an accepted target, is the next thing to try.
defaults:
  - hybridnet-mix

name: hybridnet-expert
trainer:
  init_checkpoint: hybridnet-mix
  search:
    iterations: 50
    neighbours: 32
  steps: 600
