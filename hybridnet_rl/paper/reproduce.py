"""``reproduce()``: build Tables I-III (and the learning benchmark), write markdown and PNGs."""

from __future__ import annotations

import platform
import time
from pathlib import Path

import torch

from hybridnet_rl.paper.experiments import TableResult, table_i, table_ii
from hybridnet_rl.paper.plots import plot_groups, plot_times
from hybridnet_rl.paper.published import (
    EDF_STALLS_COUNTED_FROM_LOGS,
    TABLE_III_EVAL,
    TABLE_III_TRAIN,
)
from hybridnet_rl.paper.runs import Runner, elapsed_note, load_sets
from hybridnet_rl.paper.settings import (
    DEFAULT_CHECKPOINTS,
    QUICK,
    SCALES,
    PaperSettings,
    Row,
    find_checkpoint,
    table_i_rows,
    table_ii_rows,
)
from hybridnet_rl.paper.tables import group_table, ours_table, simple_table, stat_cell
from hybridnet_rl.paper.timing import eval_times, train_times

TABLES_FILE = "paper_tables.md"
QUICK_NOTE = " (QUICK MODE: a few problems, small K; not comparable to the paper)"
GAP_METRICS = (
    ("gap_to_optimum_pct", "gap to optimum %"),
    ("feasibility_vs_ceiling_pct", "feasibility / ceiling %"),
)
#: Headline HybridNet row per scale, in order of preference (the paper's best rows first).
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


def _slash(values) -> str:
    return "/".join(str(v) for v in values)


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def _metric_pair(stats, metric: str) -> str:
    if not isinstance(stats, dict):
        return stats or "–"
    return stat_cell(stats.get(metric))


