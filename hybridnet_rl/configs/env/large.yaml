# Deterministic humans, 36-44 tasks, 2 robots + 2 humans (the paper's large scale, zero-shot).
defaults:
  - small
  - _self_

generator:
  name: large
