"""Learning-aware anchors benchmark: does planning for the humans' learning beat the per-round
optimum over R rounds, and by how much at most?

On generated problems whose humans learn (generator ``learning="gradual"`` by default, exact
semantics), each scale and episode length ``R`` gets one row per method of a method list:

* ``cpsat`` (**myopic CP-SAT**): each round optimal for its current estimates, blind to later
  rounds; ``edf``; ``hybridnet`` (the shipped generalist, myopic too);
* ``cpsat-rounds``: one CP-SAT model over all ``R`` rounds, with its proven bound on the total;
* ``cpsat-rolling``: plans the remaining rounds each round, executes the first;
* any other registered method (a learning-aware policy) by name;
* the **learning lower bound**: per round CP-SAT with every pair practised in every earlier round.

Methods that plan for a number of rounds (those taking ``horizon``) are run once per ``R``; the
myopic ones once over the longest ``R``, whose first rounds are the shorter episodes (no myopic
method observes the episode length). A budget table runs ``cpsat-rounds`` at several time
limits on the first problems of each scale. Writes ``learning_anchors.md`` and per (scale,
``R``) a PNG of the mean adjusted makespan and of the share of tasks given to humans per round.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl import metrics
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.fileio import save_figure, write_text
from hybridnet_rl.methods.build import _accepted, build_method
from hybridnet_rl.paper.learning import _round_values, learning_bound
from hybridnet_rl.paper.runs import Runner, cache_key, fingerprint, problems_fingerprint
from hybridnet_rl.paper.tables import simple_table
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.spec import LC_KEYS, problem_batch
from hybridnet_rl.solvers.base import SOLVERS

RESULTS_FILE = "learning_anchors.md"
BOUND = "learning lower bound"
MYOPIC = "cpsat"
JOINT = "cpsat-rounds"
LABELS = {
    "cpsat": "myopic CP-SAT",
    "cpsat-rounds": "cpsat-rounds (joint)",
    "cpsat-rolling": "cpsat-rolling (rolling horizon)",
    "hybridnet": "hybridnet (generalist, myopic)",
    "edf": "EDF",
}


@dataclass(frozen=True)
class AnchorSettings:
    """Sizes and options of the anchors benchmark.

    Args:
        scales: ``(preset, problem count)`` per scale.
        seed: generator seed.
        rounds: episode lengths.
        methods: rows, by registered method name.
        learning: the generator's learning curves (``gradual`` or ``reference``).
        stochastic, estimator_noise: stochastic humans and the noisy estimator (methods then
            plan on the estimates; the lower bound stays the deterministic one).
        time_limit: seconds per problem of ``cpsat-rounds`` (the whole joint model).
        rolling_time_limit: seconds per problem and round of ``cpsat-rolling``.
        myopic_time_limit: seconds per problem and round of myopic CP-SAT and the lower bound.
        samples: K of the policies' best-of-K.
        budgets: time limits of the ``cpsat-rounds`` budget table (empty: no table).
        budget_problems: how many problems per scale the budget table runs.
        budget_rounds: ``R`` of the budget table.
    """

    scales: tuple[tuple[str, int], ...] = (("small", 20), ("medium", 20))
    seed: int = 0
    rounds: tuple[int, ...] = (4, 10)
    methods: tuple[str, ...] = ("cpsat", "cpsat-rounds", "cpsat-rolling", "hybridnet", "edf")
    learning: str = "gradual"
    stochastic: bool = False
    estimator_noise: bool = False
    time_limit: float = 10.0
    rolling_time_limit: float = 2.0
    myopic_time_limit: float = 10.0
    samples: int = 16
    budgets: tuple[float, ...] = (1.0, 10.0, 60.0)
    budget_problems: int = 3
    budget_rounds: int = 4


@dataclass
class Cell:
    """One method's run at one scale: its result and, for a planner, its plans."""

    result: RunResult
    plans: list[dict] = field(default_factory=list)


def plans_rounds(name: str) -> bool:
    """Whether method ``name`` plans for a number of rounds (takes ``horizon``)."""
    return name in SOLVERS and "horizon" in _accepted(SOLVERS[name])


