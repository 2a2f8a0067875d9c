"""``edf-reference``: the reference EDF dispatcher, reproduced (docs/reference-semantics.md §7.1).

An integer clock ``t = 0 .. int(horizon) - 1`` drives a list scheduler. At each ``t``, with an
empty exclusion set, it repeats:

1. take the available agent (``next_free <= t``, not excluded) with the smallest mean duration
   over the unscheduled tasks (ties: lowest id); none -> next ``t``;
2. the valid tasks are the unscheduled ones whose earliest start in the current STN
   (``halfDG``: partial schedule, file bounds, restrict-same-time) is ``<= t``; none -> next ``t``;
3. fix every valid task to the agent's duration in the static ``rSTN`` (initial STN, bounds from
   the executed matrix); if that is inconsistent, exclude the agent;
4. pick the valid task with the smallest earliest finish in ``rSTN``; if its ``rSTN`` earliest
   start is after ``t``, exclude the agent, otherwise step ``(task, agent)`` and set
   ``next_free = t + duration``.

It stops when a stepped prefix is inconsistent (infeasible), when every task is placed, or when
the clock runs out (a *stall*: the reference then records nothing for the problem). Despite the
name, deadlines act only through consistency. The clock jumps straight to the next time at which
an availability, a current earliest start or an excluding ``rSTN`` start is reached: nothing the
dispatcher looks at changes in between, so this equals ticking one unit at a time.

The emitted ``action`` is always a complete schedule: the stepped pairs (the failing one
included), then every task never stepped, in id order, on the agent with the largest total
duration over them (the reference GA's "worst agent" completion). The evaluator decides
feasibility; ``solver_status`` is ``STALLED`` for stalls and ``NONE`` otherwise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum

import numpy as np
import torch
from tensordict import TensorDict

from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.solvers._reference_stn import PartialSTN, StaticProblem, static_check
from hybridnet_rl.solvers.base import Solver, register_solver


class Outcome(Enum):
    """How the dispatcher stopped."""

    DONE = "done"  # every task stepped, every prefix consistent
    INFEASIBLE = "infeasible"  # a stepped prefix was inconsistent
    STALLED = "stalled"  # the clock ran out with tasks left


@dataclass
class Dispatch:
    """Result of one problem.

    Attributes:
        pairs: ``(task, agent)`` pairs as stepped (the failing one last when infeasible).
        outcome: how the dispatcher stopped.
        makespan: the dispatcher's own makespan of its consistent prefix.
        schedule: ``pairs`` completed with the never-stepped tasks on the worst agent.
    """

    pairs: list[tuple[int, int]]
    outcome: Outcome
    makespan: float
    schedule: list[tuple[int, int]]


def dispatch(problem: StaticProblem, skip_idle: bool = True) -> Dispatch:
    """Run the reference EDF dispatcher on one problem (see the module docstring).

    Args:
        problem: the problem.
        skip_idle: jump over ticks at which nothing can change; ``False`` ticks one unit at a
            time like the reference (same result, slower; kept to check the equivalence).
    """
    m = problem.num_agents
    dur = problem.durations
    stn = PartialSTN(problem)
    next_free = np.zeros(m)
    pairs: list[tuple[int, int]] = []
    outcome = Outcome.STALLED
    t, t_end = 0, int(problem.horizon)
    while t < t_end:
        excluded = np.zeros(m, dtype=bool)
        wake: list[float] = []  # rSTN starts that excluded an agent at this t
        placed_before = len(pairs)
        while True:
            free = ~excluded & (next_free <= t)
            if not free.any():
                break
            unscheduled = ~stn.scheduled
            # Sums rank like means (same count) without float ties breaking differently.
            load = np.where(free, dur[unscheduled].sum(axis=0), np.inf)
            agent = int(np.argmin(load))
            valid = unscheduled & (stn.start <= t)
            if not valid.any():
                break
            ok, r_start, r_finish = static_check(problem, valid, agent)
            if not ok:
                excluded[agent] = True
                continue
            task = int(np.argmin(np.where(valid, r_finish, np.inf)))
            if r_start[task] > t:
                excluded[agent] = True
                wake.append(r_start[task])
                continue
            pairs.append((task, agent))
            if not stn.step(task, agent):
                outcome = Outcome.INFEASIBLE
                break
            next_free[agent] = t + dur[task, agent]
            if stn.scheduled.all():
                outcome = Outcome.DONE
                break
        if outcome is not Outcome.STALLED:
            break
        # Exclusions reset every tick: an agent excluded before a later step at this t may pass
        # at t + 1 with the smaller valid set, so only a tick without steps may be skipped.
        stepped = len(pairs) > placed_before
        t = _next_time(t, next_free, stn, wake) if skip_idle and not stepped else t + 1
    return Dispatch(pairs, outcome, stn.makespan, _complete(pairs, dur))


def _next_time(t: int, next_free: np.ndarray, stn: PartialSTN, wake: list[float]) -> int:
    """Smallest integer clock value after ``t`` at which the dispatcher's inputs can change."""
    events = np.concatenate([next_free, stn.start[~stn.scheduled], np.asarray(wake)])
    later = events[events > t]
    return int(np.ceil(later.min())) if later.size else np.iinfo(np.int64).max


