"""Table III: training time per step and evaluation time per problem, on this machine's CPU.

HybridNet and the step-based HetGAT are timed at K = 8 and 16 on each scale. Evaluation: one
problem at a time (as the reference evaluated), one best-of-K round, through
:func:`~hybridnet_rl.evaluation.run_method`; ``runtime_s`` is the per-problem time. Training:
:meth:`~hybridnet_rl.trainers.Trainer.train_step` with the paper's epoch (one problem, K = 8
episodes of 4 rounds, batch-mean baseline), after one warm-up step. The weights do not change
the cost, so a trained checkpoint is used where one exists and an untrained policy otherwise.
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Callable

import torch
from tensordict import TensorDict

from hybridnet_rl.checkpoints import load_policy
from hybridnet_rl.constants import DEFAULT_ROUNDS, SCALES
from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.paper.settings import PAPER_SETTINGS, PaperSettings
from hybridnet_rl.paper.tables import Stat
from hybridnet_rl.policies import get_policy
from hybridnet_rl.problem.generator import get_generator

#: Policies of Table III.
TIMED: tuple[str, ...] = ("hetgat", "hybridnet")
#: K of a training step (the paper's batch of 8 rollouts).
TRAIN_SAMPLES = 8
#: Evaluation: one round (as the reference timed it); training: the paper's 4-round episodes.
EVAL_SETTINGS = PAPER_SETTINGS.replace(rounds=1)
TRAIN_SETTINGS = PAPER_SETTINGS.replace(rounds=DEFAULT_ROUNDS)


def _stat(values: torch.Tensor) -> Stat:
    values = values.double().flatten()
    std = float(values.std(unbiased=False)) if values.numel() > 1 else None
    return float(values.mean()), std


def eval_times(
    sets: dict[str, TensorDict],
    checkpoints: dict[str, str | None],
    settings: PaperSettings,
    log: Callable[[str], None],
) -> dict[str, dict[str, Stat]]:
    """``{"<policy>/<K>": {scale: seconds per problem and round}}``."""
    out: dict[str, dict[str, Stat]] = {}
    for policy, k in ((p, k) for p in TIMED for k in settings.timing_ks):
        row = out.setdefault(f"{policy}/{k}", {})
        for scale in SCALES:
            log(f"Table III: evaluation time of {policy} K={k} on {scale}")
            problems = sets[scale][: settings.timing_problems]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                method = build_method(
                    policy, EVAL_SETTINGS, samples=k, checkpoint=checkpoints.get(policy)
                )
            result = run_method(method, problems, EVAL_SETTINGS, chunk_size=1, progress=False)
            row[scale] = _stat(result.runtime_s)
    return out


def train_times(
    checkpoints: dict[str, str | None], settings: PaperSettings, log: Callable[[str], None]
) -> dict[str, dict[str, Stat]] | str:
    """``{"<policy>/8": {scale: seconds per training step}}``, or why it could not be timed."""
    k, warmup = TRAIN_SAMPLES, settings.train_warmup
    try:
        from hybridnet_rl.trainers import HybridNetTrainer
    except ImportError as err:  # the trainer is optional for the tables
        return f"n/a (trainer not importable: {err})"
    out: dict[str, dict[str, Stat]] = {}
    for policy in TIMED:
        row = out.setdefault(f"{policy}/{k}", {})
        for scale in settings.train_scales:
            log(f"Table III: training time of {policy} on {scale}")
            path = checkpoints.get(policy)
            model = load_policy(path) if path else get_policy(policy)
            env = MultiRoundSchedulingEnv(generator=get_generator(scale), settings=TRAIN_SETTINGS)
            with tempfile.TemporaryDirectory() as tmp:
                seconds: list[float] = []

                def timed(trainer, step, metrics, seconds=seconds):
                    seconds.append(k * TRAIN_SETTINGS.rounds / metrics["train/samples_per_s"])

                trainer = HybridNetTrainer(
                    model,
                    env,
                    num_problems=1,
                    num_samples=k,
                    steps=settings.train_steps + warmup,
                    baseline="batch_mean",
                    val_every=0,
                    out_dir=tmp,
                    progress=False,
                    callbacks=[timed],
                )
                trainer.fit()
            row[scale] = _stat(torch.tensor(seconds[warmup:]))
    return out
