"""The hooks of :class:`~hybridnet_rl.trainers.HybridNetTrainer` (torchrl ``TrainerHookBase``).

Each training step's metrics gather in ``trainer.step_log`` (a dict, new at every batch) as
the hooks run:

* ``batch_process``: :class:`AdvantageHook` (the baseline writes ``advantage``);
* ``pre_steps_log``: :class:`BatchMetrics` (reward, feasibility, adjusted makespan);
* ``post_optim_complete_log``: :class:`LossMetrics` (loss, gradient norm, loss metrics);
* ``post_steps``: torchrl's ``LRSchedulerHook``, :class:`StepTiming`, the baseline refresh;
* ``post_steps_log``: :class:`ValidationHook`, :class:`StepLogger` (history, loggers, user
  callbacks, progress bar) and :class:`CheckpointHook` (``last.pt``).

A user adds their own with ``trainer.register_op(dest, fn)``; a ``post_steps_log`` hook that
returns a dict shows it on torchrl's progress bar.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.trainers import TrainerHookBase
from tqdm.auto import tqdm

from hybridnet_rl import metrics
from hybridnet_rl.trainers import distributed
from hybridnet_rl.trainers.baselines import Baseline
from hybridnet_rl.trainers.losses import NORMALIZE_EPS, discounted_returns, normalize_advantage
from hybridnet_rl.trainers.rollout import round_rewards

#: Validation metric that selects ``best.pt`` (lower is better), per decode strategy.
SELECTION_METRIC = "adjusted_makespan"


class _StatelessHook(TrainerHookBase):
    """A hook whose state lives elsewhere (the trainer's checkpoint)."""

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        """Nothing to restore."""


class AdvantageHook(_StatelessHook):
    """Writes ``advantage [rows, R]`` into each batch: discounted returns minus the baseline.

    Args:
        baseline: the :class:`~hybridnet_rl.trainers.baselines.Baseline`.
        gamma: discount over rounds.
        normalize: normalize the advantages over the batch.
        advantage_key: where to write the advantage (the loss module's ``advantage`` key).
    """

    def __init__(
        self,
        baseline: Baseline,
        gamma: float,
        normalize: bool,
        advantage_key: str = "advantage",
    ) -> None:
        self.baseline = baseline
        self.gamma = float(gamma)
        self.normalize = bool(normalize)
        self.advantage_key = advantage_key
        self.trainer = None

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        collector = self.trainer.collector
        k = collector.num_samples
        rows, r = batch.shape
        returns = discounted_returns(round_rewards(batch).view(rows // k, k, r), self.gamma)
        with torch.no_grad():
            value = self.baseline(
                returns, collector.reset_td, collector.env, self.gamma, collector.seed_of_step
            )
        advantage = returns - value
        self.trainer.step_log["train/advantage_std"] = advantage.std().item()
        if self.normalize and distributed.world_size() > 1:
            # statistics over every rank's episodes, as one process would normalize them
            mean, std = distributed.global_mean_std(advantage)
            advantage = (advantage - mean) / (std + NORMALIZE_EPS)
        elif self.normalize:
            advantage = normalize_advantage(advantage, NORMALIZE_EPS)
        batch.set(self.advantage_key, advantage.reshape(rows, r))
        return batch

    def refresh(self) -> None:
        """After the optimizer step: let the baseline refresh (greedy rollout's t-test)."""
        metrics = self.baseline.update(self.trainer.policy, self.trainer.step)
        model = getattr(self.baseline, "model", None)
        if metrics and model is not None:
            # the refresh decision (a t-test) must be the same on every rank: rank 0's wins
            distributed.broadcast_parameters(model)
        self.trainer.step_log.update(metrics)

    def register(self, trainer, name: str = "advantage") -> None:
        self.trainer = trainer
        trainer.register_op("batch_process", self)
        trainer.register_op("post_steps", self.refresh)


class BatchMetrics(_StatelessHook):
    """Mean reward, feasibility and adjusted makespan of the collected episodes."""

    def __call__(self, batch: TensorDictBase) -> None:
        nxt = batch["next"]
        horizon = self.trainer.collector.reset_td["horizon"].unsqueeze(-1)
        self.trainer.step_log.update(
            {
                "train/reward": round_rewards(batch).mean().item(),
                "train/feasibility_pct": metrics.feasibility_pct(nxt["feasible"]),
                "train/adjusted_makespan": metrics.adjusted_makespan(
                    nxt["makespan"], nxt["feasible"], horizon
                ),
            }
        )

    def register(self, trainer, name: str = "batch_metrics") -> None:
        self.trainer = trainer
        trainer.register_op("pre_steps_log", self)


class LossMetrics(_StatelessHook):
    """The loss (sum of the ``loss_*`` entries), gradient norm and the loss module's metrics."""

    def __call__(self, optim_steps: int, losses: TensorDictBase | None) -> None:
        if losses is None:
            return
        log = self.trainer.step_log
        total = 0.0
        for key, value in losses.items():
            if key.startswith("loss_"):
                total = total + value
            elif key.startswith("grad_norm"):
                log["train/grad_norm"] = float(value)
            else:
                log[f"train/{key}"] = float(value)
        log["train/loss"] = float(total)

    def register(self, trainer, name: str = "loss_metrics") -> None:
        self.trainer = trainer
        trainer.register_op("post_optim_complete_log", self)


class StepTiming(_StatelessHook):
    """Learning rate after the step and the step's throughput (collection to update)."""

    def __call__(self) -> None:
        trainer = self.trainer
        seconds = time.perf_counter() - trainer.collector.started
        trainer.step_log["train/lr"] = trainer.optimizer.param_groups[0]["lr"]
        trainer.step_log["train/samples_per_s"] = trainer.collector.frames_per_batch / seconds

    def register(self, trainer, name: str = "step_timing") -> None:
        self.trainer = trainer
        trainer.register_op("post_steps", self)


class ValidationHook(TrainerHookBase):
    """Validates every ``every`` steps (and before the first), keeps ``best.pt``.

    Args:
        validator: a :class:`~hybridnet_rl.trainers.validation.Validator`.
        every: period in steps (0: only at the end, from :meth:`final`).
    """

    def __init__(self, validator, every: int) -> None:
        self.validator = validator
        self.every = int(every)
        self.best_value = math.inf
        self.last: dict[str, float] = {}
        self.trainer = None

    def validate(self, step: int) -> dict[str, float]:
        trainer = self.trainer
        values = self.validator(trainer.policy, step)
        gantt = getattr(self.validator, "last_gantt", None)
        if trainer.logger_out is not None and gantt is not None:
            trainer.logger_out.log_image("val/gantt", gantt, step)
        decode = self.validator.decodes[-1]
        score = values.get(f"{decode}/{SELECTION_METRIC}", math.nan)
        if step > 0 and score < self.best_value:
            self.best_value = score
            trainer.save_policy(trainer.out_dir / "best.pt")
        self.last = values
        return values

    def at_start(self) -> None:
        if self.trainer.step == 0 and self.every:
            values = self.validate(0)
            if self.trainer.logger_out is not None:
                self.trainer.logger_out.log_scalars({f"val/{k}": v for k, v in values.items()}, 0)

    def __call__(self, batch: TensorDictBase | None = None) -> None:
        step = self.trainer.step
        if self.every and step % self.every == 0:
            values = self.validate(step)
            self.trainer.step_log.update({f"val/{k}": v for k, v in values.items()})

    def final(self) -> dict[str, float] | None:
        """Validate after the last step unless the loop just did; returns the new metrics."""
        step = self.trainer.step
        if self.every and step % self.every == 0 and step > 0:
            return None
        return {f"val/{k}": v for k, v in self.validate(step).items()}

    def state_dict(self) -> dict:
        return {"best_value": self.best_value}

    def load_state_dict(self, state_dict: dict) -> None:
        self.best_value = float(state_dict.get("best_value", math.inf))

    def register(self, trainer, name: str = "validation") -> None:
        self.trainer = trainer
        trainer.register_op("setup", self.at_start)
        trainer.register_op("post_steps_log", self)


class StepLogger(_StatelessHook):
    """Ends a step's logging: history, the run's loggers, user callbacks, progress bar.

    Args:
        callbacks: ``fn(trainer, step, metrics)`` called after every step.
    """

    def __init__(self, callbacks: list[Callable] | None = None) -> None:
        self.callbacks = [] if callbacks is None else callbacks  # shared: appends count

    def __call__(self, batch: TensorDictBase | None = None) -> dict:
        trainer = self.trainer
        step, values = trainer.step, trainer.step_log
        trainer.record(values, step)
        for callback in self.callbacks:
            callback(trainer, step, values)
        # returned values go to torchrl's progress bar (and to its logger, unset here)
        return {
            "reward": values["train/reward"],
            "feas": values["train/feasibility_pct"],
            "log_pbar": True,
        }

    def register(self, trainer, name: str = "step_logger") -> None:
        self.trainer = trainer
        trainer.register_op("post_steps_log", self)


class StepProgress(_StatelessHook):
    """Counts torchrl's progress bar in optimizer steps.

    torchrl's ``Trainer`` ticks its bar by collected frames (problems x samples of a step), so a
    6-step run read ``0/144 it``; at setup this swaps it for a bar of ``steps`` that advances by
    one per batch of ``frames_per_batch`` frames.
    """

    def __call__(self) -> None:
        trainer = self.trainer
        old = getattr(trainer, "_pbar", None)
        if old is None:
            return
        old.leave = False
        old.close()
        trainer._pbar = _StepBar(
            trainer.collector.frames_per_batch,
            total=trainer.steps,
            initial=trainer.step,
            unit="step",
        )

    def register(self, trainer, name: str = "step_progress") -> None:
        self.trainer = trainer
        trainer.register_op("setup", self)


class _StepBar(tqdm):
    """A bar in steps that torchrl's trainer updates in frames."""

    def __init__(self, frames_per_step: int, **kwargs) -> None:
        self.frames_per_step = max(1, int(frames_per_step))
        super().__init__(**kwargs)

    def update(self, n: float = 1) -> bool | None:
        return super().update(round(n / self.frames_per_step))


class CheckpointHook(_StatelessHook):
    """Writes ``last.pt`` every ``every`` steps (the trainer writes it at the end too).

    Args:
        every: period in steps.
    """

    def __init__(self, every: int) -> None:
        self.every = int(every)

    def __call__(self, batch: TensorDictBase | None = None) -> None:
        trainer = self.trainer
        if trainer.step % self.every == 0 and trainer.step < trainer.steps:
            trainer.save()

    def register(self, trainer, name: str = "checkpoint") -> None:
        self.trainer = trainer
        trainer.register_op("post_steps_log", self)
