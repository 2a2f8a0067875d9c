"""Batched local search over schedules: reinsert, swap, reassign and relocate moves.

Every iteration draws ``neighbours`` random moves of each problem's current schedule, scores all
of them (every problem's at once) with the one evaluator,
:func:`~hybridnet_rl.problem.schedule.evaluate_schedule`, under the run's semantics and the planning
durations, and moves each problem to its best neighbour unless that is worse. The search stops
at its time budget, its iteration cap, or when no problem has improved for ``patience``
iterations (problems that stall drop out of the batch earlier). Moves keep every task exactly
once and every agent real, so each neighbour is a valid schedule.

Schedules are ranked by the metric's value (:func:`~hybridnet_rl.metrics.execution_value`: the
makespan if feasible, else the horizon) and, on equal values, by a second score
(:meth:`LocalSearch.score`): the sum of finish times of a feasible schedule, so that a plateau
move that frees agents earlier counts as progress, and the summed lateness of an infeasible one,
so that the search has a slope to follow towards feasibility. The result is never worse than the
input.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from hybridnet_rl.metrics import execution_value
from hybridnet_rl.problem.schedule import evaluate_schedule

#: Move kinds, in the order of :class:`LocalSearch`'s ``move_weights``.
MOVES: tuple[str, ...] = ("reinsert", "swap", "reassign", "relocate")
#: Problem keys the evaluator reads (the planning durations are passed separately).
EVAL_KEYS: tuple[str, ...] = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")


def reinsert(action: torch.Tensor, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """Move list row ``src`` to position ``dst`` (``[R]`` each), shifting the rows between.

    Args:
        action: ``[R, N, 2]`` schedules (not modified).
        src, dst: ``[R]`` row indices below each schedule's task count.
    """
    n = action.shape[1]
    p = torch.arange(n, device=action.device).expand(len(action), n)
    src, dst = src[:, None], dst[:, None]
    shift = ((src < dst) & (p >= src) & (p < dst)).long() - (
        (src > dst) & (p > dst) & (p <= src)
    ).long()
    index = torch.where(p == dst, src, p + shift)
    return action.gather(1, index[..., None].expand_as(action))


def swap(action: torch.Tensor, i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
    """Exchange list rows ``i`` and ``j`` (``[R]`` each), each task keeping its agent."""
    n = action.shape[1]
    p = torch.arange(n, device=action.device).expand(len(action), n)
    i, j = i[:, None], j[:, None]
    index = torch.where(p == i, j, torch.where(p == j, i, p))
    return action.gather(1, index[..., None].expand_as(action))


def reassign(action: torch.Tensor, row: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
    """Give the task of list row ``row`` to ``agent`` (``[R]`` each), its position kept."""
    out = action.clone()
    out[torch.arange(len(action), device=action.device), row, 1] = agent
    return out


def other_agent(
    current: torch.Tensor, agent_mask: torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """A uniformly drawn real agent other than ``current`` ``[R]`` (itself if it is the only)."""
    rows = torch.arange(len(current), device=current.device)
    weight = agent_mask.float()
    weight[rows, current] = 0.0
    alone = weight.sum(1) == 0
    weight[alone, current[alone]] = 1.0
    return torch.multinomial(weight, 1, generator=generator).squeeze(1)


def random_moves(
    action: torch.Tensor,
    num_tasks: torch.Tensor,
    agent_mask: torch.Tensor,
    count: int,
    generator: torch.Generator | None = None,
    move_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
) -> torch.Tensor:
    """``count`` random neighbours of every schedule, ``[R, count, N, 2]``.

    Each neighbour is one move of :data:`MOVES`, drawn with ``move_weights``: *reinsert* moves a
    row to another position, *swap* exchanges two rows, *reassign* gives a row's task another
    agent, *relocate* does both (moves a row and gives it another agent). Rows are uniform over
    the real ones, the two rows of a move distinct where there are two.

    Args:
        action: ``[R, N, 2]`` valid schedules.
        num_tasks: ``[R]`` real task count of each schedule's problem.
        agent_mask: ``[R, M]`` real agents of each schedule's problem.
        count: neighbours per schedule.
        generator: random generator.
        move_weights: relative frequency of each move of :data:`MOVES`.
    """
    r, n = action.shape[:2]
    rows = r * count
    dev = action.device
    base = action.repeat_interleave(count, 0)
    nt = num_tasks.repeat_interleave(count).to(dev)
    am = agent_mask.repeat_interleave(count, 0)
    weights = torch.tensor(move_weights, dtype=torch.float, device=dev)
    kind = torch.multinomial(weights, rows, replacement=True, generator=generator)
    i = (torch.rand(rows, generator=generator, device=dev) * nt).long()
    offset = 1 + (torch.rand(rows, generator=generator, device=dev) * (nt - 1)).long()
    j = torch.where(nt > 1, (i + offset) % nt.clamp(min=1), i)
    moved = torch.where(
        (kind == MOVES.index("swap"))[:, None, None], swap(base, i, j), reinsert(base, i, j)
    )
    keep = kind == MOVES.index("reassign")
    out = torch.where(keep[:, None, None], base, moved)
    # reassign changes row i in place; relocate the row it moved to j
    target = torch.where(keep, i, j)
    current = out[torch.arange(rows, device=dev), target, 1]
    agent = other_agent(current, am, generator)
    new_agent = keep | (kind == MOVES.index("relocate"))
    out = reassign(out, target, torch.where(new_agent, agent, current))
    return out.view(r, count, n, 2)


@dataclass
class LocalSearchResult:
    """What :meth:`LocalSearch.__call__` returns.

    Attributes:
        action: ``[B, N, 2]`` the best schedule found per problem.
        key: ``[B]`` its value (:meth:`LocalSearch.score`).
        start_key: ``[B]`` the input schedules' value.
        iterations: iterations run (the longest-running problem's).
        evaluated: schedules scored by the evaluator, the inputs included.
        seconds: wall time of the whole search.
    """

    action: torch.Tensor
    key: torch.Tensor
    start_key: torch.Tensor
    iterations: int
    evaluated: int
    seconds: float

    @property
    def schedules_per_s(self) -> float:
        """Evaluator throughput of the search (schedules scored per wall second)."""
        return self.evaluated / self.seconds if self.seconds > 0 else float("nan")


class LocalSearch:
    """First-best local search over :func:`random_moves`, batched over problems.

    Args:
        semantics: ``exact`` or ``reference``: the evaluator's semantics.
        duration_key: the planning durations (what a scheduler may observe).
        neighbours: moves drawn per problem and iteration.
        max_iterations: iteration cap.
        patience: a problem stops after this many iterations without improvement.
        move_weights: relative frequency of each move of :data:`MOVES`.
        restrict_same_time: the reference list-order start rule, in the evaluator.
    """

    def __init__(
        self,
        semantics: str = "exact",
        duration_key: str = "estimated_durations",
        neighbours: int = 64,
        max_iterations: int = 10_000,
        patience: int = 50,
        move_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0),
        restrict_same_time: bool = False,
    ) -> None:
        if neighbours < 1 or max_iterations < 0 or patience < 1:
            raise ValueError("neighbours and patience must be >= 1, max_iterations >= 0")
        if len(move_weights) != len(MOVES) or min(move_weights) < 0 or sum(move_weights) <= 0:
            raise ValueError(f"move_weights: {len(MOVES)} non-negative weights, not all 0")
        self.semantics = semantics
        self.duration_key = duration_key
        self.neighbours = neighbours
        self.max_iterations = max_iterations
        self.patience = patience
        self.move_weights = tuple(float(w) for w in move_weights)
        self.restrict_same_time = restrict_same_time

    def score(self, plan: TensorDict, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(value, second)`` ``[R]`` of ``action`` ``[R, N, 2]`` on the problem rows ``plan``
        (its ``durations`` are the planning durations); smaller is better, lexicographically.

        ``value`` is the metric's :func:`~hybridnet_rl.metrics.execution_value` (the makespan if
        feasible, else the horizon, here the next float above it, so that a feasible schedule
        ending at the horizon still ranks first). ``second`` breaks its ties: for a feasible
        schedule the sum of its finish times; for an infeasible one how far it is from
        feasible, the summed lateness of its tasks (past their deadline or the horizon) plus one
        horizon for each task without a time (on a wait cycle, or, under ``reference``, after
        the first failing prefix).
        """
        res = evaluate_schedule(
            plan,
            action,
            semantics=self.semantics,
            durations=plan["durations"],
            restrict_same_time=self.restrict_same_time,
            validate=False,
        )
        horizon = plan["horizon"].double()
        # an infeasible schedule's value, the horizon, goes just above it, below no feasible one
        above = torch.nextafter(horizon, torch.full_like(horizon, torch.inf))
        value = execution_value(res["makespan"], res["feasible"], above)
        finish = res["finish_time"].double()
        real = plan["task_mask"]
        latest = torch.minimum(plan["deadline"].double(), horizon[:, None])
        late = (finish - latest).clamp(min=0).nan_to_num(0.0)
        untimed = (real & finish.isnan()).sum(-1)
        violation = late.sum(-1) + untimed * horizon
        second = torch.where(res["feasible"], finish.nansum(-1), violation)
        return value, second

    @staticmethod
    def lexicographic_best(key: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
        """Per row of ``[R, K]`` scores, the column with the smallest ``(key, second)`` (the
        first of equals)."""
        low = key == key.amin(1, keepdim=True)
        return torch.where(low, second, torch.inf).argmin(1)

    def plan(self, td: TensorDict) -> TensorDict:
        """The problem keys the evaluator needs, ``durations`` set to the planning durations."""
        keys = EVAL_KEYS + (("file_durations",) if self.semantics == "reference" else ())
        plan = td.select(*keys)
        plan["durations"] = td[self.duration_key]
        return plan

    @torch.no_grad()
    def __call__(
        self,
        td: TensorDict,
        action: torch.Tensor,
        time_budget: float | None = None,
        generator: torch.Generator | None = None,
    ) -> LocalSearchResult:
        """Improve ``action`` ``[B, N, 2]`` (valid schedules of ``td``'s problems).

        Args:
            td: problem batch.
            action: the starting schedules.
            time_budget: wall seconds for the whole batch (``None``: no limit). The check comes
                between iterations, so one iteration may run past it.
            generator: random generator of the moves.
        """
        tic = time.perf_counter()
        plan = self.plan(td)
        b = td.batch_size[0]
        best = action.long().clone()
        key, second = self.score(plan, best)
        start_key = key.clone()
        stall = torch.zeros(b, dtype=torch.long)
        num_tasks, agent_mask = plan["task_mask"].sum(-1), plan["agent_mask"]
        evaluated, iterations = b, 0
        k = self.neighbours
        while iterations < self.max_iterations:
            if time_budget is not None and time.perf_counter() - tic >= time_budget:
                break
            active = (stall < self.patience).nonzero().squeeze(1)
            if len(active) == 0:
                break
            iterations += 1
            cand = random_moves(
                best[active], num_tasks[active], agent_mask[active], k, generator, self.move_weights
            )
            rep = active.repeat_interleave(k)
            c_key, c_second = self.score(plan[rep], cand.flatten(0, 1))
            evaluated += len(rep)
            c_key, c_second = c_key.view(-1, k), c_second.view(-1, k)
            pick = self.lexicographic_best(c_key, c_second)
            rows = torch.arange(len(active))
            n_key, n_second = c_key[rows, pick], c_second[rows, pick]
            a_key, a_second = key[active], second[active]
            better = (n_key < a_key) | ((n_key == a_key) & (n_second < a_second))
            take = better | ((n_key == a_key) & (n_second == a_second))  # drift on ties
            moved = active[take]
            best[moved] = cand[rows[take], pick[take]]
            key[moved], second[moved] = n_key[take], n_second[take]
            stall[active] = torch.where(better, 0, stall[active] + 1)
        return LocalSearchResult(
            best, key, start_key, iterations, evaluated, time.perf_counter() - tic
        )
