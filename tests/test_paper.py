"""Paper reproduction (Tables I-III) and the learning benchmark: formatting, rows, bounds."""

from __future__ import annotations

import math

import pytest
import torch

from hybridnet_rl import checkpoints
from hybridnet_rl.checkpoints import read_checkpoint, save_policy, write_checkpoint
from hybridnet_rl.constants import SCALES
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.paper import QUICK, PaperSettings, reproduce
from hybridnet_rl.paper import learning as learning_benchmark
from hybridnet_rl.paper import settings as paper_settings
from hybridnet_rl.paper.document import paper_row_name
from hybridnet_rl.paper.experiments import STOCHASTIC_SETTINGS, table_i, table_ii
from hybridnet_rl.paper.learning import (
    BOUND,
    LearningSettings,
    executed_human_duration,
    learning_bound,
    run_learning_benchmark,
)
from hybridnet_rl.paper.plots import shared_rows
from hybridnet_rl.paper.runs import Runner, aggregate, clairvoyant_optimum
from hybridnet_rl.paper.settings import (
    NOT_TRAINED,
    RunSpec,
    find_checkpoint,
    table_i_rows,
    table_ii_rows,
)
from hybridnet_rl.paper.tables import NOT_RUN, Line, group_table, stat_cell
from hybridnet_rl.policies import get_policy
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.spec import problem_batch

TINY = PaperSettings(
    problems=2,
    large_count=2,
    repeats=(2, 2, 2),
    ks=(2,),
    cpsat_time_limit=2.0,
    stochastic_repeats=(2, 2, 2),
    stochastic_k=2,
    clairvoyant_time_limit=2.0,
)
EPS = 1e-6


@pytest.fixture(scope="module")
def tiny_sets(small_specs):
    # Every "scale" is two small problems: the tables' logic, not the scales, is under test.
    return {scale: problem_batch(small_specs[i : i + 2]) for i, scale in enumerate(SCALES)}


@pytest.fixture(scope="module")
def untrained_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "hybridnet-untrained.pt"
    return save_policy(get_policy("hybridnet"), path)


@pytest.fixture
def no_shipped(tmp_path, monkeypatch):
    """An empty shipped-checkpoint folder, so tests do not depend on which ones exist."""
    folder = tmp_path / "shipped"
    folder.mkdir()
    monkeypatch.setattr(paper_settings, "CHECKPOINT_DIR", folder)
    monkeypatch.setattr(learning_benchmark, "CHECKPOINT_DIR", folder)
    monkeypatch.setattr(checkpoints, "CHECKPOINT_DIR", folder)  # resolve_checkpoint's names
    return folder


@pytest.mark.parametrize(
    ("value", "digits", "expected"),
    [
        (None, 2, NOT_RUN),
        (NOT_TRAINED, 2, NOT_TRAINED),
        ((1.234, None), 2, "1.23"),
        ((1.234, 0.5), 2, "1.23 ± 0.50"),
        ((math.nan, None), 2, NOT_RUN),
        (3.14159, 3, "3.142"),
        ((2.0, math.nan), 1, "2.0"),
    ],
)
def test_stat_cell(value, digits, expected):
    assert stat_cell(value, digits) == expected


def test_aggregate_population_std_and_single_repeat():
    stats = aggregate([{"feasibility_pct": 50.0}, {"feasibility_pct": 70.0, "stalled": 3}])
    assert stats["feasibility_pct"] == pytest.approx((60.0, 10.0))
    assert aggregate([{"adjusted_makespan": 5.0}])["adjusted_makespan"] == (5.0, None)
    assert "gap_to_optimum_pct" not in aggregate([{"gap_to_optimum_pct": math.nan}])


