# torchrl WandbLogger (offline by default; WANDB_MODE=online to sync) plus CSV.
defaults:
  - csv
  - _self_

backends: [csv, wandb]
