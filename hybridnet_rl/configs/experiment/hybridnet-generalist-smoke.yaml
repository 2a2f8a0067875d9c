# @package _global_
# Smoke run of the generalist's ingredients (issue 14), not a shipped checkpoint's recipe: the
# size and team curriculum (env=mix: every step one task range of 10-220 tasks and a team of
# 1-8 robots and 0-8 humans) with the scale-invariant features, three steps of tiny batches.
#   hybridnet-rl train experiment=hybridnet-generalist-smoke
defaults:
  - override /env: mix
  - override /trainer: ci

name: hybridnet-generalist-smoke
env:
  rounds: 2
policy:
  scale_invariant: true
trainer:
  num_problems: 2
  num_samples: 2
  validation:
    num_problems: 3      # one component each, padded together (Generator.draw_batch)
    optimum: false       # CP-SAT on up to 220 tasks is not a smoke test
