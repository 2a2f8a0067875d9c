"""Earliest-deadline-first list scheduling, batched over problems."""

from __future__ import annotations

import time

import torch
from tensordict import TensorDict

from hybridnet_rl.problem.partial import PartialSchedule
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver

INF = float("inf")


def effective_deadline(
    dur: torch.Tensor,
    deadline: torch.Tensor,
    wait: torch.Tensor,
    wait_mask: torch.Tensor,
    agent_mask: torch.Tensor,
) -> torch.Tensor:
    """Latest finish of each task implied by its own deadline and its wait successors' deadlines.

    ``lf_j = min(d_j, min over i waiting on j of lf_i - min_a dur[i, a] - w_ij)``: if ``j``
    finishes later, successor ``i`` cannot meet ``lf_i`` even on its fastest agent. The
    recursion is relaxed ``N`` times (Bellman-Ford), which reaches the fixed point on acyclic
    waits; on cyclic waits (infeasible anyway) it stops after ``N`` rounds.

    Returns:
        ``[B, N]`` float, ``inf`` for tasks with no deadline downstream.
    """
    fastest = dur.masked_fill(~agent_mask[:, None, :], INF).amin(-1)
    lf = deadline.clone()
    for _ in range(deadline.shape[1]):
        # cand[b, i, j]: finish bound that successor i puts on predecessor j
        cand = (lf - fastest)[:, :, None] - wait
        new = torch.minimum(deadline, cand.masked_fill(~wait_mask, INF).amin(1))
        if torch.equal(new, lf):
            break
        lf = new
    return lf


def edf_schedule(td: TensorDict, dur: torch.Tensor) -> dict[str, torch.Tensor]:
    """Build one EDF schedule per problem with planning durations ``dur`` ``[B, N, M]``.

    Tasks are dispatched one at a time (a loop over list positions, vectorised over the batch):

    1. **Ready tasks** are the unplaced tasks whose wait predecessors are all placed. If none is
       ready while tasks remain (only possible with cyclic waits), every unplaced task counts as
       ready, so the dispatcher never stalls.
    2. **Task choice**: the ready task with the smallest :func:`effective_deadline` (its own
       deadline, tightened by the latest finish its wait successors' deadlines allow). Tasks with
       no deadline downstream come last; ties go to the lower task id.
    3. **Agent choice**: the real agent on which the task finishes earliest, starting when the
       agent is free and every placed wait predecessor ``j`` has finished plus ``w_ij``; ties go
       to the lower agent id.

    The task is appended to the list and to its agent's sequence. Every problem gets a complete
    schedule, feasible or not; the planned times equal the evaluator's ``exact`` earliest-start
    times under ``dur`` because each agent runs its tasks in list order.

    Returns:
        ``action`` ``[B, N, 2]`` and the planned ``start_time`` / ``finish_time`` ``[B, N]``
        (``nan`` for padding tasks).
    """
    task_mask, agent_mask = td["task_mask"], td["agent_mask"]
    state = PartialSchedule(task_mask, agent_mask, td["wait"], td["wait_mask"], dur)
    n = dur.shape[1]
    lf = effective_deadline(dur, td["deadline"], td["wait"], state.wait_mask, agent_mask)
    # rank by (lf, task id); padding tasks rank last and are never ready
    rank = torch.argsort(torch.argsort(lf.masked_fill(~task_mask, INF), dim=1, stable=True), dim=1)
    for _ in range(n):
        task = rank.masked_fill(~state.ready(), n + 1).argmin(1)
        agent = state.earliest_finish(task).argmin(1)
        state.place(task, agent, state.active)
    return {"action": state.action, "start_time": state.start, "finish_time": state.finish}


@register_solver("edf")
class EDFSolver(Solver):
    """Earliest-deadline-first list scheduler (see :func:`edf_schedule` for the rules).

    Deterministic and never stalls: every problem gets a complete schedule, whose feasibility is
    left to the evaluator (``solver_status`` ``NONE``).
    """

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        tic = time.perf_counter()
        action = edf_schedule(td, dur)["action"]
        elapsed = (time.perf_counter() - tic) / td.batch_size[0]
        return TensorDict(
            {"action": action, "solve_time": torch.full(td.batch_size, elapsed)},
            batch_size=td.batch_size,
        )
