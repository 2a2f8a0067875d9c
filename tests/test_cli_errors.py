"""Every bad input the command line knows of, in one table: exit status 2, one line, no work.

Each case builds its input in a temporary folder (a copy of ``paper:small/problem_0001``, edited),
runs ``main`` in process and checks the exit status and the one-line message. In the bad cases the
long work (running a method, drawing problems) is replaced by a tripwire, so a refusal that comes
only after the work fails the test. One case also runs as a real subprocess, where a traceback
would show.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import hybridnet_rl.evaluation as evaluation
import hybridnet_rl.problem.generator as generator
from hybridnet_rl.cli import main
from hybridnet_rl.data import paper_set_files
from hybridnet_rl.problem.io import problem_set_files

STEM = "problem_0001"


def _copy_problem(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in paper_set_files("small").items():
        if name.startswith(STEM):
            (folder / name).write_bytes(data)
    return folder


def _replace_first_duration(value: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        path = folder / f"{STEM}_dur.txt"
        lines = path.read_text().splitlines()
        lines[0] = " ".join([value, *lines[0].split()[1:]])
        path.write_text("\n".join(lines) + "\n")

    return edit


def _all_durations(value: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        path = folder / f"{STEM}_dur.txt"
        rows = [" ".join(value for _ in line.split()) for line in path.read_text().splitlines()]
        path.write_text("\n".join(rows) + "\n")

    return edit


def _human_row(first_row: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        path = folder / f"{STEM}_human.txt"
        lines = path.read_text().splitlines()
        lines[0] = first_row
        path.write_text("\n".join(lines) + "\n")

    return edit


def _write(suffix: str, content: bytes) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        (folder / f"{STEM}{suffix}.txt").write_bytes(content)

    return edit


def _directory_instead_of(suffix: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        path = folder / f"{STEM}{suffix}.txt"
        path.unlink()
        path.mkdir()

    return edit


def _existing_problems(folder: Path) -> None:
    assert main(["generate", "--count", "5", "--out", str(folder / "gen")]) == 0


def _existing_file(folder: Path) -> None:
    (folder / "file.txt").write_text("not a folder\n")


#: c = -20, k = 60, beta = 1 for both humans: int(c + k) = 40 in round 0, then 2, -12, -17.
NONPOSITIVE_CURVE = " ".join(["-20", "0", "60", "0", "1", "0"] * 2)


@dataclass
class Case:
    """One command line: ``{data}`` is the edited problem folder, ``{tmp}`` the test's folder."""

    id: str
    argv: list[str]
    message: str  # regex the one stderr line must match (status 2), or stdout's last (status 0)
    edits: list[Callable[[Path], None]] = field(default_factory=list)  # of the problem folder
    status: int = 2
    setup: Callable[[Path], None] | None = None  # of the test's folder, before the tripwire


def _solve(method: str = "edf", *extra: str) -> list[str]:
    return ["solve", "--method", method, "--data", "{data}", "--rounds", "4", *extra]


def _out(name: str) -> list[str]:
    return ["--out", f"{{tmp}}/{name}"]


SOLVE_GEN = ["solve", "--method", "edf", "--generate", "small:2", "--rounds", "1"]
SEARCH_GEN = ["solve", "--method", "hybridnet-search", "--generate", "small:2", "--rounds", "1"]
BENCH_GEN = ["benchmark", "--methods", "edf", "--generate", "small:2", "--rounds", "1"]
SHOW = ["show", "{data}/problem_0001.txt", "--method", "edf"]

