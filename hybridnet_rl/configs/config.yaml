# hybridnet-rl train: one option of each group; override any key on the command line, e.g.
#   hybridnet-rl train env=medium trainer.baseline=greedy_rollout logger=wandb
#   hybridnet-rl train algorithm=self_imitation
defaults:
  - env: small
  - policy: hybridnet
  - trainer: default
  - algorithm: reinforce    # writes trainer.objective (and its keys): algorithm=imitation ...
  - logger: csv
  - _self_
  - optional experiment: null   # recipes (experiment/*.yaml) override the keys below
  - override hydra/job_logging: none    # python -m hybridnet_rl.train: the run folder holds
  - override hydra/hydra_logging: none  # the logs; Hydra writes no outputs/ folder or log

name: null     # run name (default: <generator>-<policy>-<timestamp>)
out_dir: null  # run folder (default: runs/<name>)
seed: 0        # seed of every training step's problems and samples

hydra:
  output_subdir: null
  run:
    dir: .
