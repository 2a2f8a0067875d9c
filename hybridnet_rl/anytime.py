"""Anytime benchmark: solution quality against wall time per problem, for every kind of method.

Which method to choose for a given time budget? On one problem set (one round, ``exact``
semantics by default) each method is run at a ladder of effort settings and every setting is a
point ``(wall seconds per problem, feasibility %, adjusted makespan, gap to CP-SAT's bound)``:

* **CP-SAT** (1 worker) with time limits from 0.1 s to ``max_time_limit``. One run at the
  largest limit gives the whole curve from its incumbent log (``solver_incumbents``, one
  ``(seconds, makespan, bound)`` row per improving solution): the point of limit ``t`` takes,
  per problem, the last incumbent found by ``t`` (its makespan as CP-SAT computed it) and
  ``min(t, the solve's wall time)`` as its time. That is what a run stopped at ``t`` would have
  had, up to timing noise (one worker searches deterministically).
* **GA** by generations, **EDF** once, every **policy** greedy and at best-of-K for K = 1, 2, 4,
  ... (K = 1 is one sampled schedule).

The gap is :func:`~hybridnet_rl.metrics.gap_to_optimum_pct` against CP-SAT's best proven lower
bound (from its longest run) instead of an optimum: an upper estimate of the true gap, exact
where CP-SAT proved optimality. Problems CP-SAT proves infeasible are left out of the gap.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl import metrics
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.fileio import save_figure
from hybridnet_rl.limits import EVAL_CHUNK
from hybridnet_rl.methods import build_method
from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.policies import POLICIES

#: CP-SAT time limits of the curve (seconds per problem), cut at ``max_time_limit``.
CPSAT_LIMITS: tuple[float, ...] = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0)
GA_GENERATIONS: tuple[int, ...] = (0, 1, 2, 5, 10, 20, 50, 100)
#: The policy-plus-search method, run at each of :data:`SEARCH_LIMITS` (seconds per problem).
SEARCH = "hybridnet-search"
SEARCH_LIMITS: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0)
#: Time budgets (seconds per problem) of the "best choice" table.
BUDGETS: tuple[float, ...] = (0.01, 0.1, 1.0, 10.0, 60.0)


@dataclass
class Point:
    """One effort setting of one method on one problem set."""

    method: str
    setting: str
    seconds: float  # mean wall time per problem
    feasibility_pct: float
    adjusted_makespan: float
    gap_to_bound_pct: float


@dataclass
class MethodSpec:
    """A method of the anytime benchmark: a solver or policy name, and a policy's checkpoint."""

    name: str
    checkpoint: str | None = None
    max_samples: int | None = None  # a policy's largest K (None: the benchmark's)

    @property
    def label(self) -> str:
        if self.name == SEARCH:  # apart from the policy row of the same checkpoint
            return SEARCH if self.checkpoint is None else f"{SEARCH} ({self.checkpoint})"
        return self.checkpoint or self.name

    @classmethod
    def parse(cls, text: str) -> MethodSpec:
        """``edf``, ``genetic``, ``cpsat`` or ``POLICY[:CHECKPOINT]``."""
        name, _, checkpoint = text.partition(":")
        return cls(name, checkpoint or None)


class _Recorder:
    """Passes calls to ``method`` and keeps the incumbent log each call wrote (chunk order)."""

    def __init__(self, method) -> None:
        self.method = method
        self.name = method.name
        self.settings = method.settings
        self.restrict_same_time = method.restrict_same_time
        self.incumbents: list[torch.Tensor] = []

    def __call__(self, td: TensorDict) -> TensorDict:
        td = self.method(td)
        self.incumbents.append(td["solver_incumbents"])
        return td


def _point(method: str, setting: str, result: RunResult, bound: torch.Tensor) -> Point:
    return _summary_point(
        method, setting, result.makespan, result.feasible, result.horizon, result.runtime_s, bound
    )


def _summary_point(method, setting, makespan, feasible, horizon, seconds, bound) -> Point:
    return Point(
        method=method,
        setting=setting,
        seconds=float(seconds.double().mean()),
        feasibility_pct=metrics.feasibility_pct(feasible),
        adjusted_makespan=metrics.adjusted_makespan(makespan, feasible, horizon),
        gap_to_bound_pct=metrics.gap_to_optimum_pct(makespan, feasible, horizon, bound),
    )


@dataclass
class CPSATRun:
    """CP-SAT's longest run: its results, best bounds ``[P, 1]`` and incumbent logs.

    ``bound`` is ``inf`` where CP-SAT proved the problem infeasible (no gap is taken there) and
    ``nan`` where it proved no positive bound; ``incumbents[p]`` is problem ``p``'s ``[T, 3]``
    log of ``(seconds, makespan, bound)`` (``nan`` rows are padding).
    """

    result: RunResult
    bound: torch.Tensor
    incumbents: list[torch.Tensor]


