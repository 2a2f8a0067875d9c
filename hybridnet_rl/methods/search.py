"""Policy plus search under a time budget (``--method hybridnet-search --time-limit S``).

Per round, within ``time_limit`` seconds per problem:

1. **Start**: ``samples`` schedules sampled from a HybridNet checkpoint (one batched pass) and
   EDF's schedule; the best of them by :func:`~hybridnet_rl.metrics.ranking_key`.
2. **Local search** (:class:`~hybridnet_rl.solvers.local_search.LocalSearch`) from that
   schedule, batched over the problems, for ``search_share`` of the time left after step 1
   (all of it when CP-SAT is off), or until it stalls.
3. **CP-SAT** (:class:`~hybridnet_rl.solvers.cpsat.CPSATSolver`) with the best schedule so far
   as its solution hint, for the rest of the budget: its complete search first, for
   ``1 - lns_share`` of that time (all of it where the best schedule is infeasible or the
   problem has fewer than ``lns_min_tasks`` tasks), then, on the problems it has not proven, its
   large-neighbourhood search alone from the best schedule for what is left. The complete
   search proves most problems of up to about 20 tasks optimal within a second, and needs all of
   it for some; from about 40 tasks it proves few, and on 100-task problems it spends much of a
   second in presolve and barely moves from a good hint, where the neighbourhood search can
   improve it.

Every candidate is scored by the one evaluator under the run's semantics and the planning
durations, and the best is returned, so the method is never worse than EDF's schedule, the
policy's best sample or the local search's result. Policy, EDF and local search run batched;
their wall time is shared equally by the problems of the batch, and CP-SAT's per-problem limit is
what remains of each problem's budget. Like ``cpsat-edf`` it writes ``solver_status`` (optimal
where CP-SAT's bound proves the returned schedule, feasible, infeasible where CP-SAT proved it,
else ``NONE`` for the evaluator's verdict) and ``solver_bound``.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.checkpoints import default_checkpoint, load_policy
from hybridnet_rl.outcomes import SolverStatus, found_schedule
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver
from hybridnet_rl.solvers.cpsat import CPSATSolver
from hybridnet_rl.solvers.edf import edf_schedule
from hybridnet_rl.solvers.local_search import LocalSearch

#: CP-SAT is skipped when less than this many seconds per problem remain for it.
MIN_CPSAT_SECONDS: float = 0.01
#: Problems with fewer real tasks keep CP-SAT's complete search for all of its time (below,
#: the complete search proves most problems within a second, and halving its time loses proofs;
#: chosen on generated sets, ``benchmarks/results/cpsat_lns.md``).
LNS_MIN_TASKS: int = 30
#: Where the returned schedule came from (``search_source``).
SOURCES: tuple[str, ...] = ("policy", "edf", "local search", "cp-sat")


class PolicySearchSolver(Solver):
    """HybridNet samples and EDF, improved by local search, then by hinted CP-SAT.

    A method, not a solver: it combines a policy with solvers, so it lives above both and is
    reached by name through :func:`~hybridnet_rl.methods.build_method` (``hybridnet-search``).

    Args:
        time_limit: seconds per problem (and round) for the whole method.
        samples: schedules sampled from the policy per problem (0: EDF alone starts).
        checkpoint: HybridNet checkpoint path or shipped name (default
            :data:`~hybridnet_rl.checkpoints.METHOD_CHECKPOINTS`).
        local_search: run step 2.
        cpsat: run step 3.
        search_share: share of the time left after step 1 that the local search may use when
            CP-SAT follows.
        neighbours, patience: see :class:`~hybridnet_rl.solvers.local_search.LocalSearch`.
        lns_share: share of CP-SAT's time for its neighbourhood search where the best schedule
            is feasible and the problem has ``lns_min_tasks`` real tasks or more (0: the
            complete search alone).
        lns_min_tasks: see ``lns_share`` (:data:`LNS_MIN_TASKS`).
        num_workers: CP-SAT search workers.
        order_retries: CP-SAT re-solves under the reference semantics (see
            :class:`~hybridnet_rl.solvers.cpsat.CPSATSolver`); each may take the whole CP-SAT
            limit again, so the default 0 keeps the budget.
        settings, duration_key, restrict_same_time: see
            :class:`~hybridnet_rl.solvers.base.Solver`. The run's seed seeds the policy's sampling
            and the moves once, at construction, so successive rounds draw differently.

    Attributes:
        stats: one dict per call: seconds per problem of each step, the local search's
            iterations and evaluator throughput, and which step's schedule was returned.
    """

    name = "hybridnet-search"

    def __init__(
        self,
        time_limit: float = 1.0,
        samples: int = 16,
        checkpoint: str | Path | None = None,
        local_search: bool = True,
        cpsat: bool = True,
        search_share: float = 0.3,
        neighbours: int = 64,
        patience: int = 50,
        lns_share: float = 0.5,
        lns_min_tasks: int = LNS_MIN_TASKS,
        num_workers: int = 1,
        order_retries: int = 0,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if not 0 < time_limit < float("inf"):
            raise ValueError(f"time_limit must be a positive, finite number, got {time_limit}")
        if samples < 0 or not 0 <= search_share <= 1 or not 0 <= lns_share <= 1:
            raise ValueError("samples must be >= 0, search_share and lns_share in [0, 1]")
        if lns_min_tasks < 0:
            raise ValueError(f"lns_min_tasks must be >= 0, got {lns_min_tasks}")
        self.time_limit = float(time_limit)
        self.samples = samples
        checkpoint = checkpoint or default_checkpoint(self.name)
        if checkpoint is None:
            raise ValueError(f"{self.name}: no checkpoint given and none shipped")
        self.checkpoint = str(checkpoint)
        self.policy = None
        if samples:
            self.policy = load_policy(self.checkpoint, policy="hybridnet")
            self.policy.eval()
        self.use_local_search = local_search
        self.use_cpsat = cpsat
        self.search_share = search_share
        self.lns_share = lns_share
        self.lns_min_tasks = lns_min_tasks
        self.search = LocalSearch(
            semantics=self.semantics,
            duration_key=self.duration_key,
            neighbours=neighbours,
            patience=patience,
            restrict_same_time=self.restrict_same_time,
        )
        self.num_workers = num_workers
        self.order_retries = order_retries
        self.generator = torch.Generator().manual_seed(self.seed)
        self.stats: list[dict[str, float]] = []

    @torch.no_grad()
    def _starts(self, td: TensorDict, dur: torch.Tensor) -> torch.Tensor:
        """``[B, samples + 1, N, 2]``: the policy's samples, then EDF's schedule."""
        b = td.batch_size[0]
        edf = edf_schedule(td, dur)["action"][:, None]
        if not self.samples:
            return edf
        sampled = self.policy.rollout(td, "sample", self.samples, self.generator).action
        return torch.cat((sampled.view(b, self.samples, *edf.shape[2:]), edf), 1)

    def _best(self, plan: TensorDict, cand: torch.Tensor):
        """Per problem the best of ``cand`` ``[B, K, N, 2]``: ``(action, key, index)``."""
        b, k = cand.shape[:2]
        key, second = self.search.score(
            plan[torch.arange(b).repeat_interleave(k)], cand.flatten(0, 1)
        )
        pick = self.search.lexicographic_best(key.view(b, k), second.view(b, k))
        rows = torch.arange(b)
        return cand[rows, pick], key.view(b, k)[rows, pick], pick

    def _cpsat(
        self, td: TensorDict, hint: torch.Tensor, limit: float, lns_only: bool = False
    ) -> TensorDict:
        """CP-SAT hinted with ``hint``, without hint repair: with it, OR-Tools 9.15 aborted the
        process at short limits on XL problems (see ``repair_hint`` of
        :func:`~hybridnet_rl.solvers.cpsat_model.solve_cpsat`). Where CP-SAT drops the hint, the
        hinted schedule is still kept as the answer unless CP-SAT finds a better one."""
        solver = CPSATSolver(
            time_limit=limit,
            num_workers=self.num_workers,
            order_retries=self.order_retries,
            repair_hint=False,
            lns_only=lns_only,
            settings=self.settings,
            duration_key=self.duration_key,
        )
        return solver.solve(td, hint=hint)

    def _cpsat_steps(self, td: TensorDict, plan: TensorDict, best: dict, limit: float):
        """Step 3 within ``limit`` seconds per problem, updating ``best`` (``action``, ``key``,
        ``source``) in place; returns CP-SAT's ``(status, bound, wall)`` per problem."""
        b = td.batch_size[0]
        status = torch.zeros(b, dtype=torch.int64)
        bound = torch.full((b,), float("nan"))
        wall = torch.zeros(b)
        feasible = best["key"] <= plan["horizon"].double()
        first = limit * (1 - self.lns_share)
        split = feasible & (td["task_mask"].sum(-1) >= self.lns_min_tasks)
        groups = [(~split, limit), (split & (first >= MIN_CPSAT_SECONDS), first)]
        for rows, part_limit in groups:
            if rows.any():
                self._cpsat_into(
                    td,
                    plan,
                    best,
                    rows.nonzero().squeeze(1),
                    part_limit,
                    False,
                    (status, bound, wall),
                )
        proven = (status == SolverStatus.OPTIMAL) | (status == SolverStatus.INFEASIBLE)
        for i in (split & ~proven).nonzero().squeeze(1).tolist():
            left = limit - float(wall[i])
            if left >= MIN_CPSAT_SECONDS:
                self._cpsat_into(
                    td, plan, best, torch.tensor([i]), left, True, (status, bound, wall)
                )
        return status, bound, wall

    def _cpsat_into(self, td, plan, best, idx, limit, lns_only, record) -> None:
        """CP-SAT on problems ``idx`` hinted with their best schedule; keeps what improves it."""
        status, bound, wall = record
        out = self._cpsat(td[idx], best["action"][idx], limit, lns_only)
        found = found_schedule(out["solver_status"])
        c_key, _ = self.search.score(plan[idx], out["action"])
        better = found & (c_key < best["key"][idx])
        best["action"][idx] = torch.where(better[:, None, None], out["action"], best["action"][idx])
        best["key"][idx] = torch.where(better, c_key, best["key"][idx])
        best["source"][idx] = torch.where(better, SOURCES.index("cp-sat"), best["source"][idx])
        if not lns_only:  # the neighbourhood search proves nothing the complete one has not
            status[idx] = out["solver_status"]
        bound[idx] = torch.fmax(bound[idx], out["solver_bound"])
        wall[idx] += out["solve_time"]

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        b = td.batch_size[0]
        tic = time.perf_counter()
        budget = self.time_limit * b
        plan = self.search.plan(td)
        action, key, pick = self._best(plan, self._starts(td, dur))
        source = torch.where(pick == self.samples, 1, 0)
        start_s = time.perf_counter() - tic
        stats = {"start_s": start_s / b, "search_s": 0.0, "cpsat_s": 0.0}
        if self.use_local_search:
            left = budget - start_s
            share = left * self.search_share if self.use_cpsat else left
            res = self.search(td, action, max(share, 0.0), self.generator)
            source = torch.where(res.key < key, 2, source)
            action, key = res.action, res.key
            stats.update(
                search_s=res.seconds / b,
                iterations=res.iterations,
                schedules_per_s=res.schedules_per_s,
            )
        batched_s = (time.perf_counter() - tic) / b
        status = torch.zeros(b, dtype=torch.int64)
        bound = torch.full((b,), float("nan"))
        cpsat_wall = torch.zeros(b)
        limit = self.time_limit - batched_s
        if self.use_cpsat and limit >= MIN_CPSAT_SECONDS:
            best = {"action": action, "key": key, "source": source}
            status, bound, cpsat_wall = self._cpsat_steps(td, plan, best, limit)
            action, key, source = best["action"], best["key"], best["source"]
            stats["cpsat_s"] = float(cpsat_wall.mean())
        feasible = key <= plan["horizon"].double()
        makespan = torch.where(feasible, key, float("inf"))
        final = torch.where(makespan <= bound.double(), SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
        proven_none = status == SolverStatus.INFEASIBLE
        final = torch.where(feasible, final, torch.where(proven_none, status, SolverStatus.NONE))
        for idx, name in enumerate(SOURCES):
            stats[f"from {name}"] = int((source == idx).sum())
        self.stats.append(stats)
        return TensorDict(
            {
                "action": action,
                "solver_status": final.long(),
                "solver_bound": bound.float(),
                "solve_time": batched_s + cpsat_wall.float(),
                "search_source": source,
            },
            batch_size=td.batch_size,
        )
