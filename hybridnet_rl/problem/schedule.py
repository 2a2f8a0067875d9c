"""Batched schedule evaluation: start/finish times, feasibility, makespan, first failure.

A schedule is ``action[b] = [(task, agent), ...]`` (0-based) in list order; padding rows are
``-1``. Each agent runs its tasks in list order, agents in parallel; waits say
``s_i >= f_j + w_ij``. Earliest start times follow from the longest path over these precedences,
computed level by level (Kahn's algorithm, vectorized over the whole batch): a task gets its time
once all of its predecessors have theirs, and tasks that never do are on, or behind, a cycle.

Two semantics:

* ``exact``: the complete schedule is checked. It is feasible iff the precedence graph is acyclic,
  every task finishes by its deadline and every finish is within the horizon. On failure,
  ``num_executed`` is the number of list rows before the first row whose task violates a
  constraint (is on or behind a cycle, late, or past the horizon) and ``makespan`` the largest
  finish among those rows. Times are reported for every task not on or behind a cycle.
* ``reference``: the reference code's rule (docs/reference-semantics.md §3.4). Every prefix is
  checked with unscheduled tasks taking their smallest file duration; all deadlines and the
  horizon apply to every task, scheduled or not. The first inconsistent prefix stops execution:
  ``num_executed`` pairs ran, ``makespan`` is that feasible prefix's makespan and times are
  reported for its tasks only.

``restrict_same_time`` adds the reference EDF/GA rule that a later-listed (or unscheduled) task
never starts before an earlier-listed one.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from hybridnet_rl.constants import SEMANTICS

FAILURES: tuple[str, ...] = ("none", "cycle", "deadline", "horizon")
#: Upper bound on elements of one internal [rows, N] block in reference mode; bounds memory.
_BLOCK_ELEMENTS = 2**22


class ScheduleError(ValueError):
    """A schedule is malformed (repeated or missing task, agent out of range, bad shape)."""


def validate_action(td: TensorDict, action: torch.Tensor) -> None:
    """Raise :class:`ScheduleError` naming the first problem whose schedule is malformed."""
    b, n = td["task_mask"].shape
    m = td["agent_mask"].shape[-1]
    if action.shape != (b, n, 2):
        raise ScheduleError(f"action must have shape {(b, n, 2)}, got {tuple(action.shape)}")
    if action.dtype not in (torch.int64, torch.int32):
        raise ScheduleError(f"action must be an integer tensor, got {action.dtype}")
    task, agent = action[..., 0].long(), action[..., 1].long()
    n_real = td["task_mask"].sum(-1, keepdim=True)
    used = torch.arange(n, device=action.device) < n_real

    def fail(bad: torch.Tensor, what: str) -> None:
        if bad.any():
            idx = int(torch.nonzero(bad)[0, 0])
            raise ScheduleError(f"problem {idx}: {what} (schedule {action[idx].tolist()})")

    fail(((task < 0) | (agent < 0)) & used, "a schedule row is missing (fewer pairs than tasks)")
    fail(((task != -1) | (agent != -1)) & ~used, "padding rows after the last task must be -1")
    fail(((task >= n) | (agent >= m)) & used, "task or agent id out of range")
    safe_task, safe_agent = task.clamp(0, n - 1), agent.clamp(0, m - 1)
    fail(used & ~td["task_mask"].gather(1, safe_task), "a pair names a padding (missing) task")
    fail(used & ~td["agent_mask"].gather(1, safe_agent), "a pair names a missing agent")
    ordered = torch.where(used, task, -1 - torch.arange(n, device=action.device)).sort(-1).values
    repeated = (ordered[:, 1:] == ordered[:, :-1]).any(-1, keepdim=True)
    fail(repeated.expand(b, n), "a task is scheduled more than once")


def _structure(action: torch.Tensor, m: int) -> dict[str, torch.Tensor]:
    """Per-task position, agent and agent predecessor of a (validated) schedule, all ``[B, N]``."""
    b, n, _ = action.shape
    task, agent = action[..., 0], action[..., 1]
    used = task >= 0
    rows = torch.arange(n, device=action.device).expand(b, n)
    onehot = (agent.unsqueeze(-1) == torch.arange(m, device=action.device)) & used.unsqueeze(-1)
    last_row = torch.where(onehot, rows.unsqueeze(-1), -1).cummax(dim=1).values  # [B, N, M]
    prev_row = torch.full((b, n), -1, dtype=torch.int64, device=action.device)
    prev_row[:, 1:] = last_row[:, :-1].gather(2, agent[:, 1:].clamp(0).unsqueeze(-1)).squeeze(-1)
    prev_task = torch.where(prev_row >= 0, task.gather(1, prev_row.clamp(0)), -1)
    pos = per_task(task, rows, n)
    agent_of = per_task(task, agent.clamp(0), 0)
    pred = per_task(task, prev_task, -1)
    return {"pos": pos, "agent": agent_of, "pred": pred, "task": task}


def per_task(task: torch.Tensor, values: torch.Tensor, fill: int) -> torch.Tensor:
    """Scatter per-row ``values`` ``[B, N]`` to per-task slots; tasks not listed get ``fill``."""
    b, n = task.shape
    safe_task = torch.where(task >= 0, task, n)  # padding rows land in a dropped column
    out = torch.full((b, n + 1), fill, dtype=values.dtype, device=values.device)
    return out.scatter_(1, safe_task, values)[:, :n]


def _previous_listed(task: torch.Tensor) -> torch.Tensor:
    """Per task, the task listed just before it (``-1`` for the first and unlisted tasks)."""
    prev_in_list = torch.full_like(task, -1)
    prev_in_list[:, 1:] = task[:, :-1]
    return per_task(task, prev_in_list, -1)


def _earliest_times(
    dur: torch.Tensor,
    pred: torch.Tensor,
    start_pred: torch.Tensor | None,
    real: torch.Tensor,
    wait_edges: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Earliest start/finish by longest path, level by level; returns ``(start, finish, resolved)``.

    All inputs are flattened over ``rows * N``. ``pred`` (finish -> start, gap 0) and
    ``start_pred`` (start -> start, gap 0; ``None`` for none) hold flat indices or ``-1``;
    ``wait_edges`` are flat ``(dst, src, gap)`` meaning ``s[dst] >= f[src] + gap``.
    """
    dst, src, gap = wait_edges
    size = dur.numel()
    # A resolved sentinel at index ``size`` (time 0) stands in for "no predecessor", so the loop
    # needs no masking; index_select is used throughout as it is far faster than x[idx] on CPU.
    sentinel = pred.new_full((1,), size)
    pred = torch.cat([torch.where(pred >= 0, pred, size), sentinel])
    dur = torch.cat([dur, dur.new_zeros(1)])
    pred_dur = dur.index_select(0, pred)
    wait_lag = dur.index_select(0, src) + gap  # s[dst] >= s[src] + d[src] + gap
    if start_pred is not None:
        start_pred = torch.cat([torch.where(start_pred >= 0, start_pred, size), sentinel])
    start = dur.new_zeros(size + 1)
    resolved = torch.cat([~real, torch.ones(1, dtype=torch.bool, device=dur.device)])
    # Unresolved wait sources per task (wait edges join real tasks only, all unresolved at first).
    blocked = torch.zeros(size + 1, dtype=torch.int64, device=dur.device)
    blocked.index_add_(0, dst, torch.ones_like(dst))
    newly = None
    # Each iteration resolves one more level of the precedence DAG; at most N levels.
    for _ in range(size + 1):
        if newly is not None and len(dst):
            blocked.index_add_(0, dst, -newly.index_select(0, src).long())
        ready = (blocked == 0) & ~resolved & resolved.index_select(0, pred)
        if start_pred is not None:
            ready &= resolved.index_select(0, start_pred)
        if not ready.any():
            break
        cand = start.index_select(0, pred) + pred_dur
        if start_pred is not None:
            cand = torch.maximum(cand, start.index_select(0, start_pred))
        if len(dst):
            arrive = start.index_select(0, src) + wait_lag
            cand = cand.scatter_reduce(0, dst, arrive, reduce="amax", include_self=True)
        start = torch.where(ready, cand, start)
        resolved = resolved | ready
        newly = ready
    return start[:size], (start + dur)[:size], resolved[:size]


