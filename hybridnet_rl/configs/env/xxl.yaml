# Deterministic humans, 180-220 tasks, 8 robots + 8 humans (a warehouse's size; not in the paper).
defaults:
  - small
  - _self_

generator:
  name: xxl