def test_group_table_layout_and_not_trained():
    lines = [
        Line(
            "A",
            runs={"small": "4 x 10"},
            ours={"small": {"feasibility_pct": (80.0, 0.5)}},
            paper={"small": {"feasibility_pct": (86.9, 0.1)}},
        ),
        Line("B", ours={"small": NOT_TRAINED}),
    ]
    text = group_table(lines, ("small", "medium"), "feasibility_pct", {"small": (87.5, None)})
    head, sep, row_a, row_b = text.splitlines()
    assert head.count("|") == 2 + 2 * 3 + 1 and "small: paper" in head and "medium: optimum" in head
    cells_a = [c.strip() for c in row_a.strip("|").split("|")]
    assert cells_a == ["A", "4 x 10", "80.00 ± 0.50", "86.90 ± 0.10", "87.50", "–", "–", "–"]
    cells_b = [c.strip() for c in row_b.strip("|").split("|")]
    assert cells_b[2] == NOT_TRAINED and cells_b[1] == NOT_RUN


def test_runs_cell_per_scale_when_they_differ():
    line = Line("x", runs={"small": "4 x 10", "large": "4 x 3"})
    assert line.runs_cell(SCALES) == "S: 4 x 10, L: 4 x 3"
    assert line.runs_cell(("small",)) == "4 x 10"


def test_find_checkpoint_mapping_and_generic_fallback(no_shipped, untrained_checkpoint):
    assert find_checkpoint("hybridnet/small/batch_mean", {})[0] is None
    mapped = {"hybridnet/small/batch_mean": str(untrained_checkpoint)}
    assert find_checkpoint("hybridnet/small/batch_mean", mapped)[0] == untrained_checkpoint
    # A generic <policy>-<scale> checkpoint fills the row of the baseline its train_config names.
    state = read_checkpoint(untrained_checkpoint)
    config = {"env": {"semantics": "reference"}, "trainer": {"baseline": "greedy_rollout"}}
    write_checkpoint({**state, "train_config": config}, no_shipped / "hybridnet-small.pt")
    path, how = find_checkpoint("hybridnet/small/greedy_rollout", {})
    assert path == no_shipped / "hybridnet-small.pt" and "greedy_rollout" in how
    path, how = find_checkpoint("hybridnet/small/batch_mean", {})
    assert path is None and "greedy_rollout" in how


def test_rows_without_checkpoints_are_not_trained(no_shipped):
    rows = table_i_rows(TINY, mapping={})
    policy_rows = [r for r in rows if "HybridNet" in r.label or "HetGAT" in r.label]
    assert len(policy_rows) == (1 + 4 + 1) * len(TINY.ks)  # HetGAT, 4 paper rows, generalist
    assert all(r.run is None for r in policy_rows)
    generalist = [r for r in policy_rows if "generalist" in r.label]
    assert len(generalist) == len(TINY.ks) and all(r.scales == SCALES for r in generalist)
    medium = [r for r in policy_rows if "Medium" in r.label]
    assert all(r.scales == ("medium", "large") for r in medium)
    assert [r.label for r in rows][-1] == "CP-SAT (optimum)"
    assert all(r.run is None for r in table_ii_rows(TINY, mapping={}) if "HybridNet" in r.label)


def test_table_ii_has_both_generalists_on_every_scale(no_shipped, untrained_checkpoint):
    mapping = {
        "hybridnet/generalist": str(untrained_checkpoint),
        "hybridnet/generalist-stochastic": str(untrained_checkpoint),
    }
    generalist = [r for r in table_ii_rows(TINY, mapping) if "generalist" in r.label]
    assert ["deterministic" in r.label for r in generalist] == [True, False, False]
    assert all("stochastic training" in r.label for r in generalist[1:])
    assert all(r.run is not None and r.scales == SCALES for r in generalist)
    # the last one ranks the samples over scenarios, and its label says so
    assert [dict(r.run.options).get("scenarios", 0) for r in generalist] == [0, 0, 32]
    assert "32 scenarios" in generalist[2].label


