"""Markdown of the reproduced tables: one column group per problem scale.

A :class:`Line` holds one method's aggregated metrics per scale (or the reason it has none) and
the paper's numbers; :func:`group_table` lays a metric out as ``ours | paper | optimum`` per
scale, :func:`ours_table` lays several of our metrics side by side.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

#: A table cell's number: ``(mean, population std over repeats)``, std ``None`` for one run.
Stat = tuple[float, float | None]
#: Cell of a scale with no result: the method was not evaluated there.
NOT_RUN = "–"


def stat_cell(value: Stat | float | str | None, digits: int = 2) -> str:
    """``mean ± std`` (``mean`` alone without a std); strings pass through; ``None`` -> –."""
    if value is None:
        return NOT_RUN
    if isinstance(value, str):
        return value
    mean, std = value if isinstance(value, tuple) else (value, None)
    if mean is None or math.isnan(mean):
        return NOT_RUN
    if std is None or math.isnan(std):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


@dataclass
class Line:
    """One method in a table.

    Attributes:
        label: method name as printed.
        runs: ``rounds x repeats`` per scale (printed once when all scales agree).
        ours: per scale, metric -> :data:`Stat`, or a string saying why there is no number.
        paper: per scale, metric -> the paper's :data:`Stat`.
    """

    label: str
    runs: dict[str, str] = field(default_factory=dict)
    ours: dict[str, dict[str, Stat] | str] = field(default_factory=dict)
    paper: Mapping[str, Mapping[str, Stat]] = field(default_factory=dict)

    def value(self, scale: str, metric: str) -> Stat | str | None:
        cell = self.ours.get(scale)
        if cell is None or isinstance(cell, str):
            return cell
        return cell.get(metric)

    def runs_cell(self, scales: Sequence[str]) -> str:
        given = [self.runs[s] for s in scales if s in self.runs]
        if not given:
            return NOT_RUN
        if len(set(given)) == 1:
            return given[0]
        return ", ".join(f"{s[0].upper()}: {self.runs[s]}" for s in scales if s in self.runs)


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def group_table(
    lines: Sequence[Line],
    scales: Sequence[str],
    metric: str,
    optimum: Mapping[str, float | None],
    optimum_title: str = "optimum",
    digits: int = 2,
) -> str:
    """``metric`` per scale as ``ours | paper | optimum`` columns, one row per line."""
    head = ["method", "rounds x repeats"]
    for scale in scales:
        head += [f"{scale}: ours", f"{scale}: paper", f"{scale}: {optimum_title}"]
    out = [_row(head), _row(["---"] * len(head))]
    for line in lines:
        cells = [line.label, line.runs_cell(scales)]
        for scale in scales:
            cells.append(stat_cell(line.value(scale, metric), digits))
            cells.append(stat_cell(line.paper.get(scale, {}).get(metric), digits))
            cells.append(stat_cell(optimum.get(scale), digits))
        out.append(_row(cells))
    return "\n".join(out)


def ours_table(
    lines: Sequence[Line],
    scales: Sequence[str],
    metrics: Sequence[tuple[str, str]],
    digits: int = 2,
) -> str:
    """Several of our metrics (``(key, title)``) per scale, one row per line."""
    head = ["method"] + [f"{scale}: {title}" for scale in scales for _, title in metrics]
    out = [_row(head), _row(["---"] * len(head))]
    for line in lines:
        cells = [line.label]
        for scale in scales:
            cells += [stat_cell(line.value(scale, key), digits) for key, _ in metrics]
        out.append(_row(cells))
    return "\n".join(out)


def simple_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain markdown table."""
    return "\n".join([_row(head), _row(["---"] * len(head)), *(_row(r) for r in rows)])
