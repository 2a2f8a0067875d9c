"""Problem validation, padding and the reference file format."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from hybridnet_rl.problem.humans import curve_range, learning_curve
from hybridnet_rl.problem.io import (
    ReferenceFormatError,
    load_data,
    load_folder,
    problem_set_files,
    read_problem,
    save_folder,
)
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import ProblemError, ProblemSpec, problem_batch, problem_spec
from tests.conftest import random_spec


def test_example_a_loads_both_duration_sets(small_specs):
    spec = small_specs[0]
    assert spec.name == "problem_0001" and spec.num_tasks == 10 and spec.num_agents == 4
    np.testing.assert_array_equal(spec.durations[:, 2], [54, 33, 31, 95, 31, 39, 74, 40, 92, 43])
    np.testing.assert_array_equal(spec.file_durations[0], [32, 20, 54, 24])
    assert spec.horizon == 524 and spec.waits.tolist() == [[9, 0, 4]]
    assert np.isinf(spec.deadline).all() and spec.is_human.tolist() == [False, False, True, True]


@pytest.mark.parametrize(("name", "sizes"), [("small", (9, 11)), ("medium", (18, 22))])
def test_whole_sets_load(name, sizes):
    specs = load_data(f"paper:{name}")
    assert len(specs) == 200
    assert {s.num_tasks for s in specs} == set(range(sizes[0], sizes[1] + 1))


def test_round_trip(tmp_path, small_specs):
    save_folder(small_specs[:20], tmp_path)
    again = load_folder(tmp_path)
    for a, b in zip(small_specs[:20], again, strict=True):
        for key in ("durations", "file_durations", "deadline", "waits"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        for key in a.lc:
            np.testing.assert_array_equal(a.lc[key], b.lc[key])


@pytest.fixture
def header(tmp_path, reference_folders):
    """A copy of small problem_0001's files in ``tmp_path``, to edit; its header path."""
    for path in reference_folders["small"].glob("problem_0001*"):
        shutil.copy(path, tmp_path / path.name)
    return tmp_path / "problem_0001.txt"


@pytest.mark.parametrize(("suffix", "content"), [("_ddl", ""), ("_ddl", "3 40\n"), ("_wait", "")])
def test_empty_and_one_row_files(tmp_path, header, suffix, content):
    (tmp_path / f"problem_0001{suffix}.txt").write_text(content)
    spec = read_problem(header)
    if content and suffix == "_ddl":
        assert spec.deadline[2] == 40 and np.isinf(np.delete(spec.deadline, 2)).all()


