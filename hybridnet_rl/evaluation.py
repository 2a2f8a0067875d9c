"""Run any method on a problem batch through the multi-round environment; collect results.

This is the single evaluation path of the CLI, the benchmarks and the trainer's validation:
problems -> :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` -> method -> evaluator ->
:mod:`hybridnet_rl.metrics`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from hybridnet_rl import metrics
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.limits import EVAL_CHUNK
from hybridnet_rl.outcomes import (
    GAVE_UP,
    OUTCOMES,
    Outcome,
    SolverStatus,
    classify,
    gave_up,
    no_schedule,
)


@dataclass
class RunResult:
    """Per (problem, round) results of one method; tensors are ``[P, R, ...]``."""

    method: str
    makespan: torch.Tensor
    feasible: torch.Tensor
    num_executed: torch.Tensor
    failure: torch.Tensor
    solver_status: torch.Tensor
    runtime_s: torch.Tensor
    action: torch.Tensor
    start_time: torch.Tensor
    finish_time: torch.Tensor
    horizon: torch.Tensor  # [P, 1]
    realized_durations: torch.Tensor  # [P, R, N, M]: what each round executed with
    bound: torch.Tensor | None = None  # [P, R]: the solver's proven makespan bound, nan if none

    def __post_init__(self) -> None:
        if self.bound is None:  # results saved before bounds were recorded
            self.bound = torch.full(self.makespan.shape, math.nan, dtype=torch.float64)

    def state(self) -> dict:
        """Every field by name, as ``RunResult(**state)`` rebuilds it (cache files)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def outcome(self) -> torch.Tensor:
        """The :class:`~hybridnet_rl.outcomes.Outcome` code per (problem, round)."""
        return classify(self.feasible, self.solver_status)

    @property
    def optimal(self) -> torch.Tensor:
        """Where the executed schedule is proven optimal (solver says so and it is feasible)."""
        return self.outcome() == Outcome.OPTIMAL

    def gave_up_note(self) -> str:
        """``""``, or how many executions the solver gave up on and why (for printed lines)."""
        status = self.solver_status
        if not gave_up(status).any():
            return ""
        reasons = ", ".join(
            f"{int((status == code).sum())} {why}"
            for code, why in GAVE_UP.items()
            if (status == code).any()
        )
        count = int(gave_up(status).sum())
        return f"{self.method} gave up on {count} of {status.numel()} ({reasons})"

    def optimum(self) -> torch.Tensor:
        """Per execution: the makespan where proven optimal, ``inf`` where infeasible, else nan."""
        value = torch.full_like(self.makespan, math.nan, dtype=torch.float64)
        value = torch.where(self.optimal, self.makespan.double(), value)
        return torch.where(self.solver_status == SolverStatus.INFEASIBLE, math.inf, value)

    def summary(self, optimum: torch.Tensor | None = None) -> dict[str, float]:
        """All metrics (:func:`hybridnet_rl.metrics.summarize`); gaps against ``optimum``."""
        solvable = None if optimum is None else ~torch.isinf(optimum)
        return metrics.summarize(
            self.makespan,
            self.feasible,
            self.horizon,
            runtime_s=self.runtime_s,
            outcome=self.outcome(),
            optimum=optimum,
            solvable=solvable,
            bound=self.bound,
        )

    def round_result(self, r: int) -> TensorDict:
        """Round ``r``'s evaluation as a ``[P]`` TensorDict (the evaluator's keys)."""
        keys = ("start_time", "finish_time", "feasible", "failure", "makespan", "num_executed")
        return TensorDict(
            {key: getattr(self, key)[:, r] for key in keys}, batch_size=[self.makespan.shape[0]]
        )

    def records(self, names: list[str]) -> list[dict]:
        """One JSON-ready dict per (problem, round); task ids 1-based, agents 0-based.

        ``status`` is the execution's outcome (:data:`~hybridnet_rl.outcomes.OUTCOMES`), and
        ``optimal`` is true where it is ``optimal`` (kept as a flag of its own); ``bound`` is the
        solver's proven lower bound on the makespan (``None`` where it has none). Where a solver
        returned no schedule, ``makespan`` is ``None`` and ``schedule`` empty.
        """
        out = []
        status = self.outcome()
        value = metrics.execution_value(self.makespan, self.feasible, self.horizon)
        optimal = self.optimal
        for p, name in enumerate(names):
            for r in range(self.makespan.shape[1]):
                pairs = [[t + 1, a] for t, a in self.action[p, r].tolist() if t >= 0]
                makespan, bound = float(self.makespan[p, r]), float(self.bound[p, r])
                out.append(
                    {
                        "id": name,
                        "round": r,
                        "status": OUTCOMES[int(status[p, r])],
                        "optimal": bool(optimal[p, r]),
                        "makespan": None if math.isnan(makespan) else makespan,
                        "bound": bound if math.isfinite(bound) else None,
                        "adjusted_makespan": float(value[p, r]),
                        "runtime_s": float(self.runtime_s[p, r]),
                        "schedule": pairs if math.isfinite(makespan) else [],
                    }
                )
        return out


