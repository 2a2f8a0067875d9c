"""Gantt charts: feasibility stated plainly, a makespan that matches the bars, a full legend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
import torch  # noqa: E402

from hybridnet_rl.problem.gantt import draw_gantt  # noqa: E402
from hybridnet_rl.problem.generator import get_generator  # noqa: E402
from hybridnet_rl.problem.schedule import evaluate_schedule  # noqa: E402
from hybridnet_rl.solvers import get_solver  # noqa: E402


@pytest.fixture(scope="module")
def problems():
    td = get_generator("small", seed=0)(2)
    return td.update(get_solver("edf")(td.clone()).select("action"))


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_feasible_title_makespan_is_the_bars_end(problems, semantics):
    result = evaluate_schedule(problems, problems["action"], semantics)
    feasible = result["feasible"].nonzero().flatten().tolist()
    assert feasible, "EDF schedules some generated problem feasibly"
    b = feasible[0]
    fig = draw_gantt(problems, b, problems["action"][b], result, title="t")
    ax = fig.axes[0]
    ends = [p.get_x() + p.get_width() for p in ax.patches if p.get_width() > 0]
    summary = ax.get_title().splitlines()[1]
    assert summary.startswith("feasible, makespan")
    assert f"makespan {max(ends):g}," in summary
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for word in ("robot", "human", "late", "deadline", "wait"):
        assert any(word in label for label in labels), word


def test_infeasible_schedule_says_so_and_names_the_prefix(problems):
    td = problems.clone()
    fourth = int(td["action"][0, 3, 0])
    td["deadline"][0, fourth] = 1.0  # no task finishes by time 1: the fourth row fails
    result = evaluate_schedule(td, td["action"], "exact")
    assert not bool(result["feasible"][0]) and int(result["num_executed"][0]) == 3
    fig = draw_gantt(td, 0, td["action"][0], result)
    summary = fig.axes[0].get_title()
    assert summary.startswith("INFEASIBLE (deadline)")
    assert "prefix" in summary and "planned bars end at" in summary
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("not executed" in label for label in labels)
    alphas = {p.get_alpha() for p in fig.axes[0].patches if p.get_width() > 0}
    assert len(alphas) == 2  # executed rows opaque, the planned rest faded
    assert torch.isfinite(result["makespan"][0])
