"""``reproduce()``: build Tables I-III (and the learning benchmark), write markdown and PNGs."""

from __future__ import annotations

import time
from pathlib import Path

import torch

from hybridnet_rl.constants import SCALES
from hybridnet_rl.fileio import write_text
from hybridnet_rl.paper.document import PaperResults, markdown
from hybridnet_rl.paper.experiments import table_i, table_ii
from hybridnet_rl.paper.plots import plot_groups, plot_times
from hybridnet_rl.paper.published import TABLE_III_EVAL
from hybridnet_rl.paper.runs import Runner, elapsed_note, load_sets
from hybridnet_rl.paper.settings import (
    DEFAULT_CHECKPOINTS,
    QUICK,
    PaperSettings,
    find_checkpoint,
    table_i_rows,
    table_ii_rows,
)
from hybridnet_rl.paper.timing import eval_times, train_times

TABLES_FILE = "paper_tables.md"


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def _timed_checkpoints(mapping: dict[str, str]) -> dict[str, str | None]:
    """The checkpoints Table III times (the weights do not change the cost)."""
    timed = {
        "hybridnet": find_checkpoint("hybridnet/small/batch_mean", mapping)[0]
        or find_checkpoint("hybridnet/small/greedy_rollout", mapping)[0],
        "hetgat": find_checkpoint("hetgat/small/batch_mean", mapping)[0],
    }
    return {k: (str(v) if v else None) for k, v in timed.items()}


def write_plots(results: PaperResults, out: Path) -> None:
    """``paper_table1.png`` .. ``paper_table3.png`` of a finished reproduction."""
    plot_groups(
        results.table_i.lines,
        SCALES,
        results.table_i.optimum,
        out / "paper_table1.png",
        "Table I (deterministic): ours (bars), paper (diamonds), CP-SAT optimum (dashed)",
    )
    plot_groups(
        results.table_ii.lines,
        SCALES,
        results.table_ii.optimum,
        out / "paper_table2.png",
        "Table II (stochastic): ours, paper, clairvoyant CP-SAT optimum",
        optimum_label="clairvoyant optimum",
    )
    plot_times(
        results.eval_times,
        TABLE_III_EVAL,
        SCALES,
        out / "paper_table3.png",
        "Table III: evaluation seconds per problem and round",
    )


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
        learning: also run :mod:`hybridnet_rl.paper.learning`.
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

    rows_i = table_i_rows(settings, mapping)
    t1 = table_i(sets, rows_i, settings, runner, _log)
    rows_ii = table_ii_rows(settings, mapping)
    t2 = table_ii(sets, rows_ii, settings, runner, _log)
    timed = _timed_checkpoints(mapping)
    evals = eval_times(sets, timed, settings, _log)
    trains = train_times(timed, settings, _log)

    elapsed = time.perf_counter() - start
    results = PaperResults(
        settings=settings,
        quick=quick,
        sizes={s: sets[s].batch_size[0] for s in SCALES},
        rows_i=rows_i,
        table_i=t1,
        rows_ii=rows_ii,
        table_ii=t2,
        eval_times=evals,
        train_times=trains,
        timed=timed,
        timing=elapsed_note(elapsed, cache_dir),
    )
    write_plots(results, out)
    write_text(out / TABLES_FILE, markdown(results))
    _log(f"wrote {out / TABLES_FILE} ({elapsed / 60:.1f} min)")
    if learning:
        from hybridnet_rl.paper.learning import run_learning_benchmark

        run_learning_benchmark(quick=quick, out=out, checkpoints=mapping, runner=runner)
    _log(f"done in {(time.perf_counter() - start) / 60:.1f} min")
    return 0


__all__ = ["reproduce", "write_plots"]