BAD: list[Case] = [
    # Section 2: impossible inputs are refused at load time, whatever the method.
    *(
        Case(
            f"curve_nonpositive_{method}",
            [*_solve(method), *_out("r.json")],
            r"_human.txt:1: human 1's learning curve \(c = -20, k = 60, beta = 1\) gives "
            r"durations from -20 to 40 over the rounds; every round's must be in 1\.\.16777216$",
            [_human_row(NONPOSITIVE_CURVE)],
        )
        for method in ("hybridnet", "edf", "cpsat")
    ),
    Case(
        "duration_beyond_float32_1e12",
        [*_solve(), *_out("r.json")],
        r"_dur.txt:1: duration 1000000000100 not in 1\.\.16777216$",
        [_replace_first_duration("1000000000100"), _write("_ddl", b"1 1000000000000\n")],
    ),
    Case(
        "duration_2p24_plus_1",
        [*_solve(), *_out("r.json")],
        r"_dur.txt:1: duration 16777217 not in 1\.\.16777216$",
        [_replace_first_duration("16777217"), _write("_ddl", b"1 16777216\n")],
    ),
    Case(
        "deadline_beyond_float32",
        [*_solve(), *_out("r.json")],
        r"_ddl.txt:1: deadline 1000000000000 not in 1\.\.16777216$",
        [_write("_ddl", b"1 1000000000000\n")],
    ),
    Case(
        "makespan_beyond_float32",
        [*_solve(), *_out("r.json")],
        r"problem_0001.txt: problem_0001: times can reach 20000004 \(each task's longest duration "
        r"plus every wait\), beyond 16777216 = 2\*\*24",
        [_all_durations("2000000")],
    ),
    Case(
        "fractional_duration",
        [*_solve(), *_out("r.json")],
        r"_dur.txt:1: duration 10.5 is not an integer$",
        [_replace_first_duration("10.5")],
    ),
    Case(
        "two_deadlines_for_one_task",
        [*_solve(), *_out("r.json")],
        r"_ddl.txt:2: a second deadline for task 3 \(first on line 1\)$",
        [_write("_ddl", b"3 400\n3 100\n")],
    ),
    Case(
        "two_waits_for_one_pair",
        [*_solve(), *_out("r.json")],
        r"_wait.txt:3: a second wait for tasks \(10, 1\) \(first on line 1\)$",
        [_write("_wait", b"10 1 4\n\n10 1 5\n")],
    ),
    Case(
        "fractional_task_count",
        [*_solve(), *_out("r.json")],
        r"problem_0001.txt:1: task count N 10.5 is not an integer$",
        [_write("", b"10.5 2 2 5 15 100 0.25 0.25\n")],
    ),
    Case(
        "inf_human_parameter_cpsat",
        [*_solve("cpsat"), *_out("r.json")],
        r"_human.txt:1: 'inf' is not a finite number$",
        [_human_row("inf 17 3 18 10 1 33 6 11 5 25 5")],
    ),
    Case(
        "negative_std_human_parameter",
        [*_solve(), *_out("r.json")],
        r"_human.txt:1: beta and the standard deviations must be non-negative$",
        [_human_row("51 -17 3 18 10 1 33 6 11 5 25 5")],
    ),
    # Section 3: unreadable input, one line.
    Case(
        "binary_duration_file",
        [*_solve(), *_out("r.json")],
        r"_dur.txt:2: not UTF-8 text \(byte 0x80\); a binary file\?$",
        [_write("_dur", bytes(range(256)) * 4)],
    ),
    Case(
        "non_utf8_wait_file",
        [*_solve(), *_out("r.json")],
        r"_wait.txt:2: not UTF-8 text \(byte 0xb4\)",
        [_write("_wait", b"10 1 4\n2 1 \xb4\n")],
    ),
    Case(
        "nan_in_header_counts",
        [*_solve(), *_out("r.json")],
        r"problem_0001.txt:1: 'nan' is not a finite number$",
        [_write("", b"nan 2 2 5 15 100 0.25 0.25\n")],
    ),
    Case(
        "inf_in_header_counts",
        [*_solve(), *_out("r.json")],
        r"problem_0001.txt:1: 'inf' is not a finite number$",
        [_write("", b"10 inf 2 5 15 100 0.25 0.25\n")],
    ),
    Case(
        "number_overflowing_float",
        [*_solve(), *_out("r.json")],
        r"problem_0001.txt:1: 1e999 is too large for a number$",
        [_write("", b"10 1e999 2 5 15 100 0.25 0.25\n")],
    ),
    Case(
        "folder_instead_of_duration_file",  # fails for root too, unlike a chmod 000 file
        [*_solve(), *_out("r.json")],
        r"_dur.txt: not a regular file$",
        [_directory_instead_of("_dur")],
    ),
    # Values CP-SAT could not take (OverflowError / TypeError before) never reach it.
    Case(
        "duration_too_large_for_cpsat",
        [*_solve("cpsat"), *_out("r.json")],
        r"_dur.txt:1: duration 100000000000000000000 not in 1\.\.16777216$",
        [_replace_first_duration("1e20")],
    ),
    Case(
        "duration_int64_max_for_cpsat",
        [*_solve("cpsat"), *_out("r.json")],
        r"_dur.txt:1: duration 9223372036854775808 not in 1\.\.16777216$",
        [_replace_first_duration("9223372036854775807")],
    ),
    Case(
        "wait_too_large_for_cpsat",
        [*_solve("cpsat"), *_out("r.json")],
        r"_wait.txt:1: wait 1000000000000000019884624838656 not in 0\.\.16777216$",
        [_write("_wait", b"10 1 1e30\n")],
    ),
    # Arguments.
    Case(
        "solve_seed_negative", [*SOLVE_GEN, "--seed", "-1", *_out("r.json")], r"--seed -1: a seed"
    ),
    Case(
        "generate_seed_negative",
        ["generate", "--count", "2", "--seed", "-1", *_out("gen")],
        r"--seed -1: a seed must be a non-negative integer$",
    ),
    Case(
        "generate_spec_seed_negative",
        ["solve", "--method", "edf", "--generate", "small:2:-1", *_out("r.json")],
        r"--generate small:2:-1: SEED -1: a seed must be a non-negative integer$",
    ),
    Case("show_seed_negative", [*SHOW, "--seed", "-1", *_out("g.png")], r"--seed -1: a seed"),
    Case("benchmark_seed_negative", [*BENCH_GEN, "--seed", "-1", *_out("b")], r"--seed -1"),
    Case("solve_out_existing_folder", [*SOLVE_GEN, "--out", "{tmp}"], r"is a folder; give a file"),
    Case(
        "solve_out_under_a_file",
        [*SOLVE_GEN, *_out("file.txt/r.json")],
        r"--out .*/file.txt/r.json: .*/file.txt is a file, not a folder$",
        setup=_existing_file,
    ),
    Case(
        "benchmark_out_is_a_file",
        [*BENCH_GEN, *_out("file.txt")],
        r"--out .*/file.txt: is a file, not a folder$",
        setup=_existing_file,
    ),
    Case(
        "benchmark_out_under_a_file",
        [*BENCH_GEN, *_out("file.txt/b")],
        r"file.txt is a file, not a folder$",
        setup=_existing_file,
    ),
    Case(
        "generate_out_is_a_file",
        ["generate", "--count", "2", *_out("file.txt")],
        r"file.txt: is a file, not a folder$",
        setup=_existing_file,
    ),
    Case(
        "show_out_txt",
        [*SHOW, *_out("g.txt")],
        r"--out .*/g.txt: give an image file name ending in one of .*\.pdf.*\.png",
    ),
    Case("show_out_folder", [*SHOW, "--out", "{tmp}"], r"is a folder; give a file name$"),
    Case("show_out_no_extension", [*SHOW, *_out("gantt")], r"give an image file name ending in"),
    Case(
        "benchmark_methods_comma",
        ["benchmark", "--methods", ",", "--generate", "small:2", *_out("b")],
        r"--methods ',': names no method$",
    ),
    Case("time_limit_nan", [*SOLVE_GEN, "--time-limit", "nan", *_out("r.json")], r"nan: must be"),
    Case("time_limit_inf", [*SOLVE_GEN, "--time-limit", "inf", *_out("r.json")], r"inf: must be"),
    Case("time_limit_zero", [*SOLVE_GEN, "--time-limit", "0", *_out("r.json")], r"0.0: must be"),
    Case("workers_zero", [*SOLVE_GEN, "--workers", "0", *_out("r.json")], r"--workers 0: must"),
    Case(
        "search_time_limit_negative",
        [*SEARCH_GEN, "--time-limit", "-1", *_out("r.json")],
        r"--time-limit -1.0: must be a positive, finite number$",
    ),
    Case(
        "search_time_limit_nan",
        [*SEARCH_GEN, "--time-limit", "nan", *_out("r.json")],
        r"--time-limit nan: must be",
    ),
    Case(
        "samples_zero",
        ["solve", "--method", "hybridnet", "--generate", "small:2", "--samples", "0"],
        r"--samples must be at least 1, got 0$",
    ),
    Case("limit_zero", [*SOLVE_GEN, "--limit", "0", *_out("r.json")], r"--limit must be at least"),
    Case("rounds_zero", [*SOLVE_GEN[:-1], "0", *_out("r.json")], r"--rounds must be at least 1"),
    # Section 4.
    Case(
        "generate_into_folder_with_problems",
        ["generate", "--count", "3", "--seed", "1", *_out("gen")],
        r"--out .*/gen: already holds problems \(25 files\); pass --overwrite",
        setup=_existing_problems,
    ),
    # Bad inputs the command line already refused in one line.
    Case(
        "unknown_method", ["solve", "--method", "nope", "--generate", "small:2"], "unknown method"
    ),
    Case(
        "no_such_folder", ["solve", "--method", "edf", "--data", "/no/such/dir"], "no such folder"
    ),
    Case("bad_scale", ["solve", "--method", "edf", "--generate", "tiny:2"], "SCALE:COUNT"),
    Case("bad_count", ["solve", "--method", "edf", "--generate", "small:x"], "must be integers"),
    Case(
        "benchmark_unknown_method_after_a_good_one",
        ["benchmark", "--methods", "edf,nope", "--generate", "small:2"],
        "unknown method 'nope'",
    ),
    Case("methods_missing", ["benchmark", "--generate", "small:2"], "--methods is required"),
    Case(
        "unknown_bundled_set", ["solve", "--method", "edf", "--data", "paper:large"], "no bundled"
    ),
    Case(
        "unknown_bundled_problem",
        ["solve", "--method", "edf", "--data", "paper:small/problem_0201"],
        "no such problem",
    ),
    Case("show_whole_set", ["show", "paper:small", "--method", "edf"], "names 200 problems"),
    Case("show_no_such_problem", ["show", "/no/such/problem_0001.txt"], "no such folder or prob"),
]

