"""Learning benchmark (beyond the paper): does reasoning about human learning pay off?

Multi-round episodes on problems whose humans really learn (generator ``learning="gradual"``,
exact semantics, deterministic durations): every executed (task, human) pair makes that human
faster at that task in later rounds. Compared per round and over the episode:

* **myopic CP-SAT**: optimal in each round for the current durations, blind to the future;
* **EDF**: the deadline-aware list scheduler, re-run each round;
* **HybridNet**: the checkpoint trained on this setting when one exists, and beside it a shipped
  one trained without learning, each labelled with what it was trained on;
* **HybridNet generalist** (``hybridnet``, myopic best-of-K) and **hybridnet-learning** (the
  generalist's samples ranked by their value over the rounds left,
  :mod:`hybridnet_rl.solvers.learning`), which plans for the episode's length: it is run once
  per reported length ``R`` with ``horizon = R``;
* **learning lower bound**: CP-SAT on the durations every human would have after practising
  every task in every earlier round (``r`` repetitions in round ``r``). Durations never grow
  with practice and the earliest-start makespan is monotone in the durations, so no method can
  do better in round ``r``: the gap between the myopic optimum and this bound is the most any
  learning-aware scheduler could gain.

No myopic method observes the episode length, so their ``R = 4`` episode is exactly the first 4
rounds of the ``R = 10`` one; both are reported from one 10-round run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl import metrics
from hybridnet_rl.checkpoints import CHECKPOINT_DIR
from hybridnet_rl.constants import EXACT
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult
from hybridnet_rl.fileio import save_figure, write_text
from hybridnet_rl.paper.experiments import status_counts
from hybridnet_rl.paper.runs import Runner, clairvoyant_optimum, elapsed_note
from hybridnet_rl.paper.settings import DEFAULT_CHECKPOINTS, RunSpec, find_checkpoint
from hybridnet_rl.paper.tables import simple_table, stat_cell
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.humans import expected_durations, human_cells
from hybridnet_rl.problem.spec import problem_batch

RESULTS_FILE = "learning_rounds.md"
#: Humans must really learn, which the reference semantics never lets them do.
SETTINGS = RunSettings(semantics=EXACT)
BOUND = "learning lower bound"
MYOPIC = "myopic CP-SAT"
GENERALIST = "HybridNet `hybridnet` (the generalist, myopic)"
AWARE = "hybridnet-learning (generalist samples ranked over the rounds left)"


@dataclass(frozen=True)
class LearningSettings:
    """Sizes of the learning benchmark.

    Args:
        preset: generator scale (with ``learning="gradual"``).
        problems, seed: how many problems and the generator seed.
        rounds: episode lengths reported (all read from one run of the longest).
        samples: K of HybridNet's best-of-K.
        cpsat_time_limit: seconds per problem and round of CP-SAT (myopic and bound).
    """

    preset: str = "medium"
    problems: int = 100
    seed: int = 0
    rounds: tuple[int, ...] = (4, 10)
    samples: int = 16
    cpsat_time_limit: float = 20.0


@dataclass
class LearningResults:
    """Everything ``learning_rounds.md`` reports.

    Attributes:
        settings: sizes of the run.
        quick: whether this was the quick (CI) mode.
        results: per method (myopic CP-SAT, EDF, HybridNet rows) its ``max(rounds)``-round run.
        planned: per episode length, the runs of the methods that plan for it (their horizon).
        bound: per round, the learning lower bound's CP-SAT run.
        summary: per episode length, per method (and the bound) the totals of
            :func:`_summaries`.
        durations: per method, ``[R]`` mean duration of the human tasks it executed.
        aware: whether a learning-aware (gradual-trained) checkpoint is among the rows.
        fallback_label: without one, the label of the row that stands in for it (or ``None``).
        timing: how long the run took (one line).
    """

    settings: LearningSettings
    quick: bool
    results: dict[str, RunResult]
    planned: dict[int, dict[str, RunResult]]
    bound: list[RunResult]
    summary: dict[int, dict[str, dict[str, float]]]
    durations: dict[str, torch.Tensor]
    aware: bool
    fallback_label: str | None
    timing: str


QUICK_LEARNING = LearningSettings(
    preset="small", problems=4, rounds=(2, 3), samples=2, cpsat_time_limit=2.0
)


def _training_setting(path: Path) -> str:
    """``gradual learning, exact semantics`` from a checkpoint's ``train_config``."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    env = (state.get("train_config") or {}).get("env") or {}
    if not env:
        return "training setting not recorded"
    learning = (env.get("generator") or {}).get("learning", "reference")
    stochastic = ", stochastic" if env.get("stochastic") else ""
    return f"trained on {learning} learning, {env.get('semantics', '?')} semantics{stochastic}"


