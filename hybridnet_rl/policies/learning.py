"""What practice is worth: the observation and features of HybridNet's ``learning_features``.

A human's duration of a task follows ``y = c + k * exp(-beta * n)`` over its ``n`` earlier
executions (:mod:`hybridnet_rl.problem.humans`). A myopic policy sees only today's estimates (and
``log1p(n)`` on the graph's edges); to value practice it needs what one more execution gains and
for how many rounds that gain pays. Per (task, agent) cell, in units of the row's mean estimated
duration (the time scale of :func:`~hybridnet_rl.policies.graph.time_scale`) and clipped to
``±FEATURE_CLIP`` like the other decode-time features:

* ``saving``: ``(curve(n) - curve(n + 1)) * later``: what executing it once now saves over the
  ``later = rounds_left - 1`` rounds after this one, if the task stays with that human;
* ``gap``: ``curve(n) - trunc(c)``: how much faster the human can still get at it;
* ``later``: ``log1p(later)``, the same for every cell of a row.

Robot cells and padding are zero: robots do not learn. The features read the curve parameters
(``lc_c``, ``lc_k``, ``lc_beta``: the estimator's model of each human) and the repetitions, never
a realized or true duration.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from hybridnet_rl.problem.humans import learning_curve

#: Observation keys the learning features add.
LEARNING_OBS_KEYS: tuple[str, ...] = ("lc_c", "lc_k", "lc_beta", "rounds_left")
#: Features of each (task, agent) cell: saving over the later rounds, gap to the asymptote,
#: log1p of the later rounds.
LEARNING_TASK_FEATURES = 3
#: Features of each agent: the largest saving among its unscheduled tasks, log1p(later).
LEARNING_AGENT_FEATURES = 2


def learning_observation(td: TensorDictBase, plan_rounds: int | None) -> dict[str, torch.Tensor]:
    """The curve parameters and ``rounds_left`` ``[B]`` (this round included, at least 1) of
    ``td``: its own ``rounds_left`` if it has one, else ``plan_rounds - td["round"]``."""
    missing = [key for key in LEARNING_OBS_KEYS[:3] if key not in td.keys()]
    if missing:
        raise KeyError(f"learning_features need the learning-curve keys {missing}")
    if "rounds_left" in td.keys():
        left = td["rounds_left"]
    elif plan_rounds is not None and "round" in td.keys():
        left = plan_rounds - td["round"]
    else:
        raise KeyError(
            "learning_features need rounds_left in the batch, or round and policy.plan_rounds"
        )
    obs = {key: td[key] for key in LEARNING_OBS_KEYS[:3]}
    obs["rounds_left"] = left.long().clamp(min=1)
    return obs


def cell_features(obs: dict[str, torch.Tensor], per_duration: torch.Tensor, clip: float):
    """``[R, M, N, 3]`` learning features of every (agent, task) cell, agent-major (see the
    module), and ``[R, 1]`` ``log1p(later)``."""
    n = obs["repetitions"]
    c, k, beta = obs["lc_c"], obs["lc_k"], obs["lc_beta"]
    now = learning_curve(c, k, beta, n)
    later = (obs["rounds_left"] - 1).clamp(min=0).to(now.dtype)  # [R]
    human = obs["task_mask"].unsqueeze(-1) & (obs["is_human"] & obs["agent_mask"]).unsqueeze(-2)
    gain = (now - learning_curve(c, k, beta, n + 1)) * later.view(-1, 1, 1)
    gap = now - torch.trunc(c)
    scale = per_duration.view(-1, 1, 1)
    feats = torch.stack([gain * scale, gap * scale], -1).clamp(-clip, clip)
    feats = torch.where(human.unsqueeze(-1), feats, 0.0)
    rounds = torch.log1p(later).view(-1, 1)
    rows = feats.new_zeros(feats.shape[:-1]).unsqueeze(-1) + rounds.view(-1, 1, 1, 1)
    return torch.cat([feats, rows], -1).transpose(1, 2).contiguous(), rounds


def agent_features(cells: torch.Tensor, rounds: torch.Tensor, open_tasks: torch.Tensor):
    """``[R, M, 2]``: each agent's largest saving among the unscheduled tasks, and
    ``log1p(later)``."""
    saving = torch.where(open_tasks.unsqueeze(1), cells[..., 0], 0.0).amax(-1)  # [R, M]
    return torch.stack([saving, rounds.expand_as(saving)], -1)
