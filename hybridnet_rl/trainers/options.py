"""``TrainerOptions``: every ``trainer`` option, its default, its doc and its value rule, in one
place, checked once when constructed.

The ``trainer`` node of a run config is these options (plus ``validation``, the
:class:`~hybridnet_rl.trainers.validation.Validator`'s node). Everything else that names them is
derived from this dataclass: the fields of
:class:`~hybridnet_rl.trainers.config.HybridNetTrainerConfig` (so Hydra composes every key with
its default, and ``configs/trainer/default.yaml`` does not repeat them), the schema's trainer
check (:func:`~hybridnet_rl.trainers.schema.check_config` builds a ``TrainerOptions``), the
keywords of :class:`~hybridnet_rl.trainers.HybridNetTrainer` and the comments of
``hybridnet-rl train --print-config``.

An option's value rule returns the cause of a bad value in words (:mod:`hybridnet_rl.value_rules`);
the checks that relate two options (``labels`` and ``search`` with ``objective``, ``num_blocks``
with ``num_problems``) follow. A bad value raises :class:`~hybridnet_rl.value_rules.ConfigError`
with one line naming ``trainer.<key>``, its value and the cause. What the options name on disk
(the label folders, the init checkpoint) is read by :meth:`TrainerOptions.read_inputs`, once, and
handed to the trainer as :class:`TrainerInputs`.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hybridnet_rl.checkpoints import CheckpointError, read_policy_state, resolve_checkpoint
from hybridnet_rl.labels import LabelError, LabelSet
from hybridnet_rl.trainers.algorithms import ALGORITHMS, labelled_objectives
from hybridnet_rl.trainers.baselines import BASELINES, Baseline
from hybridnet_rl.trainers.imitation import LabelSampler
from hybridnet_rl.trainers.losses import DEFAULT_GAMMA
from hybridnet_rl.trainers.search_target import search_options_error
from hybridnet_rl.value_rules import above, at_least, failure, flag, one_of, within

#: The options of each baseline a run may choose (``trainer.baselines``).
BASELINE_DEFAULTS: dict[str, dict[str, Any]] = {
    "best_of_k": {"weight": 1.0},
    "greedy_rollout": {"update_every": 100, "ttest": True, "alpha": 0.05},
}


def option(default: Any, doc: str, rule: Callable[[Any], str | None] | None = None) -> Any:
    """A :class:`TrainerOptions` field: its default, its doc (first sentence: the comment of
    ``--print-config``) and the rule its value must pass (``None``: any value)."""
    metadata = {"doc": doc, "rule": rule}
    if isinstance(default, dict):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=metadata)
    return field(default=default, metadata=metadata)


def _label_folders_error(value) -> str | None:
    """Why ``trainer.labels`` is neither ``None``, a folder nor a non-empty list of folders."""
    if value is None or isinstance(value, (str, Path)):
        return None
    if isinstance(value, Sequence) and value and all(isinstance(v, (str, Path)) for v in value):
        return None
    return "must be a folder or a non-empty list of folders"


def _baseline_error(value) -> str | None:
    return None if isinstance(value, Baseline) else one_of(BASELINES)(value)


def _baselines_error(value) -> str | None:
    if value is None or isinstance(value, Mapping):
        return None
    return "must be a mapping of baseline names to their options"


@dataclass(frozen=True)
class TrainerInputs:
    """What the options name on disk, read once (:meth:`TrainerOptions.read_inputs`).

    Attributes:
        labels: the label sets of ``trainer.labels``, complete and verified (``None``: none).
        init: the resolved path and the verified state of ``trainer.init_checkpoint``.
    """

    labels: list[LabelSet] | None = None
    init: tuple[Path, dict] | None = None


@dataclass(frozen=True)
class TrainerOptions:
    """The options of :class:`~hybridnet_rl.trainers.HybridNetTrainer` (the ``trainer`` node).

    Each field's default, doc and value rule are in its :func:`option`; :meth:`doc` returns the
    doc. Construction checks every value and the options that relate to each other, once.

    Raises:
        ConfigError: a value breaks its rule (one line naming ``trainer.<key>``).
    """

    num_problems: int = option(
        64, "Fresh problems per step (per process under torchrun).", at_least(1)
    )
    num_blocks: int = option(
        1,
        "Draw each step's problems as this many blocks, each seeded by its index. A process of "
        "N * P problems in N blocks steps like N data-parallel ranks of P.",
        at_least(1),
    )
    num_samples: int = option(
        8, "K sampled episodes per problem (paper batch size 8).", at_least(1)
    )
    objective: str = option(
        "reinforce",
        "The training algorithm (hybridnet_rl.trainers.algorithms; set by the algorithm group). "
        "It owns the loss, the data source and whether a baseline applies: reinforce, "
        "learning_reinforce, self_imitation or imitation.",
        one_of(ALGORITHMS),
    )
    labels: str | Path | list[str | Path] | None = option(
        None,
        "Imitation: a folder written by hybridnet-rl label, or a list that takes turns by step.",
        _label_folders_error,
    )
    search: dict | None = option(
        None,
        "Self-imitation: {iterations: I, neighbours: M} of local search improve each best "
        "sample before it is fitted (null: fit it as sampled). An optional max_nll_gap: G drops "
        "found schedules G nats less likely than the sample under the policy.",
        search_options_error,
    )
    steps: int = option(2000, "Optimizer steps in total.", at_least(0))
    baseline: str | Baseline = option(
        "batch_mean",
        "batch_mean (paper step-based) | best_of_k | greedy_rollout | none (or an instance).",
        _baseline_error,
    )
    baselines: dict[str, dict] = option(
        BASELINE_DEFAULTS,
        "Options of each baseline. best_of_k.weight: bonus of the best of the K episodes (its "
        "margin over the runner-up); greedy_rollout.update_every: steps between refreshes (or "
        "t-tests) of the frozen greedy copy; ttest: refresh only if a paired t-test on held-out "
        "problems favours the learner, at level alpha.",
        _baselines_error,
    )
    heldout_size: int = option(256, "Held-out problems of the greedy t-test.", at_least(1))
    gamma: float = option(DEFAULT_GAMMA, "Discount over rounds.", within(0.0, 1.0))
    normalize_advantage: bool = option(True, "Normalize the advantages over the batch.", flag)
    entropy_coef: float = option(
        0.0, "Weight of the entropy bonus (paper: 0).", at_least(0.0, integer=False)
    )
    lr: float = option(2.0e-3, "Adam's learning rate (paper: 2e-3).", above(0.0))
    weight_decay: float = option(
        5.0e-4, "Adam's weight decay (paper: 5e-4).", at_least(0.0, integer=False)
    )
    lr_decay_every: int = option(4000, "lr x lr_decay every this many steps.", at_least(1))
    lr_decay: float = option(0.5, "The lr's decay factor.", above(0.0))
    grad_clip: float = option(0.75, "Max L2 norm of the gradient (paper: 0.75).", above(0.0))
    val_every: int = option(
        100,
        "Validation period in steps (0: validate only at the end; also at the start).",
        at_least(0),
    )
    checkpoint_every: int = option(
        200, "Period of last.pt in steps (also written at the end and on a signal).", at_least(1)
    )
    init_checkpoint: str | Path | None = option(
        None,
        "Start from these weights (a policy or training checkpoint, or the name of a shipped "
        "one such as hybridnet-small).",
    )
    progress: bool = option(True, "Show torchrl's progress bar.", flag)
    flush_denormal: bool = option(
        True,
        "Denormal floats -> 0 (several times faster late in training). A sharpening policy "
        "makes tiny probabilities whose denormal arithmetic slowed steps 4x over 2000 steps; "
        "flushing changes results at the 1e-38 level only, but runs with and without it are "
        "not bit-equal.",
        flag,
    )
    device: str | None = option(
        None,
        "cpu (default), cuda, cuda:1, ...: problems, env, policy, baselines and validation.",
    )

    def __post_init__(self) -> None:
        for item in dataclasses.fields(self):
            rule, value = item.metadata["rule"], getattr(self, item.name)
            cause = None if rule is None else rule(value)
            if cause is not None:
                raise failure(f"trainer.{item.name}", value, cause)
        self._check_together()

    def _check_together(self) -> None:
        labelled = labelled_objectives()
        if self.objective in labelled and self.labels is None:
            raise failure(
                "trainer.labels",
                None,
                f"trainer.objective={self.objective} fits labelled schedules; give the folder "
                "that hybridnet-rl label wrote",
            )
        if self.objective not in labelled and self.labels is not None:
            raise failure(
                "trainer.labels",
                self.labels,
                f"only read by trainer.objective={'|'.join(labelled)}, not {self.objective}",
            )
        if self.search is not None and not ALGORITHMS[self.objective].searches:
            raise failure(
                "trainer.search",
                self.search,
                f"improves self_imitation targets only, not trainer.objective={self.objective}",
            )
        if self.num_problems % self.num_blocks:
            raise failure(
                "trainer.num_blocks",
                self.num_blocks,
                f"num_blocks must be >= 1 and divide num_problems={self.num_problems}",
            )

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in their config order."""
        return tuple(item.name for item in dataclasses.fields(cls))

    @classmethod
    def doc(cls, name: str) -> str:
        """The doc of option ``name``."""
        return {item.name: item.metadata["doc"] for item in dataclasses.fields(cls)}[name]

    @classmethod
    def from_config(cls, node: Mapping) -> TrainerOptions:
        """The options of a ``trainer`` node (keys it does not hold take their defaults;
        ``validation`` is not an option)."""
        return cls(**{k: v for k, v in node.items() if k != "validation"})

    def baseline_options(self) -> dict:
        """The options of the chosen baseline (``trainer.baselines.<baseline>``)."""
        if not isinstance(self.baseline, str):
            return {}
        return dict((self.baselines or {}).get(self.baseline) or {})

    def read_inputs(self) -> TrainerInputs:
        """Read and verify the label sets and the init checkpoint the options name.

        Raises:
            ConfigError: a label set is incomplete or holds no schedule, or the checkpoint is
                missing or does not verify (one line naming the key).
        """
        labels = None
        if self.labels is not None:
            try:  # a fixed seed: reading draws nothing from torch's global generator
                labels = LabelSampler(self.labels, seed=0).sets
            except LabelError as err:
                raise failure("trainer.labels", self.labels, _cause(err, self.labels)) from None
        init = None
        if self.init_checkpoint is not None:
            value = self.init_checkpoint
            try:
                path = resolve_checkpoint(str(value))
                init = (path, read_policy_state(path))
            except (FileNotFoundError, CheckpointError) as err:
                raise failure("trainer.init_checkpoint", value, _cause(err, str(value))) from None
        return TrainerInputs(labels, init)


def _cause(err: Exception, value) -> str:
    """``err``'s message without the path it starts with (the key's value names it)."""
    text = str(err)
    if isinstance(value, (str, Path)):
        text = text.removeprefix(f"{value}: ").removeprefix(f"{Path(value)}: ")
    return text
