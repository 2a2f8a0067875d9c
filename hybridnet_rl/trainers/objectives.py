"""Training objectives over a batch of sampled episodes ``[B * K rows, R rounds]``.

* ``reinforce``: the paper's policy gradient, ``-(A · (log pi_task + log pi_agent))`` with
  discounted returns over rounds minus a baseline (optionally normalized), plus an optional
  entropy bonus.
* ``self_imitation``: the log-likelihood of the best of each problem's ``K`` schedules (feasible
  first, then the highest reward), per round, scored by teacher forcing; the episodes are
  sampled without gradients. It trains the policy towards what best-of-K decoding keeps.

Both return ``(loss, metrics)``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase

from hybridnet_rl.trainers.losses import discounted_returns, normalize_advantage, reinforce_loss

OBJECTIVES: tuple[str, ...] = ("reinforce", "self_imitation")
#: Lowers infeasible schedules below every feasible one when ranking samples.
INFEASIBLE_RANK_OFFSET = 1e9


def reinforce_objective(
    episodes: TensorDictBase,
    rewards: torch.Tensor,
    baseline: Callable[[torch.Tensor], torch.Tensor],
    gamma: float,
    normalize: bool,
    entropy_coef: float,
) -> tuple[torch.Tensor, dict[str, float]]:
    """REINFORCE loss of ``episodes`` (with gradients) whose round rewards are ``[B, K, R]``."""
    b, k, r = rewards.shape
    returns = discounted_returns(rewards, gamma)
    with torch.no_grad():
        value = baseline(returns)
    advantage = returns - value
    if normalize:
        advantage = normalize_advantage(advantage)
    log_prob = (episodes["log_prob_agent"] + episodes["log_prob_task"]).view(b, k, r)
    entropy = episodes["entropy"].view(b, k, r)
    loss = reinforce_loss(advantage, log_prob, entropy, entropy_coef)
    return loss, {
        "train/advantage_std": (returns - value).std().item(),
        "train/entropy": entropy.mean().item(),
    }


def self_imitation_objective(
    policy, episodes: TensorDictBase, rewards: torch.Tensor, entropy_coef: float
) -> tuple[torch.Tensor, dict[str, float]]:
    """Negative log-likelihood of the best of the ``K`` episodes of each problem and round."""
    b, k, r = rewards.shape
    feasible = episodes["next", "feasible"].view(b, k, r)
    score = torch.where(feasible, rewards, rewards - INFEASIBLE_RANK_OFFSET)
    rows = torch.arange(b).unsqueeze(-1) * k + score.argmax(1)  # [B, R]
    log_prob = entropy = 0.0
    for t in range(r):
        best = episodes[:, t][rows[:, t]]
        obs = policy.observe(best)
        out = policy.decode(obs, policy.encode(obs), "teacher", action=best["action"])
        log_prob = log_prob + out.log_prob
        entropy = entropy + out.entropy
    loss = -(log_prob + entropy_coef * entropy).mean()
    return loss, {
        "train/best_reward": score.amax(1).mean().item(),
        "train/entropy": (entropy / r).mean().item(),
    }
