"""PNG plots of the reproduced tables (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from hybridnet_rl.fileio import save_figure
from hybridnet_rl.paper.settings import NOT_TRAINED
from hybridnet_rl.paper.tables import Line, Stat

PANELS: tuple[tuple[str, str], ...] = (
    ("feasibility_pct", "feasibility (%)"),
    ("adjusted_makespan", "adjusted makespan"),
)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    _pyplot().close(fig)
    return path


def shared_rows(
    lines: Sequence[Line], scales: Sequence[str], metric: str
) -> tuple[list[str], dict[str, list[tuple[float, float, float, str]]]]:
    """One row set for every scale's panel of ``metric``: the methods with a number on some
    scale, and per scale ``(ours, std, paper, gap)`` per row; ``ours`` is ``nan`` where that
    scale has no number and ``gap`` says why (so a bar always sits beside its own label)."""
    kept = [line for line in lines if any(_number(line.value(s, metric)) for s in scales)]
    values = {}
    for scale in scales:
        column = []
        for line in kept:
            value = line.value(scale, metric)
            ours, std = value if _number(value) else (math.nan, None)
            gap = "" if _number(value) else ("not trained" if value == NOT_TRAINED else "not run")
            ref = line.paper.get(scale, {}).get(metric)
            column.append((ours, std or 0.0, ref[0] if ref else math.nan, gap))
        values[scale] = column
    return [line.label for line in kept], values


def _number(value) -> bool:
    return isinstance(value, tuple) and not math.isnan(value[0])


def plot_groups(
    lines: Sequence[Line],
    scales: Sequence[str],
    optimum: Mapping[str, Mapping[str, Stat]],
    path: str | Path,
    title: str,
    optimum_label: str = "CP-SAT optimum",
) -> Path:
    """Metric x scale grid: our value per method (bars, std whiskers), the paper's (black
    diamonds) and the optimum (dashed red line). All panels share one row set, labelled on the
    left; a method without a number on a scale has a gap there, marked with the reason."""
    plt = _pyplot()
    height = max(len(shared_rows(lines, scales, m)[0]) for m, _ in PANELS)
    fig, axes = plt.subplots(
        len(PANELS), len(scales), figsize=(5.2 * len(scales), 0.32 * height * 2 + 3), squeeze=False
    )
    for i, (metric, label) in enumerate(PANELS):
        names, values = shared_rows(lines, scales, metric)
        pos = list(range(len(names)))
        for j, scale in enumerate(scales):
            ax = axes[i][j]
            ours, errs, paper, gaps = zip(*values[scale], strict=True) if names else [()] * 4
            ax.barh(pos, ours, xerr=errs, color="tab:blue", label="ours")
            ax.scatter(paper, pos, marker="D", color="black", zorder=3, label="paper")
            for p, gap in zip(pos, gaps, strict=True):
                if gap:
                    ax.text(0, p, f" {gap}", va="center", fontsize=6, color="0.4")
            opt = optimum.get(scale, {}).get(metric)
            if opt is not None and math.isfinite(opt[0]):
                ax.axvline(opt[0], color="tab:red", linestyle="--", label=optimum_label)
            ax.set_yticks(pos)
            ax.set_yticklabels(names if j == 0 else [""] * len(names), fontsize=7)
            ax.set_ylim(len(names) - 0.5, -0.5)  # first row on top, the same rows in every panel
            ax.set_xlabel(label)
            ax.set_title(f"{scale}: {label}", fontsize=9)
    # One legend for the grid, above it, where no bar can hide under it.
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", ncol=len(labels), fontsize=7)
    fig.suptitle(title, fontsize=10, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _save(fig, path)


def plot_times(
    ours: Mapping[str, Mapping[str, Stat]],
    paper: Mapping[str, Mapping[str, Stat]],
    scales: Sequence[str],
    path: str | Path,
    title: str,
) -> Path:
    """Seconds per problem (log scale) per method and scale: ours (bars) vs the paper's GPU."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    methods = list(ours)
    width = 0.8 / max(len(methods), 1)
    for m, method in enumerate(methods):
        xs = [s + (m - (len(methods) - 1) / 2) * width for s in range(len(scales))]
        vals = [ours[method].get(scale, (math.nan, None))[0] for scale in scales]
        ax.bar(xs, vals, width, label=f"{method} (ours, CPU)")
        ref = [paper.get(method, {}).get(scale, (math.nan, None))[0] for scale in scales]
        ax.scatter(xs, ref, marker="D", color="black", zorder=3)
    ax.scatter([], [], marker="D", color="black", label="paper (GPU)")
    ax.set_xticks(range(len(scales)))
    ax.set_xticklabels(scales)
    ax.set_yscale("log")
    ax.set_ylabel("seconds per problem and round")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
