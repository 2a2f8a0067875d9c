# @package _global_
# Trial recipe of a learning-aware HybridNet (NOT shipped: `--method hybridnet-learning` runs the
# generalist's weights, hybridnet_rl/solvers/learning.py):
#   hybridnet-rl train experiment=hybridnet-learning       (resume: --resume runs/hybridnet-learning)
# Measured: 15 steps in 46 min on the shared 2-core CPU (load 12-16 from parallel runs; about
# 3 min a step of 4 problems x 8 episodes x 4 rounds, every round re-encoded per episode), then
# stopped. Greedy validation (16 generated problems, 4 rounds): 649.98 at step 0, 652.28 at
# step 10, feasibility 59.4 % both: no gain at this budget, so no checkpoint was shipped.
# The generalist `hybridnet` extended with policy.learning_features (zero-initialised, so step 0
# decodes exactly as the generalist): each pick also sees what practising it saves over the
# rounds left and how far the human is from the learning curve's asymptote. Humans who really
# learn (learning="gradual"), exact semantics, 4-round episodes.
# Objective: the trainer's REINFORCE is already episodic: the advantage of round t is the
# undiscounted return-to-go G_t = r_t + ... + r_R (gamma 1) minus the mean G_t of the K episodes
# of the same problem (batch_mean), so a schedule that gives a human practice is paid by the
# faster rounds after it, and rounds before it get no credit for it. A critic (GAE) was not
# added: its value of the multi-round state would have to be learned from scratch within the
# budget, while the K-sample baseline is exact for the problem at hand.
# Generated problems only (seed 1; the learning benchmark's set is seed 0).
defaults:
  - override /env: medium
  - override /algorithm: learning_reinforce   # REINFORCE, gamma 1, learning features required

name: hybridnet-learning
seed: 1
env:
  semantics: exact
  rounds: 4
  generator:
    learning: gradual
policy:
  num_heads: 4
  lstm_dim: 64
  selector_hidden: 128
  deadline_mask: true
  dynamic_features: true
  assignment_features: true
  learning_features: true
trainer:
  init_checkpoint: hybridnet
  baseline: batch_mean
  num_problems: 4
  num_samples: 8
  steps: 20
  lr: 2.0e-4
  lr_decay_every: 10
  val_every: 10
  checkpoint_every: 2
  validation:
    num_problems: 16
    seed: 4321
    decodes: [greedy]
    optimum: false
    gantt: false
