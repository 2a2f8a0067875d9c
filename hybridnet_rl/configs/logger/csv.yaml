# torchrl CSVLogger under <run>/csv.
backends: [csv]
project: hybridnet-rl
offline: null   # W&B: null = offline unless WANDB_MODE=online
