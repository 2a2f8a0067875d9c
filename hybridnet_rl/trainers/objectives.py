"""Training objectives as torchrl ``LossModule``\\ s over a batch of episodes ``[B * K, R]``.

Rows are problem-major (``b * K + k``: the ``K`` sampled episodes of problem ``b``), one
column per round. Each module returns a TensorDict of ``loss_*`` entries (summed by torchrl's
optimization stepper) and detached metrics.

* :class:`PolicyGradientLoss` (``reinforce``): the paper's policy gradient
  ``-(A · (log pi_task + log pi_agent))`` summed over rounds, averaged over episodes, with the
  advantage written into the batch by a baseline hook; plus an optional entropy bonus. The
  log-probabilities carry the graph of the sampling rollout.
* :class:`SelfImitationLoss` (``self_imitation``): the log-likelihood of the best of each
  problem's ``K`` schedules (feasible first, then the highest reward), per round, scored by
  teacher forcing; the episodes are sampled without gradients. With ``improve`` (the
  trainer's ``search``, :mod:`hybridnet_rl.trainers.search_target`) the best schedule is first
  improved by local search, and the policy fits the improved one.
* :class:`ImitationLoss` (``imitation``): the log-likelihood of labelled schedules (CP-SAT's,
  written by ``hybridnet-rl label``, in their canonical order), scored by teacher forcing.

Both imitation objectives score a given schedule with :func:`teacher_forced`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from hybridnet_rl.policies.decoding import Decoded
from hybridnet_rl.trainers.losses import reinforce_loss

#: Lowers infeasible schedules below every feasible one when ranking samples.
INFEASIBLE_RANK_OFFSET = 1e9


def teacher_forced(policy: torch.nn.Module, td: TensorDictBase, action: torch.Tensor) -> Decoded:
    """``policy``'s log-probabilities (with the graph) of decoding ``action`` ``[B, N, 2]`` in
    its list order on the problems of ``td``: one encoding, one teacher-forced decoding."""
    obs = policy.observe(td)
    return policy.decode(obs, policy.encode(obs), "teacher", action=action)


class _PolicyLoss(LossModule):
    """A loss of the policy alone (``actor_network``) with an entropy weight; no value network
    and no value estimator (advantages come from a baseline hook, targets from the batch)."""

    def __init__(self, actor: torch.nn.Module, entropy_coef: float = 0.0) -> None:
        super().__init__()
        self.actor_network = actor
        self.entropy_coef = float(entropy_coef)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        """No value estimator."""


class PolicyGradientLoss(_PolicyLoss):
    """REINFORCE loss of sampled episodes whose advantage a baseline hook wrote.

    Args:
        actor: the policy that sampled the episodes (its log-probabilities keep the graph).
        entropy_coef: weight of the entropy bonus (paper: 0).

    Reads ``advantage``, ``log_prob_task``, ``log_prob_agent`` and ``entropy`` (rename them
    with :meth:`set_keys`); writes ``loss_objective`` (and ``loss_entropy`` when
    ``entropy_coef > 0``) and the metric ``entropy``.
    """

    #: The rollout must keep the graph of the sampled log-probabilities.
    needs_rollout_grad = True

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads (set with ``.set_keys(key=value)``).

        Attributes:
            advantage: ``[rows, R]`` advantage of each episode and round.
            log_prob_task: log-probability of the task choices of each round's schedule.
            log_prob_agent: log-probability of the agent choices.
            entropy: entropy of each round's decoding.
        """

        advantage: NestedKey = "advantage"
        log_prob_task: NestedKey = "log_prob_task"
        log_prob_agent: NestedKey = "log_prob_agent"
        entropy: NestedKey = "entropy"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_objective", "loss_entropy", "entropy"]

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        return [keys.advantage, keys.log_prob_task, keys.log_prob_agent, keys.entropy]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        advantage = tensordict.get(keys.advantage)
        log_prob = tensordict.get(keys.log_prob_agent) + tensordict.get(keys.log_prob_task)
        entropy = tensordict.get(keys.entropy)
        out = {"loss_objective": reinforce_loss(advantage, log_prob), "entropy": entropy.mean()}
        if self.entropy_coef:
            out["loss_entropy"] = -(self.entropy_coef * entropy).sum(-1).mean()
        out["entropy"] = out["entropy"].detach()
        return TensorDict(out, batch_size=[])


