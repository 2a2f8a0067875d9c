"""List orders of a fixed schedule that pass the ``reference`` prefix rule.

Under reference semantics every prefix of a schedule is checked, with the unscheduled tasks timed
by their shortest *file* duration and every deadline applying to them too
(:mod:`hybridnet_rl.problem.schedule`). A schedule whose agent sequences are feasible can therefore
be
rejected in one list order and accepted in another: a task whose file minimum exceeds its
executed duration pushes its wait successors late while it is still unscheduled.

Any merge of the per-agent sequences (an order that keeps each agent's sequence) gives the same
complete schedule, hence the same times and makespan. :func:`reference_order` searches these
merges depth-first for one whose every prefix is consistent. Whether a prefix is consistent
depends only on which tasks it holds, i.e. on how far into each agent's sequence it has got, so
the search visits each such state at most once. Every candidate is scored by the batched
evaluator (one call per expanded state, all of its children at once), so there is one
definition of feasibility.
"""

from __future__ import annotations

import heapq

import torch
from tensordict import TensorDict

from hybridnet_rl.problem.schedule import evaluate_schedule

#: Default cap on the states one search expands (a few hundred suffice on the paper's sets).
DEFAULT_MAX_STATES: int = 2000


def reference_order(
    td: TensorDict,
    action: torch.Tensor,
    durations: torch.Tensor,
    max_states: int = DEFAULT_MAX_STATES,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reorder schedules so that they pass the reference prefix rule, where an order exists.

    Schedules that already pass, or whose complete schedule is infeasible (no order can pass),
    are returned unchanged; the others are searched one by one (they are rare, and each search
    is sequential by nature).

    Args:
        td: problem batch ``[B]``.
        action: ``[B, N, 2]`` schedules (valid, padding rows ``-1``).
        durations: ``[B, N, M]`` durations to check with (the solver's planning durations).
        max_states: cap on the states one search expands.

    Returns:
        ``(action, passes, capped)``: the reordered schedules; ``[B]`` bool, True where the
        returned order passes the prefix rule; ``[B]`` bool, True where a search stopped at
        ``max_states`` (elsewhere a failed search visited every state: no order passes).
    """
    if max_states < 1:
        raise ValueError(f"max_states must be at least 1, got {max_states}")
    ref = evaluate_schedule(td, action, "reference", durations=durations, validate=False)
    exact = evaluate_schedule(td, action, "exact", durations=durations, validate=False)
    passes = ref["feasible"].clone()
    capped = torch.zeros_like(passes)
    out = action.clone()
    for b in (exact["feasible"] & ~passes).nonzero().flatten().tolist():
        one = td[b : b + 1]
        order, capped[b] = _search(
            one, action[b], durations[b : b + 1], exact["start_time"][b], max_states
        )
        if order is not None:
            out[b] = order
            passes[b] = True
    return out, passes, capped


def _priority_tasks(td: TensorDict) -> torch.Tensor:
    """``[N]`` bool: tasks with a deadline and every task they (transitively) wait on."""
    real = td["task_mask"][0]
    waits_on = td["wait_mask"][0] & real[:, None] & real[None, :]  # [i, j]: i waits on j
    marked = torch.isfinite(td["deadline"][0]) & real
    for _ in range(real.shape[0]):
        grown = marked | (waits_on & marked[:, None]).any(0)
        if torch.equal(grown, marked):
            break
        marked = grown
    return marked


def _search(
    td: TensorDict,
    action: torch.Tensor,
    durations: torch.Tensor,
    start: torch.Tensor,
    max_states: int,
) -> tuple[torch.Tensor | None, bool]:
    """Depth-first search over merges of the agent sequences: ``(order or None, capped)``."""
    pairs = [(t, a) for t, a in action.tolist() if t >= 0]
    agents = sorted({a for _, a in pairs})
    chains = [[t for t, a in pairs if a == ag] for ag in agents]
    agent_of = {t: a for t, a in pairs}
    chain_of = {t: agents.index(a) for t, a in pairs}
    priority = _priority_tasks(td).tolist()
    # Deadline tasks and their wait ancestors first: scheduling them early replaces their
    # file-minimum durations by the executed ones, which is what makes early prefixes fail.
    key = {t: (not priority[t], float(start[t]), t) for t, _ in pairs}
    n_rows, n_real = action.shape[0], len(pairs)

    def complete(ptr: tuple[int, ...]) -> list[int]:
        heads = [(key[chains[c][p]], c) for c, p in enumerate(ptr) if p < len(chains[c])]
        heapq.heapify(heads)
        ptr, rest = list(ptr), []
        while heads:
            _, c = heapq.heappop(heads)
            rest.append(chains[c][ptr[c]])
            ptr[c] += 1
            if ptr[c] < len(chains[c]):
                heapq.heappush(heads, (key[chains[c][ptr[c]]], c))
        return rest

    def as_action(order: list[int]) -> list[list[int]]:
        return [[t, agent_of[t]] for t in order] + [[-1, -1]] * (n_rows - n_real)

    stack: list[tuple[tuple[int, ...], list[int]]] = [((0,) * len(chains), [])]
    seen: set[tuple[int, ...]] = set()
    expanded = 0
    while stack and expanded < max_states:
        ptr, prefix = stack.pop()
        if ptr in seen:
            continue
        seen.add(ptr)
        expanded += 1
        children = []
        for c, p in enumerate(ptr):
            if p < len(chains[c]):
                child = ptr[:c] + (p + 1,) + ptr[c + 1 :]
                if child not in seen:
                    children.append((child, [*prefix, chains[c][p]]))
        if not children:
            continue
        orders = [child_prefix + complete(child) for child, child_prefix in children]
        k = len(orders)
        rows = torch.tensor([as_action(o) for o in orders], dtype=action.dtype)
        res = evaluate_schedule(
            td.expand(k), rows, "reference", durations=durations.expand(k, -1, -1), validate=False
        )
        if res["feasible"].any():
            return rows[int(res["feasible"].nonzero()[0, 0])], False
        executed = res["num_executed"].tolist()
        viable = [i for i in range(k) if executed[i] >= len(children[i][1])]
        # Best child on top: its completion got furthest. Above it, the deepest consistent
        # prefix of that completion, so the search dives to where the completion failed.
        viable.sort(key=lambda i: key[children[i][1][-1]], reverse=True)
        viable.sort(key=lambda i: executed[i])
        for i in viable:
            stack.append(children[i])
        if viable:
            best = viable[-1]
            deep = orders[best][: executed[best]]
            if len(deep) > len(children[best][1]):
                counts = [0] * len(chains)
                for t in deep:
                    counts[chain_of[t]] += 1
                stack.append((tuple(counts), deep))
    return None, bool(stack)
