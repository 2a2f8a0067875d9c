"""The paper's genetic algorithm: mutate the EDF schedule, keep the best, batched over problems."""

from __future__ import annotations

import time

import torch
from tensordict import TensorDict

from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver
from hybridnet_rl.solvers.edf import edf_schedule
from hybridnet_rl.solvers.local_search import other_agent

#: Problem keys the evaluator reads (the planning durations are passed separately).
_EVAL_KEYS = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")


def mutate_allocation(
    action: torch.Tensor, n_real: torch.Tensor, agent_mask: torch.Tensor, gen: torch.Generator
) -> torch.Tensor:
    """Move one uniformly chosen task of each schedule to a different uniformly chosen agent.

    Args:
        action: ``[R, N, 2]`` schedules (not modified).
        n_real: ``[R]`` real task count of each schedule's problem.
        agent_mask: ``[R, M]`` real agents of each schedule's problem.
        gen: random generator.

    Returns:
        The mutated copy. A problem with a single agent keeps its schedule.
    """
    out = action.clone()
    rows = torch.arange(len(action))
    pos = (torch.rand(len(action), generator=gen) * n_real).long()
    out[rows, pos, 1] = other_agent(out[rows, pos, 1], agent_mask, gen)
    return out


def mutate_order(action: torch.Tensor, n_real: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Swap the list positions of two distinct uniformly chosen tasks (with their agents).

    Args:
        action: ``[R, N, 2]`` schedules (not modified).
        n_real: ``[R]`` real task count of each schedule's problem.
        gen: random generator.

    Returns:
        The mutated copy. A one-task problem keeps its schedule.
    """
    out = action.clone()
    rows = torch.arange(len(action))
    p = (torch.rand(len(action), generator=gen) * n_real).long()
    shift = 1 + (torch.rand(len(action), generator=gen) * (n_real - 1)).long()
    q = torch.where(n_real > 1, (p + shift) % n_real.clamp(min=1), p)
    out[rows, p], out[rows, q] = action[rows, q], action[rows, p]
    return out


@register_solver("genetic")
class GeneticSolver(Solver):
    """Genetic algorithm seeded from EDF (paper §V: 10 generations, 90 schedules, 10 + 10 mutants).

    * **Initial population**: the :func:`~hybridnet_rl.solvers.edf.edf_schedule` seed plus
      ``population - 1`` mutants of it, each after 1 to ``init_mutations`` random mutations.
    * **Mutations** (both keep every task exactly once): a *task-allocation* mutation moves one
      task to another agent (:func:`mutate_allocation`); a *task-order* mutation swaps the list
      positions of two tasks (:func:`mutate_order`). Parents are chosen by binary tournament
      among the survivors.
    * **Fitness**: the evaluator's makespan under ``semantics`` and the planning durations if
      feasible, else the horizon. Among infeasible schedules, ones whose first violation comes
      later in the list rank better (a tie-break only; the reported value stays the horizon).
    * **Selection**: the best ``population`` of survivors and children (elitist, so the result
      is never worse than the EDF seed; on equal fitness children win, to drift on plateaus).

    Every candidate of every problem in a generation is scored in one batched evaluator call.
    The result is reproducible: each call reseeds its generator from ``seed``.

    Args:
        generations: number of generations.
        population: survivors kept per generation ("baseline schedules").
        allocation_mutations: task-allocation children per generation.
        order_mutations: task-order children per generation.
        init_mutations: most mutations applied to one initial mutant.
        duration_key, semantics, seed, restrict_same_time: see
            :class:`~hybridnet_rl.solvers.base.Solver` (``restrict_same_time``: the reference
            GA's list-order start rule, in the fitness and in execution).
    """

    def __init__(
        self,
        generations: int = 10,
        population: int = 90,
        allocation_mutations: int = 10,
        order_mutations: int = 10,
        init_mutations: int = 3,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        counts = (generations, allocation_mutations, order_mutations)
        if population < 1 or init_mutations < 1 or min(counts) < 0:
            raise ValueError("population and init_mutations must be >= 1, other counts >= 0")
        self.generations = generations
        self.population = population
        self.allocation_mutations = allocation_mutations
        self.order_mutations = order_mutations
        self.init_mutations = init_mutations

    def _score(self, plan: TensorDict, dur: torch.Tensor, action: torch.Tensor):
        """Fitness ``[B, K]`` and ranking key ``[B, K]`` of ``action`` ``[B, K, N, 2]``."""
        b, k = action.shape[:2]
        rep = torch.arange(b).repeat_interleave(k)
        res = evaluate_schedule(
            plan[rep],
            action.flatten(0, 1),
            semantics=self.semantics,
            durations=dur[rep],
            restrict_same_time=self.restrict_same_time,
            validate=False,
        )
        horizon = plan["horizon"][rep].double()
        n_real = plan["task_mask"][rep].sum(1)
        fitness = torch.where(res["feasible"], res["makespan"].double(), horizon)
        key = fitness + torch.where(res["feasible"], 0, 1 + n_real - res["num_executed"])
        return fitness.view(b, k), key.view(b, k)

    def _children(self, parents: torch.Tensor, n_real, agent_mask, gen) -> torch.Tensor:
        """``allocation_mutations + order_mutations`` children per problem from ``[B, P, N, 2]``."""
        b, p = parents.shape[:2]
        counts = (self.allocation_mutations, self.order_mutations)
        kids = []
        for count, alloc in zip(counts, (True, False), strict=True):
            if count == 0:
                continue
            # binary tournament: survivors are sorted by rank, so the smaller index wins
            pick = torch.randint(p, (b, count, 2), generator=gen).amin(-1)
            chosen = parents[torch.arange(b)[:, None], pick].flatten(0, 1)
            nr, am = n_real.repeat_interleave(count), agent_mask.repeat_interleave(count, 0)
            child = (
                mutate_allocation(chosen, nr, am, gen) if alloc else mutate_order(chosen, nr, gen)
            )
            kids.append(child.view(b, count, *parents.shape[2:]))
        return torch.cat(kids, 1)

    def _initial(self, seed_action: torch.Tensor, n_real, agent_mask, gen) -> torch.Tensor:
        b = len(seed_action)
        k = self.population - 1
        pop = seed_action.repeat_interleave(k, 0)
        nr, am = n_real.repeat_interleave(k), agent_mask.repeat_interleave(k, 0)
        steps = torch.randint(1, self.init_mutations + 1, (b * k,), generator=gen)
        for step in range(self.init_mutations):
            alloc = torch.rand(b * k, generator=gen) < 0.5
            mutated = torch.where(
                alloc[:, None, None],
                mutate_allocation(pop, nr, am, gen),
                mutate_order(pop, nr, gen),
            )
            pop = torch.where((step < steps)[:, None, None], mutated, pop)
        return torch.cat((seed_action[:, None], pop.view(b, k, *pop.shape[1:])), 1)

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        tic = time.perf_counter()
        gen = torch.Generator().manual_seed(self.seed)
        keys = _EVAL_KEYS + (("file_durations",) if self.semantics == "reference" else ())
        plan = td.select(*keys)
        b = td.batch_size[0]
        n_real, agent_mask = td["task_mask"].sum(1), td["agent_mask"]
        pop = self._initial(edf_schedule(td, dur)["action"], n_real, agent_mask, gen)
        fitness, key = self._score(plan, dur, pop)
        key, idx = key.sort(dim=1, stable=True)
        pop, fitness = pop[torch.arange(b)[:, None], idx], fitness.gather(1, idx)
        rows = torch.arange(b)[:, None]
        for _ in range(self.generations):
            kids = self._children(pop, n_real, agent_mask, gen)
            if kids.shape[1] == 0:
                break
            kid_fit, kid_key = self._score(plan, dur, kids)
            pool = torch.cat((kids, pop), 1)
            pool_fit, pool_key = torch.cat((kid_fit, fitness), 1), torch.cat((kid_key, key), 1)
            key, idx = pool_key.sort(dim=1, stable=True)
            key, idx = key[:, : self.population], idx[:, : self.population]
            pop, fitness = pool[rows, idx], pool_fit.gather(1, idx)
        feasible = key[:, 0] <= plan["horizon"].double()
        status = torch.where(feasible, int(SolverStatus.FEASIBLE), int(SolverStatus.UNKNOWN))
        elapsed = (time.perf_counter() - tic) / b
        return TensorDict(
            {
                "action": pop[:, 0],
                "solver_status": status,
                "solve_time": torch.full((b,), elapsed),
            },
            batch_size=td.batch_size,
        )
