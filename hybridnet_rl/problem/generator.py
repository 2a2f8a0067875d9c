"""Random problem instances with the reference distributions (docs/reference-semantics.md §2.1).

:class:`ProblemGenerator` draws problems (vectorized, in chunks) with a seeded ``numpy`` generator
and returns either :class:`~hybridnet_rl.problem.spec.ProblemSpec` lists or a padded problem batch
TensorDict (always padded to the largest task count the generator can draw, so environments built
on it have fixed shapes). Presets ``small`` / ``medium`` / ``large`` (2 robots + 2 humans, the
paper's scales), ``xl`` (90-110 tasks, 4 + 4) and ``xxl`` (180-220 tasks, 8 + 8) are in
:data:`~hybridnet_rl.names.PRESETS`; any team size and task range can be given instead
(:func:`get_generator`). This module also holds the one registry of named generators
(:data:`GENERATORS`, :func:`register_generator`, :func:`get_generator`): the presets, the
mixtures of :mod:`~hybridnet_rl.problem.mixture`, and those other modules register.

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
   human parameters are kept), as the reference does (``rejection="problem"``). Locations are
   not drawn (unused).

   That rule accepts fewer draws the more tasks have deadlines: about 2 % at XL and almost none
   at XXL (50 deadlines per problem). ``rejection="task"`` (the ``xxl`` preset) redraws the waits
   until they alone are consistent (no cycle, within the horizon), then only the deadlines that
   fall before their task's earliest finish. Given the waits, the deadlines follow exactly the
   reference rule's conditional distribution (the relaxed STN only bounds finishes from above,
   so each deadline is accepted or not on its own); only the waits are not tilted toward the
   ones that leave deadlines more room.

``learning="gradual"`` (not in the reference) makes humans improve over several rounds: ``mean``,
``c_std``, ``k_std`` as above, but ``k = round(s·mean)`` with share ``s ~ U[0.3, 0.6]`` (clamped
so that ``c >= lo``), ``beta ~ U[0.2, 0.8]`` and ``beta_std ~ U[0, beta/3)``. After ``n``
repetitions a human keeps ``exp(-beta·n)`` of the learnable part ``k``: 55–82 % after one round,
9–55 % after three.

RNG-exact reproduction of the reference files is not a goal; the distributions are.
"""

from __future__ import annotations

from collections.abc import Callable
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
from hybridnet_rl.names import LEARNING_SETTINGS, PRESETS
from hybridnet_rl.problem.base import Generator
from hybridnet_rl.problem.consistency import consistent, earliest_finish
from hybridnet_rl.problem.humans import learning_curve
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch

#: ``problem``: redraw all deadlines and waits of an inconsistent problem (reference);
#: ``task``: redraw waits until consistent, then each deadline before its task's earliest finish.
REJECTION_RULES: tuple[str, ...] = ("problem", "task")
#: ``learning="gradual"``: learning rate range and learnable share ``k / (c + k)``.
GRADUAL_BETA_RANGE: tuple[float, float] = (0.2, 0.8)
GRADUAL_K_SHARE: tuple[float, float] = (0.3, 0.6)
#: Problems drawn together (vectorized) at most.
CHUNK: int = 512
#: ``[chunk, N, N]`` entries of the consistency check's arrays at most (512 problems of 44 tasks):
#: larger problems are drawn in smaller chunks, so XXL does not need gigabytes.
CHUNK_ENTRIES: int = 512 * 44 * 44


def team_errors(
    num_tasks: tuple[int, int] | int, num_robots: int, num_humans: int
) -> dict[str, str]:
    """Why a task range and team cannot be generated, keyed by argument (empty: they can).

    The one place of these rules: :class:`ProblemGenerator` raises on the first, the command
    line names its own flag for each key.
    """
    errors: dict[str, str] = {}
    lo, hi = (num_tasks, num_tasks) if isinstance(num_tasks, int) else tuple(num_tasks)
    if lo < 1:
        errors["num_tasks"] = f"the smallest task count must be at least 1, got {lo}"
    elif lo > hi:
        errors["num_tasks"] = f"the low end {lo} is above the high end {hi}"
    for key, count in (("num_robots", num_robots), ("num_humans", num_humans)):
        if count < 0:
            errors[key] = f"must be 0 or more, got {count}"
    if "num_robots" not in errors and "num_humans" not in errors and num_robots + num_humans < 1:
        errors["team"] = "a team needs at least one agent (robot or human), got none"
    return errors


