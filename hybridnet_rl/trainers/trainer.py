"""HybridNetTrainer: one training loop for every training algorithm, on torchrl's ``Trainer``.

The algorithm named by ``trainer.objective`` (:mod:`hybridnet_rl.trainers.algorithms`) gives
the step's data source and its loss module: REINFORCE-style algorithms roll out
``num_samples`` episodes of ``rounds`` schedules on ``num_problems`` fresh problems per step
(:class:`~hybridnet_rl.trainers.collector.EpisodeCollector`), imitation draws ``num_problems``
labelled problems and scores their labels for one round
(:class:`~hybridnet_rl.trainers.imitation.LabelCollector`). Where the algorithm uses one, the
baseline hook writes the advantage; the loss module returns ``loss_*`` entries that torchrl's
``DefaultOptimizationStepper`` backpropagates, clips and applies (Adam); torchrl's
``LRSchedulerHook`` decays the lr; validation, logging and checkpoints are hooks
(:mod:`hybridnet_rl.trainers.hooks`). The options are one
:class:`~hybridnet_rl.trainers.options.TrainerOptions`, checked once.

Every step's randomness (problems, stochastic draws, sampling) is seeded from ``(seed, step)``,
so a resumed run repeats an uninterrupted one step for step. SIGINT/SIGTERM stop the loop after
the current step (torchrl's ``stop_on_signal``) and write ``last.pt``; a second SIGINT aborts.

Thin overrides of torchrl's Trainer, and why:

* logging: the run's :class:`~hybridnet_rl.trainers.loggers.TrainingLogger` (torchrl's CSV and
  W&B loggers) is written per optimizer step by a hook, not by ``Trainer._log``, which indexes
  rows by collected frames and throttles them by a frame interval; a resume rewinds the CSV
  rows by step.
* checkpoints: :meth:`save` / :meth:`restore` write the project's checkpoint format
  (:mod:`hybridnet_rl.checkpoints`: atomic, checksummed, loadable with ``weights_only``, a
  policy checkpoint too) instead of torchrl's ``save_trainer``/``load_from_file``.
* the collector keeps the rollout's graph (see :mod:`hybridnet_rl.trainers.collector`).
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.trainers import DefaultOptimizationStepper, LRSchedulerHook, Trainer

from hybridnet_rl.checkpoints import (
    CheckpointError,
    load_training_state,
    load_weights_into,
    policy_state,
    provenance,
    save_policy,
    save_training_state,
)
from hybridnet_rl.device import resolve_device
from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.policies import SchedulingPolicy
from hybridnet_rl.trainers import distributed
from hybridnet_rl.trainers.algorithms import DataRequest, LossContext, get_algorithm
from hybridnet_rl.trainers.collector import step_seed
from hybridnet_rl.trainers.hooks import (
    AdvantageHook,
    BatchMetrics,
    CheckpointHook,
    LossMetrics,
    StepLogger,
    StepProgress,
    StepTiming,
    ValidationHook,
)
from hybridnet_rl.trainers.loggers import TrainingLogger
from hybridnet_rl.trainers.options import TrainerInputs, TrainerOptions
from hybridnet_rl.trainers.validation import Validator

#: Policy config keys that change decoding only; weights trained with any value fit any other.
DECODING_KEYS: tuple[str, ...] = ("deadline_mask", "num_samples")
#: Stream id of the held-out problems in :func:`step_seed` (never a training step).
HELDOUT_STREAM = 2**31 - 1


@dataclass
class TrainResult:
    """Outcome of :meth:`HybridNetTrainer.fit`."""

    step: int
    interrupted: bool
    checkpoint: Path
    history: list[dict[str, float]] = field(default_factory=list)
    validation: dict[str, float] = field(default_factory=dict)


class HybridNetTrainer(Trainer):
    """Trains a scheduling policy with REINFORCE (paper defaults) on torchrl's ``Trainer``.

    Args:
        policy: the policy to train (a :class:`SchedulingPolicy`).
        env: a :class:`MultiRoundSchedulingEnv` with a problem generator; the trainer uses its
            settings, generator and device (its batch size does not matter).
        options: the training options (:class:`~hybridnet_rl.trainers.options.TrainerOptions`,
            which holds each one's default, doc and rule), or give them as keywords
            (``HybridNetTrainer(policy, env, num_problems=8, steps=3)``), checked by the same
            dataclass.
        inputs: what ``options.read_inputs()`` returned (the label sets and the init
            checkpoint, read once); ``None``: read here.
        baseline_options: keyword arguments of a named baseline (default: the options'
            ``baselines.<baseline>``).
        seed: seed of every step's randomness.
        validator: scores the policy every ``val_every`` steps (and at the start and the end).
        out_dir: run folder (checkpoints, logs, Gantt charts).
        logger: a :class:`TrainingLogger` (``None``: no logging).
        config: the run's full config (stored in checkpoints; compared on resume).
        callbacks: ``fn(trainer, step, metrics)`` called after every step (a shortcut for a
            ``post_steps_log`` hook registered with :meth:`register_op`).
        **option_values: the options as keywords (without ``options``).

    Under ``torchrun`` (``WORLD_SIZE > 1``) the trainer joins the process group
    (:mod:`hybridnet_rl.trainers.distributed`): rank ``r`` draws blocks
    ``r * num_blocks ..`` of each step, the gradients are averaged before clipping, and only
    rank 0 logs, validates and writes checkpoints (every rank resumes from the same file).

    Raises:
        ConfigError: an option's value breaks its rule, or a file it names does not verify.
    """

    def __init__(
        self,
        policy: SchedulingPolicy,
        env: MultiRoundSchedulingEnv,
        options: TrainerOptions | None = None,
        *,
        inputs: TrainerInputs | None = None,
        baseline_options: dict | None = None,
        seed: int = 0,
        validator: Validator | None = None,
        out_dir: str | Path = "runs/train",
        logger: TrainingLogger | None = None,
        config: dict | None = None,
        callbacks: list[Callable] | None = None,
        **option_values,
    ) -> None:
        if options is None:
            options = TrainerOptions(**option_values)
        elif option_values:
            raise TypeError(f"options given twice: as TrainerOptions and {sorted(option_values)}")
        if inputs is None:
            inputs = options.read_inputs()
        self.options = options
        o = options
        algorithm = get_algorithm(o.objective)
        self.device = env.device if o.device is None else resolve_device(o.device)
        self.device = distributed.init_distributed(self.device)
        self.is_main = distributed.is_main()
        progress = o.progress
        if not self.is_main:
            validator, logger, progress = None, None, False
        self.policy = policy.to(self.device)
        # learning features read the rounds left of the training episodes
        policy.plan_rounds = env.settings.rounds
        self.objective = o.objective
        self.algorithm = algorithm
        self.num_problems, self.num_samples = int(o.num_problems), int(o.num_samples)
        self.steps = int(o.steps)
        self.out_dir = Path(out_dir)
        self.logger_out = logger
        self.config = copy.deepcopy(config) if config is not None else {}
        self.flush_denormal = bool(o.flush_denormal)
        self.history: list[dict[str, float]] = []
        #: Metrics of the step in progress, filled by the hooks.
        self.step_log: dict[str, float] = {}
        #: Provenance of the checkpoint training started from (kept in every checkpoint).
        self.init: dict | None = None
        if inputs.init is not None:
            path, state = inputs.init
            load_weights_into(state, policy, str(path), ignore=DECODING_KEYS, extend=True)
            self.init = provenance(state, path)
        distributed.broadcast_parameters(policy)
        blocks, samples = o.num_blocks, o.num_samples
        context = LossContext(
            env, o.gamma, samples, o.entropy_coef, o.search, lambda: collector.seed_of_step
        )
        loss = algorithm.loss(policy, context)
        reads = getattr(getattr(loss, "tensor_keys", None), "advantage", None)
        if reads is not None and not algorithm.uses_baseline:
            raise ValueError(
                f"algorithm {algorithm.name!r}: its loss reads {reads!r}, which only a baseline "
                "writes; set uses_baseline = True on the class"
            )
        collector = algorithm.data(
            DataRequest(
                env,
                policy,
                o.num_problems // blocks,
                samples,
                o.steps,
                seed,
                self.device,
                inputs.labels,
                grad=loss.needs_rollout_grad,
                blocks=blocks,
                first_block=distributed.rank() * blocks,
            )
        )
        train_env = collector.env
        stepper = (
            distributed.AllReduceOptimizationStepper()
            if distributed.world_size() > 1
            else DefaultOptimizationStepper()
        )
        super().__init__(
            collector=collector,
            total_frames=collector.total_frames,
            frame_skip=1,
            optim_steps_per_batch=1,
            loss_module=loss,
            optimizer=torch.optim.Adam(policy.parameters(), lr=o.lr, weight_decay=o.weight_decay),
            optimization_stepper=stepper,
            logger=None,
            clip_grad_norm=True,
            clip_norm=o.grad_clip,
            progress_bar=progress,
            auto_log_optim_steps=False,
        )
        self.env = train_env
        self.scheduler = torch.optim.lr_scheduler.StepLR(
            self.optimizer, step_size=o.lr_decay_every, gamma=o.lr_decay
        )
        self.lr_hook = LRSchedulerHook(self.scheduler)
        self.lr_hook.register(self)
        if baseline_options is None:
            baseline_options = o.baseline_options()
        baseline = algorithm.baseline(o.baseline, baseline_options)
        self.baseline = baseline
        heldout = None
        if getattr(baseline, "needs_heldout", False):
            generator = copy.deepcopy(env.generator)
            generator.reseed(step_seed(int(seed), HELDOUT_STREAM))
            heldout = generator(o.heldout_size, self.device)
        baseline.setup(policy, train_env, self.num_samples, heldout)
        self.register_op("batch_process", self._new_step)
        StepTiming().register(self)
        self.advantage = None
        if algorithm.uses_baseline:
            self.advantage = AdvantageHook(
                baseline, o.gamma, o.normalize_advantage, loss.tensor_keys.advantage
            )
            self.advantage.register(self)
        BatchMetrics().register(self)
        LossMetrics().register(self)
        self.validation = None
        if validator is not None:
            self.validation = ValidationHook(validator, o.val_every)
            self.validation.register(self)
        #: ``fn(trainer, step, metrics)`` called after every step (append to add one).
        self.callbacks: list[Callable] = list(callbacks or [])
        StepLogger(self.callbacks).register(self)
        StepProgress().register(self)
        if self.is_main:
            CheckpointHook(o.checkpoint_every).register(self)

    # -- progress ---------------------------------------------------------------------------

    @property
    def step(self) -> int:
        """Optimizer steps done (the collector's batch count)."""
        return self.collector.step

    @step.setter
    def step(self, value: int) -> None:
        self.collector.step = int(value)
        self.collected_frames = int(value) * self.collector.frames_per_batch
        self._optim_count = int(value)

    @property
    def best_value(self) -> float:
        """Best validation score so far (``best.pt``)."""
        return math.inf if self.validation is None else self.validation.best_value

    def _new_step(self, batch: TensorDictBase) -> TensorDictBase:
        self.step_log = {}
        return batch

    def record(self, values: dict[str, float], step: int) -> None:
        """Append a step's metrics to the history and send them to the loggers."""
        self.history.append({"step": step, **values})
        if self.logger_out is not None:
            self.logger_out.log_scalars(values, step)

    # -- loop -------------------------------------------------------------------------------

    def fit(self) -> TrainResult:
        """Train until ``steps`` (or a signal); returns the last step and the checkpoint."""
        self.policy.train()
        if self.flush_denormal:
            torch.set_flush_denormal(True)
        self._stop_training, self._stop_reason = False, None
        try:
            with self.stop_on_signal():
                self.train()
        finally:
            if getattr(self, "_pbar", None) is not None:
                self._pbar.close()
        interrupted = self._stop_training
        validation = {} if self.validation is None else self.validation.last
        if not interrupted and self.validation is not None:
            final = self.validation.final()
            if final is not None:
                self.record(final, self.step)
            validation = self.validation.last
        path = self.save()
        if interrupted:
            print(f"stopped ({self._stop_reason}) at step {self.step}; resume from {path}")
        else:
            self.save_policy(self.out_dir / "policy.pt")
        if self.logger_out is not None:
            self.logger_out.close()
        return TrainResult(self.step, interrupted, path, self.history, validation)

    # -- checkpoints ------------------------------------------------------------------------

    def save_policy(self, path: Path) -> Path:
        """Write the policy checkpoint ``path`` (with the run's config and provenance; rank 0)."""
        if not self.is_main:
            return Path(path)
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
            "wandb_id": None if self.logger_out is None else self.logger_out.wandb_id,
        }

    def save(self, path: str | Path | None = None) -> Path:
        """Write the training checkpoint (default ``<out_dir>/last.pt``; rank 0 only)."""
        path = Path(path or self.out_dir / "last.pt")
        if not self.is_main:
            return path
        return save_training_state(path, self.state())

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
        step = int(state["step"])
        try:
            self.optimizer.load_state_dict(state["optimizer"])
            self.lr_hook.load_state_dict(
                {"scheduler": state["scheduler"], "last_optim_count": step}
            )
            self.baseline.load_state_dict(saved["state"])
        except (ValueError, KeyError, RuntimeError) as err:
            raise CheckpointError(f"{path}: optimizer/baseline state does not fit: {err}") from err
        torch.set_rng_state(state["rng"]["torch"])
        self.step = step
        if self.validation is not None:
            self.validation.load_state_dict({"best_value": state.get("best_value", math.inf)})
        self.init = state.get("init", self.init)
        if self.logger_out is not None:
            # steps logged after this checkpoint (a kill between checkpoints) are replayed
            self.logger_out.rewind(self.step)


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