@pytest.mark.parametrize(
    ("suffix", "content", "match"),
    [
        ("_wait", "10 1 x\n", r"_wait.txt:1: non-numeric"),
        ("_wait", "10 1\n", r"_wait.txt:1: expected 3 values"),
        ("_ddl", "3 40\n12 50\n", r"_ddl.txt:2: task id 12 not in 1..10"),
        ("_dur", "1 2 3 4\n", r"_dur.txt: expected 10 rows"),
        ("_human", "", r"_human.txt: expected 10 rows"),
        ("_wait", "10 1 4\n3 3 1\n", r"_wait.txt:2: a wait relates task 3 to itself"),
        ("_wait", "10 1 -4\n", r"_wait.txt:1: wait -4 not in 0..16777216"),
        ("_wait", "10 1 1_0\n", r"_wait.txt:1: non-numeric value '1_0'"),
        ("_ddl", "3 0\n", r"_ddl.txt:1: deadline 0 not in 1..16777216"),
        ("_ddl", "3 NaN\n", r"_ddl.txt:1: 'NaN' is not a finite number"),
        ("", "10 2 2 5 15 100 0.25\n", r"problem_0001.txt:1: expected 8 values, got 7"),
        ("", "10 2 2 5 15 100 0.25 0.25\n" * 2, r"problem_0001.txt:1: expected one header line"),
        ("", "10 0 0 5 15 100 0.25 0.25\n", r"problem_0001.txt:1: no agents"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, header, suffix, content, match):
    (tmp_path / f"problem_0001{suffix}.txt").write_text(content)
    with pytest.raises(ReferenceFormatError, match=match):
        read_problem(header)


def test_missing_folder_and_file(tmp_path, header):
    with pytest.raises(FileNotFoundError):
        load_folder(tmp_path / "nope")
    (tmp_path / "problem_0001_wait.txt").unlink()
    with pytest.raises(ReferenceFormatError, match="missing"):
        read_problem(header)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"durations": [[1.0, 0.0]]}, r"durations\[task 0, agent 1\] = 0.0"),
        ({"durations": [[1.0, float("nan")]]}, "must be positive, not NaN"),
        ({"durations": [1.0, 2.0]}, "must be 2-D"),
        ({"durations": [[1.0]], "waits": [[0, 3, 1.0]]}, "missing task"),
        ({"durations": [[1.0], [2.0]], "waits": [[0, 1, -1.0]]}, "negative"),
        ({"durations": [[1.0], [2.0]], "deadline": [1.0]}, r"deadline must have shape \(2,\)"),
        ({"durations": [[1.0, 1.0]], "is_human": [True]}, "is_human must have shape"),
        # Exactness: float32 holds every integer up to 2**24 (EXACT_TIME_LIMIT), no further.
        ({"durations": [[2.0**24 + 1]]}, r"durations\[task 0, agent 0\] = 16777217.0"),
        ({"durations": [[1e12 + 100]], "deadline": [1e12]}, r"= 1000000000100.0 .*at most"),
        ({"durations": [[float("inf")]]}, r"durations\[task 0, agent 0\] = inf"),
        ({"durations": [[1.0]], "deadline": [2.0**25]}, r"deadline\[task 0\] = 33554432.0"),
        ({"durations": [[1.0]], "deadline": [-np.inf]}, r"deadline\[task 0\] = -inf"),
        ({"durations": [[1.0], [2.0]], "waits": [[0, 1, 2.0**30]]}, "must be in 0..16777216"),
        ({"durations": [[1.0]], "horizon": 2.0**25}, r"horizon must be in \(0, 16777216\]"),
        ({"durations": [[2.0**23]] * 3}, "times can reach 25165824"),
        ({"durations": [[2.0**23], [1.0]], "waits": [[1, 0, 2.0**23]]}, "can reach 16777217"),
        # A learning curve must give durations of at least 1 in every round (c <= 0 does not).
        (
            {
                "durations": [[40.0]],
                "is_human": [True],
                "lc": {"lc_c": [[-20.0]], "lc_k": [[60.0]], "lc_beta": [[1.0]]},
            },
            r"task 0 on human 0: learning curve \(c = -20, k = 60, beta = 1\) gives durations",
        ),
        (
            {"durations": [[3.0]], "is_human": [True], "lc": {"lc_c": [[float("inf")]]}},
            "lc_c holds a non-finite value",
        ),
        (
            {"durations": [[3.0]], "is_human": [True], "lc": {"lc_c": [[2.0**25]]}},
            "gives durations from 33554432 to 33554432",
        ),
    ],
)
def test_problem_errors_name_problem_and_cause(kwargs, match):
    with pytest.raises(ProblemError, match=f"bad: .*{match}"):
        ProblemSpec(name="bad", **kwargs)


def test_wait_cycle_is_not_an_error():
    spec = ProblemSpec([[1.0], [2.0]], waits=[[0, 1, 1.0], [1, 0, 1.0]])
    assert len(spec.waits) == 2