def _run(name, problems, settings, options, cache: Path | None) -> Cell:
    """Run one method (its plans kept), reusing a cached run of the same key: the method, its
    options, the problems (their learning curves too) and every run setting."""
    path = None
    if cache is not None:
        payload = {
            "method": name,
            "options": options,
            "problems": problems_fingerprint(problems),
            "curves": fingerprint(*(problems[k] for k in LC_KEYS)),
            "settings": asdict(settings),
        }
        path = cache / f"{cache_key(payload)}.pt"
        if path.is_file():
            state = torch.load(path, weights_only=False)
            return Cell(RunResult(**state["result"]), state["plans"])
    method = build_method(name, settings, warn_ignored=False, **options)
    result = run_method(method, problems, settings, name=name, progress=False)
    cell = Cell(result, list(getattr(method, "plan_log", [])))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"result": result.state(), "plans": cell.plans}, path)
    return cell


def _options(name: str, s: AnchorSettings, rounds: int) -> dict:
    if name == JOINT:
        return {"time_limit": s.time_limit, "horizon": rounds}
    if plans_rounds(name):
        return {"time_limit": s.rolling_time_limit, "horizon": rounds}
    if name in SOLVERS and "time_limit" in _accepted(SOLVERS[name]):
        return {"time_limit": s.myopic_time_limit}
    return {"samples": s.samples}


def round_values(result: RunResult, rounds: int) -> torch.Tensor:
    """``[P, rounds]`` adjusted makespans (the horizon where infeasible)."""
    return _round_values(result)[:, :rounds]


def human_share(result: RunResult, problems: TensorDict, rounds: int) -> torch.Tensor:
    """``[rounds]`` share (%) of the listed tasks each round gave to a human, over problems."""
    action = result.action[:, :rounds]
    task, agent = action[..., 0], action[..., 1]
    listed = task >= 0
    is_human = problems["is_human"].unsqueeze(1).expand(-1, action.shape[1], -1)
    human = listed & is_human.gather(2, agent.clamp(min=0))
    return 100.0 * human.sum((0, 2)).double() / listed.sum((0, 2)).clamp(min=1).double()


def run_anchors_benchmark(
    settings: AnchorSettings | None = None,
    out: str | Path = "benchmarks/results",
    cache: str | Path | None = None,
    log=print,
) -> dict:
    """Run the benchmark, write ``learning_anchors.md`` (and its PNGs); returns the tables."""
    torch.set_num_threads(1)
    s = settings or AnchorSettings()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else None
    tic = time.perf_counter()
    run = RunSettings(
        rounds=max(s.rounds), stochastic=s.stochastic, estimator_noise=s.estimator_noise, seed=0
    )
    tables, budgets = {}, {}
    for preset, count in s.scales:
        gen = get_generator(preset, learning=s.learning, seed=s.seed)
        problems = problem_batch(gen.sample(count))
        longest = {}
        for name in s.methods:
            if not plans_rounds(name):
                log(f"anchors: {preset} {name}, {max(s.rounds)} rounds")
                opts = _options(name, s, max(s.rounds))
                longest[name] = _run(name, problems, run, opts, cache and cache / preset)
        log(f"anchors: {preset} learning lower bound")
        bound = learning_bound(problems, max(s.rounds), s.myopic_time_limit, Runner(cache))
        bound_values = torch.cat([round_values(b, 1) for b in bound], 1)
        for rounds in s.rounds:
            cells = {}
            for name in s.methods:
                if plans_rounds(name):
                    log(f"anchors: {preset} {name}, {rounds} rounds")
                    opts = _options(name, s, rounds)
                    cell = _run(
                        name, problems, run.replace(rounds=rounds), opts, cache and cache / preset
                    )
                    cells[name] = cell
                else:
                    cells[name] = longest[name]
            tables[preset, rounds] = _table(cells, bound_values, problems, rounds)
            _plot(
                tables[preset, rounds],
                preset,
                rounds,
                out / f"learning_anchors_{preset}_R{rounds}.png",
            )
        if s.budgets and JOINT in s.methods:
            sub = problems[: s.budget_problems]
            for limit in s.budgets:
                log(f"anchors: {preset} budget {limit:g} s")
                opts = {"time_limit": float(limit), "horizon": s.budget_rounds}
                cell = _run(
                    JOINT,
                    sub,
                    run.replace(rounds=s.budget_rounds),
                    opts,
                    cache and cache / preset / "budget",
                )
                budgets[preset, limit] = _row(
                    cell, round_values(cell.result, s.budget_rounds), sub, s.budget_rounds
                )
    elapsed = time.perf_counter() - tic
    text = anchors_markdown(s, tables, budgets, elapsed)
    write_text(out / RESULTS_FILE, text)
    summary = {f"{p} R={r}": t for (p, r), t in tables.items()}
    write_text(out / "learning_anchors.json", json.dumps(summary, indent=1, default=float))
    log(f"wrote {out / RESULTS_FILE} ({elapsed / 60:.1f} min)")
    return summary