def run_cpsat(
    problems: TensorDict, time_limit: float, settings: RunSettings, run: Callable
) -> CPSATRun:
    """One CP-SAT run (1 worker) at ``time_limit``; ``run(method, problems, name)`` evaluates."""
    recorder = _Recorder(build_method("cpsat", settings, time_limit=time_limit, num_workers=1))
    result = run(recorder, problems, f"cpsat {time_limit:g}s", warm_up=False)
    infeasible = result.solver_status[:, :1] == SolverStatus.INFEASIBLE
    bound = result.bound[:, :1].double()
    # A bound of 0 (nothing proven yet, e.g. presolve still running at XXL) gives no gap.
    bound = torch.where(bound > 0, bound, math.nan)
    bound = torch.where(infeasible, math.inf, bound)
    logs = [row for chunk in recorder.incumbents for row in chunk]
    return CPSATRun(result, bound, logs)


def cached_cpsat(
    problems: TensorDict,
    time_limit: float,
    settings: RunSettings,
    run: Callable,
    cache_dir: str | Path | None,
) -> CPSATRun:
    """:func:`run_cpsat`, or its result stored in ``cache_dir`` by an earlier call on the same
    problems, limit and settings (CP-SAT's run dominates the benchmark's time, and it does
    not change when other methods are added). Wall times are those of the stored run."""
    if cache_dir is None:
        return run_cpsat(problems, time_limit, settings, run)
    # the reproduction's cache keys (imported here: only a cached run needs the paper wing)
    from hybridnet_rl.paper.runs import cache_key, problems_fingerprint

    payload = {
        "problems": problems_fingerprint(problems),
        "time_limit": float(time_limit),
        "settings": {k: v for k, v in asdict(settings).items() if k != "seed"},
    }
    path = Path(cache_dir) / f"anytime-cpsat-{cache_key(payload)}.pt"
    if path.is_file():
        stored = torch.load(path, weights_only=True)
        return CPSATRun(RunResult(**stored["result"]), stored["bound"], stored["incumbents"])
    longest = run_cpsat(problems, time_limit, settings, run)
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = {
        "result": longest.result.state(),
        "bound": longest.bound,
        "incumbents": longest.incumbents,
    }
    torch.save(stored, path)
    return longest


def cpsat_points(longest: CPSATRun, limits: Sequence[float]) -> list[Point]:
    """The CP-SAT curve, read off the incumbent logs of its longest run.

    The point of limit ``t`` takes, per problem, the makespan of the last incumbent found by
    ``t`` (none yet: infeasible) and ``min(t, the solve's wall time)`` as its time.
    """
    wall = longest.result.runtime_s[:, 0]
    points = []
    for limit in limits:
        makespan = torch.full_like(wall, math.nan)
        for p, log in enumerate(longest.incumbents):
            found = log[torch.isfinite(log[:, 0]) & (log[:, 0] <= limit)]
            if len(found):
                makespan[p] = found[-1, 1]
        points.append(
            _summary_point(
                "cpsat",
                f"{limit:g} s limit",
                makespan.unsqueeze(-1),
                torch.isfinite(makespan).unsqueeze(-1),
                longest.result.horizon,
                wall.clamp(max=limit).unsqueeze(-1),
                longest.bound,
            )
        )
    return points