def test_padding_and_extraction_round_trip():
    rng = np.random.default_rng(0)
    specs = [random_spec(rng, n, m) for n, m in [(3, 2), (7, 3), (5, 1)]]
    td = problem_batch(specs)
    assert td.batch_size == torch.Size([3]) and td["durations"].shape == (3, 7, 3)
    assert td["task_mask"].sum(-1).tolist() == [3, 7, 5]
    assert td["agent_mask"].sum(-1).tolist() == [2, 3, 1]
    for idx, spec in enumerate(specs):
        back = problem_spec(td, idx)
        np.testing.assert_array_equal(back.durations, spec.durations)
        np.testing.assert_array_equal(back.deadline, spec.deadline)
        assert sorted(map(tuple, back.waits)) == sorted(map(tuple, spec.waits))


def test_largest_exact_problem_is_accepted_and_evaluated_exactly():
    """At the limit itself: makespan 2**24 exactly, one more unit past the deadline is late."""
    spec = ProblemSpec(
        [[2.0**23], [2.0**23 - 5]],
        waits=[[1, 0, 5.0]],
        deadline=[np.inf, 2.0**24 - 1],
        horizon=2.0**24,
    )
    td = problem_batch([spec])
    result = evaluate_schedule(td, torch.tensor([[[0, 0], [1, 0]]]))
    assert float(result["finish_time"][0, 1]) == 2**24 and not bool(result["feasible"][0])
    spec.deadline[1] = 2.0**24
    result = evaluate_schedule(problem_batch([spec]), torch.tensor([[[0, 0], [1, 0]]]))
    assert bool(result["feasible"][0]) and float(result["makespan"][0]) == 2**24


@pytest.mark.parametrize(
    ("c", "k", "beta", "low", "high"),
    [
        (20.0, 30.0, 0.5, 20, 50),  # learns from c + k down towards c
        (50.0, -30.0, 0.5, 20, 50),  # negative k: slows down from c + k up towards c
        (-20.0, 60.0, 1.0, -20, 40),  # c <= 0: positive at first, not later
        (-20.0, 60.0, 0.0, 40, 40),  # beta = 0: never changes
        (0.5, 0.7, 0.0, 1, 1),  # truncation: int(1.2) = 1
    ],
)
def test_curve_range_bounds_every_round(c, k, beta, low, high):
    got_low, got_high = curve_range(np.array([c]), np.array([k]), np.array([beta]))
    assert (got_low[0], got_high[0]) == (low, high)
    rounds = learning_curve(
        *(torch.full((1,), v, dtype=torch.float32) for v in (c, k, beta)),
        torch.arange(200).unsqueeze(-1),
    )
    assert low <= float(rounds.min()) and float(rounds.max()) <= high


def test_unreadable_file_is_one_line_even_for_root(header, monkeypatch):
    """Root reads chmod 000 files, so a PermissionError is simulated where the file is read."""
    real = Path.read_bytes

    def read_bytes(self):
        if self.name.endswith("_wait.txt"):
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", read_bytes)
    with pytest.raises(ReferenceFormatError, match=r"_wait.txt: cannot read: Permission denied$"):
        read_problem(header)


def test_write_refuses_what_read_would_refuse(tmp_path):
    with pytest.raises(ProblemError, match="integer times only"):
        save_folder([ProblemSpec([[1.5]])], tmp_path)
    with pytest.raises(ProblemError, match="deadlines of at least 1"):
        save_folder([ProblemSpec([[1.0]], deadline=[0.0])], tmp_path)
    assert not list(tmp_path.iterdir())


def test_problem_set_files_lists_only_the_format(tmp_path):
    save_folder([ProblemSpec([[1.0]]), ProblemSpec([[2.0]])], tmp_path)
    (tmp_path / "notes.txt").write_text("kept")
    (tmp_path / "problem_0003_extra.txt").write_text("kept")
    names = [p.name for p in problem_set_files(tmp_path)]
    assert len(names) == 10 and "notes.txt" not in names and "problem_0003_extra.txt" not in names


def test_byte_order_mark_is_no_error(header):
    header.write_bytes(b"\xef\xbb\xbf" + header.read_bytes())
    assert read_problem(header).num_tasks == 10
