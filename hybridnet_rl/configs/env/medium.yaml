# Deterministic humans, 18-22 tasks (the paper's medium scale).
defaults:
  - small
  - _self_

generator:
  name: medium
