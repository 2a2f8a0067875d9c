"""The REINFORCE training loop over the batched multi-round environment.

Each step draws ``num_problems`` fresh problems, rolls out ``num_samples`` episodes of
``rounds`` schedules for each (torchrl ``env.rollout`` with the policy as the actor), takes the
discounted returns over rounds, subtracts the baseline, optionally normalizes, and minimizes
``-(A · (log pi_task + log pi_agent))`` with Adam, gradient clipping and a step lr decay.

Every step's randomness (problems, stochastic draws, sampling) is seeded from ``(seed, step)``,
so a resumed run repeats an uninterrupted one step for step. SIGINT/SIGTERM stop the loop after
the current step and write ``last.pt``; a second SIGINT aborts at once.
"""

from __future__ import annotations

import copy
import math
import signal
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from hybridnet_rl import metrics
from hybridnet_rl.checkpoints import (
    CheckpointError,
    load_training_state,
    load_weights_into,
    policy_state,
    provenance,
    read_policy_state,
    resolve_checkpoint,
    save_policy,
    save_training_state,
)
from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.policies import SchedulingPolicy
from hybridnet_rl.trainers.baselines import Baseline, NoBaseline, get_baseline
from hybridnet_rl.trainers.loggers import TrainingLogger
from hybridnet_rl.trainers.losses import DEFAULT_GAMMA
from hybridnet_rl.trainers.objectives import (
    OBJECTIVES,
    reinforce_objective,
    self_imitation_objective,
)
from hybridnet_rl.trainers.rollout import rollout, round_rewards, training_env
from hybridnet_rl.trainers.validation import Validator

#: Policy config keys that change decoding only; weights trained with any value fit any other.
DECODING_KEYS: tuple[str, ...] = ("deadline_mask", "semantics", "num_samples")
#: Objectives that subtract a baseline (the others ignore ``baseline``).
BASELINE_OBJECTIVES: tuple[str, ...] = ("reinforce",)
#: Validation metric that selects ``best.pt`` (lower is better), per decode strategy.
SELECTION_METRIC = "adjusted_makespan"
#: Stream id of the held-out problems in :func:`step_seed` (never a training step).
HELDOUT_STREAM = 2**31 - 1


def step_seed(seed: int, step: int) -> int:
    """Seed of training step ``step`` (independent streams per step, 32 bits)."""
    return int(np.random.SeedSequence([seed, step]).generate_state(1)[0])


@dataclass
class TrainResult:
    """Outcome of :meth:`Trainer.fit`."""

    step: int
    interrupted: bool
    checkpoint: Path
    history: list[dict[str, float]] = field(default_factory=list)
    validation: dict[str, float] = field(default_factory=dict)


