# 4-5 tasks and 2 rounds: smoke tests and CI.
defaults:
  - small
  - _self_

generator:
  num_tasks: [4, 5]
rounds: 2
