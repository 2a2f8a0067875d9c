# The size and team curriculum (issue 14): every training step draws one task range and team
# (hybridnet_rl.problem.mixture.MixtureGenerator), deterministic humans. null keeps the mix preset's
# value; give either the three ranges or components.
defaults:
  - small
  - _self_

generator:
  name: mix
  num_tasks: null         # [low, high] of a step's centre task count, log-uniform (mix: [10, 220])
  num_robots: null        # [low, high] robots per step, uniform (mix: [1, 8])
  num_humans: null        # [low, high] humans per step, uniform; empty teams redrawn (mix: [0, 8])
  task_spread: 0.1        # a step's problems have centre ± 10 % tasks (as the presets)
  components: null        # instead of the ranges: a list of presets or {num_tasks, num_robots, num_humans}
  rejection: null         # null: problem for teams of <= 2 robots, task above (see mixture.py)