def _check(
    finish: torch.Tensor,
    resolved: torch.Tensor,
    real: torch.Tensor,
    deadline: torch.Tensor,
    horizon: torch.Tensor,
) -> torch.Tensor:
    """Per-task failure code (index into FAILURES) for ``[rows, N]`` times."""
    code = torch.zeros_like(finish, dtype=torch.int64)
    code = torch.where(real & (finish > horizon.unsqueeze(-1)), 3, code)
    code = torch.where(real & (finish > deadline), 2, code)
    return torch.where(real & ~resolved, 1, code)


def _wait_edges(
    wait_mask: torch.Tensor, wait: torch.Tensor, rows_per_problem: int, n: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Flat wait edges over ``B * rows_per_problem`` rows of ``N`` tasks each."""
    b_idx, i_idx, j_idx = torch.nonzero(wait_mask, as_tuple=True)
    gap = wait[b_idx, i_idx, j_idx]
    rep = torch.arange(rows_per_problem, device=wait.device)
    row = (b_idx.unsqueeze(-1) * rows_per_problem + rep).reshape(-1)
    dst = row * n + i_idx.repeat_interleave(rows_per_problem)
    src = row * n + j_idx.repeat_interleave(rows_per_problem)
    return dst, src, gap.repeat_interleave(rows_per_problem)


def _to_flat(index: torch.Tensor, n: int) -> torch.Tensor:
    rows = torch.arange(index.shape[0], device=index.device).unsqueeze(-1)
    return torch.where(index >= 0, rows * n + index, -1).reshape(-1)


def evaluate_schedule(
    td: TensorDict,
    action: torch.Tensor,
    semantics: str = "exact",
    durations: torch.Tensor | None = None,
    horizon: torch.Tensor | None = None,
    restrict_same_time: bool = False,
    validate: bool = True,
) -> TensorDict:
    """Evaluate a batch of schedules.

    Args:
        td: problem batch (see :mod:`hybridnet_rl.problem.spec`).
        action: ``[B, N, 2]`` int64 ``(task, agent)`` pairs in list order, padding rows ``-1``.
        semantics: ``"exact"`` or ``"reference"`` (see the module docstring).
        durations: ``[B, N, M]`` durations to execute with (default ``td["durations"]``), e.g.
            realized stochastic draws or the estimator's output.
        horizon: ``[B]`` latest allowed finish (default ``td["horizon"]``).
        restrict_same_time: the reference EDF/GA list-order start rule.
        validate: check the schedules first (raises :class:`ScheduleError`).

    Returns:
        TensorDict ``[B]`` with ``start_time``/``finish_time`` ``[B, N]`` (``nan`` where not
        executed), ``feasible``, ``makespan``, ``num_executed`` and ``failure`` (index into
        :data:`FAILURES`).
    """
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics must be one of {SEMANTICS}, got {semantics!r}")
    if validate:
        validate_action(td, action)
    action = action.long()
    dur_all = td["durations"] if durations is None else durations
    horizon = td["horizon"] if horizon is None else horizon
    b, n, m = dur_all.shape
    real, deadline = td["task_mask"], td["deadline"]
    st = _structure(action, m)
    d_exec = dur_all.gather(2, st["agent"].unsqueeze(-1)).squeeze(-1)
    d_exec = torch.where(real, d_exec, 0.0)
    if semantics == "exact":
        return _evaluate_exact(td, st, d_exec, real, deadline, horizon, restrict_same_time)
    return _evaluate_reference(td, st, d_exec, real, deadline, horizon, restrict_same_time)


def _evaluate_exact(td, st, d_exec, real, deadline, horizon, restrict_same_time) -> TensorDict:
    b, n = real.shape
    task = st["task"]
    start_pred = _to_flat(_previous_listed(task), n) if restrict_same_time else None
    edges = _wait_edges(td["wait_mask"] & real.unsqueeze(1) & real.unsqueeze(2), td["wait"], 1, n)
    start, finish, resolved = _earliest_times(
        d_exec.reshape(-1),
        _to_flat(st["pred"], n),
        start_pred,
        real.reshape(-1),
        edges,
    )
    start, finish, resolved = (x.view(b, n) for x in (start, finish, resolved))
    code = _check(finish, resolved, real, deadline, horizon)  # per task
    row_code = torch.where(task >= 0, code.gather(1, task.clamp(0)), 0)  # per list row
    bad = row_code > 0
    first_bad = torch.where(bad.any(-1), bad.float().argmax(-1), real.sum(-1))
    rows = torch.arange(n, device=real.device)
    row_finish = torch.where(task >= 0, finish.gather(1, task.clamp(0)), 0.0)
    ok_rows = rows < first_bad.unsqueeze(-1)
    makespan = torch.where(ok_rows, row_finish, 0.0).amax(-1)
    failure = row_code.gather(1, first_bad.clamp(max=n - 1).unsqueeze(-1)).squeeze(-1)
    feasible = ~bad.any(-1)
    failure = torch.where(feasible, 0, failure)
    shown = real & resolved
    nan = torch.tensor(float("nan"), device=real.device)
    return TensorDict(
        {
            "start_time": torch.where(shown, start, nan),
            "finish_time": torch.where(shown, finish, nan),
            "feasible": feasible,
            "makespan": makespan,
            "num_executed": first_bad.long(),
            "failure": failure,
        },
        batch_size=[b],
    )


def _evaluate_reference(td, st, d_exec, real, deadline, horizon, restrict_same_time) -> TensorDict:
    b, n = real.shape
    block = max(1, _BLOCK_ELEMENTS // (n * n))
    parts = [
        _reference_block(
            td[lo : lo + block],
            {k: v[lo : lo + block] for k, v in st.items()},
            d_exec[lo : lo + block],
            horizon[lo : lo + block],
            restrict_same_time,
        )
        for lo in range(0, b, block)
    ]
    return torch.cat(parts) if len(parts) > 1 else parts[0]


def file_minimum(td: TensorDict) -> torch.Tensor:
    """``[B, N]`` the duration an unscheduled task is charged under reference semantics.

    It is the task's smallest file duration over the problem's agents (0 for padding tasks).
    """
    big = torch.finfo(td["file_durations"].dtype).max
    lo = td["file_durations"].masked_fill(~td["agent_mask"].unsqueeze(1), big).amin(-1)
    return torch.where(td["task_mask"], lo, 0.0)


def _reference_block(td, st, d_exec, horizon, restrict_same_time) -> TensorDict:
    """Evaluate all N prefixes of every schedule at once (rows = problem x prefix length)."""
    real, deadline = td["task_mask"], td["deadline"]
    b, n = real.shape
    lo_dur = file_minimum(td)
    k = torch.arange(1, n + 1, device=real.device)  # prefix lengths 1..N
    pos = st["pos"].unsqueeze(1)  # [B, 1, N]
    scheduled = pos < k.view(1, n, 1)  # [B, K, N]
    dur = torch.where(scheduled, d_exec.unsqueeze(1), lo_dur.unsqueeze(1))
    pred = torch.where(scheduled, st["pred"].unsqueeze(1), -1)
    task = st["task"]
    start_pred = None
    if restrict_same_time:
        own_prev = _previous_listed(task)
        last_listed = task.unsqueeze(-1).expand(b, n, n)  # row k-1 = last scheduled of prefix k
        start_pred = torch.where(scheduled, own_prev.unsqueeze(1), last_listed)
        start_pred = torch.where(real.unsqueeze(1), start_pred, -1)
        start_pred = _to_flat(start_pred.reshape(b * n, n), n)
    rows_real = real.unsqueeze(1).expand(b, n, n)
    flat_rows = b * n
    wait_mask = td["wait_mask"] & real.unsqueeze(1) & real.unsqueeze(2)
    start, finish, resolved = _earliest_times(
        dur.reshape(-1),
        _to_flat(pred.reshape(flat_rows, n), n),
        start_pred,
        rows_real.reshape(-1),
        _wait_edges(wait_mask, td["wait"], n, n),
    )
    start, finish, resolved = (x.view(b, n, n) for x in (start, finish, resolved))
    code = _check(finish, resolved, rows_real, deadline.unsqueeze(1), horizon.unsqueeze(-1))
    # A prefix fails with the first applicable code in FAILURES order (cycle, deadline, horizon).
    prefix_code = torch.where(
        (code == 1).any(-1), 1, torch.where((code == 2).any(-1), 2, (code == 3).long().amax(-1) * 3)
    )
    n_real = real.sum(-1)
    in_range = k.unsqueeze(0) <= n_real.unsqueeze(-1)
    bad = (prefix_code > 0) & in_range
    feasible = ~bad.any(-1)
    first_bad = torch.where(feasible, n_real, bad.float().argmax(-1))  # = pairs executed
    fail_at = first_bad.clamp(max=n - 1).unsqueeze(-1)
    failure = torch.where(feasible, 0, prefix_code.gather(1, fail_at).squeeze(-1))
    # Times and makespan of the last consistent prefix (length first_bad; none when 0).
    shown_prefix = (first_bad - 1).clamp(min=0)
    pick = shown_prefix.view(b, 1, 1).expand(b, 1, n)
    s_last, f_last = start.gather(1, pick).squeeze(1), finish.gather(1, pick).squeeze(1)
    done = (st["pos"] < first_bad.unsqueeze(-1)) & real
    nan = torch.tensor(float("nan"), device=real.device)
    makespan = torch.where(done, f_last, 0.0).amax(-1)
    return TensorDict(
        {
            "start_time": torch.where(done, s_last, nan),
            "finish_time": torch.where(done, f_last, nan),
            "feasible": feasible,
            "makespan": makespan,
            "num_executed": first_bad.long(),
            "failure": failure,
        },
        batch_size=[b],
    )


def earliest_start_order(
    td: TensorDict, action: torch.Tensor, durations: torch.Tensor | None = None
) -> torch.Tensor:
    """The canonical list order of schedules: by earliest start, then finish, then task id.

    The times are the ``exact`` evaluator's (left-justified: each task as early as its agent
    sequence and waits allow, under ``durations``, default ``td["estimated_durations"]``), so
    the order depends only on each task's agent and each agent's task sequence, not on how
    the schedule was listed or on slack in a solver's own times. It keeps every agent's
    sequence (an agent's starts strictly increase) and lists a task after the tasks it waits
    on, so evaluating the reordered schedule gives the same times; applying it twice changes
    nothing. Padding rows (``-1``) stay last. Meant for schedules without a wait cycle (a
    cyclic schedule's tasks on or behind the cycle have no times and go last, by task id).
    """
    if durations is None:
        durations = td["estimated_durations"]
    res = evaluate_schedule(td, action, "exact", durations=durations, validate=False)
    task = action[..., 0]
    used = task >= 0
    key = torch.stack(
        [res[k].gather(1, task.clamp(min=0)) for k in ("start_time", "finish_time")], -1
    )
    key = torch.nan_to_num(key.double(), nan=float("inf"))
    key = key.masked_fill(~used[..., None], float("inf"))
    perm = task.masked_fill(~used, task.shape[1]).argsort(dim=1, stable=True)
    for col in (1, 0):  # least significant key first; stable sorts compose lexicographically
        k = key[..., col].gather(1, perm)
        perm = perm.gather(1, k.argsort(dim=1, stable=True))
    return action.gather(1, perm[..., None].expand_as(action))
