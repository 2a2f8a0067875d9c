# Deterministic humans, 90-110 tasks, 4 robots + 4 humans (a real cell's size; not in the paper).
defaults:
  - small
  - _self_

generator:
  name: xl
