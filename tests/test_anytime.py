"""The anytime benchmark: curves read off CP-SAT's incumbent log, best choices, the CLI."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pytest
import torch

from hybridnet_rl.anytime import CPSATRun, Point, best_choices, cpsat_points
from hybridnet_rl.cli import main


def _longest(logs, wall, horizon=(300.0, 400.0, 500.0)) -> CPSATRun:
    result = SimpleNamespace(
        runtime_s=torch.tensor(wall, dtype=torch.float64)[:, None],
        horizon=torch.tensor(horizon)[:, None],
    )
    bound = torch.tensor([[80.0], [math.nan], [50.0]], dtype=torch.float64)
    incumbents = [torch.tensor(log, dtype=torch.float64).reshape(-1, 3) for log in logs]
    return CPSATRun(result=result, bound=bound, incumbents=incumbents)


def test_cpsat_curve_is_read_off_the_incumbent_log():
    # problem 0 improves at 0.05 s and 0.5 s and runs to the limit; problem 1 finds nothing;
    # problem 2 is solved (and proven optimal) at 2.0 s and stops at 2.1 s.
    logs = [[(0.05, 100, 70), (0.5, 90, 80)], [], [(2.0, 50, 50)]]
    longest = _longest(logs, wall=[10.0, 10.0, 2.1])
    first, second, last = cpsat_points(longest, [0.1, 1.0, 10.0])
    assert first.feasibility_pct == pytest.approx(100 / 3)
    assert first.adjusted_makespan == pytest.approx((100 + 400 + 500) / 3)
    assert first.seconds == pytest.approx(0.1)
    assert second.adjusted_makespan == pytest.approx((90 + 400 + 500) / 3)
    assert last.adjusted_makespan == pytest.approx((90 + 400 + 50) / 3)
    assert last.seconds == pytest.approx((10 + 10 + 2.1) / 3)  # a solved problem stops early
    # gap to the bound: problem 1 has none; infeasible-by-now problem 2 counts with its horizon
    assert first.gap_to_bound_pct == pytest.approx((100 * 20 / 80 + 100 * 450 / 50) / 2)
    assert last.gap_to_bound_pct == pytest.approx((100 * 10 / 80 + 0) / 2)


def test_best_choice_is_the_lowest_makespan_within_the_budget():
    points = [
        Point("edf", "-", 0.005, 60.0, 700.0, 40.0),
        Point("ga", "10", 0.05, 65.0, 650.0, 30.0),
        Point("cpsat", "1 s", 0.9, 70.0, 500.0, 5.0),
    ]
    picks = dict(best_choices(points, budgets=(0.001, 0.01, 0.1, 1.0)))
    assert picks[0.001] is None
    assert picks[0.01].method == "edf" and picks[0.1].method == "ga"
    assert picks[1.0].method == "cpsat"


def test_benchmark_anytime_writes_curves(tmp_path):
    argv = ["benchmark", "--anytime", "--generate", "small:2", "--no-progress"]
    argv += ["--methods", "edf,genetic,hybridnet:hybridnet-small", "--time-limit", "0.3"]
    assert main([*argv, "--samples", "2", "--out", str(tmp_path)]) == 0
    table = (tmp_path / "anytime.md").read_text()
    for row in ("| cpsat | 0.1 s limit |", "| cpsat | 0.3 s limit |", "| edf | - |"):
        assert row in table
    for row in ("| genetic | 100 generations |", "| hybridnet-small | greedy |"):
        assert row in table
    assert "| hybridnet-small | K = 2 |" in table and "K = 4" not in table
    points = json.loads((tmp_path / "anytime.json").read_text())["points"]
    assert len(points) == 3 + 1 + 8 + 3
    assert all(0 <= p["feasibility_pct"] <= 100 and p["seconds"] > 0 for p in points)
    assert (tmp_path / "anytime.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("methods", "message"),
    [("edf,nope", "unknown method 'nope'"), ("hybridnet", "give its checkpoint")],
)
def test_benchmark_anytime_bad_methods_are_one_line(tmp_path, capsys, methods, message):
    argv = ["benchmark", "--anytime", "--generate", "small:2", "--methods", methods]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_cpsat_run_is_cached_and_search_runs_at_each_budget(tmp_path):
    from hybridnet_rl.anytime import MethodSpec, anytime_points
    from hybridnet_rl.problem.generator import get_generator

    problems = get_generator("small", seed=3)(2)
    search = MethodSpec("hybridnet-search", "hybridnet-small")
    common = {"max_time_limit": 0.3, "progress": False, "log": lambda line: None}
    first = anytime_points(problems, [search], cache_dir=tmp_path, **common)
    assert len(list(tmp_path.glob("anytime-cpsat-*.pt"))) == 1
    labels = [(p.method, p.setting) for p in first if p.method != "cpsat"]
    assert labels == [
        ("hybridnet-search (hybridnet-small)", "0.1 s budget"),
        ("hybridnet-search (hybridnet-small)", "0.3 s budget"),
    ]
    # the second call reads CP-SAT's run back: the same curve, wall times included
    again = anytime_points(problems, [], cache_dir=tmp_path, **common)
    assert again == [p for p in first if p.method == "cpsat"]
    other = get_generator("small", seed=4)(2)
    anytime_points(other, [], cache_dir=tmp_path, **common)
    assert len(list(tmp_path.glob("anytime-cpsat-*.pt"))) == 2  # other problems, other run
