# Deterministic humans, 18-22 tasks, 2 robots + 2 humans (the paper's medium scale).
defaults:
  - small
  - _self_

generator:
  name: medium
