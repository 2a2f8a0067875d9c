"""Problem validation, padding and the reference file format."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from hybridnet_rl.io import ReferenceFormatError, load_data, load_folder, read_problem, save_folder
from hybridnet_rl.problem import ProblemError, ProblemSpec, problem_batch, problem_spec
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
        ("_ddl", "3 40\n12 50\n", r"_ddl.txt:2: task id 12 is not in 1..10"),
        ("_dur", "1 2 3 4\n", r"_dur.txt: expected 10 rows"),
        ("_human", "", r"_human.txt: expected 10 rows"),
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
