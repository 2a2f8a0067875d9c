# Deterministic humans, 36-44 tasks (the paper's large scale, zero-shot in the paper).
defaults:
  - small
  - _self_

generator:
  name: large
