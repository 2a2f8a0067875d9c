# @package _global_
# The first generalist (issue 14; shipped as `hybridnet` until it was replaced by
# experiment=hybridnet, which validated better: 70.83 % / 1259 against 64.58 / 1601 on the 48
# problems below; no longer shipped). Phase 2 after experiment=hybridnet-imitation (its recipe
# labels the problems and fits CP-SAT's schedules), run from the same folder:
#   hybridnet-rl train experiment=hybridnet-from-imitation     (13.9 min on the shared 2-core
#                                                               CPU; it ran as runs/hybridnet)
# Self-imitation on the same six task ranges and teams (10-110 tasks, 1-4 robots, 2-4 humans):
# every step samples K schedules of each of 16 fresh generated problems and fits the best one,
# so the policy learns from its own best schedules where the labels stop (problems CP-SAT left
# without a schedule, and the scored objective with its infeasibility penalty).
# Under the reference semantics (the paper's prefix rule; its feasible schedules are feasible
# under the exact rule too, and EDF loses little to it: on 20 generated problems each, the same
# feasibility on medium and large, 30 against 35 % on xl), one round as every shipped recipe.
# Validated on the phase-1 recipe's 48 generated problems; never on the paper's test sets.
defaults:
  - hybridnet-imitation

name: hybridnet-from-imitation
env:
  semantics: reference
trainer:
  objective: self_imitation
  labels: null
  init_checkpoint: runs/hybridnet-imitation/best.pt
  num_problems: 16
  num_samples: 32
  steps: 300       # the best.pt is step 300's; 300 more steps (trainer.steps=600 on
                   # --resume, 8.5 min more) validated worse (1704, 1777, 1783 vs 1601)
  lr: 5.0e-4
  lr_decay_every: 150
  val_every: 100
  checkpoint_every: 25