class SelfImitationLoss(_PolicyLoss):
    """Negative log-likelihood of the best of the ``K`` episodes of each problem and round.

    Args:
        actor: the policy to train (a :class:`~hybridnet_rl.policies.SchedulingPolicy`).
        num_samples: ``K``, episodes per problem (rows ``b * K + k``).
        entropy_coef: weight of the entropy bonus.
        improve: ``fn(rows, action) -> (action, changed)`` that improves the best schedules
            before they are fitted (e.g. :class:`~hybridnet_rl.trainers.search_target.
            SearchTarget`); an improved schedule the policy cannot decode (zero probability
            under its masks) is replaced by the sample. ``None`` fits them as sampled.
        max_nll_gap: with ``improve``, also replace an improved schedule by the sample where
            its teacher-forced log-likelihood is more than this many nats below the sample's
            (``None``: no bound). Targets the policy finds near-impossible dominate the
            gradient (``experiment=hybridnet-expert``).

    Reads ``action``, ``("next", "reward")`` and ``("next", "feasible")`` plus the policy's
    observation keys; writes ``loss_imitation`` and the metrics ``best_reward`` and
    ``entropy`` (and with ``improve``, ``improved_pct``: the share of targets it changed and
    the policy can decode).
    """

    needs_rollout_grad = False

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads (set with ``.set_keys(key=value)``).

        Attributes:
            action: the sampled schedule of each round.
            reward: the round's reward.
            feasible: whether the round's schedule was feasible.
        """

        action: NestedKey = "action"
        reward: NestedKey = ("next", "reward")
        feasible: NestedKey = ("next", "feasible")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_imitation", "best_reward", "entropy"]

    def __init__(
        self,
        actor: torch.nn.Module,
        num_samples: int,
        entropy_coef: float = 0.0,
        improve: Callable[[TensorDictBase, torch.Tensor], tuple] | None = None,
        max_nll_gap: float | None = None,
    ):
        super().__init__(actor, entropy_coef)
        if max_nll_gap is not None and (improve is None or max_nll_gap < 0):
            raise ValueError(f"max_nll_gap needs improve and must be >= 0, got {max_nll_gap}")
        self.num_samples = int(num_samples)
        self.improve = improve
        self.max_nll_gap = max_nll_gap

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        return [keys.action, keys.reward, keys.feasible]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys, policy, k = self.tensor_keys, self.actor_network, self.num_samples
        rows, r = tensordict.shape
        b = rows // k
        rewards = tensordict.get(keys.reward).view(b, k, r)
        feasible = tensordict.get(keys.feasible).view(b, k, r)
        score = torch.where(feasible, rewards, rewards - INFEASIBLE_RANK_OFFSET)
        best_rows = torch.arange(b, device=score.device).unsqueeze(-1) * k + score.argmax(1)
        log_prob = entropy = 0.0
        changed = []
        for t in range(r):
            best = tensordict[:, t][best_rows[:, t]]
            action = best.get(keys.action)
            if self.improve is not None:
                improved, changed_t = self.improve(best, action)
                # the search may list a task before one it waits on, or give it to an agent
                # the deadline mask closes: the decoder cannot pick such a list, so fit the
                # sample there instead
                with torch.no_grad():
                    target_lp = teacher_forced(policy, best, improved).log_prob
                    ok = torch.isfinite(target_lp)
                    if self.max_nll_gap is not None:
                        sample_lp = teacher_forced(policy, best, action).log_prob
                        ok &= sample_lp - target_lp <= self.max_nll_gap
                action = torch.where(ok.view(-1, 1, 1), improved, action)
                changed.append(changed_t & ok)
            out = teacher_forced(policy, best, action)
            log_prob = log_prob + out.log_prob
            entropy = entropy + out.entropy
        loss = -(log_prob + self.entropy_coef * entropy).mean()
        metrics = {
            "loss_imitation": loss,
            "best_reward": score.amax(1).mean().detach(),
            "entropy": (entropy / r).mean().detach(),
        }
        if changed:
            metrics["improved_pct"] = 100.0 * torch.stack(changed).float().mean()
        return TensorDict(metrics, batch_size=[])


class ImitationLoss(_PolicyLoss):
    """Negative log-likelihood of labelled schedules, teacher-forced (a supervised warm start).

    The batch holds labelled problems (``hybridnet-rl label``) whose ``action`` is CP-SAT's
    schedule in the canonical order of :mod:`hybridnet_rl.labels`: by earliest start time
    under the exact evaluator, then finish time, then task id. The policy decodes that list
    step by step (agent, then task), and the loss is ``-(log pi_agent + log pi_task)`` averaged
    over the schedule's pairs and then over problems, minus an optional entropy bonus (per
    pair too), so that label sets of any task count weigh alike. Only
    the first round is scored: labels are schedules of the problem as generated.

    Args:
        actor: the policy to train (a :class:`~hybridnet_rl.policies.SchedulingPolicy`).
        entropy_coef: weight of the entropy bonus.

    Reads ``action`` (the label) plus the policy's observation keys; writes
    ``loss_imitation`` and the metrics ``nll_per_pair`` (the loss per scheduled pair, comparable
    across task counts) and ``entropy``.
    """

    needs_rollout_grad = False

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads (set with ``.set_keys(key=value)``).

        Attributes:
            action: the labelled schedule of each problem.
        """

        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_imitation", "nll_per_pair", "entropy"]

    @property
    def in_keys(self) -> list[NestedKey]:
        return [self.tensor_keys.action]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        first = tensordict[:, 0] if tensordict.batch_dims == 2 else tensordict
        out = teacher_forced(self.actor_network, first, first.get(self.tensor_keys.action))
        pairs = first["task_mask"].sum(-1).clamp(min=1)
        # per pair, so that a step of 200-task labels weighs as much as one of 10-task labels
        loss = -((out.log_prob + self.entropy_coef * out.entropy) / pairs).mean()
        return TensorDict(
            {
                "loss_imitation": loss,
                "nll_per_pair": (-out.log_prob / pairs).mean().detach(),
                "entropy": out.entropy.mean().detach(),
            },
            batch_size=[],
        )