def pick_policies(preset: str, mapping: dict[str, str]) -> list[tuple[Path, str, bool]]:
    """(checkpoint, label, learning-aware?) of the HybridNet rows: the gradual-learning
    checkpoint if it exists, then, for comparison, the first shipped HybridNet one of
    ``preset``'s scale (trained without learning)."""
    out = []
    path, _ = find_checkpoint("hybridnet/gradual", mapping)
    if path is not None:
        out.append((path, f"HybridNet `{path.stem}` ({_training_setting(path)})", True))
    order = [f"hybridnet-{preset}", "hybridnet-medium", "hybridnet-small"]
    order += sorted(p.stem for p in CHECKPOINT_DIR.glob("hybridnet-*.pt"))
    for name in order:
        candidate = CHECKPOINT_DIR / f"{name}.pt"
        if candidate.is_file() and candidate != path:
            label = f"HybridNet `{name}` ({_training_setting(candidate)})"
            return [*out, (candidate, label, False)]
    return out


def learning_bound(
    problems: TensorDict, rounds: int, time_limit: float, runner: Runner
) -> list[RunResult]:
    """Per round ``r``: CP-SAT with every (task, human) pair practised ``r`` times."""
    out = []
    humans = human_cells(problems)
    for r in range(rounds):
        reps = torch.where(humans, r, 0).to(problems["repetitions"].dtype)
        learned = expected_durations(problems, repetitions=reps)
        out.append(clairvoyant_optimum(problems, learned, time_limit, SETTINGS, runner))
    return out


def executed_human_duration(result: RunResult, problems: TensorDict) -> torch.Tensor:
    """``[R]`` mean duration of the (task, human) pairs each round executed."""
    action = result.action  # [P, R, N, 2]
    task, agent = action[..., 0], action[..., 1]
    rows = torch.arange(action.shape[2])
    ran = (task >= 0) & (rows < result.num_executed.unsqueeze(-1))
    is_human = problems["is_human"].unsqueeze(1).expand(-1, action.shape[1], -1)
    human = ran & is_human.gather(2, agent.clamp(min=0))
    m = result.realized_durations.shape[-1]
    flat = result.realized_durations.flatten(2)  # [P, R, N*M]
    dur = flat.gather(2, task.clamp(min=0) * m + agent.clamp(min=0))
    total = (dur * human).sum((0, 2))
    return total / human.sum((0, 2)).clamp(min=1)


def _round_values(result: RunResult) -> torch.Tensor:
    """``[P, R]`` execution values (makespan, or the horizon when infeasible)."""
    return metrics.execution_value(result.makespan, result.feasible, result.horizon)


