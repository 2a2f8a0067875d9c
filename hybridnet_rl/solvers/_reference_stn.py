"""The two simple temporal networks of the reference EDF (docs/reference-semantics.md §3, §7.1).

Both are solved in the closed form of docs/reference-semantics.md §3.4: earliest starts are longest
paths over "start >= start + gap" precedences, and the network is consistent iff those paths are
bounded (no positive cycle) and every task meets its deadline and the horizon. Upper bounds from
durations and waits never bind in the earliest-start solution, so this equals the reference's
Johnson negative-cycle test.

* :class:`PartialSTN` is the environment's STN with a partial schedule applied (``halfDG``):
  exact durations for scheduled tasks, the smallest *file* duration for the others, agent
  sequencing and the restrict-same-time rule.
* :func:`static_check` is the dispatcher's ``rSTN``: the initial STN, without any partial
  schedule, whose bounds come from the *executed* matrix, with some tasks' durations fixed.

Everything is per problem (numpy, ``N`` <= a few dozen): the dispatcher is sequential.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridnet_rl.problem.spec import DurationShape

NO_EDGE = -np.inf


@dataclass(frozen=True)
class StaticProblem(DurationShape):
    """One problem's data, padding removed.

    Attributes:
        durations: ``[N, M]`` executed durations (what the dispatcher plans and steps with).
        file_lo: ``[N]`` smallest file duration per task (bound of unscheduled tasks in ``halfDG``).
        deadline: ``[N]`` finish deadlines, ``inf`` where none.
        wait: ``[N, N]`` ``wait[i, j] = w`` means ``s_i >= f_j + w``; ``-inf`` where no wait.
        horizon: latest allowed finish (the reference ``max_deadline``).
    """

    durations: np.ndarray
    file_lo: np.ndarray
    deadline: np.ndarray
    wait: np.ndarray
    horizon: float


def longest_starts(gap: np.ndarray) -> np.ndarray | None:
    """Earliest starts ``s_i = max(0, max_j s_j + gap[i, j])``; ``None`` on a positive cycle.

    Jacobi relaxation: after ``k`` rounds every path of ``k`` edges is accounted for, so an
    acyclic graph on ``N`` tasks settles within ``N`` rounds and any later change is a cycle.
    """
    n = gap.shape[0]
    start = np.zeros(n)
    for _ in range(n + 1):
        new = np.maximum(start, (start[None, :] + gap).max(axis=1))
        if np.array_equal(new, start):
            return start
        start = new
    return None


def _consistent(problem: StaticProblem, finish: np.ndarray) -> bool:
    return bool((finish <= problem.deadline).all() and finish.max() <= problem.horizon)


def static_check(problem: StaticProblem, fixed: np.ndarray, agent: int):
    """Solve the ``rSTN`` with the tasks in ``fixed`` (bool ``[N]``) taking ``agent``'s duration.

    Returns:
        ``(consistent, start, finish)``: earliest times, or ``(False, None, None)`` on a cycle.
    """
    dur = np.where(fixed, problem.durations[:, agent], problem.durations.min(axis=1))
    start = longest_starts(problem.wait + dur[None, :])
    if start is None:
        return False, None, None
    finish = start + dur
    return _consistent(problem, finish), start, finish


class PartialSTN:
    """The environment STN as pairs are stepped in (docs/reference-semantics.md §3.3).

    Restrict-same-time applies, as in the reference EDF.

    Args:
        problem: the problem.
    """

    def __init__(self, problem: StaticProblem) -> None:
        n = problem.num_tasks
        self.problem = problem
        self.dur = problem.file_lo.astype(np.float64).copy()
        self.scheduled = np.zeros(n, dtype=bool)
        self.sequence = np.zeros((n, n), dtype=bool)  # [i, j]: i follows j on the same agent
        self.start_gap = np.full((n, n), NO_EDGE)  # [k, p]: s_k >= s_p (restrict-same-time)
        self.last_on_agent = np.full(problem.num_agents, -1)
        start, finish = self._solve()
        # A problem can be inconsistent before any step (e.g. a deadline below the file minimum):
        # the dispatcher still runs on its earliest times and the first step reports it.
        self.cyclic = start is None
        self.start = np.zeros(n) if start is None else start
        self.finish = self.start + self.dur if finish is None else finish

    def _solve(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        gap = np.maximum(self.problem.wait + self.dur[None, :], self.start_gap)
        gap = np.where(self.sequence, np.maximum(gap, self.dur[None, :]), gap)
        start = longest_starts(gap)
        return start, None if start is None else start + self.dur

    def step(self, task: int, agent: int) -> bool:
        """Append ``(task, agent)``; returns whether the new prefix is consistent.

        On an inconsistent prefix the previous earliest times are kept (the reference stops).
        """
        if self.scheduled[task]:
            raise ValueError(f"task {task} is already scheduled")
        prev = self.last_on_agent[agent]
        if prev >= 0:
            self.sequence[task, prev] = True
        self.last_on_agent[agent] = task
        self.dur[task] = self.problem.durations[task, agent]
        self.scheduled[task] = True
        # Later-stepped tasks must not start before this one.
        self.start_gap[~self.scheduled, task] = 0.0
        start, finish = self._solve()
        if start is None or not _consistent(self.problem, finish):
            return False
        self.start, self.finish = start, finish
        return True

    @property
    def makespan(self) -> float:
        """Largest earliest finish among scheduled tasks (0 when none)."""
        return float(self.finish[self.scheduled].max()) if self.scheduled.any() else 0.0
