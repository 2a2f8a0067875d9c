"""Training algorithms as classes: each owns its loss, its baseline, and where its batches come
from (episodes of fresh problems or a label set). Found by name in :data:`ALGORITHMS`.

``HybridNetTrainer`` asks the algorithm named by ``trainer.objective`` for its loss module
(:meth:`Algorithm.loss`), its data source (:meth:`Algorithm.data`: a
:class:`~hybridnet_rl.trainers.collector.StepCollector` that yields one batch per step) and its
baseline (:meth:`Algorithm.baseline`), and registers the advantage hook only where
:attr:`Algorithm.uses_baseline` says so; it has no branch of its own per algorithm. A new
algorithm is a subclass decorated with :func:`register_algorithm` (see ``docs/extending.md``).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch
from torchrl.objectives import LossModule

from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.trainers.baselines import Baseline, NoBaseline, get_baseline
from hybridnet_rl.trainers.collector import EpisodeCollector, StepCollector
from hybridnet_rl.trainers.imitation import LabelCollector
from hybridnet_rl.trainers.objectives import ImitationLoss, PolicyGradientLoss, SelfImitationLoss
from hybridnet_rl.trainers.rollout import training_env
from hybridnet_rl.trainers.search_target import NLL_GAP_KEY, SearchTarget


@dataclass
class DataRequest:
    """What an algorithm's data source is built from (the trainer's settings).

    Attributes:
        env: the trainer's env (settings, problem generator).
        policy: the policy being trained.
        num_problems: problems per block.
        num_samples: ``K``, sampled episodes per problem.
        steps: batches in total.
        seed: seed of every step's randomness.
        device: where the batches live.
        labels: ``trainer.labels`` (``None``: none).
        grad: the loss needs the rollout's graph (``needs_rollout_grad``).
        blocks: blocks per batch.
        first_block: index of the first block (a data-parallel rank's offset).
    """

    env: MultiRoundSchedulingEnv
    policy: torch.nn.Module
    num_problems: int
    num_samples: int
    steps: int
    seed: int
    device: torch.device
    labels: str | Path | list | None = None
    grad: bool = True
    blocks: int = 1
    first_block: int = 0


@dataclass
class LossContext:
    """What an algorithm's loss may read besides the policy (the trainer's settings).

    Attributes:
        env: the trainer's env (its settings).
        gamma: the discount over rounds of the advantage.
        num_samples: ``K``, sampled episodes per problem.
        entropy_coef: weight of the entropy bonus.
        search: the ``trainer.search`` options (``None``: none).
        seed_of_step: the seed of the step being fitted (read while training).
    """

    env: MultiRoundSchedulingEnv
    gamma: float
    num_samples: int
    entropy_coef: float
    search: dict | None
    seed_of_step: Callable[[], int]


class Algorithm(abc.ABC):
    """A training algorithm: its loss, its data source and its baseline.

    Class attributes:
        name: the ``trainer.objective`` that selects it.
        uses_baseline: a baseline writes each episode's advantage before the loss (the
            others get :class:`~hybridnet_rl.trainers.baselines.NoBaseline`).
        reads_labels: it fits ``trainer.labels`` (and needs them).
        searches: it accepts ``trainer.search``.
    """

    name: ClassVar[str] = ""
    uses_baseline: ClassVar[bool] = False
    reads_labels: ClassVar[bool] = False
    searches: ClassVar[bool] = False

    def data(self, request: DataRequest) -> StepCollector:
        """The batches of every step: ``num_samples`` episodes sampled by the policy of
        ``num_problems`` fresh problems of the env's generator per block."""
        env = training_env(request.env, request.num_problems, request.num_samples, request.device)
        return EpisodeCollector(
            env,
            request.policy,
            request.num_samples,
            request.steps,
            request.seed,
            grad=request.grad,
            blocks=request.blocks,
            first_block=request.first_block,
        )

    def baseline(self, requested: str | Baseline, options: dict) -> Baseline:
        """The baseline of the run: ``requested`` (a name of
        :data:`~hybridnet_rl.trainers.baselines.BASELINES` built with ``options``, or an
        instance) where :attr:`uses_baseline`, else
        :class:`~hybridnet_rl.trainers.baselines.NoBaseline` (nothing reads an advantage, so
        no frozen copy, held-out set or refresh t-test is paid for)."""
        if not self.uses_baseline:
            return NoBaseline()
        return get_baseline(requested, **options) if isinstance(requested, str) else requested

    @abc.abstractmethod
    def loss(self, policy: torch.nn.Module, context: LossContext) -> LossModule:
        """The loss module the trainer's optimizer minimizes."""


