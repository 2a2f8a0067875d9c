"""Common solver interface and registry.

A solver reads a problem TensorDict batch and writes ``action`` (``[B, N, 2]`` int64, 0-based
``(task, agent)`` pairs in list order, padding rows ``-1``), so its schedules go through the same
evaluator, environment and metrics as a policy's. It also writes ``solver_status`` (``[B]``
int64, a :class:`~hybridnet_rl.outcomes.SolverStatus`), ``solver_bound`` (``[B]`` float, ``nan``
where unknown) and ``solve_time`` (``[B]`` float seconds).
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import torch
from tensordict import TensorDict

from hybridnet_rl.envs.settings import RunSettings


class Solver(abc.ABC):
    """Base class: ``solver(td)`` writes the solver keys into ``td`` and returns it.

    Args:
        settings: the run the solver plans for (default ``RunSettings()``); its semantics is
            what solvers that score schedules score under, its seed (0 when ``None``) seeds any
            randomness. The solver keeps no copy of either, and
            :func:`~hybridnet_rl.evaluation.run_method` refuses to score it under other settings.
        duration_key: the duration matrix the solver plans with. ``estimated_durations`` is what a
            scheduler may observe; pass ``durations`` only for a clairvoyant bound.
        restrict_same_time: the execution rule the solver's schedules are meant for: a
            later-listed task never starts before an earlier-listed one (the reference EDF and
            GA rule, :mod:`hybridnet_rl.problem.schedule`). Solvers that score schedules use it, and
            :func:`~hybridnet_rl.evaluation.run_method` executes them under it.
    """

    name: str = "solver"
    #: See ``restrict_same_time`` above; every solver has it (``run_method`` reads it).
    restrict_same_time: bool

    def __init__(
        self,
        settings: RunSettings | None = None,
        *,
        duration_key: str = "estimated_durations",
        restrict_same_time: bool = False,
    ) -> None:
        self.settings = RunSettings() if settings is None else settings
        self.duration_key = duration_key
        self.restrict_same_time = bool(restrict_same_time)

    @property
    def semantics(self) -> str:
        """The semantics of the run the solver plans for."""
        return self.settings.semantics

    @property
    def seed(self) -> int:
        """The run's seed (0 when ``None``)."""
        return self.settings.seed or 0

    @abc.abstractmethod
    def solve(self, td: TensorDict) -> TensorDict:
        """Return a TensorDict with at least ``action`` (and optionally the other solver keys)."""

    def __call__(self, td: TensorDict, **kwargs) -> TensorDict:
        """Solve ``td`` (``kwargs`` go to :meth:`solve`) and write every key it returns."""
        out = self.solve(td, **kwargs)
        b = td.batch_size[0]
        for key, default in (("solver_status", 0), ("solver_bound", float("nan"))):
            dtype = torch.int64 if key == "solver_status" else torch.float32
            td[key] = out.get(key, torch.full((b,), default, dtype=dtype))
        td["solve_time"] = out.get("solve_time", torch.full((b,), float("nan")))
        for key in out.keys():
            td[key] = out[key]
        return td


SOLVERS: dict[str, type[Solver]] = {}


def register_solver(name: str) -> Callable[[type[Solver]], type[Solver]]:
    """Class decorator that makes a solver available to
    :func:`~hybridnet_rl.solvers.get_solver` under ``name``."""

    def wrap(cls: type[Solver]) -> type[Solver]:
        if name in SOLVERS:
            raise ValueError(f"solver {name!r} is registered twice")
        cls.name = name
        SOLVERS[name] = cls
        return cls

    return wrap
