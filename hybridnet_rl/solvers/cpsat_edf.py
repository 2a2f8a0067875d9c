"""CP-SAT with EDF's schedule as its first incumbent and its fallback (``--method cpsat-edf``).

On 100-200-task problems CP-SAT with one worker often finds no schedule of its own within
seconds, while EDF has one in milliseconds. This method runs both and returns the better, so it
is never worse than EDF, and it is CP-SAT wherever CP-SAT finds something better.

EDF's schedule is not given to CP-SAT as a solution hint by default (``hint_edf``): without hint
repair (off by default, see ``repair_hint`` of :func:`~hybridnet_rl.solvers.cpsat.solve_cpsat`:
OR-Tools 9.15 can abort the process repairing one) CP-SAT kept the hinted schedule and found
worse ones than on its own (4 generated XL problems, 10 s: hinted 588 / 564 where unhinted
found 473 / 439; with repair 497 / 440).
"""

from __future__ import annotations

import math
import time

import torch
from tensordict import TensorDict

from hybridnet_rl.outcomes import SolverStatus, found_schedule
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import register_solver
from hybridnet_rl.solvers.cpsat import CPSATSolver
from hybridnet_rl.solvers.edf import EDFSolver


@register_solver("cpsat-edf")
class EDFFallbackCPSATSolver(CPSATSolver):
    """:class:`~hybridnet_rl.solvers.cpsat.CPSATSolver` with EDF's schedule as its fallback.

    Takes the same arguments, and ``hint_edf`` (give EDF's schedule to CP-SAT as a solution
    hint too; see the module's note on why it is off by default). Where EDF's schedule is
    feasible (on the planning durations, under the solver's semantics) and CP-SAT returns
    nothing better, EDF's schedule is the answer
    (status ``FEASIBLE``, or ``OPTIMAL`` where CP-SAT's bound proves it). ``solve_time`` and the
    incumbent log include EDF's time; the time limit applies to CP-SAT alone.
    """

    def __init__(self, *, hint_edf: bool = False, **kwargs) -> None:
        super().__init__(**kwargs)
        self.hint_edf = hint_edf

    def solve(self, td: TensorDict) -> TensorDict:
        b = td.batch_size[0]
        tic = time.perf_counter()
        edf = EDFSolver(settings=self.settings, duration_key=self.duration_key).solve(td)
        edf_res = evaluate_schedule(
            td, edf["action"], self.semantics, durations=planning_inputs(td, self.duration_key)
        )
        edf_seconds = (time.perf_counter() - tic) / b
        out = super().solve(td, hint=edf["action"] if self.hint_edf else None)
        mine = out["solver_incumbents"]
        mine[..., 0] += edf_seconds
        edf_ok = edf_res["feasible"]
        span = edf_res["makespan"].double()
        first = torch.stack(
            [torch.full_like(span, edf_seconds), span, torch.full_like(span, math.nan)], -1
        )
        log = torch.cat([torch.where(edf_ok[:, None], first, math.nan)[:, None], mine], 1)
        out["solver_incumbents"] = _improving(log)
        status, bound = out["solver_status"], out["solver_bound"]
        cpsat_span = _last_finite(mine[..., 1])
        keep_edf = edf_ok & ~(found_schedule(status) & (cpsat_span < span))
        out["action"][keep_edf] = edf["action"][keep_edf]
        proven = keep_edf & (span <= bound.double())
        edf_status = torch.where(proven, SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
        out["solver_status"] = torch.where(keep_edf, edf_status, status)
        out["solve_time"] = out["solve_time"] + edf_seconds
        return out


def _last_finite(values: torch.Tensor) -> torch.Tensor:
    """Per row, the smallest finite value (an incumbent log only improves), ``inf`` if none."""
    return torch.where(torch.isfinite(values), values, math.inf).amin(-1)


def _improving(log: torch.Tensor) -> torch.Tensor:
    """``log`` ``[B, T, 3]`` with every row that does not improve on the earlier ones set to
    ``nan``, so the log stays a list of improving incumbents."""
    span = torch.where(torch.isfinite(log[..., 1]), log[..., 1], math.inf)
    best_before = torch.cat(
        [torch.full_like(span[:, :1], math.inf), span.cummin(-1).values[:, :-1]], 1
    )
    return torch.where((span < best_before)[..., None], log, math.nan)
