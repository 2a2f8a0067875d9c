"""The paper's test sets bundled in the package, and the data specs that name problems."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from hybridnet_rl.data import PAPER_SETS, paper_set_files
from hybridnet_rl.problem.io import load_data, load_folder, read_problem
from hybridnet_rl.trainers.build import compose_config, validation_problems

# SHA-256 over the published files, sorted by name, each as name + NUL + bytes; computed from the
# original reference folders when the bundle was made.
DIGESTS = {
    "small": "af652e7def219d45bdfaabb3816bdb577f9a010c853ce557f61ee467e1673685",
    "medium": "3677efe555dab6b32ab93b8b32173f4700c119c3ee0a29563a3d3e7dfe402380",
}
SUFFIXES = ("", "_ddl", "_dur", "_human", "_loc", "_wait")


@pytest.mark.parametrize("name", PAPER_SETS)
def test_bundle_is_the_published_set_byte_for_byte(name):
    files = paper_set_files(name)
    expected = {f"problem_{i:04d}{s}.txt" for i in range(1, 201) for s in SUFFIXES}
    assert set(files) == expected
    digest = hashlib.sha256()
    for file_name in sorted(files):
        digest.update(file_name.encode() + b"\0" + files[file_name])
    assert digest.hexdigest() == DIGESTS[name]


@pytest.mark.parametrize(
    ("name", "file_name", "sha256"),
    [
        ("small", "problem_0001_human.txt", "499a0a2981a953eca1"),
        ("medium", "problem_0200_dur.txt", "47c40a1d5bb8b88e4a"),
        ("medium", "problem_0017_loc.txt", "50d7231ab7c6ea103d"),
    ],
)
def test_single_files_match_published_checksums(name, file_name, sha256):
    assert hashlib.sha256(paper_set_files(name)[file_name]).hexdigest().startswith(sha256)


def test_literal_contents():
    small, medium = paper_set_files("small"), paper_set_files("medium")
    assert small["problem_0001.txt"] == b"10 2 2 5 15 100 0.25 0.25\n"
    assert small["problem_0001_wait.txt"] == b"10 1 4\n" and small["problem_0001_ddl.txt"] == b""
    assert medium["problem_0200_ddl.txt"] == b"5 53\n12 99\n16 53\n17 79\n"


def _same(a, b):
    assert a.name == b.name
    for key in ("durations", "file_durations", "deadline", "waits", "is_human"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for key in a.lc:
        np.testing.assert_array_equal(a.lc[key], b.lc[key])


@pytest.mark.parametrize("name", PAPER_SETS)
def test_paper_spec_reads_like_the_extracted_folder(name, reference_folders):
    bundled, folder = load_data(f"paper:{name}"), load_folder(reference_folders[name])
    assert [s.name for s in bundled] == [f"problem_{i:04d}" for i in range(1, 201)]
    for a, b in zip(bundled, folder, strict=True):
        _same(a, b)
    assert [s.name for s in load_data(reference_folders[name], limit=3)] == [
        s.name for s in bundled[:3]
    ]


def test_one_problem_specs(reference_folders):
    (by_name,) = load_data("paper:medium/problem_0042")
    (with_txt,) = load_data("paper:medium/problem_0042.txt")
    (by_file,) = load_data(reference_folders["medium"] / "problem_0042.txt")
    _same(by_name, read_problem(reference_folders["medium"] / "problem_0042.txt"))
    _same(by_name, with_txt)
    _same(by_name, by_file)
    assert len(load_data("paper:small", limit=7)) == 7


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("paper:xyz", r"^paper:xyz: no bundled set of that name \(bundled: paper:small, paper:m"),
        ("paper:small/problem_0000", r"^paper:small/problem_0000: no such problem in paper:small"),
        ("paper:small/problem_0001_dur", "no such problem"),
        ("/no/such/folder", r"^/no/such/folder: no such folder"),
    ],
)
def test_bad_specs_say_what_is_missing(spec, match):
    with pytest.raises(FileNotFoundError, match=match):
        load_data(spec)


def test_training_validation_reads_a_bundled_set():
    overrides = ["trainer.validation.data=paper:medium", "trainer.validation.num_problems=3"]
    td = validation_problems(compose_config(overrides))
    assert td["task_mask"].sum(-1).tolist() == [20, 21, 22]  # medium problems 1-3
