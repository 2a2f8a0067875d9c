"""``paper_tables.md``: the markdown of a finished reproduction (:class:`PaperResults`).

Every table names what it compares: our rows say how their checkpoint was trained (a last
self-imitation phase is not the paper's REINFORCE training), and the headline names the paper's
row beside ours and says whether the two were trained alike.
"""

from __future__ import annotations

import platform
from dataclasses import dataclass
from pathlib import Path

from hybridnet_rl.constants import SCALES, SCENARIO_SCALE
from hybridnet_rl.paper.experiments import TableResult
from hybridnet_rl.paper.published import (
    EDF_STALLS_COUNTED_FROM_LOGS,
    TABLE_III_EVAL,
    TABLE_III_TRAIN,
)
from hybridnet_rl.paper.settings import BASELINE_NAMES, PaperSettings, Row
from hybridnet_rl.paper.tables import Stat, group_table, ours_table, simple_table, stat_cell

QUICK_NOTE = " (QUICK MODE: a few problems, small K; not comparable to the paper)"
GAP_METRICS = (
    ("gap_to_optimum_pct", "gap to optimum %"),
    ("feasibility_vs_ceiling_pct", "feasibility / ceiling %"),
)
#: Headline HybridNet row per scale, in order of preference (the paper's best rows first); a
#: row trained like the paper's (REINFORCE to the end) is preferred over one that is not.
HEADLINE_ROWS: dict[str, tuple[str, ...]] = {
    "small": ("hybridnet/small/batch_mean", "hybridnet/small/greedy_rollout"),
    "medium": (
        "hybridnet/medium/greedy_rollout",
        "hybridnet/medium/batch_mean",
        "hybridnet/small/batch_mean",
        "hybridnet/small/greedy_rollout",
    ),
    "large": (
        "hybridnet/medium/greedy_rollout",
        "hybridnet/medium/batch_mean",
        "hybridnet/small/batch_mean",
        "hybridnet/small/greedy_rollout",
    ),
}


@dataclass
class PaperResults:
    """Everything ``paper_tables.md`` reports.

    Attributes:
        settings: sizes of the runs.
        quick: whether this was the quick (CI) mode.
        sizes: problems per scale.
        rows_i, table_i: Table I's rows and results (deterministic humans).
        rows_ii, table_ii: Table II's (stochastic humans, clairvoyant optimum).
        eval_times: Table III evaluation seconds, ``{"<policy>/<K>": {scale: Stat}}``.
        train_times: Table III training seconds per step, or why they were not measured.
        timed: policy -> checkpoint timed in Table III (``None``: untrained weights).
        timing: how long the run took (one line).
    """

    settings: PaperSettings
    quick: bool
    sizes: dict[str, int]
    rows_i: list[Row]
    table_i: TableResult
    rows_ii: list[Row]
    table_ii: TableResult
    eval_times: dict[str, dict[str, Stat]]
    train_times: dict[str, dict[str, Stat]] | str
    timed: dict[str, str | None]
    timing: str


def _slash(values) -> str:
    return "/".join(str(v) for v in values)


def _pair(stats, metric: str = "feasibility_pct", other: str = "adjusted_makespan") -> str:
    """``feasibility / adjusted makespan`` of a scale's cell (or why it has none)."""
    if not isinstance(stats, dict):
        return stats or "–"
    return f"{stat_cell(stats.get(metric))} / {stat_cell(stats.get(other))}"


def paper_row_name(paper_key: str) -> str:
    """``hybridnet/medium/greedy_rollout/16`` -> ``HybridNet Medium (greedy rollout), K=16``:
    the paper's row, all of whose policies were trained with REINFORCE only."""
    policy, scale, baseline, k = paper_key.split("/")
    name = "HetGAT" if policy == "hetgat" else "HybridNet"
    return f"{name} {scale.capitalize()} ({BASELINE_NAMES[baseline]}), K={k}"


