# REINFORCE with the paper's defaults; many fresh problems per step.
# Every trainer option (its default, doc and value rule) is a field of
# hybridnet_rl.trainers.options.TrainerOptions, which trainer/hybridnet (HybridNetTrainerConfig)
# is derived from; `hybridnet-rl train --print-config` lists each with its value and doc.
# objective is set by the algorithm group (configs/algorithm/: reinforce, self_imitation,
# imitation, learning_reinforce; algorithm=NAME or trainer.objective=NAME).
defaults:
  - hybridnet             # HybridNetTrainerConfig (ConfigStore: trainer/hybridnet)
  - _self_

validation:               # the Validator's options (hybridnet_rl.trainers.validation)
  num_problems: 128
  seed: 1234
  data: null              # paper:small, paper:medium or a folder instead of generated problems
  rounds: ${env.rounds}
  decodes: [greedy, best_of_k]
  samples: 16             # K of best_of_k
  optimum: true           # CP-SAT optimum of round 1 for the gap
  gantt: true             # draw a validation schedule at every validation
