"""Random problem instances with the reference distributions (reference-semantics §2.1).

:class:`ProblemGenerator` draws problems one at a time with a seeded ``numpy`` generator and
returns either :class:`~hybridnet_rl.problem.ProblemSpec` lists or a padded problem batch
TensorDict (always padded to the largest task count the generator can draw, so environments built
on it have fixed shapes). Presets ``small`` / ``medium`` / ``large`` are in :data:`PRESETS`.

Per problem (``lo, hi`` = the duration range, 15..100 by default; ``U{a..b}`` inclusive):

1. ``N ~ U{num_tasks}``.
2. Human learning parameters per (task, human), ``learning="reference"``: ``mean ~ U{2lo..hi-1}``,
   ``stdev ~ U{1..max(2,(hi-lo)//3)-1}``, ``c ~ U{lo..mean-2}``, ``k = mean - c``,
   ``c_std ~ U{1..max(2,stdev)-1}``, ``k_std = floor(sqrt(stdev² - c_std²))``,
   ``beta ~ U{10..10N-1}``, ``beta_std ~ U{1..beta//3-1}``. With ``beta >= 10`` the curve is a
   one-step drop from ``c + k`` to ``c``.
3. Placeholder ("file") matrix: per task ``M = int(mean_h(c+k))``, ``G = int(mean_h
   int(sqrt(c_std²+k_std²)))``, every agent column drawn from ``U{max(lo,M-3G)..min(M+3G,hi)}``.
   Robots execute these durations; humans execute ``int(c + k·exp(-beta·n))``. Without humans the
   statistics come from one virtual human's parameters, drawn the same way.
4. Deadlines: each task with probability ``deadline_prob`` gets ``dd ~ U{1..round(10N/R)}`` (R =
   robot count, at least 1). Waits: each ordered pair ``(i, j)``, ``i != j``, with probability
   ``wait_prob/(N-1)`` gets ``s_i >= f_j + w``, ``w ~ U{1..max_wait}``.
5. Rejection: when the relaxed STN (durations in the ``[min, max]`` of the file row, horizon
   ``consistency_coef × max column sum``) is inconsistent, step 4 is redrawn (durations and
   human parameters are kept), as the reference does. Locations are not drawn (unused).

``learning="gradual"`` (not in the reference) makes humans improve over several rounds: ``mean``,
``c_std``, ``k_std`` as above, but ``k = round(s·mean)`` with share ``s ~ U[0.3, 0.6]`` (clamped
so that ``c >= lo``), ``beta ~ U[0.2, 0.8]`` and ``beta_std ~ U[0, beta/3)``. After ``n``
repetitions a human keeps ``exp(-beta·n)`` of the learnable part ``k``: 55–82 % after one round,
9–55 % after three.

RNG-exact reproduction of the reference files is not a goal; the distributions are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from hybridnet_rl.constants import (
    DEADLINE_PROB,
    MAX_DURATION,
    MAX_WAIT,
    MIN_DURATION,
    TRAIN_INFEASIBLE_COEF,
    WAIT_PROB,
)
from hybridnet_rl.humans import learning_curve
from hybridnet_rl.problem import ProblemSpec, problem_batch

LEARNING_SETTINGS: tuple[str, ...] = ("reference", "gradual")
#: ``learning="gradual"``: learning rate range and learnable share ``k / (c + k)``.
GRADUAL_BETA_RANGE: tuple[float, float] = (0.2, 0.8)
GRADUAL_K_SHARE: tuple[float, float] = (0.3, 0.6)


@dataclass(frozen=True)
class _HumanParams:
    c: np.ndarray
    c_std: np.ndarray
    k: np.ndarray
    k_std: np.ndarray
    beta: np.ndarray
    beta_std: np.ndarray


class ProblemGenerator:
    """Seeded generator of random problems (reference §2.1 distributions).

    Args:
        num_tasks: inclusive ``(low, high)`` range of the task count (or one int).
        num_robots: robots per problem (agents ``0..R-1``).
        num_humans: humans per problem (agents ``R..R+H-1``).
        learning: ``"reference"`` (beta in 10..10N: a one-step drop) or ``"gradual"`` (see the
            module docstring).
        duration_range: ``(lo, hi)`` duration range; stochastic draws are clipped to it.
        deadline_prob: probability that a task gets a deadline.
        wait_prob: expected waits per task (per ordered pair: ``wait_prob / (N-1)``).
        max_wait: waits are drawn from ``1..max_wait``.
        consistency_coef: horizon multiplier of the relaxed-STN check (reference: 2.0).
        max_tries: redraws of deadlines/waits before giving up on one problem.
        seed: seed of the generator; the same seed gives the same sequence of problems.
    """

    def __init__(
        self,
        num_tasks: tuple[int, int] | int = (9, 11),
        num_robots: int = 2,
        num_humans: int = 2,
        learning: str = "reference",
        duration_range: tuple[int, int] = (MIN_DURATION, MAX_DURATION),
        deadline_prob: float = DEADLINE_PROB,
        wait_prob: float = WAIT_PROB,
        max_wait: int = MAX_WAIT,
        consistency_coef: float = TRAIN_INFEASIBLE_COEF,
        max_tries: int = 10_000,
        seed: int | None = None,
    ) -> None:
        lo_n, hi_n = (num_tasks, num_tasks) if isinstance(num_tasks, int) else num_tasks
        if not 1 <= lo_n <= hi_n:
            raise ValueError(f"num_tasks must satisfy 1 <= low <= high, got {num_tasks}")
        if num_robots < 0 or num_humans < 0 or num_robots + num_humans < 1:
            raise ValueError(
                f"need at least one agent, got {num_robots} robots, {num_humans} humans"
            )
        if learning not in LEARNING_SETTINGS:
            raise ValueError(f"learning must be one of {LEARNING_SETTINGS}, got {learning!r}")
        lo, hi = duration_range
        if not (2 <= lo and 2 * lo < hi):
            raise ValueError(f"duration_range (lo, hi) needs 2 <= lo and 2*lo < hi, got {lo, hi}")
        if not (0 <= deadline_prob <= 1 and 0 <= wait_prob and max_wait >= 1):
            raise ValueError("deadline_prob must be in [0, 1], wait_prob >= 0, max_wait >= 1")
        self.num_tasks = (int(lo_n), int(hi_n))
        self.num_robots = int(num_robots)
        self.num_humans = int(num_humans)
        self.learning = learning
        self.duration_range = (int(lo), int(hi))
        self.deadline_prob = float(deadline_prob)
        self.wait_prob = float(wait_prob)
        self.max_wait = int(max_wait)
        self.consistency_coef = float(consistency_coef)
        self.max_tries = int(max_tries)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    @property
    def max_tasks(self) -> int:
        """Task count every batch is padded to."""
        return self.num_tasks[1]

    @property
    def num_agents(self) -> int:
        return self.num_robots + self.num_humans

    def reseed(self, seed: int | None) -> None:
        """Restart the random sequence from ``seed``."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_tasks={self.num_tasks}, num_robots={self.num_robots}, "
            f"num_humans={self.num_humans}, learning={self.learning!r}, seed={self.seed})"
        )

    def __call__(self, batch_size: int, device: torch.device | str = "cpu") -> TensorDict:
        """A problem batch TensorDict of ``batch_size`` fresh problems, padded to ``max_tasks``."""
        return self.batch(self.sample(batch_size), device)

    def batch(self, specs: list[ProblemSpec], device: torch.device | str = "cpu") -> TensorDict:
        """Pad ``specs`` to ``max_tasks`` tasks into one batch TensorDict."""
        # problem_batch pads to the largest problem, so a throw-away full-size problem fixes N
        # without a second padding implementation.
        filler = ProblemSpec(
            durations=np.ones((self.max_tasks, self.num_agents)),
            is_human=self._is_human(),
        )
        return problem_batch([*specs, filler])[: len(specs)].clone().to(device)

    def sample(self, count: int) -> list[ProblemSpec]:
        """Draw ``count`` problems (advances the generator)."""
        if count < 1:
            raise ValueError(f"count must be positive, got {count}")
        return [self._problem(f"generated_{idx:04d}") for idx in range(1, count + 1)]

    def _is_human(self) -> np.ndarray:
        return np.array([False] * self.num_robots + [True] * self.num_humans)

    def _problem(self, name: str) -> ProblemSpec:
        rng, r, h = self.rng, self.num_robots, self.num_humans
        n = int(rng.integers(self.num_tasks[0], self.num_tasks[1] + 1))
        params = self._human_params(n, h)
        file_dur = self._file_durations(n, params if h else self._human_params(n, 1))
        durations = file_dur.copy()
        if h:
            durations[:, r:] = learning_curve(
                torch.from_numpy(params.c),
                torch.from_numpy(params.k),
                torch.from_numpy(params.beta),
                torch.zeros(n, h, dtype=torch.int64),
            ).numpy()
        lo = file_dur.min(axis=1)
        horizon = self.consistency_coef * file_dur.sum(axis=0).max()
        deadline, waits = self._consistent_constraints(n, lo, horizon, name)
        lc = {}
        for key in ("c", "c_std", "k", "k_std", "beta", "beta_std"):
            full = np.zeros((n, r + h))
            full[:, r:] = getattr(params, key)
            lc[f"lc_{key}"] = full
        return ProblemSpec(
            durations=durations,
            deadline=deadline,
            waits=waits,
            is_human=self._is_human(),
            file_durations=file_dur,
            lc=lc,
            name=name,
        )

    def _human_params(self, n: int, h: int) -> _HumanParams:
        rng, (lo, hi) = self.rng, self.duration_range
        mean = rng.integers(2 * lo, hi, size=(n, h))
        stdev = rng.integers(1, max(2, (hi - lo) // 3), size=(n, h))
        c_std = rng.integers(1, np.maximum(2, stdev))
        k_std = np.floor(np.sqrt(np.maximum(stdev**2 - c_std**2, 0)))
        if self.learning == "reference":
            c = rng.integers(lo, mean - 1)
            beta = rng.integers(10, max(10 * n, 11), size=(n, h)).astype(np.float64)
            beta_std = rng.integers(1, np.maximum(beta // 3, 2)).astype(np.float64)
        else:
            share = rng.uniform(*GRADUAL_K_SHARE, size=(n, h))
            c = np.maximum(lo, mean - np.round(share * mean))
            beta = rng.uniform(*GRADUAL_BETA_RANGE, size=(n, h))
            beta_std = rng.uniform(0.0, beta / 3)
        c = c.astype(np.float64)
        return _HumanParams(
            c=c,
            c_std=c_std.astype(np.float64),
            k=mean - c,
            k_std=k_std,
            beta=beta,
            beta_std=beta_std,
        )

    def _file_durations(self, n: int, p: _HumanParams) -> np.ndarray:
        lo, hi = self.duration_range
        centre = np.floor((p.c + p.k).mean(axis=1))
        spread = np.floor(np.floor(np.sqrt(p.c_std**2 + p.k_std**2)).mean(axis=1))
        lower = np.maximum(lo, centre - 3 * spread)
        upper = np.minimum(centre + 3 * spread, hi)
        size = (n, self.num_agents)
        return self.rng.integers(lower[:, None], upper[:, None] + 1, size=size).astype(np.float64)

    def _consistent_constraints(
        self, n: int, lo: np.ndarray, horizon: float, name: str
    ) -> tuple[np.ndarray, np.ndarray]:
        """Redraw deadlines and waits until the relaxed STN is consistent.

        Candidates are drawn and checked in growing blocks and the first consistent one in draw
        order is kept, which is distributed exactly like one-at-a-time rejection but amortizes the
        Floyd–Warshall passes when rejections are frequent (large problems).
        """
        tried, block = 0, 1
        while tried < self.max_tries:
            count = min(block, self.max_tries - tried)
            deadline, gap = self._constraints(n, count)
            ok = _consistent(lo, deadline, gap, horizon)
            if ok.any():
                first = int(np.argmax(ok))
                i, j = np.nonzero(np.isfinite(gap[first]))
                waits = np.stack([i, j, gap[first, i, j]], axis=1).astype(np.float64)
                return deadline[first], waits
            tried, block = tried + count, min(2 * block, 64)
        raise RuntimeError(
            f"{name}: no consistent deadlines/waits after {self.max_tries} draws; "
            "lower deadline_prob or wait_prob"
        )

    def _constraints(self, n: int, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` candidate deadline vectors ``[T, N]`` and wait matrices ``[T, N, N]``.

        ``gap[t, i, j] = w`` means ``s_i >= f_j + w``; ``nan`` marks no wait.
        """
        rng = self.rng
        deadline = np.full((count, n), np.inf)
        has = rng.random((count, n)) <= self.deadline_prob
        last = int(round(10 * n / max(self.num_robots, 1)))
        deadline[has] = rng.integers(1, last + 1, size=int(has.sum()))
        gap = np.full((count, n, n), np.nan)
        if n > 1:
            pick = rng.random((count, n, n)) < self.wait_prob / (n - 1)
            pick[:, np.arange(n), np.arange(n)] = False
            gap[pick] = rng.integers(1, self.max_wait + 1, size=int(pick.sum()))
        return deadline, gap


def relaxed_stn_consistent(
    lo: np.ndarray, deadline: np.ndarray, waits: np.ndarray, horizon: float
) -> bool:
    """Whether the relaxed STN (no agent sequencing) of one problem has a solution.

    Task ``i`` lasts at least ``lo[i]`` (its smallest file duration), finishes by ``deadline[i]``
    (``inf``: none) and by ``horizon``; a wait row ``(i, j, w)`` means ``s_i >= f_j + w``. The
    upper duration bound of the reference STN is left out because it can never bind: eliminating
    each start ``s_i`` (Fourier–Motzkin) leaves only ``lo_i <= hi_i`` from it.
    """
    n = len(lo)
    gap = np.full((1, n, n), np.nan)
    for i, j, w in np.asarray(waits, dtype=np.float64).reshape(-1, 3):
        gap[0, int(i), int(j)] = np.nanmax([gap[0, int(i), int(j)], w])
    return bool(_consistent(lo, np.asarray(deadline)[None], gap, horizon)[0])


def _consistent(
    lo: np.ndarray, deadline: np.ndarray, gap: np.ndarray, horizon: float
) -> np.ndarray:
    """Batched Floyd–Warshall consistency check; ``deadline [T,N]``, ``gap [T,N,N]`` -> ``[T]``.

    The STN of reference §3.2 with the start events eliminated: nodes are the origin, the global
    end and each task's finish ``f_i``; an edge ``u -> v`` with weight ``w`` means
    ``t_v - t_u <= w``: ``f_i >= lo_i``, ``f_i >= f_j + w_ij + lo_i``, ``f_i <= deadline_i``,
    ``f_i <= end <= horizon``. Consistent iff there is no negative cycle.
    """
    count, n = deadline.shape
    lo = np.asarray(lo, dtype=np.float64)
    size = n + 2
    origin, end = 0, 1
    finish = 2 + np.arange(n)
    base = np.full((size, size), np.inf)
    np.fill_diagonal(base, 0.0)
    base[origin, end] = horizon
    base[end, finish] = 0.0
    base[finish, origin] = -lo
    dist = np.repeat(base[None], count, axis=0)
    dist[:, origin, finish] = deadline
    ff = (slice(None), finish[:, None], finish[None, :])
    dist[ff] = np.where(np.isnan(gap), np.inf, -(gap + lo[None, :, None]))
    for k in range(size):
        np.minimum(dist, dist[:, :, k : k + 1] + dist[:, k : k + 1, :], out=dist)
    return (np.diagonal(dist, axis1=1, axis2=2) >= 0).all(axis=1)


#: Named generator settings (all 2 robots + 2 humans, reference distributions).
PRESETS: dict[str, dict] = {
    "small": {"num_tasks": (9, 11)},
    "medium": {"num_tasks": (18, 22)},
    "large": {"num_tasks": (36, 44)},
}


def get_generator(name: str, **overrides) -> ProblemGenerator:
    """A :class:`ProblemGenerator` for preset ``name`` (keyword arguments override the preset)."""
    if name not in PRESETS:
        raise ValueError(f"unknown generator preset {name!r}; choose from {sorted(PRESETS)}")
    return ProblemGenerator(**{**PRESETS[name], **overrides})
