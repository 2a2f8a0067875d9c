# @package _global_
# hybridnet-rl train experiment=ci: a few steps of a tiny policy on tiny problems.
defaults:
  - override /env: tiny
  - override /policy: tiny
  - override /trainer: ci