class Trainer:
    """Trains a scheduling policy with REINFORCE (paper defaults).

    Args:
        policy: the policy to train (a :class:`SchedulingPolicy`).
        env: a :class:`MultiRoundSchedulingEnv` with a problem generator; the trainer uses its
            settings and generator (its batch size does not matter).
        num_problems: fresh problems per step.
        num_samples: sampled episodes per problem (``K``; paper 8).
        objective: ``reinforce`` (the paper's policy gradient) or ``self_imitation``
            (maximize the log-likelihood of the best of the ``K`` samples of each problem and
            round, sampled without gradients; the baseline and advantage options are unused,
            and the baseline is never set up or refreshed).
        steps: optimizer steps in total.
        baseline: baseline name (:data:`~hybridnet_rl.trainers.baselines.BASELINES`) or instance.
        baseline_options: keyword arguments of a named baseline.
        gamma: discount over rounds.
        normalize_advantage: normalize the advantages over the batch.
        entropy_coef: weight of the entropy bonus (paper: 0).
        lr, weight_decay: Adam settings (paper: 2e-3, 5e-4).
        lr_decay_every, lr_decay: multiply the lr by ``lr_decay`` every ``lr_decay_every`` steps.
        grad_clip: max L2 norm of the gradient (paper: 0.75).
        seed: seed of every step's randomness.
        validator: scores the policy every ``val_every`` steps (and at the start and the end).
        val_every: validation period in steps (0: only at the end).
        checkpoint_every: period of ``last.pt`` in steps (also written at the end and on a signal).
        heldout_size: held-out problems for a baseline that tests on them (greedy t-test).
        out_dir: run folder (checkpoints, logs, Gantt charts).
        logger: a :class:`TrainingLogger` (``None``: no logging).
        progress: show a progress bar.
        config: the run's full config (stored in checkpoints; compared on resume).
        init_checkpoint: start from the weights of this policy or training checkpoint (a path
            or the name of a shipped checkpoint, e.g. ``hybridnet-small``).
        callbacks: ``fn(trainer, step, metrics)`` called after every step.
        flush_denormal: flush denormal floats to zero while training. A sharpening policy
            produces tiny probabilities and gate activations whose denormal arithmetic is
            several times slower on CPUs (steps slowed 4x over 2000 steps); flushing changes
            results only at the 1e-38 level, but runs with and without it are not bit-equal.
    """

    def __init__(
        self,
        policy: SchedulingPolicy,
        env: MultiRoundSchedulingEnv,
        *,
        num_problems: int = 64,
        num_samples: int = 8,
        objective: str = "reinforce",
        steps: int = 1000,
        baseline: str | Baseline = "batch_mean",
        baseline_options: dict | None = None,
        gamma: float = DEFAULT_GAMMA,
        normalize_advantage: bool = True,
        entropy_coef: float = 0.0,
        lr: float = 2e-3,
        weight_decay: float = 5e-4,
        lr_decay_every: int = 4000,
        lr_decay: float = 0.5,
        grad_clip: float = 0.75,
        seed: int = 0,
        validator: Validator | None = None,
        val_every: int = 100,
        checkpoint_every: int = 200,
        heldout_size: int = 256,
        out_dir: str | Path = "runs/train",
        logger: TrainingLogger | None = None,
        progress: bool = True,
        config: dict | None = None,
        init_checkpoint: str | Path | None = None,
        callbacks: list[Callable] | None = None,
        flush_denormal: bool = True,
    ) -> None:
        if num_problems < 1 or num_samples < 1 or steps < 0:
            raise ValueError("num_problems and num_samples must be >= 1 and steps >= 0")
        if checkpoint_every < 1 or val_every < 0 or lr_decay_every < 1:
            raise ValueError("checkpoint_every and lr_decay_every must be >= 1, val_every >= 0")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        self.policy = policy
        self.objective = objective
        self.env = training_env(env, num_problems, num_samples)
        self.num_problems, self.num_samples = int(num_problems), int(num_samples)
        self.steps = int(steps)
        self.gamma = float(gamma)
        self.normalize = bool(normalize_advantage)
        self.entropy_coef = float(entropy_coef)
        self.grad_clip = float(grad_clip)
        self.seed = int(seed)
        self.validator = validator
        self.val_every = int(val_every)
        self.checkpoint_every = int(checkpoint_every)
        self.out_dir = Path(out_dir)
        self.logger = logger
        self.progress = progress
        self.config = copy.deepcopy(config) if config is not None else {}
        self.callbacks = list(callbacks or [])
        self.flush_denormal = bool(flush_denormal)
        #: Provenance of the checkpoint training started from (kept in every checkpoint).
        self.init: dict | None = None
        if init_checkpoint is not None:
            path = resolve_checkpoint(init_checkpoint)
            state = read_policy_state(path)
            load_weights_into(state, policy, str(path), ignore=DECODING_KEYS)
            self.init = provenance(state, path)
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=lr, weight_decay=weight_decay)
        self.scheduler = torch.optim.lr_scheduler.StepLR(
            self.optimizer, step_size=lr_decay_every, gamma=lr_decay
        )
        if isinstance(baseline, str):
            baseline = get_baseline(baseline, **(baseline_options or {}))
        if objective not in BASELINE_OBJECTIVES:
            # nothing reads it: no frozen copy, held-out set or refresh t-tests to pay for
            baseline = NoBaseline()
        self.baseline = baseline
        heldout = None
        if getattr(baseline, "needs_heldout", False):
            generator = copy.deepcopy(env.generator)
            generator.reseed(step_seed(self.seed, HELDOUT_STREAM))
            heldout = generator(heldout_size)
        baseline.setup(policy, self.env, self.num_samples, heldout)
        self.sampler = torch.Generator()
        self.step = 0
        self.best_value = math.inf
        self.history: list[dict[str, float]] = []
        self._stop: str | None = None

    # -- one step ---------------------------------------------------------------------------

    def train_step(self, step: int) -> dict[str, float]:
        """Sample, evaluate and update once; returns the step's metrics."""
        b, k, r = self.num_problems, self.num_samples, self.env.settings.rounds
        seed = step_seed(self.seed, step)
        self.env.set_seed(seed)
        self.sampler.manual_seed(seed)
        start = time.perf_counter()
        reset_td = self.env.reset()
        with torch.set_grad_enabled(self.objective == "reinforce"):
            episodes = rollout(self.env, self.policy, reset_td, "sample", self.sampler, k)
        rewards = round_rewards(episodes).view(b, k, r)
        if self.objective == "reinforce":
            loss, values = reinforce_objective(
                episodes,
                rewards,
                lambda returns: self.baseline(returns, reset_td, self.env, self.gamma, seed),
                self.gamma,
                self.normalize,
                self.entropy_coef,
            )
        else:
            loss, values = self_imitation_objective(
                self.policy, episodes, rewards, self.entropy_coef
            )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        seconds = time.perf_counter() - start
        nxt = episodes["next"]
        horizon = reset_td["horizon"].unsqueeze(-1)
        return {
            "train/loss": loss.item(),
            "train/reward": rewards.mean().item(),
            "train/feasibility_pct": metrics.feasibility_pct(nxt["feasible"]),
            "train/adjusted_makespan": metrics.adjusted_makespan(
                nxt["makespan"], nxt["feasible"], horizon
            ),
            **values,
            "train/grad_norm": float(grad_norm),
            "train/lr": self.optimizer.param_groups[0]["lr"],
            "train/samples_per_s": b * k * r / seconds,
        }

    # -- loop -------------------------------------------------------------------------------

    def fit(self) -> TrainResult:
        """Train until ``steps`` (or a signal); returns the last step and the checkpoint."""
        self.policy.train()
        if self.flush_denormal:
            torch.set_flush_denormal(True)
        previous = self._install_signals()
        validation: dict[str, float] = {}
        bar = tqdm(
            total=self.steps,
            initial=self.step,
            desc="train",
            unit="step",
            disable=not self.progress,
            dynamic_ncols=True,
        )
        try:
            if self.step == 0 and self.validator is not None and self.val_every:
                validation = self._validate(0)
                if self.logger is not None:
                    self.logger.log_scalars({f"val/{k}": v for k, v in validation.items()}, 0)
            while self.step < self.steps and self._stop is None:
                step = self.step + 1
                values = self.train_step(step)
                self.step = step
                values.update(self.baseline.update(self.policy, step))
                if self.validator is not None and self.val_every and step % self.val_every == 0:
                    validation = self._validate(step)
                    values.update({f"val/{k}": v for k, v in validation.items()})
                self._log(values, step)
                for callback in self.callbacks:
                    callback(self, step, values)
                if step % self.checkpoint_every == 0 and step < self.steps:
                    self.save()
                bar.update(1)
                bar.set_postfix(
                    reward=f"{values['train/reward']:.1f}",
                    feas=f"{values['train/feasibility_pct']:.1f}",
                    refresh=False,
                )
        finally:
            bar.close()
            self._restore_signals(previous)
        interrupted = self._stop is not None
        if not interrupted and self.validator is not None:
            if not (self.val_every and self.step % self.val_every == 0 and self.step > 0):
                validation = self._validate(self.step)
                self._log({f"val/{k}": v for k, v in validation.items()}, self.step)
        path = self.save()
        if not interrupted:
            self._save_policy(self.out_dir / "policy.pt")
        if interrupted:
            tqdm.write(f"stopped by {self._stop} at step {self.step}; resume from {path}")
        if self.logger is not None:
            self.logger.close()
        return TrainResult(self.step, interrupted, path, self.history, validation)

    def _log(self, values: dict[str, float], step: int) -> None:
        self.history.append({"step": step, **values})
        if self.logger is not None:
            self.logger.log_scalars(values, step)

    def _validate(self, step: int) -> dict[str, float]:
        values = self.validator(self.policy, step)
        if self.logger is not None:
            gantt = getattr(self.validator, "last_gantt", None)
            if gantt is not None:
                self.logger.log_image("val/gantt", gantt, step)
        decode = self.validator.decodes[-1]
        score = values.get(f"{decode}/{SELECTION_METRIC}", math.nan)
        if step > 0 and score < self.best_value:
            self.best_value = score
            self._save_policy(self.out_dir / "best.pt")
        return values

    # -- signals ----------------------------------------------------------------------------

    def _install_signals(self) -> dict | None:
        if threading.current_thread() is not threading.main_thread():
            return None
        self._stop = None

        def handler(signum, frame):
            if self._stop is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self._stop = signal.Signals(signum).name

        return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}

    @staticmethod
    def _restore_signals(previous: dict | None) -> None:
        for sig, old in (previous or {}).items():
            signal.signal(sig, old)

    # -- checkpoints ------------------------------------------------------------------------

    def _save_policy(self, path: Path) -> Path:
        return save_policy(self.policy, path, train_config=self.config, init=self.init)

    def state(self) -> dict:
        """Everything :meth:`restore` needs (tensors and plain values only)."""
        return {
            **policy_state(self.policy, self.config, self.init),
            "step": self.step,
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "baseline": {"name": self.baseline.name, "state": self.baseline.state_dict()},
            "rng": {"torch": torch.get_rng_state()},
            "best_value": self.best_value,
            "wandb_id": None if self.logger is None else self.logger.wandb_id,
        }

    def save(self, path: str | Path | None = None) -> Path:
        """Write the training checkpoint (default ``<out_dir>/last.pt``)."""
        return save_training_state(path or self.out_dir / "last.pt", self.state())

    def restore(self, path: str | Path) -> None:
        """Continue from a training checkpoint (``last.pt`` or a run folder)."""
        state = load_training_state(path)
        load_weights_into(state, self.policy, str(path))
        saved = state["baseline"]
        if saved["name"] != self.baseline.name:
            raise CheckpointError(
                f"{path}: trained with baseline {saved['name']!r}, this run uses "
                f"{self.baseline.name!r}"
            )
        changed = _diff(state["train_config"], self.config)
        if changed:
            warnings.warn(f"resuming with a changed config: {changed}", stacklevel=2)
        try:
            self.optimizer.load_state_dict(state["optimizer"])
            self.scheduler.load_state_dict(state["scheduler"])
            self.baseline.load_state_dict(saved["state"])
        except (ValueError, KeyError, RuntimeError) as err:
            raise CheckpointError(f"{path}: optimizer/baseline state does not fit: {err}") from err
        torch.set_rng_state(state["rng"]["torch"])
        self.step = int(state["step"])
        self.best_value = float(state.get("best_value", math.inf))
        self.init = state.get("init", self.init)
        if self.logger is not None:
            # steps logged after this checkpoint (a kill between checkpoints) are replayed
            self.logger.rewind(self.step)


def _diff(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _diff(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out
