"""Gantt charts of evaluated schedules: one lane per agent, constraints and failures marked.

Robots and humans get different colours; every bar is labelled with its 1-based task id (as in
the reference files). Deadlines are red ticks at the deadline on the task's lane, waits are grey
arrows from the end of the awaited task to the start of the waiting one, and tasks that miss their
deadline or the horizon are outlined in red; the legend says so. An infeasible schedule says so
first in the title; the rows after its first violation did not execute and are drawn faded, and
the makespan in the title is then the executed prefix's (the evaluator's), not the bars' end.
Tasks without times (not executed, or on a cycle) are listed under the chart.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.problem.schedule import FAILURES

ROBOT_COLOUR, HUMAN_COLOUR, LATE_COLOUR, WAIT_COLOUR = "#4c72b0", "#dd8452", "#c44e52", "0.4"
#: Opacity of the bars of rows after the first violation (planned, never executed).
NOT_EXECUTED_ALPHA = 0.35


def _legend(ax, faded: bool, horizon_drawn: bool) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Patch(facecolor=ROBOT_COLOUR, edgecolor="black", label="robot task"),
        Patch(facecolor=HUMAN_COLOUR, edgecolor="black", label="human task"),
        Patch(
            facecolor="white", edgecolor=LATE_COLOUR, linewidth=2.5, label="late (deadline/horizon)"
        ),
        Line2D([], [], color=LATE_COLOUR, marker="|", ls="", markersize=10, label="deadline dN"),
        Line2D([], [], color=WAIT_COLOUR, marker=">", lw=0.8, label="wait: awaited -> waiting"),
    ]
    if horizon_drawn:
        handles.append(Line2D([], [], color=LATE_COLOUR, ls="--", lw=1, label="horizon"))
    if faded:
        handles.append(
            Patch(facecolor="0.6", alpha=NOT_EXECUTED_ALPHA, label="not executed (after failure)")
        )
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)


def draw_gantt(
    problem: TensorDict,
    index: int,
    action: torch.Tensor,
    result: TensorDict,
    path: str | Path | None = None,
    ax=None,
    title: str = "",
):
    """Draw problem ``index``'s schedule ``action`` ``[N, 2]`` with its evaluation ``result``.

    Args:
        problem: the problem batch.
        index: which problem of the batch.
        action: its schedule (0-based ``(task, agent)`` rows, padding ``-1``).
        result: the evaluator's output for the batch (or the env's next-step TensorDict).
        path: if given, save the figure there (PNG).
        ax: draw into this matplotlib axis instead of a new figure.
        title: figure title (a feasibility and makespan line is appended).

    Returns:
        The matplotlib figure.
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    row = problem[index]
    n_agents = int(row["agent_mask"].sum())
    start = result["start_time"][index].double()
    finish = result["finish_time"][index].double()
    deadline, horizon = row["deadline"].double(), float(row["horizon"])
    is_human = row["is_human"]
    feasible = bool(result["feasible"][index])
    executed = int(result["num_executed"][index])
    if ax is None:
        width = max(8.0, min(20.0, float(torch.nan_to_num(finish, nan=0).max()) / 40 + 6))
        fig, ax = plt.subplots(figsize=(width + 2.5, 1.4 + 0.7 * n_agents))
    else:
        fig = ax.figure
    lane_of = {}
    untimed = []
    faded = False
    bars_end = 0.0
    for position, (task, agent) in enumerate(action.tolist()):
        if task < 0:
            continue
        lane_of[task] = agent
        s, f = float(start[task]), float(finish[task])
        if math.isnan(s):
            untimed.append(task + 1)
            continue
        ran = feasible or position < executed
        faded |= not ran
        bars_end = max(bars_end, f)
        late = f > float(deadline[task]) or f > horizon
        colour = HUMAN_COLOUR if bool(is_human[agent]) else ROBOT_COLOUR
        ax.barh(
            agent,
            f - s,
            left=s,
            height=0.6,
            color=colour,
            alpha=1.0 if ran else NOT_EXECUTED_ALPHA,
            edgecolor=LATE_COLOUR if late else "black",
            linewidth=2.5 if late else 0.6,
        )
        ax.text((s + f) / 2, agent, str(task + 1), ha="center", va="center", fontsize=8)
        if math.isfinite(float(deadline[task])):
            d = float(deadline[task])
            ax.plot([d, d], [agent - 0.4, agent + 0.4], color=LATE_COLOUR, linewidth=1.5)
            ax.text(d, agent + 0.42, f"d{task + 1}", color=LATE_COLOUR, fontsize=6, ha="center")
    waits = torch.nonzero(row["wait_mask"])
    for i, j in waits.tolist():
        if i in lane_of and j in lane_of and not (math.isnan(start[i]) or math.isnan(finish[j])):
            ax.annotate(
                "",
                xy=(float(start[i]), lane_of[i]),
                xytext=(float(finish[j]), lane_of[j]),
                arrowprops={"arrowstyle": "->", "color": WAIT_COLOUR, "linewidth": 0.8},
            )
    finite = [float(v) for v in torch.cat([finish, deadline]) if math.isfinite(float(v))]
    right = max(finite, default=horizon) * 1.05
    horizon_drawn = horizon <= 1.5 * right  # far beyond the schedule it would only squash it
    if horizon_drawn:
        ax.axvline(horizon, color=LATE_COLOUR, linestyle="--", linewidth=1)
        right = max(right, horizon * 1.02)
    ax.set_xlim(0, right)
    _legend(ax, faded, horizon_drawn)
    labels = [f"{'human' if bool(is_human[a]) else 'robot'} {a}" for a in range(n_agents)]
    ax.set_yticks(range(n_agents), labels)
    ax.set_ylim(-0.7, n_agents - 0.3)
    ax.invert_yaxis()
    ax.set_xlabel("time")
    ax.set_title(_summary(result, index, horizon, bars_end, untimed, title), fontsize=9)
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
    return fig


def _summary(result, index, horizon, bars_end, untimed, title) -> str:
    """The title: the caller's line, then feasibility and a makespan that matches the bars or
    says that it is the executed prefix's."""
    makespan = float(result["makespan"][index])
    if bool(result["feasible"][index]):
        summary = f"feasible, makespan {makespan:g}, horizon {horizon:g}"
    else:
        failure = FAILURES[int(result["failure"][index])]
        executed = int(result["num_executed"][index])
        summary = (
            f"INFEASIBLE ({failure}): only the first {executed} rows executed; makespan of that "
            f"prefix {makespan:g}"
        )
        if abs(bars_end - makespan) > 1e-6:
            summary += f" (the planned bars end at {bars_end:g})"
        summary += f", horizon {horizon:g}"
    if untimed:
        summary += f"; not executed / on a cycle: tasks {untimed}"
    return f"{title}\n{summary}" if title else summary
