# HybridNet: HetGAT encoder + LSTM schedule propagator (paper: hidden 64, 8 heads, LSTM 32).
_target_: hybridnet_rl.policies.HybridNetPolicy
hidden_dim: 64
num_heads: 8
num_layers: 3
lstm_dim: 32
selector_hidden: 64
deadline_mask: false            # mask pairs that would certainly miss a deadline (ablation)
num_samples: 16
scale_invariant: false          # distances / horizon, estimator std / its start (graph.py)
dynamic_features: false         # the partial schedule's times on each pick, / mean duration (hybridnet.py)
assignment_features: false      # finish beyond the best agent and the makespan (hybridnet.py)
learning_features: false        # what practice saves over the rounds left (policies/learning.py)
