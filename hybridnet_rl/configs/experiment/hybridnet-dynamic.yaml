# @package _global_
# Recipe of the shipped `hybridnet-dynamic` checkpoint (issue 14; its best.pt): the third phase
# of the generalist `hybridnet` (experiment=hybridnet adds the assignment features to it), and
# the generalist itself until 2026-12-17 #5 (it was shipped as hybridnet.pt; same file, renamed):
#   hybridnet-rl train experiment=hybridnet-dynamic
#   (43.0 min on the shared 2-core CPU, beside experiment=hybridnet-stochastic; best.pt = step
#   600 of 600; it ran as runs/hybridnet under the recipe name hybridnet)
# The third phase of the generalist: experiment=hybridnet-mix's self-imitation on the same six
# task ranges and teams, from the shipped hybridnet-mix, with policy.dynamic_features switched
# on (the selectors also see the partial schedule's times; their projections start at zero, so
# step 0 decodes exactly as hybridnet-mix) and a higher learning rate (1e-3, halved every 200
# steps: at 3e-4 the zero-initialised projections grow too slowly; a 100-step trial validated
# 1218.85 at 1e-3 against 1246.23 at 3e-4, from 1258.94). Validated on the same 48 generated
# problems; never on the paper's test sets.
defaults:
  - hybridnet-mix

name: hybridnet-dynamic
policy:
  dynamic_features: true
trainer:
  init_checkpoint: hybridnet-mix
  steps: 600
  lr: 1.0e-3
  lr_decay_every: 200
