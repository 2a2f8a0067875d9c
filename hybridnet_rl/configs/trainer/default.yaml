# REINFORCE with the paper's defaults; many fresh problems per step.
defaults:
  - hybridnet             # HybridNetTrainerConfig (ConfigStore: trainer/hybridnet)
  - _self_

num_problems: 64          # fresh problems per step
num_samples: 8            # K sampled episodes per problem (paper batch size 8)
# objective: set by the algorithm group (configs/algorithm/: reinforce, self_imitation,
#   imitation, learning_reinforce; algorithm=NAME or trainer.objective=NAME)
labels: null              # imitation: a folder written by hybridnet-rl label
search: null              # self_imitation: {iterations: I, neighbours: M} of local search that
                          # improve each best sample before it is fitted (null: fit it as sampled);
                          # optional max_nll_gap: G drops found lists G nats less likely than it
steps: 2000
baseline: batch_mean      # batch_mean (paper step-based) | best_of_k | greedy_rollout | none
baselines:                # options of each baseline
  best_of_k:
    weight: 1.0           # bonus of the best of the K episodes: its margin over the runner-up
  greedy_rollout:
    update_every: 100     # steps between refreshes (or t-tests) of the frozen greedy copy
    ttest: true           # refresh only if a paired t-test on held-out problems favours the learner
    alpha: 0.05
heldout_size: 256         # held-out problems of the greedy t-test
gamma: 0.99               # discount over rounds
normalize_advantage: true
entropy_coef: 0.0
lr: 2.0e-3
weight_decay: 5.0e-4
lr_decay_every: 4000      # lr x lr_decay every this many steps
lr_decay: 0.5
grad_clip: 0.75
val_every: 100            # 0: validate only at the end
checkpoint_every: 200
init_checkpoint: null     # start from these weights (policy or training checkpoint)
progress: true
flush_denormal: true      # denormal floats -> 0 (several times faster late in training)
device: null              # cpu (default), cuda, cuda:1, ...: problems, env, policy, baselines
validation:
  num_problems: 128
  seed: 1234
  data: null              # paper:small, paper:medium or a folder instead of generated problems
  rounds: ${env.rounds}
  decodes: [greedy, best_of_k]
  samples: 16             # K of best_of_k
  optimum: true           # CP-SAT optimum of round 1 for the gap
  gantt: true             # draw a validation schedule at every validation
