"""REINFORCE baselines (registry :data:`BASELINES`, :func:`get_baseline`).

A baseline maps the returns ``G [B, K, R]`` of ``K`` sampled episodes of each of ``B`` problems
to values broadcastable against them; the advantage is ``G - baseline``.

* ``none``: zero.
* ``batch_mean``: the paper's step-based baseline, the mean return over the ``K`` samples of the
  same problem, for each round.
* ``greedy_rollout``: the discounted return of a frozen greedy copy of the policy on the same
  problems (its own episode, its own env), refreshed every ``update_every`` steps; with
  ``ttest`` only when the learner's greedy return on a held-out set is higher with a one-sided
  paired t-test ``p < alpha`` (as RL4CO's ``RolloutBaseline``).
"""

from __future__ import annotations

import abc
import copy

import torch
from tensordict import TensorDictBase
from torch import nn

from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.trainers.losses import discounted_returns
from hybridnet_rl.trainers.rollout import bare_problems, fixed_env, rollout, round_rewards


class Baseline(abc.ABC):
    """Interface of a baseline; stateless ones only implement :meth:`__call__`."""

    name: str = "baseline"

    def setup(  # noqa: B027  (an optional hook, not abstract)
        self,
        policy: nn.Module,
        env: MultiRoundSchedulingEnv,
        num_samples: int,
        heldout: TensorDictBase | None = None,
    ) -> None:
        """Called once before training with the learner and the training env."""

    @abc.abstractmethod
    def __call__(
        self,
        returns: torch.Tensor,
        reset_td: TensorDictBase,
        env: MultiRoundSchedulingEnv,
        gamma: float,
        seed: int,
    ) -> torch.Tensor:
        """Baseline values for ``returns [B, K, R]``.

        Args:
            returns: discounted returns of the sampled episodes.
            reset_td: the reset observation the episodes started from (``B * K`` rows).
            env: the training env (settings for any extra rollouts).
            gamma: discount over rounds.
            seed: seed for any randomness of this step.
        """

    def update(self, policy: nn.Module, step: int) -> dict[str, float]:
        """Called after optimizer step ``step``; returns metrics to log."""
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        if state:
            raise ValueError(f"baseline {self.name!r} has no state, got keys {sorted(state)}")


class NoBaseline(Baseline):
    """Plain REINFORCE: the advantage is the return."""

    name = "none"

    def __call__(self, returns, reset_td, env, gamma, seed):
        return torch.zeros_like(returns)


class BatchMeanBaseline(Baseline):
    """Mean return of the ``K`` episodes of the same problem, per round (step-based baseline)."""

    name = "batch_mean"

    def setup(self, policy, env, num_samples, heldout=None):
        if num_samples < 2:
            raise ValueError("the batch_mean baseline needs num_samples >= 2 episodes per problem")

    def __call__(self, returns, reset_td, env, gamma, seed):
        return returns.mean(1, keepdim=True)


class BestOfKBaseline(BatchMeanBaseline):
    """Batch mean, plus a bonus for the episode that best-of-K decoding would keep.

    The bonus is the leave-one-out gain ``max_k G - max_{k' != k} G`` (nonzero only for the best
    episode: its margin over the runner-up), the policy-gradient weight of ``E[max of K]``.
    Expected-return training alone sharpens the policy until its K samples stop differing; the
    bonus keeps rewarding the best sample, which is what best-of-K evaluation uses.

    Args:
        weight: weight of the bonus relative to the batch-mean advantage.
    """

    name = "best_of_k"

    def __init__(self, weight: float = 1.0) -> None:
        if weight < 0:
            raise ValueError(f"weight must be >= 0, got {weight}")
        self.weight = float(weight)

    def __call__(self, returns, reset_td, env, gamma, seed):
        top = returns.topk(2, dim=1).values  # [B, 2, R]
        is_best = returns == top[:, :1]
        first = is_best.long().cumsum(1) == 1  # the first of tied maxima gets the bonus
        gain = torch.where(is_best & first, top[:, :1] - top[:, 1:], 0.0)
        return super().__call__(returns, reset_td, env, gamma, seed) - self.weight * gain


