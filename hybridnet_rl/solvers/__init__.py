"""Solvers: EDF, the genetic algorithm, CP-SAT, random schedules and the reference EDF.

Every solver shares the interface of :class:`~hybridnet_rl.solvers.base.Solver` and is available
by name through :func:`get_solver` (``"edf"``, ``"genetic"``, ``"cpsat"``, ``"cpsat-edf"``,
``"random"``, ``"edf-reference"``, ``"hybridnet-search"``, ``"hybridnet-learning"``).
"""

from hybridnet_rl.solvers import (  # noqa: F401
    cpsat,
    cpsat_edf,
    edf,
    edf_reference,
    genetic,
    learning,
    local_search,
    random,
    search,
)
from hybridnet_rl.solvers.base import SOLVERS, Solver, SolverStatus, get_solver, register_solver
from hybridnet_rl.solvers.cpsat import CPSATSolver, solve_cpsat
from hybridnet_rl.solvers.edf import EDFSolver, edf_schedule, effective_deadline
from hybridnet_rl.solvers.genetic import GeneticSolver
from hybridnet_rl.solvers.random import RandomSolver, random_schedule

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
