"""HybridNetTrainer: REINFORCE (self-imitation, imitation of labels) on torchrl's ``Trainer``.

Each step the :class:`~hybridnet_rl.trainers.collector.EpisodeCollector` draws
``num_problems`` fresh problems and rolls out ``num_samples`` episodes of ``rounds`` schedules
for each (``imitation``: ``num_problems`` labelled problems, one round playing their labels);
the baseline hook writes the advantage; the loss module of the training algorithm
(:data:`~hybridnet_rl.trainers.algorithms.ALGORITHMS`, named by ``objective``) returns
``loss_*`` entries that torchrl's ``DefaultOptimizationStepper`` backpropagates, clips and
applies (Adam); torchrl's ``LRSchedulerHook`` decays the lr; validation, logging and
checkpoints are hooks (:mod:`hybridnet_rl.trainers.hooks`).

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
    read_policy_state,
    resolve_checkpoint,
    save_policy,
    save_training_state,
)
from hybridnet_rl.device import resolve_device
from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.policies import SchedulingPolicy
from hybridnet_rl.trainers import distributed
from hybridnet_rl.trainers.algorithms import (
    DataRequest,
    LossContext,
    get_algorithm,
    labelled_objectives,
)
from hybridnet_rl.trainers.baselines import Baseline, NoBaseline, get_baseline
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
from hybridnet_rl.trainers.losses import DEFAULT_GAMMA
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
        num_problems: fresh problems per step (per process under ``torchrun``).
        num_blocks: draw each step's problems as this many blocks of
            ``num_problems / num_blocks``, each seeded by its index (a process of ``N * P``
            problems in ``N`` blocks steps like ``N`` data-parallel ranks of ``P``).
        num_samples: sampled episodes per problem (``K``; paper 8).
        objective: the training algorithm
            (:data:`~hybridnet_rl.trainers.algorithms.ALGORITHMS`, which owns the loss, the data
            source and whether a baseline applies): ``reinforce`` (the paper's policy gradient,
            :class:`PolicyGradientLoss`) or
            ``self_imitation`` (:class:`SelfImitationLoss`: maximize the log-likelihood of the
            best of the ``K`` samples of each problem and round, sampled without gradients;
            the baseline and advantage options are unused, and no baseline is set up) or
            ``imitation`` (:class:`ImitationLoss`: maximize the teacher-forced log-likelihood of
            the CP-SAT schedules of ``labels``; each step draws ``num_problems`` of its
            problems that have one and plays their labels for one round, whatever
            ``env.rounds`` and ``num_samples`` say; no baseline).
        labels: the label folder of ``imitation`` (written by ``hybridnet-rl label``), or a
            list of folders that take turns by step (:class:`LabelSampler`).
        search: ``{"iterations": I, "neighbours": M}`` for ``self_imitation``: improve each
            best schedule with ``I`` local-search iterations of ``M`` moves before fitting it
            (:class:`~hybridnet_rl.trainers.search_target.SearchTarget`); ``None``: fit it as
            sampled. An optional ``"max_nll_gap": G`` keeps a found schedule only where the
            policy's log-likelihood of it is at most ``G`` nats below the sample's.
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
        progress: show torchrl's progress bar.
        config: the run's full config (stored in checkpoints; compared on resume).
        init_checkpoint: start from the weights of this policy or training checkpoint (a path
            or the name of a shipped checkpoint, e.g. ``hybridnet-small``).
        callbacks: ``fn(trainer, step, metrics)`` called after every step (a shortcut for a
            ``post_steps_log`` hook registered with :meth:`register_op`).
        flush_denormal: flush denormal floats to zero while training. A sharpening policy
            produces tiny probabilities and gate activations whose denormal arithmetic is
            several times slower on CPUs (steps slowed 4x over 2000 steps); flushing changes
            results only at the 1e-38 level, but runs with and without it are not bit-equal.
        device: where problems, env, evaluator, policy and baselines run (``cpu``, ``cuda``,
            ``cuda:1``...; default ``env``'s device). The validator runs where it was built.

    Under ``torchrun`` (``WORLD_SIZE > 1``) the trainer joins the process group
    (:mod:`hybridnet_rl.trainers.distributed`): rank ``r`` draws blocks
    ``r * num_blocks ..`` of each step, the gradients are averaged before clipping, and only
    rank 0 logs, validates and writes checkpoints (every rank resumes from the same file).
    """

    def __init__(
        self,
        policy: SchedulingPolicy,
        env: MultiRoundSchedulingEnv,
        *,
        num_problems: int = 64,
        num_blocks: int = 1,
        num_samples: int = 8,
        objective: str = "reinforce",
        labels: str | Path | list[str | Path] | None = None,
        search: dict[str, int] | None = None,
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
        device: str | None = None,
    ) -> None:
        if num_problems < 1 or num_samples < 1 or steps < 0:
            raise ValueError("num_problems and num_samples must be >= 1 and steps >= 0")
        if checkpoint_every < 1 or val_every < 0 or lr_decay_every < 1:
            raise ValueError("checkpoint_every and lr_decay_every must be >= 1, val_every >= 0")
        algorithm = get_algorithm(objective)
        if num_blocks < 1 or num_problems % num_blocks:
            raise ValueError(
                f"num_blocks must be >= 1 and divide num_problems={num_problems}, got {num_blocks}"
            )
        self.device = env.device if device is None else resolve_device(device)
        self.device = distributed.init_distributed(self.device)
        self.is_main = distributed.is_main()
        if not self.is_main:
            validator, logger, progress = None, None, False
        self.policy = policy.to(self.device)
        # learning features read the rounds left of the training episodes
        policy.plan_rounds = env.settings.rounds
        self.objective = objective
        self.algorithm = algorithm
        self.num_problems, self.num_samples = int(num_problems), int(num_samples)
        self.steps = int(steps)
        self.out_dir = Path(out_dir)
        self.logger_out = logger
        self.config = copy.deepcopy(config) if config is not None else {}
        self.flush_denormal = bool(flush_denormal)
        self.history: list[dict[str, float]] = []
        #: Metrics of the step in progress, filled by the hooks.
        self.step_log: dict[str, float] = {}
        #: Provenance of the checkpoint training started from (kept in every checkpoint).
        self.init: dict | None = None
        if init_checkpoint is not None:
            path = resolve_checkpoint(init_checkpoint)
            state = read_policy_state(path)
            load_weights_into(state, policy, str(path), ignore=DECODING_KEYS, extend=True)
            self.init = provenance(state, path)
        distributed.broadcast_parameters(policy)
        if algorithm.reads_labels != (labels is not None):
            raise ValueError(
                f"labels are read by the objectives {labelled_objectives()} only, and they need "
                f"them (objective {objective!r}, labels {labels!r})"
            )
        if search is not None and not algorithm.searches:
            raise ValueError(f"search improves self_imitation targets only, not {objective!r}")
        context = LossContext(
            env, gamma, num_samples, entropy_coef, search, lambda: collector.seed_of_step
        )
        loss = algorithm.loss(policy, context)
        collector = algorithm.data(
            DataRequest(
                env,
                policy,
                num_problems // num_blocks,
                num_samples,
                steps,
                seed,
                self.device,
                labels,
                grad=loss.needs_rollout_grad,
                blocks=num_blocks,
                first_block=distributed.rank() * num_blocks,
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
            optimizer=torch.optim.Adam(policy.parameters(), lr=lr, weight_decay=weight_decay),
            optimization_stepper=stepper,
            logger=None,
            clip_grad_norm=True,
            clip_norm=grad_clip,
            progress_bar=progress,
            auto_log_optim_steps=False,
        )
        self.env = train_env
        self.scheduler = torch.optim.lr_scheduler.StepLR(
            self.optimizer, step_size=lr_decay_every, gamma=lr_decay
        )
        self.lr_hook = LRSchedulerHook(self.scheduler)
        self.lr_hook.register(self)
        if isinstance(baseline, str):
            baseline = get_baseline(baseline, **(baseline_options or {}))
        if not algorithm.uses_baseline:
            # nothing reads it: no frozen copy, held-out set or refresh t-tests to pay for
            baseline = NoBaseline()
        self.baseline = baseline
        heldout = None
        if getattr(baseline, "needs_heldout", False):
            generator = copy.deepcopy(env.generator)
            generator.reseed(step_seed(int(seed), HELDOUT_STREAM))
            heldout = generator(heldout_size, self.device)
        baseline.setup(policy, train_env, self.num_samples, heldout)
        self.register_op("batch_process", self._new_step)
        StepTiming().register(self)
        self.advantage = None
        if algorithm.uses_baseline:
            self.advantage = AdvantageHook(
                baseline, gamma, normalize_advantage, loss.tensor_keys.advantage
            )
            self.advantage.register(self)
        BatchMetrics().register(self)
        LossMetrics().register(self)
        self.validation = None
        if validator is not None:
            self.validation = ValidationHook(validator, val_every)
            self.validation.register(self)
        #: ``fn(trainer, step, metrics)`` called after every step (append to add one).
        self.callbacks: list[Callable] = list(callbacks or [])
        StepLogger(self.callbacks).register(self)
        StepProgress().register(self)
        if self.is_main:
            CheckpointHook(checkpoint_every).register(self)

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