class GreedyRolloutBaseline(Baseline):
    """Return of a frozen greedy copy of the policy on the same problems.

    Args:
        update_every: steps between refreshes (or t-tests) of the frozen copy (reference: 5).
        ttest: refresh only when a paired t-test on the held-out set favours the learner.
        alpha: significance level of that test.
        heldout_seed: seed of the held-out env's randomness (stochastic durations).
    """

    name = "greedy_rollout"

    @property
    def needs_heldout(self) -> bool:
        return self.ttest

    def __init__(
        self,
        update_every: int = 100,
        ttest: bool = True,
        alpha: float = 0.05,
        heldout_seed: int = 0,
    ) -> None:
        if update_every < 1:
            raise ValueError(f"update_every must be >= 1, got {update_every}")
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"alpha must be in (0, 1), got {alpha}")
        self.update_every = int(update_every)
        self.ttest = bool(ttest)
        self.alpha = float(alpha)
        self.heldout_seed = int(heldout_seed)
        self.model: nn.Module | None = None
        self._heldout_env: MultiRoundSchedulingEnv | None = None
        self._gamma = 1.0
        self._model_value: torch.Tensor | None = None  # held-out returns of the frozen copy

    def setup(self, policy, env, num_samples, heldout=None):
        self.model = copy.deepcopy(policy).eval().requires_grad_(False)
        if self.ttest:
            if heldout is None:
                raise ValueError("greedy_rollout with ttest=True needs a held-out problem set")
            self._heldout_env = fixed_env(env, bare_problems(heldout), self.heldout_seed)

    def __call__(self, returns, reset_td, env, gamma, seed):
        self._gamma = gamma
        k = returns.shape[1]
        problems = bare_problems(reset_td[::k])
        value = self._greedy_returns(self.model, fixed_env(env, problems, seed))
        return value.unsqueeze(1)

    def _greedy_returns(self, model: nn.Module, env: MultiRoundSchedulingEnv) -> torch.Tensor:
        with torch.no_grad():
            episodes = rollout(env, model, env.reset(), decode="greedy")
        return discounted_returns(round_rewards(episodes), self._gamma)

    def _heldout_value(self, model: nn.Module) -> torch.Tensor:
        """Discounted episode return ``G_0`` per held-out problem (same draws every call)."""
        self._heldout_env.set_seed(self.heldout_seed)
        return self._greedy_returns(model, self._heldout_env)[:, 0]

    def update(self, policy, step):
        if step % self.update_every:
            return {}
        if not self.ttest:
            self.model.load_state_dict(policy.state_dict())
            return {"baseline/updated": 1.0}
        from scipy.stats import ttest_rel

        candidate = self._heldout_value(policy)
        if self._model_value is None:
            self._model_value = self._heldout_value(self.model)
        better = bool(candidate.mean() > self._model_value.mean())
        p_value = float(
            ttest_rel(candidate.numpy(), self._model_value.numpy(), alternative="greater").pvalue
        )
        updated = better and p_value < self.alpha
        metrics = {
            "baseline/heldout_return": float(self._model_value.mean()),
            "baseline/candidate_return": float(candidate.mean()),
            "baseline/p_value": p_value,
            "baseline/updated": float(updated),
        }
        if updated:
            self.model.load_state_dict(policy.state_dict())
            self._model_value = candidate
        return metrics

    def state_dict(self) -> dict:
        return {"model": self.model.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        if set(state) != {"model"}:
            raise ValueError(f"greedy_rollout state needs the key 'model', got {sorted(state)}")
        self.model.load_state_dict(state["model"])
        self._model_value = None  # recomputed (deterministically) at the next test


BASELINES: dict[str, type[Baseline]] = {
    cls.name: cls for cls in (NoBaseline, BatchMeanBaseline, BestOfKBaseline, GreedyRolloutBaseline)
}


def get_baseline(name: str, **options) -> Baseline:
    """Instantiate the baseline registered as ``name`` with ``options``."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; choose from {sorted(BASELINES)}")
    try:
        return BASELINES[name](**options)
    except TypeError as err:
        raise ValueError(f"baseline {name!r}: bad options {options}: {err}") from err
