"""Earliest-deadline-first list scheduling, batched over problems."""

from __future__ import annotations

import time

import torch
from tensordict import TensorDict

from hybridnet_rl.solvers._common import compact_action, planning_inputs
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
    wait, wait_mask = td["wait"], td["wait_mask"] & task_mask[:, None, :] & task_mask[:, :, None]
    b, n, m = dur.shape
    lf = effective_deadline(dur, td["deadline"], wait, wait_mask, agent_mask)
    # rank by (lf, task id); padding tasks rank last and are never ready
    rank = torch.argsort(torch.argsort(lf.masked_fill(~task_mask, INF), dim=1, stable=True), dim=1)
    rows = torch.arange(b)
    placed = ~task_mask
    start = torch.full((b, n), float("nan"))
    finish = torch.full((b, n), float("nan"))
    agent_of = torch.zeros(b, n, dtype=torch.long)
    agent_free = torch.zeros(b, m)
    order = torch.zeros(b, n, dtype=torch.long)
    for pos in range(n):
        unplaced = ~placed
        blocked = (wait_mask & unplaced[:, None, :]).any(-1)
        ready = unplaced & ~blocked
        ready = torch.where(ready.any(1, keepdim=True), ready, unplaced)
        active = ready.any(1)
        task = rank.masked_fill(~ready, n + 1).argmin(1)
        # earliest start from placed wait predecessors (unplaced ones only in the cyclic fallback)
        pred = wait_mask[rows, task] & placed & task_mask
        release = (finish + wait[rows, task]).masked_fill(~pred, 0.0).amax(1).clamp(min=0.0)
        cand_start = torch.maximum(agent_free, release[:, None])
        cand_finish = (cand_start + dur[rows, task]).masked_fill(~agent_mask, INF)
        agent = cand_finish.argmin(1)
        a_start, a_finish = cand_start[rows, agent], cand_finish[rows, agent]
        order[:, pos] = torch.where(active, task, order[:, pos])
        upd = active.nonzero().squeeze(1)
        t, a = task[upd], agent[upd]
        start[upd, t], finish[upd, t] = a_start[upd], a_finish[upd]
        agent_of[upd, t] = a
        agent_free[upd, a] = a_finish[upd]
        placed[upd, t] = True
    real = torch.arange(n) < task_mask.sum(1, keepdim=True)
    return {
        "action": compact_action(order, agent_of, real),
        "start_time": start,
        "finish_time": finish,
    }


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