GOOD: list[Case] = [
    Case(
        "good_solve_generated", [*SOLVE_GEN, *_out("r.json")], r"^edf: feasibility .*->", status=0
    ),
    Case("good_solve_folder", [*_solve("cpsat"), *_out("r.json")], r"^cpsat: feasib", status=0),
    Case(
        "good_benchmark",
        [*BENCH_GEN, "--methods", "random,edf", "--time-limit", "5", *_out("b")],
        r"wrote .*table.md, plot.png, results.json$",
        status=0,
    ),
    Case("good_show_png", [*SHOW, *_out("g.png")], r"^wrote .*/g.png$", status=0),
    Case("good_show_pdf", [*SHOW, *_out("g.pdf")], r"^wrote .*/g.pdf$", status=0),
    Case("good_generate", ["generate", "--count", "3", *_out("gen")], r"^wrote 3 small", status=0),
    Case(
        "good_generate_overwrite",
        ["generate", "--count", "3", "--seed", "1", "--overwrite", *_out("gen")],
        r"^wrote 3 small problems .* to .*/gen \(replaced 25 old problem files\)$",
        status=0,
        setup=_existing_problems,
    ),
]


def _run(case: Case, tmp_path: Path, capsys) -> tuple[str, str]:
    """Run ``case`` (its setup done) in process; returns ``(stdout, stderr)``."""
    data = _copy_problem(tmp_path / "data")
    for edit in case.edits:
        edit(data)
    argv = [a.replace("{data}", str(data)).replace("{tmp}", str(tmp_path)) for a in case.argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / ("o.png" if argv[0] == "show" else "o"))]
    if argv[0] in ("solve", "benchmark"):
        argv.append("--no-progress")
    capsys.readouterr()
    with warnings.catch_warnings():  # a user sees warnings on stderr, so the test does too
        warnings.simplefilter("always")
        warnings.showwarning = _print_warning
        status = main(argv)
    out, err = capsys.readouterr()
    assert status == case.status, (out, err)
    assert "Traceback" not in out + err
    return out, err