#: Algorithm name -> its class.
ALGORITHMS: dict[str, type[Algorithm]] = {}


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    """Class decorator: add ``cls`` to :data:`ALGORITHMS` under ``cls.name``."""
    if not cls.name or cls.name in ALGORITHMS:
        raise ValueError(f"an algorithm needs a new name, got {cls.name!r}")
    ALGORITHMS[cls.name] = cls
    return cls


def get_algorithm(name: str) -> Algorithm:
    """The algorithm registered as ``name``."""
    if name not in ALGORITHMS:
        raise ValueError(f"objective must be one of {tuple(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name]()


@register_algorithm
class Reinforce(Algorithm):
    """The paper's policy gradient on sampled episodes (:class:`PolicyGradientLoss`); a
    baseline writes the advantage. With ``gamma=1`` and ``policy.learning_features`` it is the
    learning-aware recipe (``experiment=hybridnet-learning``): the return-to-go of each round
    pays a schedule for the practice it gives."""

    name = "reinforce"
    uses_baseline = True

    def loss(self, policy, context):
        return PolicyGradientLoss(policy, context.entropy_coef)


@register_algorithm
class LearningReinforce(Reinforce):
    """REINFORCE for a learning-aware policy (``policy.learning_features``) on the
    undiscounted return-to-go (``gamma=1``, ``experiment=hybridnet-learning``): the advantage
    of round ``t`` pays a schedule that gives a human practice for the faster rounds after it,
    and rounds before it get no credit for it. Refuses a policy without learning features and
    a discount below 1, under which the practice would be paid less than it saves."""

    name = "learning_reinforce"

    def loss(self, policy, context):
        if not getattr(policy, "learning_features", False):
            raise ValueError("learning_reinforce trains a policy with policy.learning_features")
        if context.gamma != 1.0:
            raise ValueError(f"learning_reinforce needs gamma=1.0, got {context.gamma}")
        return super().loss(policy, context)


@register_algorithm
class SelfImitation(Algorithm):
    """Fit the best of the ``K`` samples of each problem and round (:class:`SelfImitationLoss`),
    optionally improved first by local search (``trainer.search``, :class:`SearchTarget`)."""

    name = "self_imitation"
    searches = True

    def loss(self, policy, context):
        improve, gap = None, None
        if context.search is not None:
            options = dict(context.search)
            gap = options.pop(NLL_GAP_KEY, None)
            improve = SearchTarget(
                context.env.settings, **options, seed_of_step=context.seed_of_step
            )
        return SelfImitationLoss(policy, context.num_samples, context.entropy_coef, improve, gap)


@register_algorithm
class Imitation(Algorithm):
    """Fit the CP-SAT schedules of ``trainer.labels`` (:class:`ImitationLoss`): each block
    draws ``num_problems`` labelled problems, scored with their labels for one round
    (:class:`~hybridnet_rl.trainers.imitation.LabelCollector`)."""

    name = "imitation"
    reads_labels = True

    def data(self, request):
        return LabelCollector(
            request.labels,
            request.env,
            request.num_problems,
            request.steps,
            request.seed,
            request.device,
            request.blocks,
            request.first_block,
        )

    def loss(self, policy, context):
        return ImitationLoss(policy, context.entropy_coef)


#: The names ``trainer.objective`` accepts (the registry itself: a new algorithm is in it).
OBJECTIVES = ALGORITHMS


def labelled_objectives() -> tuple[str, ...]:
    """Names of the algorithms that fit ``trainer.labels``."""
    return tuple(name for name, cls in ALGORITHMS.items() if cls.reads_labels)
