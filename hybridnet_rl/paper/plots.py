"""PNG plots of the reproduced tables (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from hybridnet_rl.paper.tables import Line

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
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def plot_groups(
    lines: Sequence[Line],
    scales: Sequence[str],
    optimum: Mapping[str, Mapping[str, tuple[float, float | None]]],
    path: str | Path,
    title: str,
    optimum_label: str = "CP-SAT optimum",
) -> Path:
    """Metric x scale grid: our value per method (bars, std whiskers), the paper's (black
    diamonds) and the optimum (dashed red line). Methods without a number are left out."""
    plt = _pyplot()
    fig, axes = plt.subplots(
        len(PANELS), len(scales), figsize=(5.2 * len(scales), 0.32 * len(lines) * 2 + 3)
    )
    for i, (metric, label) in enumerate(PANELS):
        for j, scale in enumerate(scales):
            ax = axes[i][j]
            names, ours, errs, paper = [], [], [], []
            for line in lines:
                value = line.value(scale, metric)
                if not isinstance(value, tuple):
                    continue
                names.append(line.label)
                ours.append(value[0])
                errs.append(value[1] or 0.0)
                ref = line.paper.get(scale, {}).get(metric)
                paper.append(ref[0] if ref else math.nan)
            pos = list(range(len(names)))
            ax.barh(pos, ours, xerr=errs, color="tab:blue", label="ours")
            ax.scatter(paper, pos, marker="D", color="black", zorder=3, label="paper")
            opt = optimum.get(scale, {}).get(metric)
            if opt is not None and math.isfinite(opt[0]):
                ax.axvline(opt[0], color="tab:red", linestyle="--", label=optimum_label)
            ax.set_yticks(pos)
            ax.set_yticklabels(names if j == 0 else [""] * len(names), fontsize=7)
            ax.invert_yaxis()
            ax.set_xlabel(label)
            ax.set_title(f"{scale}: {label}", fontsize=9)
            if i == 0 and j == len(scales) - 1:
                ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_times(
    ours: Mapping[str, Mapping[str, tuple[float, float | None]]],
    paper: Mapping[str, Mapping[str, tuple[float, float | None]]],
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