def run_learning_benchmark(
    quick: bool = False,
    out: str | Path = "benchmarks/results",
    settings: LearningSettings | None = None,
    checkpoints: dict[str, str] | None = None,
    runner: Runner | None = None,
    log=print,
) -> dict:
    """Run the benchmark, write ``learning_rounds.md`` and ``learning_rounds_R<R>.png``.

    Returns:
        ``{"rounds": {R: {method: {"total": ..., "feasibility_pct": ..., ...}}}}``.
    """
    torch.set_num_threads(1)
    start = time.perf_counter()
    s = settings or (QUICK_LEARNING if quick else LearningSettings())
    mapping = {**DEFAULT_CHECKPOINTS, **(checkpoints or {})}
    runner = runner or Runner()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    gen = get_generator(s.preset, learning="gradual", seed=s.seed)
    problems = problem_batch(gen.sample(s.problems))
    horizon = max(s.rounds)
    policies = pick_policies(s.preset, mapping)
    aware = any(is_aware for _, _, is_aware in policies)
    specs = {
        MYOPIC: RunSpec(
            "cpsat", rounds=horizon, options=(("time_limit", float(s.cpsat_time_limit)),)
        ),
        "EDF": RunSpec("edf", rounds=horizon),
    }
    for path, label, _ in policies:
        specs[label] = RunSpec("hybridnet", rounds=horizon, samples=s.samples, checkpoint=str(path))
    generalist = CHECKPOINT_DIR / "hybridnet.pt"
    if generalist.is_file():
        specs[GENERALIST] = RunSpec(
            "hybridnet", rounds=horizon, samples=s.samples, checkpoint=str(generalist)
        )
    results = {}
    for name, spec in specs.items():
        log(f"learning benchmark: {name}, {horizon} rounds")
        results[name] = runner.run(spec, problems, SETTINGS)[0]
    planned: dict[int, dict[str, RunResult]] = {r: {} for r in s.rounds}
    if generalist.is_file():
        for rounds in s.rounds:
            log(f"learning benchmark: {AWARE}, {rounds} rounds")
            spec = RunSpec(
                "hybridnet-learning",
                rounds=rounds,
                samples=s.samples,
                checkpoint=str(generalist),
                options=(("horizon", rounds),),
            )
            planned[rounds][AWARE] = runner.run(spec, problems, SETTINGS)[0]
    log("learning benchmark: learning lower bound")
    bound = learning_bound(problems, horizon, s.cpsat_time_limit, runner)
    summary = _summaries(results, planned, bound, s.rounds)
    durations = {n: executed_human_duration(r, problems) for n, r in results.items()}
    for rounds in s.rounds:
        shown = {**results, **planned[rounds]}
        # the runs over the longest episode serve every length: only the planners' are new
        planned_durations = {
            n: executed_human_duration(r, problems) for n, r in planned[rounds].items()
        }
        shown_durations = {**durations, **planned_durations}
        _plot(shown, bound, shown_durations, rounds, out / f"learning_rounds_R{rounds}.png")
    elapsed = time.perf_counter() - start
    report = LearningResults(
        settings=s,
        quick=quick,
        results=results,
        planned=planned,
        bound=bound,
        summary=summary,
        durations=durations,
        aware=aware,
        fallback_label=policies[-1][1] if policies and not aware else None,
        timing=elapsed_note(elapsed, runner.cache_dir),
    )
    write_text(out / RESULTS_FILE, learning_markdown(report))
    log(f"wrote {out / RESULTS_FILE} ({elapsed / 60:.1f} min)")
    return {"rounds": summary}


def _summaries(results, planned, bound, lengths) -> dict[int, dict[str, dict[str, float]]]:
    bound_values = torch.cat([_round_values(b) for b in bound], dim=1)
    out = {}
    for rounds in lengths:
        table = {}
        for name, res in {**results, **planned.get(rounds, {})}.items():
            values = _round_values(res)[:, :rounds]
            table[name] = {
                "total": values.sum(1).mean().item(),
                "feasibility_pct": metrics.feasibility_pct(res.feasible[:, :rounds]),
                "per_round_feasibility": (100 * res.feasible[:, :rounds].double().mean(0)).tolist(),
                "per_round_value": values.mean(0).tolist(),
                "seconds_per_round": res.runtime_s[:, :rounds].double().mean().item(),
            }
        values = bound_values[:, :rounds]
        feas = torch.cat([b.feasible for b in bound], 1)[:, :rounds]
        table[BOUND] = {
            "total": values.sum(1).mean().item(),
            "feasibility_pct": metrics.feasibility_pct(feas),
            "per_round_feasibility": (100 * feas.double().mean(0)).tolist(),
            "per_round_value": values.mean(0).tolist(),
            "seconds_per_round": float("nan"),
        }
        out[rounds] = table
    return out


