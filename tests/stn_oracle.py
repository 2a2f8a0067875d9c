"""A deliberately plain, independent schedule checker: one STN per (prefix of a) schedule,
solved with Floyd–Warshall. Used only to cross-check the batched evaluator."""

from __future__ import annotations

import numpy as np

from hybridnet_rl.problem.spec import ProblemSpec


def floyd_warshall(weights: np.ndarray) -> np.ndarray:
    dist = weights.copy()
    for k in range(len(dist)):
        dist = np.minimum(dist, dist[:, k : k + 1] + dist[k : k + 1, :])
    return dist


def _stn(spec, pairs, durations, horizon, restrict_same_time, final):
    """Distance graph over nodes 0 = origin, 1+2i = s_i, 2+2i = f_i (edge u->v: t_v - t_u <= w)."""
    n = spec.num_tasks
    w = np.full((2 * n + 1, 2 * n + 1), np.inf)
    np.fill_diagonal(w, 0.0)

    def edge(u, v, weight):
        w[u, v] = min(w[u, v], weight)

    s, f = (lambda i: 1 + 2 * i), (lambda i: 2 + 2 * i)
    lo, hi = spec.file_durations.min(axis=1), spec.file_durations.max(axis=1)
    scheduled = {task: agent for task, agent in pairs}
    for i in range(n):
        edge(s(i), 0, 0.0)  # s_i >= 0
        edge(0, f(i), horizon)
        if np.isfinite(spec.deadline[i]):
            edge(0, f(i), spec.deadline[i])
        if i in scheduled:
            d = durations[i, scheduled[i]]
            edge(s(i), f(i), d)
            edge(f(i), s(i), -d)
        elif not final:
            edge(s(i), f(i), hi[i])
            edge(f(i), s(i), -lo[i])
    for i, j, gap in spec.waits:
        edge(s(int(i)), f(int(j)), -gap)  # s_i >= f_j + gap
    last = {}
    for pos, (task, agent) in enumerate(pairs):
        if agent in last:
            edge(s(task), f(last[agent]), 0.0)
        last[agent] = task
        if restrict_same_time:
            for later in range(n):
                if later not in dict(pairs[: pos + 1]):
                    edge(s(later), s(task), 0.0)  # later-listed tasks start no earlier
    return w


def check(spec: ProblemSpec, pairs, semantics="exact", restrict_same_time=False):
    """Returns (feasible, makespan, num_executed); makespan of the executed (feasible) part."""
    durations, horizon = spec.durations, spec.horizon
    if semantics == "exact":
        dist = floyd_warshall(_stn(spec, pairs, durations, horizon, restrict_same_time, True))
        if (np.diag(dist) < 0).any():
            return False, None, None
        finish = -dist[[2 + 2 * t for t, _ in pairs], 0]
        return True, float(finish.max()), len(pairs)
    makespan = 0.0
    for k in range(1, len(pairs) + 1):
        prefix = pairs[:k]
        dist = floyd_warshall(_stn(spec, prefix, durations, horizon, restrict_same_time, False))
        if (np.diag(dist) < 0).any():
            return False, makespan, k - 1
        makespan = float((-dist[[2 + 2 * t for t, _ in prefix], 0]).max())
    return True, makespan, len(pairs)
