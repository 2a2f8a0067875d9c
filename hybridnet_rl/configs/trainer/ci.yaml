# A few steps on tiny batches: smoke tests and CI.
defaults:
  - default
  - _self_

num_problems: 3
num_samples: 4
steps: 3
val_every: 0
checkpoint_every: 2
heldout_size: 8
progress: false
baselines:
  greedy_rollout:
    update_every: 2
validation:
  num_problems: 4
  samples: 2
