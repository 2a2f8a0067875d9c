# Step-based HetGAT scheduler (the paper's HetGAT baseline): re-encodes after every pick.
_target_: hybridnet_rl.policies.HetGATScheduler
hidden_dim: 64
num_heads: 8
num_layers: 3
embed_dim: 32
selector_hidden: 32
deadline_mask: false
num_samples: 16
scale_invariant: false          # distances / horizon, estimator std / its start (graph.py)
dynamic_features: false         # HybridNet only (this scheduler re-encodes at every pick)
assignment_features: false      # HybridNet only
learning_features: false        # HybridNet only
