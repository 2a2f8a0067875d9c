"""The simple temporal network (STN) of a problem batch and its all-pairs shortest paths.

Event nodes, ``V = 2N + 2`` per problem: index 0 is the origin ``s0`` (time 0), 1 the global end
``f0``, ``2 + i`` the start ``s_i`` and ``2 + N + i`` the finish ``f_i`` of task ``i``. An edge
``u -> v`` of weight ``w`` means ``t_v - t_u <= w`` (docs/reference-semantics.md §3.2):

* horizon ``s0 -> f0 : H``; per task ``s_i -> s0 : 0`` and ``f0 -> f_i : 0``;
* duration ``s_i -> f_i : hi_i`` and ``f_i -> s_i : -lo_i`` (``lo``/``hi`` = min/max over the real
  agents of the duration matrix passed in), replaced by the exact ``d`` once scheduled;
* deadline ``s0 -> f_i : dd_i``; wait ``s_i -> f_j : -w_ij``; agent sequence ``s_i -> f_p : 0``
  for the previous task ``p`` of ``i``'s agent.

Padded tasks have no edges. Shortest-path distances ``D[u, v]`` are the tightest upper bounds on
``t_v - t_u``; a negative diagonal marks an inconsistent (infeasible) network. Distances are
clamped from below at :func:`distance_floor`, under any simple path, which keeps them finite when a
negative cycle exists.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

ORIGIN, END = 0, 1


def start_node(task: torch.Tensor | int) -> torch.Tensor | int:
    """STN index of the start event of ``task``."""
    return task + 2


def finish_node(task: torch.Tensor | int, num_tasks: int) -> torch.Tensor | int:
    """STN index of the finish event of ``task`` in a batch padded to ``num_tasks``."""
    return task + 2 + num_tasks


def stn_weights(
    problem: Mapping[str, torch.Tensor], durations: torch.Tensor | None = None
) -> torch.Tensor:
    """Edge weights ``[B, V, V]`` of the initial STN (nothing scheduled); ``inf`` = no edge.

    Args:
        problem: a problem batch or its observations (masks, ``deadline``, waits, ``horizon``).
        durations: ``[B, N, M]`` durations; default ``problem["estimated_durations"]``.
    """
    if durations is None:
        durations = problem["estimated_durations"]
    task_mask, agent_mask = problem["task_mask"], problem["agent_mask"]
    deadline, wait, wait_mask = problem["deadline"], problem["wait"], problem["wait_mask"]
    horizon = problem["horizon"]
    b, n, _ = durations.shape
    v = 2 * n + 2
    inf = torch.tensor(float("inf"), dtype=durations.dtype, device=durations.device)
    real_cells = task_mask.unsqueeze(-1) & agent_mask.unsqueeze(-2)
    lo = torch.where(real_cells, durations, inf).amin(-1)
    hi = torch.where(real_cells, durations, -inf).amax(-1)
    w = torch.full((b, v, v), float("inf"), dtype=durations.dtype, device=durations.device)
    tasks = torch.arange(n, device=durations.device)
    s, f = start_node(tasks), finish_node(tasks, n)
    zeros = torch.zeros(b, n, dtype=durations.dtype, device=durations.device)

    def put(src: torch.Tensor, dst: torch.Tensor, value: torch.Tensor) -> None:
        w[:, src, dst] = torch.where(task_mask, value, inf)

    put(s, torch.full_like(s, ORIGIN), zeros)
    put(torch.full_like(f, END), f, zeros)
    put(s, f, hi)
    put(f, s, -lo)
    put(torch.full_like(f, ORIGIN), f, torch.where(torch.isfinite(deadline), deadline, inf))
    w[:, ORIGIN, END] = horizon
    real_wait = wait_mask & task_mask.unsqueeze(-1) & task_mask.unsqueeze(-2)
    w[:, 2 : 2 + n, 2 + n :] = torch.where(real_wait, -wait, inf)
    diag = torch.arange(v, device=durations.device)
    w[:, diag, diag] = 0.0
    return w


def distance_floor(weights: torch.Tensor) -> torch.Tensor:
    """``[B, 1, 1]`` lower bound on every simple path of the network and of its scheduled updates.

    Twice the total absolute finite edge weight: scheduling replaces ``-lo`` by ``-d`` with
    ``d <= hi`` and adds zero-weight edges, which at most doubles the total.
    """
    finite = torch.where(torch.isfinite(weights), weights.abs(), 0.0)
    return -2.0 * finite.sum((-1, -2), keepdim=True)


def floyd_warshall(weights: torch.Tensor) -> torch.Tensor:
    """All-pairs shortest paths ``[B, V, V]`` of a batch of dense edge-weight matrices, each
    step clamped from below at :func:`distance_floor`.

    The clamp only acts where a negative cycle drives distances below the floor. Distances only
    decrease from one step to the next, so if none of the unclamped final distances is below the
    floor, none was at any step and the clamp never acted: the network is then solved without
    it, in place (two operations per step instead of three), and solved again with it otherwise.
    """
    lower = distance_floor(weights)
    dist = weights.clone()
    for k in range(dist.shape[-1]):
        torch.minimum(dist, dist[:, :, k : k + 1] + dist[:, k : k + 1, :], out=dist)
    if bool((dist >= lower).all()):
        return dist
    dist = weights.clone()
    for k in range(dist.shape[-1]):
        dist = torch.minimum(dist, dist[:, :, k : k + 1] + dist[:, k : k + 1, :])
        dist = torch.maximum(dist, lower)
    return dist


def relax_edge(
    dist: torch.Tensor,
    src: torch.Tensor,
    dst: torch.Tensor,
    weight: torch.Tensor,
    lower: torch.Tensor,
) -> torch.Tensor:
    """Shortest paths after lowering edge ``src[b] -> dst[b]`` to ``weight[b]`` (``inf``: no-op).

    Exact for a consistent network in ``O(V^2)``: a new shortest path uses the edge at most once,
    so ``D'[x, y] = min(D[x, y], D[x, src] + w + D[dst, y])``.
    """
    b, v, _ = dist.shape
    to_src = dist.gather(2, src.view(b, 1, 1).expand(b, v, 1))
    from_dst = dist.gather(1, dst.view(b, 1, 1).expand(b, 1, v))
    return torch.maximum(torch.minimum(dist, to_src + weight.view(b, 1, 1) + from_dst), lower)


def schedule_pair(
    dist: torch.Tensor,
    task: torch.Tensor,
    duration: torch.Tensor,
    previous: torch.Tensor,
    lower: torch.Tensor,
) -> torch.Tensor:
    """Update the distances for ``task[b]`` placed with ``duration[b]`` after ``previous[b]``.

    ``previous`` is the agent's last task (``-1`` if none); rows with ``task < 0`` are unchanged.
    All three edges only lower weights (``lo <= d <= hi``), so :func:`relax_edge` applies.
    """
    n = (dist.shape[-1] - 2) // 2
    active = task >= 0
    inf = torch.full_like(duration, float("inf"))
    t = task.clamp(min=0)
    s, f = start_node(t), finish_node(t, n)
    dist = relax_edge(dist, s, f, torch.where(active, duration, inf), lower)
    dist = relax_edge(dist, f, s, torch.where(active, -duration, inf), lower)
    seq = active & (previous >= 0)
    prev_f = finish_node(previous.clamp(min=0), n)
    return relax_edge(dist, s, prev_f, torch.where(seq, torch.zeros_like(duration), inf), lower)