def _print_warning(message, category, filename, lineno, file=None, line=None) -> None:
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _tripwire(*args, **kwargs):
    raise AssertionError("the long work started before the input was refused")


@pytest.mark.parametrize("case", BAD, ids=lambda c: c.id)
def test_bad_input_is_one_line_exit_2_before_work(case, tmp_path, capsys, monkeypatch):
    if case.setup is not None:
        case.setup(tmp_path)
    # the commands import these where they run, so patching the defining modules reaches them
    monkeypatch.setattr(evaluation, "run_method", _tripwire)
    monkeypatch.setattr(generator, "get_generator", _tripwire)
    out, err = _run(case, tmp_path, capsys)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"hybridnet-rl {case.argv[0]}: error: ")
    assert re.search(case.message, lines[0]), lines[0]
    assert out == ""


@pytest.mark.parametrize("case", GOOD, ids=lambda c: c.id)
def test_good_input_runs(case, tmp_path, capsys):
    if case.setup is not None:
        case.setup(tmp_path)
    out, _ = _run(case, tmp_path, capsys)
    assert re.search(case.message, out.strip().splitlines()[-1]), out
    if case.id == "good_generate_overwrite":  # no stale problem of the earlier run of 5 is left
        assert len(problem_set_files(tmp_path / "gen")) == 3 * 5


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0,
    reason="root reads a chmod 000 file; folder_instead_of_duration_file and "
    "test_problem_io's simulated PermissionError cover the unreadable path for root",
)
def test_unreadable_file_as_non_root(tmp_path, capsys):
    data = _copy_problem(tmp_path / "data")
    (data / f"{STEM}_dur.txt").chmod(0)
    argv = ["solve", "--method", "edf", "--data", str(data), "--out", str(tmp_path / "r.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(
        r"hybridnet-rl solve: error: .*_dur.txt: cannot read: Permission denied", err
    )


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders"
)
def test_read_only_out_folder_as_non_root(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    argv = ["solve", "--method", "edf", "--generate", "small:2", "--out", str(locked / "r.json")]
    assert main(argv) == 2
    assert "cannot write in" in capsys.readouterr().err


def test_console_prints_no_traceback(tmp_path):
    """The installed entry point (a real process) on a binary file: one line, status 2."""
    data = _copy_problem(tmp_path / "data")
    (data / f"{STEM}_dur.txt").write_bytes(bytes(range(256)))
    argv = ["solve", "--method", "edf", "--data", str(data), "--out", str(tmp_path / "r.json")]
    proc = subprocess.run(
        [sys.executable, "-m", "hybridnet_rl.cli", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stdout + proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "not UTF-8 text" in proc.stderr