def test_table_i_bounded_by_the_optimum(no_shipped, tiny_sets, untrained_checkpoint):
    mapping = {"hybridnet/small/batch_mean": str(untrained_checkpoint)}
    rows = table_i_rows(TINY, mapping)
    result = table_i(tiny_sets, rows, TINY, Runner(), log=lambda _: None)
    by_label = {line.label: line for line in result.lines}
    for scale in SCALES:
        ceiling = result.optimum[scale]["feasibility_pct"][0]
        for line in result.lines:
            value = line.value(scale, "feasibility_pct")
            if isinstance(value, tuple):
                assert value[0] <= ceiling + EPS, (line.label, scale)
                gap = line.value(scale, "gap_to_optimum_pct")
                assert gap is None or gap[0] >= -EPS, (line.label, scale)
    cpsat = by_label["CP-SAT (optimum)"]
    assert cpsat.value("small", "adjusted_makespan")[0] == pytest.approx(
        result.optimum["small"]["adjusted_makespan"][0]
    )
    hybrid = by_label["HybridNet Small (batch mean), K=2"]
    assert hybrid.runs["small"] == f"{TINY.policy_rounds} x 2"
    assert hybrid.value("small", "adjusted_makespan")[1] is not None  # a std over 2 repeats
    assert by_label["HybridNet Small (greedy rollout), K=2"].ours["small"] == NOT_TRAINED
    excluded, counted = result.lines[0], result.lines[1]
    assert excluded.value("small", "feasibility_pct") == counted.value("small", "feasibility_pct")


def test_table_ii_clairvoyant_bound_holds(no_shipped, tiny_sets):
    rows = [r for r in table_ii_rows(TINY, mapping={}) if r.run is not None]
    result = table_ii(tiny_sets, rows, TINY, Runner(), log=lambda _: None)
    for line in result.lines:
        for scale in SCALES:
            gap = line.value(scale, "gap_to_optimum_pct")
            assert gap is None or gap[0] >= -EPS
            ratio = line.value(scale, "feasibility_vs_ceiling_pct")
            assert ratio[0] <= 100 + EPS


def test_methods_share_the_draws_of_a_seed(tiny_sets):
    """The clairvoyant bound is computed once per (seed, round): that needs equal draws."""
    runner = Runner()
    runs = [
        runner.run(RunSpec(m, rounds=2, repeats=1), tiny_sets["small"], STOCHASTIC_SETTINGS)[0]
        for m in ("edf", "genetic")
    ]
    assert torch.equal(runs[0].realized_durations, runs[1].realized_durations)
    bound = clairvoyant_optimum(tiny_sets["small"], runs[0].realized_durations[:, 0], 2.0)
    opt = bound.optimum()[:, 0]
    for run in runs:
        ok = run.feasible[:, 0] & torch.isfinite(opt)
        assert (opt[ok] <= run.makespan[ok, 0] + EPS).all()
        assert not (run.feasible[:, 0] & torch.isinf(opt)).any()  # proven infeasible = no method


def test_runner_cache_round_trip(tmp_path, tiny_sets):
    spec = RunSpec("edf", rounds=2)
    first = Runner(tmp_path).run(spec, tiny_sets["small"])[0]
    assert len(list(tmp_path.glob("*.pt"))) == 1
    again = Runner(tmp_path).run(spec, tiny_sets["small"])[0]
    assert torch.equal(first.makespan, again.makespan) and torch.equal(first.action, again.action)


def test_learning_bound_below_myopic_optimum():
    problems = problem_batch(get_generator("small", learning="gradual", seed=3).sample(3))
    runner = Runner()
    myopic = runner.run(
        RunSpec("cpsat", rounds=3, options=(("time_limit", 2.0),)), problems, RunSettings()
    )[0]
    bound = learning_bound(problems, 3, 2.0, runner)
    for r, b in enumerate(bound):
        lo, hi = b.optimum()[:, 0], myopic.optimum()[:, r]
        both = torch.isfinite(lo) & torch.isfinite(hi)
        assert (lo[both] <= hi[both] + EPS).all()
    durations = executed_human_duration(myopic, problems)
    assert durations.shape == (3,) and (durations > 0).all()
    # Practice never slows a human down: every cell's duration is non-increasing over rounds.
    realized = myopic.realized_durations
    assert (realized[:, 1:] <= realized[:, :-1] + EPS).all()
    assert (realized[:, -1] < realized[:, 0]).any()  # and gradual learning does speed some up