def _row(cell: Cell, values: torch.Tensor, problems: TensorDict, rounds: int) -> dict:
    res = cell.result
    row = {
        "total": values.sum(1).mean().item(),
        "feasibility_pct": metrics.feasibility_pct(res.feasible[:, :rounds]),
        "per_round_value": values.mean(0).tolist(),
        "human_share_pct": human_share(res, problems, rounds).tolist(),
        "runtime_s": res.runtime_s[:, :rounds].sum(1).mean().item(),
    }
    if cell.plans:  # plans that played the myopic plan or EDF (the joint search failed)
        fell_back = sum(p.get("fallback", False) for p in cell.plans)
        row["fallback_pct"] = 100.0 * fell_back / len(cell.plans)
    first = [p for p in cell.plans if p["round"] == 0 and p["rounds_planned"] == rounds]
    if first and res.method == JOINT:  # the joint plan's proof covers the whole episode
        bounds = [p["bound"] for p in first]
        row["proven_optimal_pct"] = 100.0 * sum(p["optimal"] for p in first) / len(first)
        row["bound_total"] = (
            sum(bounds) / len(bounds) if all(math.isfinite(b) for b in bounds) else math.nan
        )
    return row


def _table(cells, bound_values, problems, rounds) -> dict:
    table = {
        name: _row(cell, round_values(cell.result, rounds), problems, rounds)
        for name, cell in cells.items()
    }
    if MYOPIC in cells:  # per problem: how many totals beat, tie or lose to myopic CP-SAT's
        base = round_values(cells[MYOPIC].result, rounds).sum(1)
        for name, cell in cells.items():
            diff = round_values(cell.result, rounds).sum(1) - base
            table[name]["vs_myopic_problems"] = [
                int((diff < -1e-6).sum()),
                int((diff.abs() <= 1e-6).sum()),
                int((diff > 1e-6).sum()),
            ]
    values = bound_values[:, :rounds]
    table[BOUND] = {
        "total": values.sum(1).mean().item(),
        "per_round_value": values.mean(0).tolist(),
    }
    return table


