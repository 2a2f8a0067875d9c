"""The ``benchmark`` and ``demo`` commands' outputs: a markdown table and summary bar charts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from hybridnet_rl.fileio import save_figure
from hybridnet_rl.paper.tables import simple_table, stat_cell

#: (summary key, column title, decimals) of the benchmark table.
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("feasibility_pct", "feasibility %", 2),
    ("adjusted_makespan", "adjusted makespan", 2),
    ("adjusted_makespan_excluding_stalls", "adj. makespan, stalls excluded", 2),
    ("feasible_makespan", "feasible-only makespan", 2),
    ("gap_to_optimum_pct", "gap to optimum %", 2),
    ("feasibility_vs_ceiling_pct", "feasibility / ceiling %", 2),
    ("runtime_per_problem_s", "runtime / problem (s)", 4),
)


def markdown_table(summaries: dict[str, dict[str, float]]) -> str:
    """One row per method; columns that no method reports are left out."""
    cols = [c for c in COLUMNS if any(c[0] in s for s in summaries.values())]
    head = ["method"] + [title for _, title, _ in cols]
    rows = [
        [method] + [stat_cell(summary.get(key), digits) for key, _, digits in cols]
        for method, summary in summaries.items()
    ]
    return simple_table(head, rows)


def plot_summary(
    summaries: dict[str, dict[str, float]],
    path: str | Path,
    ceiling_pct: float | None = None,
    optimum_makespan: float | None = None,
    title: str = "",
) -> Path:
    """Bar charts of feasibility % and adjusted makespan per method, CP-SAT ceiling dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods: Sequence[str] = list(summaries)
    fig, axes = plt.subplots(1, 2, figsize=(max(8, 1.3 * len(methods) + 4), 4))
    panels = (
        ("feasibility_pct", "feasibility (%)", ceiling_pct, "CP-SAT ceiling"),
        ("adjusted_makespan", "adjusted makespan", optimum_makespan, "CP-SAT optimum"),
    )
    for ax, (key, label, line, line_label) in zip(axes, panels, strict=True):
        values = [summaries[m].get(key, math.nan) for m in methods]
        ax.bar(methods, values, color="tab:blue")
        if line is not None and math.isfinite(line):
            ax.axhline(line, color="tab:red", linestyle="--", label=f"{line_label} ({line:.2f})")
            ax.legend(loc="lower right")
        ax.set_ylabel(label)
        ax.tick_params(axis="x", rotation=30)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