def test_learning_benchmark_writes_tables(tmp_path, no_shipped):
    settings = LearningSettings(
        preset="small", problems=2, rounds=(2, 3), samples=2, cpsat_time_limit=2.0
    )
    out = run_learning_benchmark(
        out=tmp_path, settings=settings, checkpoints={}, log=lambda _: None
    )
    text = (tmp_path / "learning_rounds.md").read_text()
    assert "## R = 2" in text and "## R = 3" in text and BOUND in text
    assert (tmp_path / "learning_rounds_R3.png").is_file()
    table = out["rounds"][3]
    assert table[BOUND]["total"] <= table["myopic CP-SAT"]["total"] + EPS


@pytest.mark.slow
def test_quick_reproduction_end_to_end(tmp_path, untrained_checkpoint, no_shipped):
    # no shipped checkpoints: one row from the untrained policy, the others must say so
    mapping = {"hybridnet/small/batch_mean": str(untrained_checkpoint)}
    assert reproduce(quick=True, out=tmp_path, checkpoints=mapping) == 0
    text = (tmp_path / "paper_tables.md").read_text()
    for heading in ("## Headline", "## Table I", "## Table II", "## Table III"):
        assert heading in text
    for label in (
        "EDF-reference, stalls excluded",
        "GA (ours)",
        "CP-SAT (optimum)",
        f"HybridNet Small (batch mean), K={QUICK.ks[0]}",
        NOT_TRAINED,
    ):
        assert label in text
    assert "| hybridnet K=8 |" in text
    for png in (
        "paper_table1.png",
        "paper_table2.png",
        "paper_table3.png",
        "learning_rounds_R3.png",
    ):
        assert (tmp_path / png).is_file()


def test_learning_rows_put_the_aware_policy_beside_a_reference_trained_one(
    no_shipped, untrained_checkpoint
):
    shipped = no_shipped / "hybridnet-medium.pt"
    shipped.write_bytes(untrained_checkpoint.read_bytes())
    rows = learning_benchmark.pick_policies("medium", {"hybridnet/gradual": str(shipped)})
    assert [aware for _, _, aware in rows] == [True]  # the same file is not listed twice
    rows = learning_benchmark.pick_policies(
        "medium", {"hybridnet/gradual": str(untrained_checkpoint)}
    )
    assert [(p, aware) for p, _, aware in rows] == [(untrained_checkpoint, True), (shipped, False)]
    assert learning_benchmark.pick_policies("medium", {"hybridnet/gradual": "absent"}) == [
        (shipped, rows[1][1], False)
    ]


@pytest.mark.parametrize(("objective", "marked"), [("self_imitation", True), ("reinforce", False)])
def test_rows_say_when_training_ended_with_self_imitation(
    no_shipped, untrained_checkpoint, tmp_path, objective, marked
):
    state = read_checkpoint(untrained_checkpoint)
    config = {"trainer": {"baseline": "batch_mean", "objective": objective}}
    path = write_checkpoint({**state, "train_config": config}, tmp_path / f"{objective}.pt")
    rows = table_i_rows(TINY, {"hybridnet/small/batch_mean": str(path)})
    row = next(r for r in rows if r.run is not None and r.run.checkpoint == str(path))
    assert ("then self-imitation" in row.label) == marked
    assert row.like_paper == (not marked)
    assert paper_row_name(row.paper_key) == f"HybridNet Small (batch mean), K={TINY.ks[0]}"


def test_plot_panels_share_one_row_set():
    lines = [
        Line("small only", ours={"small": {"feasibility_pct": (80.0, 1.0)}}),
        Line(
            "medium only", ours={"small": NOT_TRAINED, "medium": {"feasibility_pct": (70.0, None)}}
        ),
        Line("nowhere", ours={"small": NOT_TRAINED}),
    ]
    names, values = shared_rows(lines, ("small", "medium"), "feasibility_pct")
    assert names == ["small only", "medium only"]
    assert values["small"][0][:2] == (80.0, 1.0) and values["small"][1][3] == "not trained"
    assert math.isnan(values["medium"][0][0]) and values["medium"][0][3] == "not run"
    assert values["medium"][1][0] == 70.0 and values["medium"][1][3] == ""