def headline(rows: list[Row], table: TableResult, ks: tuple[int, ...]) -> str:
    """Per scale: our HybridNet row beside the paper's row of the same name, whether the two
    were trained alike, the CP-SAT optimum and EDF (ours and the reference's)."""
    by_key = {row.paper_key: (row, line) for row, line in zip(rows, table.lines, strict=True)}
    edf = next(line for line in table.lines if line.label.startswith("EDF (ours)"))
    edf_ref = table.lines[0]
    k = max(ks)
    out = []
    for scale in SCALES:
        ready = [by_key[f"{key}/{k}"] for key in HEADLINE_ROWS[scale]]
        ready = [(row, line) for row, line in ready if isinstance(line.ours.get(scale), dict)]
        alike = [(row, line) for row, line in ready if row.like_paper]
        cells = [scale]
        if not ready:
            cells += ["no trained HybridNet", "–", "–", "–", "–", "–"]
        else:
            row, line = (alike or ready)[0]
            cells += [
                line.label,
                _pair(line.ours[scale]),
                paper_row_name(row.paper_key),
                _pair(line.paper.get(scale, {})),
                "yes" if row.like_paper else "no: ours ends with self-imitation",
                stat_cell(line.value(scale, "gap_to_optimum_pct")),
            ]
        cells += [
            _pair(table.optimum[scale]),
            _pair(edf.ours[scale]),
            _pair(edf_ref.ours[scale]),
        ]
        out.append(cells)
    head = [
        "scale",
        "ours: row",
        "ours: feasibility % / adj. makespan",
        "paper: row (REINFORCE)",
        "paper: feasibility % / adj. makespan",
        "trained alike?",
        "ours: gap to opt. %",
        "CP-SAT optimum",
        "EDF (ours)",
        "EDF-reference (stalls excluded)",
    ]
    return simple_table(head, out)


def _table_section(title: str, table: TableResult, optimum_title: str) -> list[str]:
    parts = []
    for metric, name in (
        ("feasibility_pct", "Feasibility %"),
        ("adjusted_makespan", "Adjusted makespan"),
    ):
        optimum = {s: table.optimum.get(s, {}).get(metric) for s in SCALES}
        parts += [
            f"### {title}: {name}",
            "",
            group_table(table.lines, SCALES, metric, optimum, optimum_title),
            "",
        ]
    parts += [
        f"### {title}: distance to the {optimum_title} (ours)",
        "",
        ours_table(table.lines, SCALES, GAP_METRICS),
        "",
        f"{optimum_title} solver status per scale: "
        + "; ".join(f"{s}: {n}" for s, n in table.notes.items()),
        "",
    ]
    return parts


def _checkpoint_notes(rows: list[Row]) -> list[str]:
    seen, out = set(), []
    for row in rows:
        if row.note and row.label not in seen and (row.run is None or row.run.checkpoint):
            seen.add(row.label)
            state = "used" if row.run is not None else "**missing**"
            out.append(f"- {row.label}: {state} — {row.note}")
    return out


def _paired_table(ours, paper, scales, digits: int, extra_rows=()) -> str:
    """Rows ``<policy> K=<k>``: ours (CPU) beside the paper's (GPU) per scale."""
    head = ["method"] + [f"{c}: {w}" for c in scales for w in ("ours (CPU)", "paper (GPU)")]
    rows = []
    for name, per_scale in ours.items():
        cells = [name.replace("/", " K=")]
        for c in scales:
            cells += [stat_cell(per_scale.get(c), digits), stat_cell(paper.get(name, {}).get(c))]
        rows.append(cells)
    return simple_table(head, rows + list(extra_rows))


def _timing_section(r: PaperResults) -> list[str]:
    cp = ["CP-SAT (optimum, 1 worker)"]
    for scale in SCALES:
        rt = r.table_i.cpsat[scale].runtime_s.double()
        spread = (float(rt.mean()), float(rt.std(unbiased=False)))
        cp += [f"{stat_cell(spread, 4)} (max {float(rt.max()):.2f})", "–"]
    out = ["### Table III: evaluation seconds per problem and round", ""]
    out += [_paired_table(r.eval_times, TABLE_III_EVAL, SCALES, 4, [cp]), ""]
    out += ["### Table III: training seconds per step (one problem x 8 episodes x 4 rounds)", ""]
    if isinstance(r.train_times, str):
        out += [r.train_times, ""]
    else:
        out += [_paired_table(r.train_times, TABLE_III_TRAIN, r.settings.train_scales, 3), ""]
    return out


