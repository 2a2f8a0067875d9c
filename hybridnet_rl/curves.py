"""Training curves of run folders: read their logged scalars, draw reward, validation and gap.

A run folder's scalars come from ``metrics.csv`` (``step,metric,value``, written by
:class:`~hybridnet_rl.trainers.loggers.TrainingLogger`), or, for runs made before it existed,
from torchrl's headerless per-metric files under ``csv/scalars``. :func:`plot_runs` draws three
panels side by side (training reward, validation adjusted makespan, validation gap to the
CP-SAT optimum), one colour per run, best-of-K solid and greedy dashed. It uses matplotlib's
``Figure`` without pyplot, so it works without a display, and imports neither torch nor torchrl.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from hybridnet_rl.fileio import save_figure

#: The run's table of every logged scalar (``step,metric,value``), in the run folder.
METRICS_FILE = "metrics.csv"
METRICS_HEADER: tuple[str, ...] = ("step", "metric", "value")

#: Curves of a run: metric name -> (steps, values), in logged order.
Curves = dict[str, tuple[list[int], list[float]]]
#: The panels: title, y label, and the metrics drawn in it (with their line style).
PANELS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("training reward", "mean reward per episode", {"train/reward": "-"}),
    (
        "validation",
        "adjusted makespan",
        {"val/best_of_k/adjusted_makespan": "-", "val/greedy/adjusted_makespan": "--"},
    ),
    (
        "gap to CP-SAT",
        "gap to the optimum (%)",
        {"val/best_of_k/gap_to_optimum_pct": "-", "val/greedy/gap_to_optimum_pct": "--"},
    ),
)


class CurvesError(ValueError):
    """A run folder holds no logged scalars, or a malformed ``metrics.csv``."""


def read_curves(run_dir: str | Path) -> Curves:
    """Every scalar logged in ``run_dir``; :class:`CurvesError` if it holds none."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CurvesError(f"{run_dir}: no such run folder")
    table = run_dir / METRICS_FILE
    if table.is_file():
        return _read_table(table)
    scalars = run_dir / "csv" / "scalars"
    curves: Curves = {}
    for path in sorted(scalars.glob("**/*.csv")):
        name = path.relative_to(scalars).with_suffix("").as_posix()
        rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
        curves[name] = ([int(r[0]) for r in rows], [float(r[1]) for r in rows])
    if not curves:
        raise CurvesError(f"{run_dir}: no {METRICS_FILE} and no csv/scalars (not a training run?)")
    return curves


def _read_table(path: Path) -> Curves:
    curves: Curves = {}
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        if tuple(next(reader, ())) != METRICS_HEADER:
            raise CurvesError(f"{path}: the first line must be {','.join(METRICS_HEADER)}")
        for lineno, row in enumerate(reader, start=2):
            try:
                step, name, value = int(row[0]), row[1], float(row[2])
            except (IndexError, ValueError):
                raise CurvesError(f"{path}:{lineno}: not step,metric,value: {row}") from None
            steps, values = curves.setdefault(name, ([], []))
            steps.append(step)
            values.append(value)
    if not curves:
        raise CurvesError(f"{path}: no rows yet")
    return curves


def plot_runs(run_dirs: list[str | Path], path: str | Path, labels: list[str] | None = None):
    """Draw the :data:`PANELS` of every run in ``run_dirs`` into the image ``path``.

    Args:
        run_dirs: run folders (``runs/<name>``).
        path: the image file (its extension picks the format).
        labels: legend names of the runs (default: the folder names).

    Returns:
        The matplotlib ``Figure``.

    Raises:
        CurvesError: a folder holds no scalars.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    runs = [read_curves(d) for d in run_dirs]
    labels = labels or [Path(d).resolve().name for d in run_dirs]
    fig = Figure(figsize=(5.0 * len(PANELS), 4.0))
    FigureCanvasAgg(fig)
    # one step axis for all panels, so a validation at the last step sits under the reward's
    axes = fig.subplots(1, len(PANELS), sharex=True)
    colours = [f"C{i % 10}" for i in range(len(runs))]
    for ax, (title, ylabel, metrics) in zip(axes, PANELS, strict=True):
        drawn = False
        for curves, label, colour in zip(runs, labels, colours, strict=True):
            for metric, style in metrics.items():
                steps, values = _finite(curves.get(metric, ([], [])))
                if not steps:
                    continue
                kind = metric.split("/")[1] if metric.startswith("val/") else ""
                name = f"{label} ({kind.replace('_', '-')})" if kind else label
                # greedy: hollow squares, so that single points (a short run) still differ
                marker = ("s" if style == "--" else "o") if len(steps) < 30 else None
                face = "none" if style == "--" else colour
                ax.plot(
                    steps, values, style, color=colour, marker=marker, ms=4, mfc=face, label=name
                )
                drawn = True
        ax.set_title(title)
        ax.set_xlabel("optimizer step")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend(fontsize=7)
        else:
            why = "no CP-SAT optimum in validation" if "gap" in title else "not logged"
            ax.text(0.5, 0.5, why, ha="center", va="center", transform=ax.transAxes, color="0.4")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return fig


def _finite(curve: tuple[list[int], list[float]]) -> tuple[list[int], list[float]]:
    """The points of a curve with a finite value (a gap is NaN where no optimum is known)."""
    pairs = [(s, v) for s, v in zip(*curve, strict=True) if math.isfinite(v)]
    return [s for s, _ in pairs], [v for _, v in pairs]