def _plot(results, bound, durations, rounds, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    x = list(range(1, rounds + 1))
    for name, res in results.items():
        left.plot(x, durations[name][:rounds].tolist(), marker="o", label=name)
        right.plot(x, _round_values(res)[:, :rounds].mean(0).tolist(), marker="o", label=name)
    lb = torch.cat([_round_values(b) for b in bound], 1)[:, :rounds].mean(0)
    right.plot(x, lb.tolist(), "k--", label=BOUND)
    left.set(
        xlabel="round",
        ylabel="mean duration of executed human tasks",
        title="human durations per round",
    )
    right.set(xlabel="round", ylabel="mean adjusted makespan", title="makespan per round")
    right.legend(fontsize=7)
    fig.suptitle(f"Gradual human learning, R = {rounds}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def learning_markdown(r: LearningResults) -> str:
    """The text of ``learning_rounds.md``."""
    s, quick = r.settings, r.quick
    parts = [
        "# Learning benchmark: multi-round episodes with gradual human learning",
        "",
        f"Generated by `python benchmarks/learning_rounds.py{' --quick' if quick else ''}` in "
        f"{r.timing}{' (QUICK MODE: a few problems)' if quick else ''}. "
        f'{s.problems} `{s.preset}` problems (generator `learning="gradual"`, seed {s.seed}), '
        f"exact semantics, deterministic durations, C = 1; CP-SAT {s.cpsat_time_limit:g} s per "
        f"problem and round; HybridNet best-of-{s.samples}. The R = {min(s.rounds)} episode is "
        f"the first rounds of the R = {max(s.rounds)} one (no method observes the episode "
        "length). Lower bound: CP-SAT with every human having practised every task in every "
        "earlier round; no schedule can beat it in that round. The bound is loose: it lets "
        "both humans practise every task in every round, which no schedule can do (a task runs "
        "on one agent per round). hybridnet-learning plans for the episode's length, so its "
        "rows are separate runs with that horizon. Seconds per problem-round are wall times on "
        "one thread of this machine (runs in a batch share a round's time equally).",
        "",
    ]
    if not r.aware:
        fallback = (
            f"the HybridNet row is the best available one: {r.fallback_label}"
            if r.fallback_label is not None
            else "no HybridNet checkpoint exists at all, so there is no HybridNet row"
        )
        parts += [
            "**No learning-aware checkpoint was trained** (none at "
            f"`{DEFAULT_CHECKPOINTS['hybridnet/gradual']}`); {fallback}.",
            "",
        ]
    for rounds, table in r.summary.items():
        base = table[MYOPIC]["total"]
        head = ["method", "total adjusted makespan", "vs myopic CP-SAT %", "feasibility %"]
        head.append("s / problem-round")
        head += [f"round {r + 1}: feas % / makespan" for r in range(rounds)]
        rows = []
        for name, row in table.items():
            cells = [
                name,
                stat_cell(row["total"]),
                stat_cell(100 * (row["total"] - base) / base),
                stat_cell(row["feasibility_pct"]),
                f"{row['seconds_per_round']:.3f}",
            ]
            cells += [
                f"{f:.0f} / {v:.1f}"
                for f, v in zip(row["per_round_feasibility"], row["per_round_value"], strict=True)
            ]
            rows.append(cells)
        parts += [
            f"## R = {rounds}",
            "",
            simple_table(head, rows),
            "",
            f"![R = {rounds}](learning_rounds_R{rounds}.png)",
            "",
        ]
    head = ["method"] + [f"round {r + 1}" for r in range(max(s.rounds))]
    rows = [[n] + [f"{v:.1f}" for v in d.tolist()] for n, d in r.durations.items()]
    parts += [
        "## Mean duration of the human tasks executed, per round",
        "",
        simple_table(head, rows),
        "",
    ]
    statuses = torch.cat([b.solver_status for b in r.bound]).flatten()
    myopic_status = r.results[MYOPIC].solver_status
    parts += [
        f"CP-SAT status, myopic: {status_counts(myopic_status)}; lower bound: "
        f"{status_counts(statuses)} (problems x rounds).",
        "",
    ]
    parts += _findings(r.summary)
    return "\n".join(parts)


def _findings(summary) -> list[str]:
    lines = ["## Findings", ""]
    for rounds, table in summary.items():
        base = table[MYOPIC]["total"]
        bound = table[BOUND]["total"]
        headroom = 100 * (base - bound) / base
        pieces = [
            f"R = {rounds}: myopic CP-SAT total {base:.1f}, lower bound {bound:.1f} "
            f"(at most {headroom:.1f} % to gain by planning for learning)"
        ]
        for name, row in table.items():
            if name in (MYOPIC, BOUND):
                continue
            diff = 100 * (row["total"] - base) / base
            verdict = "beats" if diff < 0 else "does not beat"
            pieces.append(f"{name} {verdict} the myopic optimum ({diff:+.1f} %)")
        lines.append("- " + "; ".join(pieces) + ".")
    lines.append("")
    return lines
