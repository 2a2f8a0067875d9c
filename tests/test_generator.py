import numpy as np
import pytest

from hybridnet_rl.problem.consistency import consistent, relaxed_stn_consistent
from hybridnet_rl.problem.generator import (
    CHUNK,
    PRESETS,
    GenerationError,
    ProblemGenerator,
    get_generator,
    team_errors,
)
from hybridnet_rl.problem.io import read_problem, write_problem
from hybridnet_rl.problem.spec import problem_spec


def full_stn_consistent(spec, coef=2.0) -> bool:
    """Independent oracle: Floyd–Warshall on the full reference STN (start and finish events)."""
    n = spec.num_tasks
    lo, hi = spec.file_durations.min(1), spec.file_durations.max(1)
    size = 2 * n + 2
    d = np.full((size, size), np.inf)
    np.fill_diagonal(d, 0)
    d[0, 1] = coef * spec.file_durations.sum(0).max()
    for i in range(n):
        s, f = 2 + 2 * i, 3 + 2 * i
        d[s, 0] = 0
        d[1, f] = 0
        d[s, f] = hi[i]
        d[f, s] = -lo[i]
        if np.isfinite(spec.deadline[i]):
            d[0, f] = spec.deadline[i]
    for i, j, w in spec.waits:
        d[2 + 2 * int(i), 3 + 2 * int(j)] = -w
    for k in range(size):
        d = np.minimum(d, d[:, [k]] + d[[k], :])
    return bool((np.diag(d) >= 0).all())


@pytest.mark.parametrize(
    ("name", "count", "robots", "humans"),
    [
        ("small", 40, 2, 2),
        ("medium", 40, 2, 2),
        ("large", 10, 2, 2),
        ("xl", 4, 4, 4),
        ("xxl", 2, 8, 8),
    ],
)
def test_presets_sizes(name, count, robots, humans):
    gen = get_generator(name, seed=1)
    lo, hi = PRESETS[name]["num_tasks"]
    specs = gen.sample(count)
    assert all(lo <= s.num_tasks <= hi for s in specs)
    team = [False] * robots + [True] * humans
    assert all(s.is_human.tolist() == team for s in specs)
    td = gen(2)
    assert td["durations"].shape == (2, hi, robots + humans)
    assert gen.label == name


def test_presets_cover_the_issue_scales():
    assert PRESETS["xl"] == {"num_tasks": (90, 110), "num_robots": 4, "num_humans": 4}
    xxl = {"num_tasks": (180, 220), "num_robots": 8, "num_humans": 8, "rejection": "task"}
    assert PRESETS["xxl"] == xxl


def test_overrides_and_labels():
    gen = get_generator("medium", num_robots=3, num_tasks=None, num_humans=None)
    assert (gen.num_tasks, gen.num_robots, gen.num_humans) == ((18, 22), 3, 2)
    assert gen.label == "n18-22-r3-h2" and gen.describe() == "18-22 tasks, 3 robots + 2 humans"
    # The same team as another preset is named after that preset.
    assert get_generator("small", num_tasks=(90, 110), num_robots=4, num_humans=4).label == "xl"
    assert ProblemGenerator(num_tasks=7, num_robots=0, num_humans=1).label == "n7-r0-h1"


def test_large_problems_are_drawn_in_smaller_chunks():
    assert get_generator("large").chunk == CHUNK  # the paper's scales keep their sequences
    xxl = get_generator("xxl", seed=0)
    assert 1 <= xxl.chunk < 32
    specs = xxl.sample(xxl.chunk + 1)  # crosses a chunk boundary
    assert len({s.name for s in specs}) == len(specs)
    assert all(full_stn_consistent(s) for s in specs[-2:])


@pytest.mark.parametrize(
    ("team", "key", "words"),
    [
        (((0, 5), 2, 2), "num_tasks", "at least 1"),
        (((9, 3), 2, 2), "num_tasks", "above the high end"),
        (((9, 11), -1, 2), "num_robots", "0 or more"),
        (((9, 11), 2, -3), "num_humans", "0 or more"),
        (((9, 11), 0, 0), "team", "at least one agent"),
    ],
)
def test_team_errors_name_the_argument(team, key, words):
    errors = team_errors(*team)
    assert list(errors) == [key] and words in errors[key]
    with pytest.raises(ValueError, match=key):
        ProblemGenerator(*team)


