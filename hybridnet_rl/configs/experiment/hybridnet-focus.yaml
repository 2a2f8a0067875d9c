# @package _global_
# Trial (issue 14): a fourth phase of the generalist that weights the mix towards its largest
# training sizes (large and xl twice each), from the shipped hybridnet-dynamic (then shipped as hybridnet), at half its lr. Stopped:
# validation 1223.17 -> 1223.38 at step 100.
defaults:
  - hybridnet-dynamic

name: hybridnet-focus
env:
  generator:
    components:
      - small
      - medium
      - large
      - large
      - {num_tasks: [20, 60], num_robots: 1, num_humans: 2}
      - {num_tasks: [20, 60], num_robots: 3, num_humans: 3}
      - xl
      - xl
trainer:
  init_checkpoint: hybridnet-dynamic
  steps: 500
  lr: 5.0e-4
  lr_decay_every: 200
