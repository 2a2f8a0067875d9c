"""Episodes for training: ``K`` rollouts of each problem through the batched multi-round env.

The trainer derives its environments from a user's :class:`MultiRoundSchedulingEnv` (its
:class:`~hybridnet_rl.envs.RunSettings` and its problem generator): a training env whose
generator yields every fresh problem ``K`` times in a row (rows problem-major, ``b * K + k``),
and fixed-problem envs for the greedy baseline. Rollouts go through torchrl's ``env.rollout``
with the policy as the TensorDict callable, so the log-probabilities keep their graph.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from hybridnet_rl.envs import RESULT_KEYS, MultiRoundSchedulingEnv


class RepeatedGenerator:
    """A problem generator that yields each problem of ``base`` ``repeats`` times in a row.

    Follows the generator protocol :class:`MultiRoundSchedulingEnv` uses (``__call__``,
    ``batch``, ``reseed``, ``duration_range``) and the collector's ``select``.
    """

    def __init__(self, base, repeats: int) -> None:
        if repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {repeats}")
        self.base = base
        self.repeats = int(repeats)
        self.duration_range = getattr(base, "duration_range", None)

    def __call__(self, batch_size: int, device: torch.device | str = "cpu") -> TensorDict:
        if batch_size % self.repeats:
            raise ValueError(f"batch size {batch_size} is not a multiple of {self.repeats}")
        problems = self.base(batch_size // self.repeats, device)
        return problems.repeat_interleave(self.repeats, dim=0)

    def batch(self, specs, device: torch.device | str = "cpu") -> TensorDict:
        return self.base.batch(specs, device)

    def reseed(self, seed: int | None) -> None:
        self.base.reseed(seed)

    def select(self, seed: int) -> None:
        """Pass a training step's seed on to a mixture (:meth:`MixtureGenerator.select`)."""
        select = getattr(self.base, "select", None)
        if select is not None:
            select(seed)


def training_env(
    env: MultiRoundSchedulingEnv,
    num_problems: int,
    num_samples: int,
    device: torch.device | str | None = None,
) -> MultiRoundSchedulingEnv:
    """An env like ``env`` drawing ``num_problems`` fresh problems of its generator per reset,
    each ``K`` times (on ``device``, default ``env``'s)."""
    if env.generator is None:
        raise ValueError(
            "training needs an environment with a problem generator (fresh problems every "
            "step), not a fixed problem batch"
        )
    return MultiRoundSchedulingEnv(
        generator=RepeatedGenerator(env.generator, num_samples),
        batch_size=num_problems * num_samples,
        settings=env.settings,
        duration_range=env.duration_range,
        device=env.device if device is None else device,
    )


def fixed_env(
    like: MultiRoundSchedulingEnv, problems: TensorDictBase, seed: int
) -> MultiRoundSchedulingEnv:
    """An env with the settings of ``like`` (seeded with ``seed``) that always resets to
    ``problems``."""
    return MultiRoundSchedulingEnv(
        problems=problems,
        settings=like.settings.replace(seed=seed),
        duration_range=like.duration_range,
        device=like.device,
    )


def bare_problems(td: TensorDictBase) -> TensorDictBase:
    """The problem keys of a reset observation (without evaluation results and done flags)."""
    return td.exclude(*RESULT_KEYS, "done", "terminated")


def _repeated(obs: dict[str, torch.Tensor], k: int) -> bool:
    """Whether every group of ``k`` consecutive rows holds the same observation."""
    for value in obs.values():
        groups = value.view(-1, k, *value.shape[1:])
        if not torch.equal(groups, groups[:, :1].expand_as(groups)):
            return False
    return True


def rollout(
    env: MultiRoundSchedulingEnv,
    policy,
    tensordict: TensorDictBase,
    decode: str = "sample",
    generator: torch.Generator | None = None,
    num_samples: int = 1,
) -> TensorDictBase:
    """Run ``policy`` from the reset observation ``tensordict`` for ``env.settings.rounds``
    rounds (a ``best_of_k`` decode ranks under ``env.settings.semantics``).

    With ``num_samples = K > 1`` (rows ``b * K + k`` are episodes of problem ``b``), a round
    whose ``K`` observations of each problem are still identical (the first round without
    estimator noise; every round under reference semantics, where nothing is learned) is
    encoded once per problem and decoded ``K`` times: the encoder dominates the cost.

    Returns torchrl's rollout TensorDict ``[rows, R]`` (``("next", "reward")`` etc.).
    """

    def act(td: TensorDictBase) -> TensorDictBase:
        if decode == "sample" and num_samples > 1 and _repeated(policy.observe(td), num_samples):
            return policy.rollout(td[::num_samples], "sample", num_samples, generator).write(td)
        return policy(td, decode=decode, generator=generator, semantics=env.settings.semantics)

    return env.rollout(
        env.settings.rounds,
        policy=act,
        tensordict=tensordict,
        auto_reset=False,
        break_when_any_done=False,
    )


def round_rewards(episodes: TensorDictBase) -> torch.Tensor:
    """``[rows, R]`` rewards of a rollout."""
    return episodes["next", "reward"].squeeze(-1)