@runtime_checkable
class Method(Protocol):
    """What :func:`run_method` runs: solvers and :class:`~hybridnet_rl.methods.PolicyMethod`."""

    name: str
    #: The run's settings the method was built for and plans under.
    settings: RunSettings
    #: The execution rule the method's schedules are meant for (see ``Solver``).
    restrict_same_time: bool

    def __call__(self, td: TensorDict) -> TensorDict:
        """Write ``action`` (and optionally the solver keys) into ``td`` and return it."""


def run_method(
    method: Method,
    problems: TensorDict,
    settings: RunSettings | None = None,
    *,
    name: str | None = None,
    chunk_size: int = EVAL_CHUNK,
    progress: bool = False,
    device: torch.device | str = "cpu",
    ray: str | None = None,
) -> RunResult:
    """Solve every problem for ``settings.rounds`` rounds (learning between rounds as the env
    defines), each chunk in a :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` with
    ``settings``.

    Problems are processed in chunks of ``chunk_size`` (one progress-bar tick each); chunk
    ``lo:`` gets seed ``settings.seed + lo`` (``settings.seed`` ``None`` counts as 0, so runs
    are reproducible). A method whose ``restrict_same_time`` is on (the reference dispatcher)
    is executed under that reference rule, as the reference evaluated it. The runtime of a
    chunk is shared equally by its problems, unless the method reports its own per-problem
    ``solve_time``. Envs (and so the evaluator) run on ``device``; the results come back on
    the CPU. ``progress=True`` shows a progress bar (library calls are quiet by default; the
    command line turns it on).

    With ``ray`` (a Ray address, see :func:`hybridnet_rl.distributed_ray.connect`; the ``ray``
    extra) the same chunks run on the cluster's CPUs with the same seeds, so the results are
    the local run's; a method that carries a random stream across chunks is refused
    (``ValueError``, :func:`~hybridnet_rl.distributed_ray.carries_random_state`).
    """
    if not isinstance(method, Method):
        raise TypeError(
            f"run_method runs a Method (a Solver, or a PolicyMethod around a policy) with a name "
            f"and a restrict_same_time rule, not a {type(method).__name__}"
        )
    settings = RunSettings() if settings is None else settings
    check_planned_for(method, settings)
    name = name or method.name
    rule = settings.restrict_same_time or method.restrict_same_time
    settings = settings.replace(restrict_same_time=rule)
    total = problems.batch_size[0]
    starts = range(0, total, chunk_size)
    if ray is not None and torch.device(device).type != "cpu":
        raise ValueError(f"ray: the workers run on their CPUs, not on device {device}")
    bar = tqdm(
        total=total * settings.rounds, desc=name, unit="run", disable=not progress, leave=False
    )
    if ray is None:
        chunks = [
            solve_chunk(method, problems, settings, lo, chunk_size, device, bar) for lo in starts
        ]
    else:
        from hybridnet_rl.distributed_ray import check_spreadable, map_chunks  # the ray extra

        check_spreadable(method)
        tasks = {lo: (lo, chunk_size, "cpu") for lo in starts}
        shared = (method, problems, settings)
        runs = lambda chunk: bar.update(chunk["makespan"].numel())  # noqa: E731  (P x R runs)
        out = dict(map_chunks(solve_chunk, shared, tasks, ray, "the chunk from problem", runs))
        chunks = [out[lo] for lo in starts]
    bar.close()
    fields = {key: torch.cat([c[key] for c in chunks]) for key in chunks[0]}
    return RunResult(method=name, horizon=problems["horizon"].unsqueeze(-1), **fields)