def anytime_points(
    problems: TensorDict,
    methods: Sequence[MethodSpec],
    *,
    max_time_limit: float = 60.0,
    max_samples: int = 256,
    generations: Sequence[int] = GA_GENERATIONS,
    settings: RunSettings | None = None,
    progress: bool = False,
    log: Callable[[str], None] = print,
    cache_dir: str | Path | None = None,
) -> list[Point]:
    """Every point of every method on ``problems``, CP-SAT first.

    CP-SAT always runs (its bound anchors every gap), at the limits of :data:`CPSAT_LIMITS` up
    to ``max_time_limit``; policies run greedy and at K = 1, 2, 4, ... up to ``max_samples`` (or
    their own ``MethodSpec.max_samples``). Every run is one round under ``settings`` (default
    ``RunSettings()``, ``rounds`` set to 1). ``cache_dir``: reuse CP-SAT's run stored there
    (:func:`cached_cpsat`).
    """
    settings = (RunSettings() if settings is None else settings).replace(rounds=1)

    def run(
        method, batch, name: str, chunk_size: int = EVAL_CHUNK, warm_up: bool = True
    ) -> RunResult:
        if warm_up:  # first calls (TorchScript, allocator) are not the method's steady cost
            run_method(method, batch[:1], settings, chunk_size=chunk_size, progress=False)
        return run_method(
            method, batch, settings, name=name, chunk_size=chunk_size, progress=progress
        )

    limits = [t for t in CPSAT_LIMITS if t < max_time_limit] + [max_time_limit]
    longest = cached_cpsat(problems, max_time_limit, settings, run, cache_dir)
    points = cpsat_points(longest, limits)
    log("cpsat: done")
    for spec in methods:
        if spec.name == "cpsat":
            continue
        if spec.name == "genetic":
            for g in generations:
                result = run(build_method("genetic", settings, generations=g), problems, "ga")
                points.append(_point("genetic", f"{g} generations", result, longest.bound))
        elif spec.name in POLICIES:
            policy = {"checkpoint": spec.checkpoint}
            greedy = build_method(spec.name, settings, decode="greedy", **policy)
            result = run(greedy, problems, f"{spec.label} greedy")
            points.append(_point(spec.label, "greedy", result, longest.bound))
            k = 1
            while k <= (spec.max_samples or max_samples):
                method = build_method(spec.name, settings, samples=k, **policy)
                # Bound the rollouts held at once (chunk x K) to keep XXL within memory.
                result = run(method, problems, f"{spec.label} K={k}", max(1, min(50, 2048 // k)))
                points.append(_point(spec.label, f"K = {k}", result, longest.bound))
                k *= 2
        elif spec.name == SEARCH:
            for limit in [t for t in SEARCH_LIMITS if t <= max_time_limit]:
                method = build_method(
                    SEARCH, settings, checkpoint=spec.checkpoint, time_limit=limit
                )
                result = run(method, problems, f"{spec.label} {limit:g}s")
                points.append(_point(spec.label, f"{limit:g} s budget", result, longest.bound))
        else:
            result = run(build_method(spec.name, settings), problems, spec.name)
            points.append(_point(spec.name, "-", result, longest.bound))
        log(f"{spec.label}: done")
    return points


def best_choices(points: Sequence[Point], budgets: Sequence[float] = BUDGETS) -> list[tuple]:
    """Per budget: the point of lowest adjusted makespan among those within it (or None);
    on a tie the faster one."""
    out = []
    for budget in budgets:
        within = [p for p in points if p.seconds <= budget]
        best = min(within, key=lambda p: (p.adjusted_makespan, p.seconds)) if within else None
        out.append((budget, best))
    return out


def _num(value: float, fmt: str) -> str:
    return "–" if value is None or math.isnan(value) else fmt.format(value)


def markdown(points: Sequence[Point], title: str) -> str:
    """The points as a table, then the best choice per time budget."""
    lines = [
        f"### {title}",
        "",
        "| method | setting | s / problem | feasibility % | adjusted makespan | gap to bound % |",
        "|---|---|---|---|---|---|",
    ]
    for p in points:
        lines.append(
            f"| {p.method} | {p.setting} | {_num(p.seconds, '{:.3g}')} | "
            f"{_num(p.feasibility_pct, '{:.1f}')} | {_num(p.adjusted_makespan, '{:.1f}')} | "
            f"{_num(p.gap_to_bound_pct, '{:.1f}')} |"
        )
    lines += ["", "| budget (s / problem) | best choice | adjusted makespan | feasibility % |"]
    lines.append("|---|---|---|---|")
    for budget, p in best_choices(points):
        choice = "none fits" if p is None else f"{p.method} ({p.setting})"
        lines.append(
            f"| {budget:g} | {choice} | {_num(p and p.adjusted_makespan, '{:.1f}')} | "
            f"{_num(p and p.feasibility_pct, '{:.1f}')} |"
        )
    return "\n".join(lines)


def plot(points: Sequence[Point], path, title: str) -> None:
    """Adjusted makespan, gap to bound and feasibility against time per problem (log x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6))
    panels = (
        ("adjusted_makespan", "adjusted makespan (C = 1)"),
        ("gap_to_bound_pct", "gap to CP-SAT's bound (%)"),
        ("feasibility_pct", "feasibility (%)"),
    )
    methods = list(dict.fromkeys(p.method for p in points))
    for ax, (key, label) in zip(axes, panels, strict=True):
        for method in methods:
            mine = sorted((p for p in points if p.method == method), key=lambda p: p.seconds)
            xs = [max(p.seconds, 1e-5) for p in mine]
            ax.plot(xs, [getattr(p, key) for p in mine], marker="o", ms=3, label=method)
        ax.set_xscale("log")
        ax.set_xlabel("wall time per problem (s)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
