# A very small HybridNet for smoke tests and CI.
defaults:
  - hybridnet
  - _self_

hidden_dim: 16
num_heads: 2
lstm_dim: 8
selector_hidden: 16