def markdown(r: PaperResults) -> str:
    """The text of ``paper_tables.md``."""
    s = r.settings
    command = "python benchmarks/reproduce_paper.py" + (" --quick" if r.quick else "")
    ks = " / ".join(str(k) for k in s.ks)
    sizes = ", ".join(f"{scale} {n}" for scale, n in r.sizes.items())
    cpsat_limit = (
        f"a limit of {s.cpsat_time_limit:g} in CP-SAT's deterministic time per problem "
        "(machine-independent work units, not seconds: the same search on every run)"
        if s.cpsat_deterministic
        else f"{s.cpsat_time_limit:g} s per problem"
    )
    unit = " in deterministic time" if s.cpsat_deterministic else " s"
    parts = [
        "# HybridNet (IROS 2022) tables, reproduced",
        "",
        f"Generated by `{command}` (or `hybridnet-rl benchmark --paper"
        f"{' --quick' if r.quick else ''} --out DIR`) in {r.timing} on "
        f"{platform.processor() or platform.machine()} with 1 torch thread"
        f"{QUICK_NOTE if r.quick else ''}.",
        "",
        f"Problems: {sizes}. Small and medium are the paper's shipped test sets; large is a "
        f"generated set (reference generator, seed {s.large_seed}), because the paper's large set "
        "was never shipped: its paper column is on a different set and only shows the scale.",
        "",
        "Setting (paper-compatible): reference semantics (the reference's prefix rule, file "
        "horizon), C = 1, adjusted makespan = mean over executions of makespan if feasible else "
        f"the horizon. Policies: best-of-K (K = {ks}), chosen on estimated durations, "
        f"{s.policy_rounds} rounds per problem, {_slash(s.repeats)} repeats on small/medium/large "
        "(seeds; the step-based HetGAT: "
        f"{s.hetgat_rounds} round, {_slash(s.hetgat_repeats)} repeats on "
        "small/medium/large). EDF, EDF-reference and CP-SAT are deterministic: 1 round (under "
        "reference semantics all rounds are identical); the GA: 1 round, "
        f"{_slash(s.repeats)} seeds. "
        "`±` is the population std over repeats; `rounds x repeats` says what each row ran. "
        f"CP-SAT: {cpsat_limit}, 1 worker.",
        "",
        "Training: the paper trained every policy with REINFORCE. A row marked *then "
        "self-imitation* comes from a checkpoint whose last phase fitted the best of K samples "
        "instead (`trainer.objective=self_imitation`); the paper's number beside it is the "
        "REINFORCE row with the same baseline, so the two differ in training, not only in code.",
        "",
        "Checkpoints:",
        "",
        *_checkpoint_notes(r.rows_i + r.rows_ii),
        "",
        "## Headline",
        "",
        headline(r.rows_i, r.table_i, s.ks),
        "",
        "## Table I: deterministic human proficiency",
        "",
        *_table_section("Table I", r.table_i, "optimum"),
        "- *EDF-reference* is the reference dispatcher (docs/reference-semantics.md §7.1). "
        "The paper's "
        "EDF number drops the problems on which it stalls from the makespan average; counting "
        "them at the horizon (second row) is the honest number. From the reference logs that "
        "gives " + ", ".join(f"{k} {v}" for k, v in EDF_STALLS_COUNTED_FROM_LOGS.items()) + ".",
        "- *EDF (ours)* and *GA (ours)* are this package's: deadline-aware EDF, and a GA seeded "
        "from it that never drops a task (the reference GA's seeds miss one task on "
        "EDF-infeasible problems, which inflates its feasibility; §9.9).",
        "- The paper's HetGAT medium/large rows do not match the reference logs (§9.10).",
        "",
        "![Table I](paper_table1.png)",
        "",
        "## Table II: stochastic human proficiency",
        "",
        "Human durations drawn from their learning-curve normals on every execution (clipped to "
        "15..100), Learning Curve Estimator on (noisy); every method plans with the estimates "
        "only (the scenario-ranked row also knows the estimator's noise model: it ranks its K "
        "samples by feasibility over draws of that noise around the estimates, with "
        f"{SCENARIO_SCALE:g} times its std, tuned on generated problems in `robust_ranking.md`). "
        f"{_slash(s.stochastic_repeats)} repeats on small/medium/large (seeds of the "
        "draws, the estimator and the "
        f"sampling), {s.stochastic_rounds} round(s) per problem for every method, K = "
        f"{s.stochastic_k}. The optimum columns are *clairvoyant*: CP-SAT "
        f"({s.clairvoyant_time_limit:g}{unit}) on each execution's realized durations, known "
        "only after the fact; every method is "
        "compared with the bound of its own draws (all rows share them: same seeds).",
        "",
        *_table_section("Table II", r.table_ii, "clairvoyant optimum"),
        "- The paper's stochastic HybridNet rows are its deterministically trained greedy-rollout "
        "checkpoints at K = 8 (§9.12); ours say which baseline they were trained with.",
        "",
        "![Table II](paper_table2.png)",
        "",
        "## Table III: runtime",
        "",
        f"Evaluation: {s.timing_problems} problems per scale, one at a time, one best-of-K round "
        "(reference semantics), 1 torch thread on this CPU. Policies timed: "
        + ", ".join(
            f"{k}: {Path(v).name if v else 'untrained (weights do not change the cost)'}"
            for k, v in r.timed.items()
        )
        + ". The paper's numbers are on a Quadro RTX 8000 GPU with the reference code.",
        "",
        *_timing_section(r),
        "![Table III](paper_table3.png)",
        "",
    ]
    return "\n".join(parts)
