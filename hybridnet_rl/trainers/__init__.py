"""Training: REINFORCE with the paper's baselines over the batched multi-round environment.

``Trainer(policy, env, ...).fit()`` trains; :func:`build_trainer` does the same from a Hydra
config (``hybridnet-rl train``).
"""

from __future__ import annotations

from hybridnet_rl.trainers.baselines import (
    BASELINES,
    Baseline,
    BatchMeanBaseline,
    BestOfKBaseline,
    GreedyRolloutBaseline,
    NoBaseline,
    get_baseline,
)
from hybridnet_rl.trainers.loggers import TrainingLogger
from hybridnet_rl.trainers.losses import discounted_returns, normalize_advantage, reinforce_loss
from hybridnet_rl.trainers.objectives import (
    OBJECTIVES,
    reinforce_objective,
    self_imitation_objective,
)
from hybridnet_rl.trainers.rollout import RepeatedGenerator, rollout, training_env
from hybridnet_rl.trainers.trainer import Trainer, TrainResult, step_seed
from hybridnet_rl.trainers.validation import Validator

__all__ = [
    "BASELINES",
    "OBJECTIVES",
    "Baseline",
    "BatchMeanBaseline",
    "BestOfKBaseline",
    "GreedyRolloutBaseline",
    "NoBaseline",
    "RepeatedGenerator",
    "TrainResult",
    "Trainer",
    "TrainingLogger",
    "Validator",
    "discounted_returns",
    "get_baseline",
    "normalize_advantage",
    "reinforce_loss",
    "reinforce_objective",
    "rollout",
    "self_imitation_objective",
    "step_seed",
    "training_env",
]