def counted(count: int | str, noun: str) -> str:
    """``1 human``, ``2 humans``, ``0-8 humans``: ``count`` and ``noun`` in number."""
    return f"{count} {noun}" + ("" if str(count) == "1" else "s")


def team_label(num_tasks: tuple[int, int], num_robots: int, num_humans: int) -> str:
    """The preset's name when the team and task range are a preset's, else ``n90-110-r4-h4``."""
    for name, preset in PRESETS.items():
        if (tuple(preset["num_tasks"]), preset["num_robots"], preset["num_humans"]) == (
            tuple(num_tasks),
            num_robots,
            num_humans,
        ):
            return name
    lo, hi = num_tasks
    tasks = f"{lo}" if lo == hi else f"{lo}-{hi}"
    return f"n{tasks}-r{num_robots}-h{num_humans}"


@dataclass(frozen=True)
class _HumanParams:
    c: np.ndarray
    c_std: np.ndarray
    k: np.ndarray
    k_std: np.ndarray
    beta: np.ndarray
    beta_std: np.ndarray


class GenerationError(RuntimeError):
    """No consistent deadlines and waits were found within ``max_tries`` draws."""


class ProblemGenerator(Generator):
    """Seeded generator of random problems (docs/reference-semantics.md §2.1 distributions).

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
        rejection: ``"problem"`` (reference) or ``"task"`` (see the module docstring, step 5).
        max_tries: draws of deadlines/waits per problem before giving up.
        seed: seed of the generator; the same seed gives the same sequence of problems.
    """

    team_errors = staticmethod(team_errors)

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
        rejection: str = "problem",
        max_tries: int = 10_000,
        seed: int | None = None,
    ) -> None:
        lo_n, hi_n = (num_tasks, num_tasks) if isinstance(num_tasks, int) else tuple(num_tasks)
        errors = team_errors((lo_n, hi_n), num_robots, num_humans)
        if errors:
            key, reason = next(iter(errors.items()))
            raise ValueError(f"{key}: {reason}")
        if learning not in LEARNING_SETTINGS:
            raise ValueError(f"learning must be one of {LEARNING_SETTINGS}, got {learning!r}")
        if rejection not in REJECTION_RULES:
            raise ValueError(f"rejection must be one of {REJECTION_RULES}, got {rejection!r}")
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
        self.rejection = rejection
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

    @property
    def label(self) -> str:
        """What this generator draws, for run and problem names (see :func:`team_label`)."""
        return team_label(self.num_tasks, self.num_robots, self.num_humans)

    def describe(self) -> str:
        """``90-110 tasks, 4 robots + 4 humans`` (``2 robots + 1 human``)."""
        lo, hi = self.num_tasks
        tasks = f"{lo}" if lo == hi else f"{lo}-{hi}"
        team = f"{counted(self.num_robots, 'robot')} + {counted(self.num_humans, 'human')}"
        return f"{counted(tasks, 'task')}, {team}"

    @property
    def chunk(self) -> int:
        """Problems drawn together: :data:`CHUNK`, fewer for large task counts."""
        return max(1, min(CHUNK, CHUNK_ENTRIES // self.max_tasks**2))

    def reseed(self, seed: int | None) -> None:
        """Restart the random sequence from ``seed``."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_tasks={self.num_tasks}, num_robots={self.num_robots}, "
            f"num_humans={self.num_humans}, learning={self.learning!r}, seed={self.seed})"
        )

    def batch(self, specs: list[ProblemSpec], device: torch.device | str = "cpu") -> TensorDict:
        """Pad ``specs`` to ``max_tasks`` tasks into one batch TensorDict."""
        # problem_batch pads to the largest problem, so a throw-away full-size problem fixes N
        # without a second padding implementation.
        filler = ProblemSpec(
            durations=np.ones((self.max_tasks, self.num_agents)),
            is_human=self._is_human(),
        )
        return problem_batch([*specs, filler])[: len(specs)].clone().to(device)

    def sample(
        self, count: int, on_drawn: Callable[[int], object] | None = None
    ) -> list[ProblemSpec]:
        """Draw ``count`` problems (advances the generator; ``on_drawn``: told each chunk's
        count).

        Problems are drawn together, vectorized, in chunks of :attr:`chunk`: the same seed and
        the same sequence of ``count`` values give the same problems.
        """
        if count < 1:
            raise ValueError(f"count must be positive, got {count}")
        specs: list[ProblemSpec] = []
        while len(specs) < count:
            size = min(self.chunk, count - len(specs))
            specs += self._draw(size, first=len(specs) + 1)
            if on_drawn is not None:
                on_drawn(size)
        return specs

    def _is_human(self) -> np.ndarray:
        return np.array([False] * self.num_robots + [True] * self.num_humans)

    def _draw(self, b: int, first: int) -> list[ProblemSpec]:
        """``b`` problems, drawn as ``[b, N_max, ...]`` arrays (padding tasks are ignored)."""
        r, h = self.num_robots, self.num_humans
        n = self.rng.integers(self.num_tasks[0], self.num_tasks[1] + 1, size=b)
        real = np.arange(n.max()) < n[:, None]  # [b, N_max]
        params = self._human_params(n, h)
        file_dur = self._file_durations(real, params if h else self._human_params(n, 1))
        human_dur = learning_curve(
            torch.from_numpy(params.c),
            torch.from_numpy(params.k),
            torch.from_numpy(params.beta),
            torch.zeros(params.c.shape, dtype=torch.int64),
        ).numpy()
        lo = np.where(real, file_dur.min(-1), 0.0)
        horizon = self.consistency_coef * (file_dur * real[..., None]).sum(1).max(-1)
        deadline, gap = self._consistent_constraints(n, real, lo, horizon, first)
        specs = []
        for idx in range(b):
            nt = int(n[idx])
            durations = file_dur[idx, :nt].copy()
            durations[:, r:] = human_dur[idx, :nt]
            lc = {}
            for key in ("c", "c_std", "k", "k_std", "beta", "beta_std"):
                lc[f"lc_{key}"] = np.zeros((nt, r + h))
                lc[f"lc_{key}"][:, r:] = getattr(params, key)[idx, :nt]
            i, j = np.nonzero(np.isfinite(gap[idx]))
            specs.append(
                ProblemSpec(
                    durations=durations,
                    deadline=deadline[idx, :nt],
                    waits=np.stack([i, j, gap[idx, i, j]], axis=1),
                    is_human=self._is_human(),
                    file_durations=file_dur[idx, :nt],
                    lc=lc,
                    name=f"generated_{first + idx:04d}",
                )
            )
        return specs

    def _human_params(self, n: np.ndarray, h: int) -> _HumanParams:
        rng, (lo, hi) = self.rng, self.duration_range
        size = (len(n), int(n.max()), h)
        mean = rng.integers(2 * lo, hi, size=size)
        stdev = rng.integers(1, max(2, (hi - lo) // 3), size=size)
        c_std = rng.integers(1, np.maximum(2, stdev))
        k_std = np.floor(np.sqrt(np.maximum(stdev**2 - c_std**2, 0)))
        if self.learning == "reference":
            c = rng.integers(lo, mean - 1)
            beta_high = np.maximum(10 * n, 11)[:, None, None]
            beta = rng.integers(10, beta_high, size=size).astype(np.float64)
            beta_std = rng.integers(1, np.maximum(beta // 3, 2)).astype(np.float64)
        else:
            share = rng.uniform(*GRADUAL_K_SHARE, size=size)
            c = np.maximum(lo, mean - np.round(share * mean))
            beta = rng.uniform(*GRADUAL_BETA_RANGE, size=size)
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

    def _file_durations(self, real: np.ndarray, p: _HumanParams) -> np.ndarray:
        lo, hi = self.duration_range
        centre = np.floor((p.c + p.k).mean(axis=-1))
        spread = np.floor(np.floor(np.sqrt(p.c_std**2 + p.k_std**2)).mean(axis=-1))
        lower = np.maximum(lo, centre - 3 * spread)[..., None]
        upper = np.minimum(centre + 3 * spread, hi)[..., None]
        size = (*real.shape, self.num_agents)
        return self.rng.integers(lower, upper + 1, size=size).astype(np.float64)

    def _consistent_constraints(
        self, n: np.ndarray, real: np.ndarray, lo: np.ndarray, horizon: np.ndarray, first: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Redraw deadlines and waits of the inconsistent problems until all are consistent."""
        if self.rejection == "task":
            return self._per_task_constraints(n, real, lo, horizon, first)
        deadline = np.full(real.shape, np.inf)
        gap = np.full((*real.shape, real.shape[1]), np.nan)
        pending = np.arange(len(n))
        for _ in range(self.max_tries):
            cand_deadline, cand_gap = self._constraints(n[pending], real[pending])
            ok = consistent(lo[pending], cand_deadline, cand_gap, horizon[pending])
            deadline[pending[ok]], gap[pending[ok]] = cand_deadline[ok], cand_gap[ok]
            pending = pending[~ok]
            if not len(pending):
                return deadline, gap
        raise GenerationError(
            f"generated_{first + int(pending[0]):04d}: no consistent deadlines/waits after "
            f"{self.max_tries} draws; lower deadline_prob or wait_prob, or use rejection='task' "
            "(as the xxl preset does)"
        )

    def _per_task_constraints(
        self, n: np.ndarray, real: np.ndarray, lo: np.ndarray, horizon: np.ndarray, first: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``rejection="task"``: consistent waits per problem, then each late deadline alone."""
        gap = np.full((*real.shape, real.shape[1]), np.nan)
        finish = np.zeros(real.shape)
        pending = np.arange(len(n))
        for _ in range(self.max_tries):
            cand = self._waits(n[pending], real[pending])
            cand_finish, cyclic = earliest_finish(lo[pending], cand)
            ok = ~cyclic & (cand_finish <= horizon[pending, None]).all(-1)
            gap[pending[ok]], finish[pending[ok]] = cand[ok], cand_finish[ok]
            pending = pending[~ok]
            if not len(pending):
                break
        deadline = np.full(real.shape, np.inf)
        late = real.copy()
        for _ in range(self.max_tries if not len(pending) else 0):
            deadline = np.where(late, self._deadlines(n, real), deadline)
            late = deadline < finish
            if not late.any():
                return deadline, gap
        bad = int(pending[0]) if len(pending) else int(np.nonzero(late.any(-1))[0][0])
        raise GenerationError(
            f"generated_{first + bad:04d}: no consistent waits or deadlines after "
            f"{self.max_tries} draws; lower deadline_prob or wait_prob"
        )

    def _constraints(self, n: np.ndarray, real: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate deadlines ``[P, N]`` and wait gaps ``[P, N, N]`` for ``P`` problems.

        ``gap[p, i, j] = w`` means ``s_i >= f_j + w``; ``nan`` marks no wait.
        """
        return self._deadlines(n, real), self._waits(n, real)

    def _deadlines(self, n: np.ndarray, real: np.ndarray) -> np.ndarray:
        """Candidate absolute deadlines ``[P, N]`` (``inf``: none)."""
        rng = self.rng
        has = (rng.random(real.shape) <= self.deadline_prob) & real
        # at least 1: a team of many robots per task would round the deadline window to 0
        last = np.maximum(np.round(10 * n / max(self.num_robots, 1)), 1).astype(np.int64)
        drawn = rng.integers(1, last[:, None] + 1, size=real.shape)
        return np.where(has, drawn, np.inf)

    def _waits(self, n: np.ndarray, real: np.ndarray) -> np.ndarray:
        """Candidate wait gaps ``[P, N, N]`` (``nan``: no wait)."""
        rng = self.rng
        count, width = real.shape
        prob = self.wait_prob / np.maximum(n - 1, 1)
        pick = rng.random((count, width, width)) < prob[:, None, None]
        pick &= real[:, :, None] & real[:, None, :] & ~np.eye(width, dtype=bool)
        gap = np.full(pick.shape, np.nan)
        gap[pick] = rng.integers(1, self.max_wait + 1, size=int(pick.sum()))
        return gap


#: Every named generator: name -> (class, its keyword arguments). Presets register here
#: (:data:`PRESETS`), mixtures in :mod:`~hybridnet_rl.problem.mixture`; the one registry that
#: :func:`get_generator` and the command line read.
GENERATORS: dict[str, tuple[type[Generator], dict]] = {}


def register_generator(name: str, cls: type[Generator], options: dict) -> None:
    """Make ``cls(**options)`` available to :func:`get_generator` as ``name``."""
    if name in GENERATORS:
        raise ValueError(f"generator {name!r} is registered twice")
    GENERATORS[name] = (cls, options)


def generator_entry(name: str) -> tuple[type[Generator], dict]:
    """The class and keyword arguments of generator ``name`` (``ValueError``: unknown)."""
    if name not in GENERATORS:
        raise ValueError(f"unknown generator preset {name!r}; choose from {list(GENERATORS)}")
    return GENERATORS[name]


for _name, _preset in PRESETS.items():
    register_generator(_name, ProblemGenerator, _preset)


def get_generator(name: str, **overrides) -> Generator:
    """The generator registered as ``name`` (:data:`GENERATORS`: a preset, or a mixture such as
    ``mix``, the size and team curriculum); keyword arguments override its options.

    An override of ``None`` keeps the registered value, so configs can list every key
    (``num_tasks: null``) and set only some.
    """
    cls, options = generator_entry(name)
    return cls.from_options(options, {k: v for k, v in overrides.items() if v is not None})
