"""The relaxed STN consistency check of generated problems (the generator's rejection rule).

Owns the batched earliest-finish propagation that decides whether a problem's deadlines and
waits admit any schedule when agent sequencing is ignored (docs/reference-semantics.md §3.2).
"""

from __future__ import annotations

import numpy as np


def relaxed_stn_consistent(
    lo: np.ndarray, deadline: np.ndarray, waits: np.ndarray, horizon: float
) -> bool:
    """Whether the relaxed STN (no agent sequencing) of one problem has a solution.

    Task ``i`` lasts at least ``lo[i]`` (its smallest file duration, positive), finishes by
    ``deadline[i]`` (``inf``: none) and by ``horizon``; a wait row ``(i, j, w)`` means
    ``s_i >= f_j + w``. The reference STN's upper duration bounds are left out: nothing bounds
    a start from above except its own finish, so they can never bind.
    """
    n = len(lo)
    gap = np.full((1, n, n), np.nan)
    for i, j, w in np.asarray(waits, dtype=np.float64).reshape(-1, 3):
        gap[0, int(i), int(j)] = np.nanmax([gap[0, int(i), int(j)], w])
    lo = np.asarray(lo, dtype=np.float64)[None]
    return bool(consistent(lo, np.asarray(deadline, dtype=np.float64)[None], gap, horizon)[0])


def consistent(
    lo: np.ndarray, deadline: np.ndarray, gap: np.ndarray, horizon: np.ndarray | float
) -> np.ndarray:
    """Batched consistency check of ``P`` relaxed STNs -> ``[P]`` bool.

    ``lo``, ``deadline``: ``[P, N]``; ``gap``: ``[P, N, N]`` (``nan``: no wait); ``horizon``:
    ``[P]`` or a scalar. The relaxed STN (docs/reference-semantics.md §3.2, no agent sequencing)
    only bounds starts from below (``s_i >= 0``, ``s_i >= f_j + w_ij``) and finishes from
    above (deadline,
    horizon), so it is consistent iff its earliest solution ``f_i = lo_i + max(0, max_j f_j +
    w_ij)`` exists (no wait cycle: every cycle is positive since ``lo > 0``) and meets every
    deadline and the horizon. The earliest solution is found by Bellman–Ford longest-path
    rounds, which stop as soon as nothing changes (wait chains are short); a network still
    changing after ``N + 1`` rounds has a cycle. The tests check this against Floyd–Warshall on
    the full STN. Padding tasks (``lo = 0``, no deadline, no waits) never make it inconsistent.
    """
    count, n = deadline.shape
    lo = np.broadcast_to(np.asarray(lo, dtype=np.float64), (count, n))
    finish, cyclic = earliest_finish(lo, gap)
    late = (finish > deadline).any(-1) | (finish > np.reshape(horizon, (-1, 1))).any(-1)
    return ~cyclic & ~late


def earliest_finish(lo: np.ndarray, gap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Earliest finishes ``[P, N]`` of the relaxed STN and whether it has a wait cycle ``[P]``.

    See :func:`consistent`; the finishes of a cyclic network are meaningless.
    """
    count, n = lo.shape
    weight = np.where(np.isnan(gap), -np.inf, gap)
    finish = lo.copy()
    cyclic = np.zeros(count, dtype=bool)
    active = np.arange(count)
    for _ in range(n + 1):
        via = (finish[active, None, :] + weight[active]).max(-1)
        new = lo[active] + np.maximum(0.0, via)
        changed = (new != finish[active]).any(-1)
        finish[active] = new
        active = active[changed]
        if not len(active):
            break
    cyclic[active] = True
    return finish, cyclic
