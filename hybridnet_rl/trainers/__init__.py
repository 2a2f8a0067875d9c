"""Training: HybridNetTrainer, a torchrl ``Trainer``, and what it is made of.

``HybridNetTrainer(policy, env, ...).fit()`` trains (its options: :class:`TrainerOptions`);
:func:`build_trainer` does the same from a Hydra config (``hybridnet-rl train``). The package
holds the training algorithms (:mod:`~hybridnet_rl.trainers.algorithms`, registry
:data:`ALGORITHMS`) with their loss modules, data sources and baselines, the trainer's options,
hooks, loggers and validation, and the schema and builder of its config.
"""

from __future__ import annotations

from hybridnet_rl.trainers.algorithms import (
    ALGORITHMS,
    OBJECTIVES,
    Algorithm,
    DataRequest,
    get_algorithm,
    register_algorithm,
)
from hybridnet_rl.trainers.baselines import (
    BASELINES,
    Baseline,
    BatchMeanBaseline,
    BestOfKBaseline,
    GreedyRolloutBaseline,
    NoBaseline,
    get_baseline,
)
from hybridnet_rl.trainers.collector import EpisodeCollector, StepCollector, step_seed
from hybridnet_rl.trainers.hooks import AdvantageHook, ValidationHook
from hybridnet_rl.trainers.imitation import LabelCollector, LabelSampler
from hybridnet_rl.trainers.loggers import TrainingLogger
from hybridnet_rl.trainers.losses import discounted_returns, normalize_advantage, reinforce_loss
from hybridnet_rl.trainers.objectives import (
    ImitationLoss,
    PolicyGradientLoss,
    SelfImitationLoss,
)
from hybridnet_rl.trainers.options import TrainerInputs, TrainerOptions
from hybridnet_rl.trainers.rollout import RepeatedGenerator, rollout, training_env
from hybridnet_rl.trainers.trainer import HybridNetTrainer, TrainResult
from hybridnet_rl.trainers.validation import Validator

__all__ = [
    "ALGORITHMS",
    "BASELINES",
    "OBJECTIVES",
    "AdvantageHook",
    "Algorithm",
    "Baseline",
    "BatchMeanBaseline",
    "BestOfKBaseline",
    "DataRequest",
    "EpisodeCollector",
    "GreedyRolloutBaseline",
    "HybridNetTrainer",
    "ImitationLoss",
    "LabelCollector",
    "LabelSampler",
    "NoBaseline",
    "PolicyGradientLoss",
    "RepeatedGenerator",
    "SelfImitationLoss",
    "StepCollector",
    "TrainResult",
    "TrainerInputs",
    "TrainerOptions",
    "TrainingLogger",
    "ValidationHook",
    "Validator",
    "discounted_returns",
    "get_algorithm",
    "get_baseline",
    "normalize_advantage",
    "register_algorithm",
    "reinforce_loss",
    "rollout",
    "step_seed",
    "training_env",
]
