"""Nothing lost, nothing silently wrong, every size bounded: locks between real processes, full
disks (a small tmpfs where this runs as root, else an injected ENOSPC), strict JSON, and
oversized inputs refused at once in one line with exit 2."""

from __future__ import annotations

import errno
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hybridnet_rl import fileio
from hybridnet_rl.cli import main
from hybridnet_rl.data import paper_set_files

ROOT = Path(__file__).resolve().parents[1]
HOLD = (
    "import sys, time; from hybridnet_rl.fileio import acquire_lock; "
    "h = acquire_lock(sys.argv[1]); print('locked', flush=True); time.sleep(60)"
)


def cli(argv: list[str]) -> int:
    """``main``'s exit status, also where argparse exits."""
    try:
        return main(argv)
    except SystemExit as done:
        return done.code


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def holder():
    """Start a real second process that holds a folder's lock; kill it at the end."""
    procs = []

    def start(folder: Path) -> subprocess.Popen:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.Popen(
            [sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True, env=env
        )
        procs.append(proc)
        assert proc.stdout.readline().strip() == "locked"
        return proc

    yield start
    for proc in procs:
        proc.kill()
        proc.wait()


def test_a_lock_refuses_a_second_process_and_dies_with_its_holder(tmp_path, holder):
    proc = holder(tmp_path / "run")
    with pytest.raises(fileio.FolderBusyError, match="another process is using this run folder"):
        fileio.acquire_lock(tmp_path / "run", "run folder")
    proc.kill()  # kill -9: the kernel drops the lock, no stale lock file to clean
    proc.wait()
    fileio.acquire_lock(tmp_path / "run", "run folder").close()


def test_train_refuses_a_run_folder_another_process_uses(tmp_path, holder, capsys):
    run = tmp_path / "run"
    holder(run)
    ci = ["experiment=ci", "logger=none", "trainer.validation.optimum=false"]
    assert main(["train", *ci, f"out_dir={run}", "trainer.steps=1", "--no-progress"]) == 2
    assert "another process is using this run folder" in one_line_error(capsys)
    assert sorted(p.name for p in run.iterdir()) == [fileio.LOCK_FILE]  # nothing written


def test_label_refuses_a_label_folder_another_process_uses(tmp_path, holder, capsys):
    out = tmp_path / "labels"
    holder(out)
    argv = ["label", "--num", "2", "--time-limit", "0.5", "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    assert "another process is using this label folder" in one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == [fileio.LOCK_FILE]


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs (root only); ``None`` where it cannot be mounted."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        yield None
        return
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def fill(folder: Path) -> None:
    """Fill the file system of ``folder`` to the last byte."""
    with open(folder / "filler", "wb", buffering=0) as out:
        try:
            while True:
                out.write(b"\0" * 4096)
        except OSError as err:
            assert err.errno == errno.ENOSPC


def full_disk(small_disk, monkeypatch):
    """Make the next writes fail with ENOSPC: fill the tmpfs, or inject the error."""
    if small_disk is not None:
        fill(small_disk)
        return

    def no_space(*_):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fileio.os, "fsync", no_space)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {
        p.name: p.read_bytes() if p.is_file() else b"<folder>"
        for p in sorted(folder.iterdir())
        if p.name != "filler"
    }


def test_a_results_file_survives_a_full_disk(tmp_path, small_disk, monkeypatch, capsys):
    root = small_disk or tmp_path
    out = root / "r.json"
    argv = ["solve", "--method", "edf", "--out", str(out), "--no-progress", "--generate"]
    assert main([*argv, "small:1"]) == 0
    before = out.read_bytes()
    full_disk(small_disk, monkeypatch)
    assert main([*argv, "small:40"]) == 2
    assert "No space left on device" in one_line_error(capsys)
    assert out.read_bytes() == before and json.loads(before)["method"] == "edf"
    assert [p.name for p in root.iterdir() if p.name.endswith(".tmp")] == []


def test_generate_overwrite_keeps_the_old_set_on_a_full_disk(
    tmp_path, small_disk, monkeypatch, capsys
):
    out = (small_disk or tmp_path) / "set"
    assert main(["generate", "--count", "2", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine\n")
    before = snapshot(out)
    full_disk(small_disk, monkeypatch)
    argv = ["generate", "--count", "60", "--seed", "1", "--out", str(out), "--overwrite"]
    assert main(argv) == 2
    one_line_error(capsys)
    assert snapshot(out) == before
    assert [p.name for p in out.parent.iterdir() if ".new-" in p.name] == []


def test_generate_overwrite_swaps_the_set_and_keeps_other_files(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["generate", "--count", "3", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine\n")
    assert main(["generate", "--count", "2", "--seed", "5", "--out", str(out), "--overwrite"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert "notes.txt" in names and "problem_0003.txt" not in names
    assert len([n for n in names if n.startswith("problem_")]) == 10
    assert oct(out.stat().st_mode & 0o777) == oct(0o777 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_generate_refuses_a_folder_named_like_a_problem_file_before_writing(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["generate", "--count", "2", "--out", str(out)]) == 0
    (out / "problem_0002_dur.txt").unlink()
    (out / "problem_0002_dur.txt").mkdir()
    before = snapshot(out)
    assert main(["generate", "--count", "2", "--seed", "3", "--out", str(out), "--overwrite"]) == 2
    assert "problem_0002_dur.txt is not a problem file" in one_line_error(capsys)
    assert snapshot(out).keys() == before.keys()
    assert (out / "problem_0001_dur.txt").read_bytes() == before["problem_0001_dur.txt"]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_json_is_strict(tmp_path, value):
    path = fileio.write_json(tmp_path / "x.json", {"a": [1.5, value], "b": {"c": value}})

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    assert json.loads(path.read_text(), parse_constant=refuse) == {
        "a": [1.5, None],
        "b": {"c": None},
    }


def test_results_json_writes_null_when_nothing_is_feasible(tmp_path):
    data = tmp_path / "set"
    data.mkdir()
    for name, blob in paper_set_files("small").items():
        if name.startswith("problem_0001"):
            (data / name).write_bytes(blob)
    (data / "problem_0001_ddl.txt").write_text("1 1\n")  # no task finishes by time 1
    out = tmp_path / "r.json"
    argv = ["solve", "--method", "edf", "--data", str(data), "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    text = out.read_text()
    assert "NaN" not in text and "Infinity" not in text
    summary = json.loads(text)["summary"]
    assert summary["feasibility_pct"] == 0.0
    assert summary["feasible_makespan"] is None


OVERSIZED = [
    ["solve", "--method", "edf", "--generate", "small:1000000000"],
    ["solve", "--method", "edf", "--generate", "small:2", "--tasks", "100000"],
    ["solve", "--method", "hybridnet", "--generate", "small:2", "--samples", "1000000000"],
    ["solve", "--method", "hybridnet", "--generate", "small:2", "--scenarios", "1000000000"],
    # benchmark strips the spaces of --methods: so does the size check
    [
        "benchmark",
        "--methods",
        "edf, hybridnet",
        "--generate",
        "small:2",
        "--samples",
        "1000000000",
    ],
    ["solve", "--method", "edf", "--generate", "small:2", "--rounds", "1000000000"],
    ["generate", "--count", "1000000000"],
    ["label", "--num", "1000000000"],
    ["train", "policy.hidden_dim=100000000"],
    ["train", "env.rounds=100000"],
    ["train", "trainer.num_samples=1000000000"],
]


@pytest.mark.parametrize("argv", OVERSIZED, ids=lambda argv: " ".join(argv[1:]))
def test_oversized_inputs_are_refused_at_once(tmp_path, argv, capsys, monkeypatch):
    if argv[0] == "train":
        argv = [*argv, "logger=none", f"out_dir={tmp_path / 'run'}", "--no-progress"]
        import torchrl.trainers.algorithms.configs as configs

        def tripwire(*_, **__):
            raise AssertionError("the trainer was built before the size check")

        monkeypatch.setattr(configs, "instantiate_trainer", tripwire)
    else:
        argv = [*argv, "--out", str(tmp_path / "out")]
    main(["generate", "--count", "1", "--out", str(tmp_path / "warm")])  # imports done
    import hybridnet_rl.evaluation  # noqa: F401  (what solve imports: loading it is not work)
    import hybridnet_rl.labels  # noqa: F401
    import hybridnet_rl.methods  # noqa: F401

    capsys.readouterr()
    start = time.perf_counter()
    assert main(argv) == 2
    elapsed = time.perf_counter() - start
    line = one_line_error(capsys)
    assert "of memory" in line and "lower" in line
    # train: composing Hydra's config takes seconds on a busy machine; the tripwire shows that
    # the refusal comes before the trainer is built
    assert elapsed < (10.0 if argv[0] == "train" else 0.5)
    assert not (tmp_path / "out").exists()


def test_max_memory_lowers_the_limit(tmp_path, capsys):
    argv = ["solve", "--method", "edf", "--generate", "small:2", "--out", str(tmp_path / "r")]
    assert cli(["--max-memory", "1K", *argv]) == 2
    assert "above the limit of 1 KiB; lower" in one_line_error(capsys)
    assert cli(["--max-memory", "lots", *argv]) == 2
    assert "--max-memory 'lots'" in one_line_error(capsys)


def test_an_oversized_companion_file_is_refused_before_parsing(tmp_path, capsys):
    data = tmp_path / "set"
    data.mkdir()
    for name, blob in paper_set_files("small").items():
        if name.startswith("problem_0001"):
            (data / name).write_bytes(blob)
    (data / "problem_0001_ddl.txt").write_bytes(b"1 50\n" * 2_000_000)  # 10 MB, 11 tasks
    start = time.perf_counter()
    argv = ["solve", "--method", "edf", "--data", str(data), "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert time.perf_counter() - start < 0.5
    assert "problem_0001_ddl.txt: 10000000 bytes, more than" in one_line_error(capsys)


@pytest.mark.parametrize(
    ("fields", "needle"),
    [
        ("-5 15 100 0.25 0.25", "map width -5 is negative"),
        ("5 -15 100 0.25 0.25", "duration range -15..100"),
        ("5 15 -100 0.25 0.25", "duration range 15..-100"),
        ("5 15 100 -0.25 0.25", "deadline probability -0.25"),
        ("5 15 100 0.25 -0.25", "wait probability -0.25"),
    ],
)
def test_negative_header_fields_are_refused(tmp_path, fields, needle, capsys):
    data = tmp_path / "set"
    data.mkdir()
    for name, blob in paper_set_files("small").items():
        if name.startswith("problem_0001"):
            (data / name).write_bytes(blob)
    n = (data / "problem_0001.txt").read_text().split()[0]
    (data / "problem_0001.txt").write_text(f"{n} 2 2 {fields}\n")
    argv = ["solve", "--method", "edf", "--data", str(data), "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert needle in one_line_error(capsys)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "name=../../x"], "name"),
        (["solve", "--method", "edf", "--data", ""], "empty data spec"),
        (
            ["solve", "--method", "hybridnet", "--generate", "small:1", "--scenario-scale", "inf"],
            "--scenario-scale must be a positive, finite number",
        ),
        (
            ["solve", "--method", "edf", "--generate", "small:1", "--seed", str(2**64 + 1)],
            "a seed must be at most",
        ),
        (
            ["--threads", "100000", "solve", "--method", "edf", "--generate", "small:1"],
            "--threads 100000",
        ),
        (
            ["solve", "--method", "edf", "--generate", "small:1", "--samples", "1e9"],
            "invalid int value",
        ),
        (["train", "trainer.validation.data=paper:nope"], "trainer.validation.data=paper:nope"),
    ],
)
def test_bad_values_end_in_one_line(tmp_path, argv, needle, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if argv[-1].startswith(("name=", "trainer.")):
        argv = [*argv, "logger=none", "--no-progress"]
    else:
        argv = [*argv, "--out", str(tmp_path / "r.json")]
    assert cli(argv) == 2
    line = one_line_error(capsys)
    assert needle in line
    assert not (tmp_path / "x").exists() and not (tmp_path.parent / "x").exists()


@pytest.mark.parametrize(
    "key, value, needle",
    [("num_layers", 10**7, "memory"), ("lstm_dim", 10**6, "memory"), ("hidden_dim", 0, ">= 1")],
)
def test_a_stored_policy_config_is_checked_before_anything_is_built(tmp_path, key, value, needle):
    """A checkpoint whose config was edited and its checksum recomputed is refused at once."""
    from hybridnet_rl.checkpoints import (
        CheckpointError,
        load_policy,
        read_policy_state,
        resolve_checkpoint,
        write_checkpoint,
    )

    state = read_policy_state(resolve_checkpoint("hybridnet-small"))
    state["config"] = {**state["config"], key: value}
    path = write_checkpoint(state, tmp_path / "evil.pt")
    start = time.perf_counter()
    with pytest.raises(CheckpointError, match=needle) as err:
        load_policy(path)
    assert time.perf_counter() - start < 5.0
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("step", [10**12, -1, 2.5])
def test_a_resume_state_with_a_step_outside_its_run_is_refused(tmp_path, step):
    from hybridnet_rl import checkpoints as ck

    policy = ck.read_policy_state(ck.resolve_checkpoint("hybridnet-small"))
    state = {key: {} for key in ck.TRAINING_KEYS}
    state.update(policy, format=ck.TRAINING_FORMAT, version=ck.TRAINING_VERSION, step=step)
    state["train_config"] = {"trainer": {"steps": 100}}
    path = ck.write_checkpoint(state, tmp_path / "last.pt")
    with pytest.raises(ck.CheckpointError, match="is not a step of its run"):
        ck.load_training_state(path)
    state["step"] = 100
    ck.load_training_state(ck.write_checkpoint(state, tmp_path / "last.pt"))  # a real step loads


@pytest.mark.parametrize("scale", ["small", "mix"])
def test_generate_shows_progress_on_long_sets(tmp_path, scale, capsys, monkeypatch):
    import hybridnet_rl.commands.generate as generate

    monkeypatch.setattr(generate, "LONG_SET", 2)
    assert main(["generate", "--scale", scale, "--count", "3", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "drawing" in err and "writing" in err