def solve_chunk(
    method: Method,
    problems: TensorDict,
    settings: RunSettings,
    lo: int,
    chunk_size: int,
    device: torch.device | str = "cpu",
    bar=None,
) -> dict[str, torch.Tensor]:
    """:func:`run_method`'s chunk ``problems[lo : lo + chunk_size]``, in an env seeded with
    ``settings.seed + lo``; ``[P, R, ...]`` tensors on the CPU (``bar`` counts runs)."""
    part = problems[lo : lo + chunk_size]
    chunk_settings = settings.replace(seed=(settings.seed or 0) + lo)
    env = MultiRoundSchedulingEnv(problems=part, settings=chunk_settings, device=device)
    return _run_chunk(method, env, part, settings.rounds, bar)


def check_planned_for(method: Method, settings: RunSettings) -> None:
    """Refuse (``ValueError``, one line) a method built for other settings than ``settings``:
    it would plan under one semantics or seed and be scored under another."""
    if method.settings == settings:
        return
    differ = [
        f"{f.name} {getattr(method.settings, f.name)!r} vs {getattr(settings, f.name)!r}"
        for f in fields(settings)
        if getattr(method.settings, f.name) != getattr(settings, f.name)
    ]
    raise ValueError(
        f"{method.name} was built for other run settings than it is run under "
        f"({', '.join(differ)}); build it from the run's RunSettings"
    )


def _run_chunk(method, env, part, rounds, bar) -> dict[str, torch.Tensor]:
    td = env.reset()
    per_round = []
    b = part.batch_size[0]
    for _ in range(rounds):
        start = time.perf_counter()
        td = method(td)
        elapsed = time.perf_counter() - start
        dev = td.device
        status = td.get("solver_status", torch.zeros(b, dtype=torch.int64, device=dev))
        solve_time = td.get("solve_time", torch.full((b,), math.nan, device=dev))
        bound = td.get("solver_bound", torch.full((b,), math.nan, device=dev))
        runtime = torch.where(torch.isfinite(solve_time), solve_time, elapsed / b)
        stepped = env.step(td)
        nxt = stepped["next"]
        # A solver without a schedule of its own (infeasible, gave up) fills ``action`` with a
        # stand-in schedule; whatever that stand-in scores is not the solver's and is dropped.
        none = no_schedule(status)
        nan = torch.tensor(math.nan, device=dev)
        per_round.append(
            {
                "makespan": torch.where(none, nan, nxt["makespan"]),
                "feasible": nxt["feasible"] & ~none,
                "num_executed": nxt["num_executed"].masked_fill(none, 0),
                "failure": nxt["failure"],
                "solver_status": status.clone(),
                "runtime_s": runtime.double(),
                "action": td["action"].clone(),
                "start_time": nxt["start_time"].masked_fill(none[:, None], math.nan),
                "finish_time": nxt["finish_time"].masked_fill(none[:, None], math.nan),
                "realized_durations": nxt["realized_durations"],
                "bound": bound.double().clone(),
            }
        )
        td = nxt.exclude("reward", "done", "terminated")
        if bar is not None:
            bar.update(b)
    return {key: torch.stack([r[key] for r in per_round], 1).cpu() for key in per_round[0]}
