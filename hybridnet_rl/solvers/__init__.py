"""Solvers: EDF, the genetic algorithm, CP-SAT, random schedules and the reference EDF.

Every solver shares the interface of :class:`~hybridnet_rl.solvers.base.Solver` and is available
by name through :func:`get_solver` (``"edf"``, ``"genetic"``, ``"cpsat"``, ``"cpsat-edf"``,
``"random"``, ``"edf-reference"``, and the learning-aware ``"cpsat-rounds"`` and
``"cpsat-rolling"``); each plans under the run's :class:`~hybridnet_rl.envs.RunSettings`
(``solver.settings``). ``hybridnet-search``, which runs a policy too, is a method of
:mod:`hybridnet_rl.methods`.
"""

from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.solvers import (  # noqa: F401
    cpsat,
    cpsat_edf,
    cpsat_rounds,
    edf,
    edf_reference,
    genetic,
    local_search,
    random,
    rolling,
)
from hybridnet_rl.solvers.base import SOLVERS, Solver, register_solver
from hybridnet_rl.solvers.cpsat import CPSATSolver, solve_cpsat
from hybridnet_rl.solvers.edf import EDFSolver, edf_schedule, effective_deadline
from hybridnet_rl.solvers.genetic import GeneticSolver
from hybridnet_rl.solvers.random import RandomSolver, random_schedule


def get_solver(name: str, settings: RunSettings | None = None, **kwargs) -> Solver:
    """Instantiate the solver registered under ``name`` for runs under ``settings``."""
    if name not in SOLVERS:
        raise KeyError(f"unknown solver {name!r}; choose from {sorted(SOLVERS)}")
    return SOLVERS[name](settings=settings, **kwargs)


__all__ = [
    "SOLVERS",
    "CPSATSolver",
    "EDFSolver",
    "GeneticSolver",
    "RandomSolver",
    "Solver",
    "SolverStatus",
    "edf_schedule",
    "effective_deadline",
    "get_solver",
    "random_schedule",
    "register_solver",
    "solve_cpsat",
]