def headline(rows: list[Row], table: TableResult, ks: tuple[int, ...]) -> str:
    """Per scale: our HybridNet (the paper's best configuration that we have) vs the paper vs
    the CP-SAT optimum vs EDF (ours and the reference's)."""
    by_key = {row.paper_key: (row, line) for row, line in zip(rows, table.lines, strict=True)}
    edf = next(
        line
        for row, line in zip(rows, table.lines, strict=True)
        if row.label.startswith("EDF (ours)")
    )
    edf_ref = table.lines[0]
    out = []
    k = max(ks)
    for scale in SCALES:
        chosen = None
        for key in HEADLINE_ROWS[scale]:
            row, line = by_key[f"{key}/{k}"]
            if isinstance(line.ours.get(scale), dict):
                chosen = line
                break
        opt = table.optimum[scale]
        cells = [scale]
        if chosen is None:
            cells += ["no trained HybridNet", "–", "–", "–"]
        else:
            paper = chosen.paper.get(scale, {})
            cells += [
                chosen.label,
                f"{_metric_pair(chosen.ours[scale], 'feasibility_pct')} / "
                f"{_metric_pair(chosen.ours[scale], 'adjusted_makespan')}",
                f"{stat_cell(paper.get('feasibility_pct'))} / "
                f"{stat_cell(paper.get('adjusted_makespan'))}",
                stat_cell(chosen.value(scale, "gap_to_optimum_pct")),
            ]
        cells += [
            f"{stat_cell(opt['feasibility_pct'])} / {stat_cell(opt['adjusted_makespan'])}",
            f"{_metric_pair(edf.ours[scale], 'feasibility_pct')} / "
            f"{_metric_pair(edf.ours[scale], 'adjusted_makespan')}",
            f"{_metric_pair(edf_ref.ours[scale], 'feasibility_pct')} / "
            f"{_metric_pair(edf_ref.ours[scale], 'adjusted_makespan')}",
        ]
        out.append(cells)
    head = [
        "scale",
        "HybridNet row",
        "ours: feasibility % / adj. makespan",
        "paper",
        "gap to opt. %",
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
        parts += [
            f"### {title}: {name}",
            "",
            group_table(
                table.lines,
                SCALES,
                metric,
                {s: table.optimum.get(s, {}).get(metric) for s in SCALES},
                optimum_title,
            ),
            "",
        ]
    parts += [
        f"### {title}: distance to the {optimum_title} (ours)",
        "",
        ours_table(table.lines, SCALES, GAP_METRICS),
        "",
    ]
    parts += [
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


def _timing_section(evals, trains, cpsat: dict, settings: PaperSettings) -> list[str]:
    cp = ["CP-SAT (optimum, 1 worker)"]
    for scale in SCALES:
        rt = cpsat[scale].runtime_s.double()
        spread = (float(rt.mean()), float(rt.std(unbiased=False)))
        cp += [f"{stat_cell(spread, 4)} (max {float(rt.max()):.2f})", "–"]
    out = ["### Table III: evaluation seconds per problem and round", ""]
    out += [_paired_table(evals, TABLE_III_EVAL, SCALES, 4, [cp]), ""]
    out += ["### Table III: training seconds per step (one problem x 8 episodes x 4 rounds)", ""]
    if isinstance(trains, str):
        out += [trains, ""]
    else:
        out += [_paired_table(trains, TABLE_III_TRAIN, settings.train_scales, 3), ""]
    return out


def reproduce(
    quick: bool = False,
    out: str | Path = "benchmarks/results",
    settings: PaperSettings | None = None,
    checkpoints: dict[str, str] | None = None,
    data_dir: str | Path | None = None,
    cache_dir: str | Path | None = None,
    learning: bool = True,
    progress: bool = False,
) -> int:
    """Regenerate ``paper_tables.md`` (+ PNGs) in ``out``; also the learning benchmark.

    Args:
        quick: a few problems, repeats and samples (CI); ``settings`` overrides it.
        out: output folder.
        settings: sizes of the runs (default: the paper's, or :data:`QUICK`).
        checkpoints: checkpoint key -> name or path, merged over :data:`DEFAULT_CHECKPOINTS`.
        data_dir: folder holding ``small_test_set`` and ``medium_test_set`` (default: the
            bundled ``paper:small`` and ``paper:medium``).
        cache_dir: reuse results of identical runs stored there (``None``: compute everything).
        learning: also run :mod:`hybridnet_rl.learning_benchmark`.
        progress: progress bars of the individual runs.

    Returns:
        0 (the CLI's exit code).
    """
    torch.set_num_threads(1)
    start = time.perf_counter()
    settings = settings or (QUICK if quick else PaperSettings())
    mapping = {**DEFAULT_CHECKPOINTS, **(checkpoints or {})}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runner = Runner(cache_dir, progress=progress)
    sets = load_sets(settings, data_dir)
    sizes = ", ".join(f"{s} {sets[s].batch_size[0]}" for s in SCALES)

    rows_i = table_i_rows(settings, mapping)
    t1 = table_i(sets, rows_i, settings, runner, _log)
    plot_groups(
        t1.lines,
        SCALES,
        t1.optimum,
        out / "paper_table1.png",
        "Table I (deterministic): ours (bars), paper (diamonds), CP-SAT optimum (dashed)",
    )
    rows_ii = table_ii_rows(settings, mapping)
    t2 = table_ii(sets, rows_ii, settings, runner, _log)
    plot_groups(
        t2.lines,
        SCALES,
        t2.optimum,
        out / "paper_table2.png",
        "Table II (stochastic): ours, paper, clairvoyant CP-SAT optimum",
        optimum_label="clairvoyant optimum",
    )

    timed = {
        "hybridnet": find_checkpoint("hybridnet/small/batch_mean", mapping)[0]
        or find_checkpoint("hybridnet/small/greedy_rollout", mapping)[0],
        "hetgat": find_checkpoint("hetgat/small/batch_mean", mapping)[0],
    }
    timed = {k: (str(v) if v else None) for k, v in timed.items()}
    evals = eval_times(sets, timed, settings, _log)
    trains = train_times(timed, settings, _log)
    plot_times(
        evals,
        TABLE_III_EVAL,
        SCALES,
        out / "paper_table3.png",
        "Table III: evaluation seconds per problem and round",
    )

    elapsed = time.perf_counter() - start
    timing = elapsed_note(elapsed, cache_dir)
    text = _markdown(settings, quick, sizes, rows_i, t1, rows_ii, t2, evals, trains, timed, timing)
    (out / TABLES_FILE).write_text(text)
    _log(f"wrote {out / TABLES_FILE} ({elapsed / 60:.1f} min)")
    if learning:
        from hybridnet_rl.learning_benchmark import run_learning_benchmark

        run_learning_benchmark(quick=quick, out=out, checkpoints=mapping, runner=runner)
    _log(f"done in {(time.perf_counter() - start) / 60:.1f} min")
    return 0


def _markdown(s, quick, sizes, rows_i, t1, rows_ii, t2, evals, trains, timed, timing) -> str:
    command = "python benchmarks/reproduce_paper.py" + (" --quick" if quick else "")
    ks = " / ".join(str(k) for k in s.ks)
    parts = [
        "# HybridNet (IROS 2022) tables, reproduced",
        "",
        f"Generated by `{command}` (or `hybridnet-rl benchmark --preset paper"
        f"{' --quick' if quick else ''} --out DIR`) in {timing} on "
        f"{platform.processor() or platform.machine()} with 1 torch thread"
        f"{QUICK_NOTE if quick else ''}.",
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
        f"CP-SAT: {s.cpsat_time_limit:g} s per problem, 1 worker.",
        "",
        "Checkpoints:",
        "",
        *_checkpoint_notes(rows_i + rows_ii),
        "",
        "## Headline",
        "",
        headline(rows_i, t1, s.ks),
        "",
        "## Table I: deterministic human proficiency",
        "",
        *_table_section("Table I", t1, "optimum"),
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
        f"only. {_slash(s.stochastic_repeats)} repeats on small/medium/large (seeds of the "
        "draws, the estimator and the "
        f"sampling), {s.stochastic_rounds} round(s) per problem for every method, K = "
        f"{s.stochastic_k}. The optimum columns are *clairvoyant*: CP-SAT "
        f"({s.clairvoyant_time_limit:g} s) on each execution's realized durations, known only "
        "after the fact; every method is "
        "compared with the bound of its own draws (all rows share them: same seeds).",
        "",
        *_table_section("Table II", t2, "clairvoyant optimum"),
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
            for k, v in timed.items()
        )
        + ". The paper's numbers are on a Quadro RTX 8000 GPU with the reference code.",
        "",
        *_timing_section(evals, trains, t1.cpsat, s),
        "![Table III](paper_table3.png)",
        "",
    ]
    return "\n".join(parts)


__all__ = ["headline", "reproduce"]
