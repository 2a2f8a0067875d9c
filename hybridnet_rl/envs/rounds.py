"""One round of the multi-round env as functions of its :class:`RunSettings`: the observation
of fresh problems before their first round, and the scoring of a schedule (its stochastic
execution, the evaluator's result and the reward).

:class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` resets and steps with them; whoever scores
given schedules exactly as the env would (imitation's labels, see
:mod:`hybridnet_rl.trainers.imitation`) calls them with a generator seeded as the env's.
Randomness comes from ``rng`` only, in a fixed order: the estimator's draw at reset, then per
round the stochastic durations (:func:`play_round`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.problem.humans import (
    estimate_durations,
    problem_duration_range,
    sample_durations,
)
from hybridnet_rl.problem.reward import schedule_reward
from hybridnet_rl.problem.schedule import evaluate_schedule


def estimate(td: TensorDictBase, settings: RunSettings, rng: torch.Generator) -> torch.Tensor:
    """The Learning Curve Estimator's ``estimated_durations`` of ``td`` under ``settings``."""
    return estimate_durations(td, noise=settings.estimator_noise, generator=rng)


def initial_results(td: TensorDictBase) -> dict[str, torch.Tensor]:
    """The results a reset observation holds before any round: ``makespan = 0``,
    ``feasible = False``, nothing executed, times ``nan``, the expected durations realized."""
    b, n = td["task_mask"].shape
    dev = td.device
    return {
        "makespan": torch.zeros(b, device=dev),
        "feasible": torch.zeros(b, dtype=torch.bool, device=dev),
        "num_executed": torch.zeros(b, dtype=torch.int64, device=dev),
        "failure": torch.zeros(b, dtype=torch.int64, device=dev),
        "start_time": torch.full((b, n), float("nan"), device=dev),
        "finish_time": torch.full((b, n), float("nan"), device=dev),
        "realized_durations": td["durations"].clone(),
    }


def first_observation(
    problems: TensorDictBase, settings: RunSettings, rng: torch.Generator
) -> TensorDictBase:
    """The reset observation of fresh ``problems`` (written into them): the estimator's
    ``estimated_durations`` and :func:`initial_results`."""
    problems["estimated_durations"] = estimate(problems, settings, rng)
    problems.update(initial_results(problems))
    return problems


def play_round(
    td: TensorDictBase,
    action: torch.Tensor,
    settings: RunSettings,
    rng: torch.Generator,
    duration_range: tuple[float, float],
) -> TensorDict:
    """Execute the schedules ``action [B, N, 2]`` on the observation ``td`` for one round.

    The durations are ``td["durations"]``, or one stochastic draw per cell when
    ``settings.stochastic`` (clipped to ``duration_range`` widened to each problem's own
    durations); the schedules are evaluated under ``settings.semantics`` and
    ``settings.restrict_same_time``, and rewarded with the round's expected durations in the
    penalty term (:func:`~hybridnet_rl.problem.reward.schedule_reward`).

    Returns:
        The evaluator's result ``[B]`` (:func:`~hybridnet_rl.problem.schedule.evaluate_schedule`)
        plus ``reward [B]`` and ``realized_durations [B, N, M]``.
    """
    durations = td["durations"]
    if settings.stochastic:
        clip = problem_duration_range(td, duration_range)
        durations = sample_durations(td, generator=rng, clip=clip)
    result = evaluate_schedule(
        td,
        action,
        semantics=settings.semantics,
        durations=durations,
        restrict_same_time=settings.restrict_same_time,
    )
    result["reward"] = schedule_reward(
        result, action, td["durations"], td["agent_mask"], settings.infeasible_coef
    )
    result["realized_durations"] = durations
    return result