def _plot(table: dict, preset: str, rounds: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    x = list(range(1, rounds + 1))
    for name, row in table.items():
        style = "k--" if name == BOUND else "-o"
        left.plot(x, row["per_round_value"], style, label=LABELS.get(name, name))
        if "human_share_pct" in row:
            right.plot(x, row["human_share_pct"], "-o", label=LABELS.get(name, name))
    left.set(xlabel="round", ylabel="mean adjusted makespan", title="makespan per round")
    right.set(xlabel="round", ylabel="% of tasks given to humans", title="human share per round")
    left.legend(fontsize=7)
    fig.suptitle(f"{preset}, R = {rounds}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def anchors_markdown(s: AnchorSettings, tables: dict, budgets: dict, elapsed: float) -> str:
    """The text of ``learning_anchors.md``."""
    scale = ", ".join(f"{n} `{p}`" for p, n in s.scales)
    mode = (
        "stochastic humans, noisy estimator"
        if s.stochastic or s.estimator_noise
        else ("deterministic humans, exact estimates")
    )
    if s.stochastic != s.estimator_noise:
        mode = f"stochastic humans {s.stochastic}, estimator noise {s.estimator_noise}"
    parts = [
        "# Learning-aware anchors: planning for the humans' learning over R rounds",
        "",
        f"Generated by `python benchmarks/learning_rounds.py` in {elapsed / 60:.1f} min on a "
        f"shared machine (time limits are wall-clock, so a loaded machine proves less). "
        f"Scale: {scale} problems (generator `learning={s.learning!r}`, seed {s.seed}), exact "
        f"semantics, {mode}. Value of a round: its makespan, or the horizon when infeasible "
        f"(adjusted makespan). `cpsat-rounds`: {s.time_limit:g} s per problem for the whole "
        f"joint model; `cpsat-rolling`: {s.rolling_time_limit:g} s per problem and round; myopic "
        f"CP-SAT and the lower bound: {s.myopic_time_limit:g} s per problem and round; policies "
        f"best-of-{s.samples}. Myopic rows are one run of R = {max(s.rounds)} (shorter episodes "
        "are its first rounds); planners are run per R. `bound` is the mean of cpsat-rounds' "
        "proven lower bounds on each problem's total; `gain bound` the most any schedule can gain "
        "over myopic CP-SAT by that proof; `fallback plans` the share of the planners' plans "
        "whose joint search failed (no plan, or none better than its myopic hint), which then "
        "played the myopic CP-SAT plan, or EDF where that had none; `better / equal / worse` "
        "counts the problems whose total beats, ties or loses to myopic CP-SAT's. The learning "
        "lower bound lets every human practise every task in every round (loose).",
        "",
    ]
    for (preset, rounds), table in tables.items():
        base = table[MYOPIC]["total"] if MYOPIC in table else math.nan
        head = [
            "method",
            "total",
            "vs myopic %",
            "feasibility %",
            "proven optimal %",
            "bound",
            "gain bound %",
            "fallback plans %",
            "better / equal / worse than myopic",
            "runtime s / problem",
        ]
        rows = []
        for name, row in table.items():
            bound = row.get("bound_total", math.nan)
            cells = [
                LABELS.get(name, name),
                f"{row['total']:.1f}",
                f"{100 * (row['total'] - base) / base:+.2f}",
                f"{row['feasibility_pct']:.1f}" if "feasibility_pct" in row else "",
                f"{row['proven_optimal_pct']:.0f}" if "proven_optimal_pct" in row else "",
                f"{bound:.1f}" if math.isfinite(bound) else "",
                f"{100 * (base - bound) / base:.2f}" if math.isfinite(bound) else "",
                f"{row['fallback_pct']:.0f}" if "fallback_pct" in row else "",
                " / ".join(map(str, row["vs_myopic_problems"]))
                if "vs_myopic_problems" in row and name != MYOPIC
                else "",
                f"{row['runtime_s']:.2f}" if "runtime_s" in row else "",
            ]
            rows.append(cells)
        per_round = [
            [LABELS.get(n, n)] + [f"{v:.1f}" for v in r["per_round_value"]]
            for n, r in table.items()
        ]
        share = [
            [LABELS.get(n, n)] + [f"{v:.0f}" for v in r["human_share_pct"]]
            for n, r in table.items()
            if "human_share_pct" in r
        ]
        rh = ["method"] + [f"round {i + 1}" for i in range(rounds)]
        parts += [
            f"## {preset}, R = {rounds}",
            "",
            simple_table(head, rows),
            "",
            "Mean adjusted makespan per round:",
            "",
            simple_table(rh, per_round),
            "",
            "Share of tasks given to humans per round (%):",
            "",
            simple_table(rh, share),
            "",
            f"![{preset} R = {rounds}](learning_anchors_{preset}_R{rounds}.png)",
            "",
        ]
    if budgets:
        head = ["scale", "time limit s", "total", "proven optimal %", "bound", "runtime s"]
        rows = [
            [
                p,
                f"{t:g}",
                f"{r['total']:.1f}",
                f"{r.get('proven_optimal_pct', math.nan):.0f}",
                f"{r.get('bound_total', math.nan):.1f}",
                f"{r['runtime_s']:.1f}",
            ]
            for (p, t), r in budgets.items()
        ]
        parts += [
            f"## cpsat-rounds by time budget (first {s.budget_problems} problems per scale, "
            f"R = {s.budget_rounds})",
            "",
            simple_table(head, rows),
            "",
        ]
    parts += ["Settings: `" + json.dumps(asdict(s)) + "`", ""]
    return "\n".join(parts)