def test_valid_teams_have_no_errors():
    assert team_errors((1, 1), 0, 1) == {} and team_errors(200, 16, 0) == {}


def test_seeded_reproducible():
    a, b = ProblemGenerator(seed=5)(6), ProblemGenerator(seed=5)(6)
    assert (a == b).all()
    c = ProblemGenerator(seed=6)(6)
    assert not (a["durations"] == c["durations"]).all()
    gen = ProblemGenerator(seed=5)
    first = gen(6)
    gen.reseed(5)
    assert (gen(6) == first).all()


def test_reference_distributions():
    specs = ProblemGenerator(num_tasks=(9, 11), seed=0).sample(200)
    lc = {k: np.concatenate([s.lc[k][:, 2:].ravel() for s in specs]) for k in specs[0].lc}
    total = lc["lc_c"] + lc["lc_k"]
    assert total.min() >= 30 and total.max() <= 99
    assert lc["lc_c"].min() >= 15 and (lc["lc_k"] >= 2).all()
    assert lc["lc_c_std"].min() >= 1 and lc["lc_c_std"].max() <= 26
    stdev2 = lc["lc_c_std"] ** 2 + lc["lc_k_std"] ** 2
    assert stdev2.max() <= 27**2  # stdev in 1..27
    for s in specs:
        beta = s.lc["lc_beta"][:, 2:]
        assert beta.min() >= 10 and beta.max() <= 10 * s.num_tasks - 1
        assert (s.lc["lc_beta_std"][:, 2:] < np.maximum(beta // 3, 2)).all()
        assert (s.lc["lc_c"][:, :2] == 0).all()  # robots have no curve
        assert s.file_durations.min() >= 15 and s.file_durations.max() <= 100
        np.testing.assert_array_equal(s.durations[:, :2], s.file_durations[:, :2])
        np.testing.assert_array_equal(
            s.durations[:, 2:], np.trunc(s.lc["lc_c"] + s.lc["lc_k"])[:, 2:]
        )
        assert s.horizon == s.file_durations.sum(0).max()
        assert ((s.waits[:, 2] >= 1) & (s.waits[:, 2] <= 10)).all()
        dl = s.deadline[np.isfinite(s.deadline)]
        assert ((dl >= 1) & (dl <= 5 * s.num_tasks)).all()
    # Reference statistics (docs/reference-semantics.md §1.1): 0.58 deadlines, 2.37 waits per small
    # problem; c+k mean 64.4.
    assert 0.3 < np.mean([np.isfinite(s.deadline).sum() for s in specs]) < 0.9
    assert 1.9 < np.mean([len(s.waits) for s in specs]) < 2.9
    assert 60 < total.mean() < 69


@pytest.mark.parametrize("learning", ["reference", "gradual"])
def test_every_problem_consistent(learning):
    gen = ProblemGenerator(num_tasks=(18, 22), learning=learning, seed=3)
    for spec in gen.sample(25):
        assert full_stn_consistent(spec)


def test_per_task_rejection_is_consistent_and_keeps_deadlines():
    """At XXL the reference rule accepts almost no draw; the per-task rule still draws problems
    with deadlines, every one consistent (checked by the independent full-STN oracle)."""
    gen = ProblemGenerator(num_tasks=(18, 22), rejection="task", seed=5)
    specs = gen.sample(30)
    assert all(full_stn_consistent(s) for s in specs)
    deadlines = np.mean([np.isfinite(s.deadline).sum() for s in specs])
    reference = ProblemGenerator(num_tasks=(18, 22), seed=5).sample(30)
    assert 0.5 * np.mean([np.isfinite(s.deadline).sum() for s in reference]) < deadlines
    assert np.mean([len(s.waits) for s in specs]) > 3  # ~ wait_prob per task
    assert get_generator("xxl").rejection == "task" and get_generator("xl").rejection == "problem"
    with pytest.raises(GenerationError, match="rejection='task'"):
        ProblemGenerator(num_tasks=200, num_robots=8, num_humans=8, max_tries=30, seed=0)(1)


def test_rejection_detects_inconsistency():
    lo = np.array([20.0, 20.0])
    none = np.zeros((0, 3))
    assert relaxed_stn_consistent(lo, np.array([20.0, np.inf]), none, 100.0)
    assert not relaxed_stn_consistent(lo, np.array([19.0, np.inf]), none, 100.0)
    cycle = np.array([[0, 1, 1], [1, 0, 1]])
    assert not relaxed_stn_consistent(lo, np.full(2, np.inf), cycle, 1000.0)
    chain = np.array([[1, 0, 5]])  # f_1 >= 20 + 5 + 20
    assert relaxed_stn_consistent(lo, np.array([np.inf, 45.0]), chain, 100.0)
    assert not relaxed_stn_consistent(lo, np.array([np.inf, 44.0]), chain, 100.0)
    assert not relaxed_stn_consistent(lo, np.full(2, np.inf), chain, 44.0)


def test_fast_check_matches_full_stn():
    gen = ProblemGenerator(num_tasks=6, deadline_prob=0.15, wait_prob=0.6, seed=0)
    specs = gen.sample(1)
    spec = specs[0]
    agree, verdicts = [], []
    for _ in range(200):
        deadline, gap = gen._constraints(np.array([6]), np.ones((1, 6), dtype=bool))
        fast = consistent(spec.file_durations.min(1)[None], deadline, gap, 2 * spec.horizon)[0]
        i, j = np.nonzero(np.isfinite(gap[0]))
        spec.deadline, spec.waits = deadline[0], np.stack([i, j, gap[0, i, j]], 1)
        agree.append(fast == full_stn_consistent(spec))
        verdicts.append(fast)
    assert all(agree)
    assert 10 < sum(verdicts) < 190  # both outcomes are exercised


def test_gradual_setting():
    specs = ProblemGenerator(learning="gradual", seed=2).sample(50)
    beta = np.concatenate([s.lc["lc_beta"][:, 2:].ravel() for s in specs])
    c = np.concatenate([s.lc["lc_c"][:, 2:].ravel() for s in specs])
    k = np.concatenate([s.lc["lc_k"][:, 2:].ravel() for s in specs])
    assert beta.min() >= 0.2 and beta.max() <= 0.8
    share = k / (c + k)
    assert share.min() >= 0.25 and share.max() <= 0.65 and c.min() >= 15
    # Still learning after three rounds: at least 9 % of k remains at n = 3.
    assert (np.exp(-3 * beta) > 0.09).all()


def test_any_team_size_and_round_trip(tmp_path):
    for robots, humans in [(0, 3), (3, 0), (1, 1)]:
        gen = ProblemGenerator(num_tasks=(1, 5), num_robots=robots, num_humans=humans, seed=0)
        td = gen(4)
        assert td["durations"].shape == (4, 5, robots + humans)
        assert (td["is_human"].sum(-1) == humans).all()
    spec = ProblemGenerator(learning="gradual", seed=4).sample(1)[0]
    back = read_problem(write_problem(spec, tmp_path, 1))
    np.testing.assert_allclose(back.durations, spec.durations)
    np.testing.assert_allclose(back.lc["lc_beta"], spec.lc["lc_beta"])
    td = ProblemGenerator(seed=4).batch([spec])
    np.testing.assert_array_equal(problem_spec(td, 0).durations, spec.durations)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"num_tasks": (5, 3)},
        {"num_robots": 0, "num_humans": 0},
        {"learning": "fast"},
        {"duration_range": (15, 20)},
    ],
)
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        ProblemGenerator(**kwargs)
    with pytest.raises(ValueError, match="unknown generator preset"):
        get_generator("huge")


def test_gives_up_with_clear_error():
    # Deadlines are at most 10N/R = 25 but every task takes at least 40.
    gen = ProblemGenerator(
        num_tasks=5, duration_range=(40, 100), deadline_prob=1.0, max_tries=20, seed=0
    )
    with pytest.raises(RuntimeError, match="no consistent deadlines"):
        gen.sample(1)