def _complete(pairs: list[tuple[int, int]], dur: np.ndarray) -> list[tuple[int, int]]:
    placed = {task for task, _ in pairs}
    rest = [i for i in range(dur.shape[0]) if i not in placed]
    if not rest:
        return list(pairs)
    worst = int(np.argmax(dur[rest].sum(axis=0)))
    return list(pairs) + [(i, worst) for i in rest]


def static_problems(td: TensorDict, duration_key: str) -> list[StaticProblem]:
    """Per-problem numpy views of a batch, padding removed."""
    needed = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")
    missing = [key for key in (*needed, "file_durations", duration_key) if key not in td.keys()]
    if td.batch_dims != 1 or missing:
        raise KeyError(
            f"expected a problem batch with batch_size [B] (problem.problem_batch); "
            f"got batch_size {list(td.batch_size)}, missing keys {missing}"
        )
    out = []
    for b in range(td.batch_size[0]):
        tasks = td["task_mask"][b].nonzero().squeeze(-1)
        agents = td["agent_mask"][b].nonzero().squeeze(-1)
        if not bool(td["task_mask"][b, : len(tasks)].all()) or not bool(
            td["agent_mask"][b, : len(agents)].all()
        ):
            raise ValueError(f"problem {b}: real tasks and agents must come before padding")
        n, m = len(tasks), len(agents)
        file_dur = td["file_durations"][b, :n, :m]
        wait = torch.where(td["wait_mask"][b, :n, :n], td["wait"][b, :n, :n], -float("inf"))
        out.append(
            StaticProblem(
                durations=td[duration_key][b, :n, :m].double().numpy(),
                file_lo=file_dur.amin(-1).double().numpy(),
                deadline=td["deadline"][b, :n].double().numpy(),
                wait=wait.double().numpy(),
                horizon=float(td["horizon"][b]),
            )
        )
    return out


@register_solver("edf-reference")
class EDFReferenceSolver(Solver):
    """The reference EDF dispatcher (docs/reference-semantics.md §7.1), for the published numbers.

    Its schedules are meant for ``semantics="reference"`` and the list-order start rule: its
    ``restrict_same_time`` is always on, so :func:`hybridnet_rl.evaluation.run_method` executes
    them under that rule. Stalled problems carry ``SolverStatus.STALLED`` so metrics can drop
    them as the reference does.

    Args:
        settings: the run's settings (the dispatcher is deterministic and scores nothing).
        duration_key: durations the dispatcher plans and steps with (the reference uses the
            executed matrix, equal to ``estimated_durations`` in deterministic problems).
    """

    def __init__(
        self, settings: RunSettings | None = None, duration_key: str = "estimated_durations"
    ) -> None:
        super().__init__(settings, duration_key=duration_key, restrict_same_time=True)

    def solve(self, td: TensorDict) -> TensorDict:
        b, n = td["task_mask"].shape
        action = torch.full((b, n, 2), -1, dtype=torch.int64)
        status = torch.full((b,), int(SolverStatus.NONE), dtype=torch.int64)
        seconds = torch.zeros(b)
        for idx, problem in enumerate(static_problems(td, self.duration_key)):
            tic = time.perf_counter()
            result = dispatch(problem)
            seconds[idx] = time.perf_counter() - tic
            action[idx, : problem.num_tasks] = torch.tensor(result.schedule, dtype=torch.int64)
            if result.outcome is Outcome.STALLED:
                status[idx] = int(SolverStatus.STALLED)
        return TensorDict(
            {"action": action, "solver_status": status, "solve_time": seconds}, batch_size=[b]
        )
