"""Checkpoints: names, checksums (a flipped bit is refused), atomic writes under kill -9,
provenance and export."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
import torch

from hybridnet_rl.checkpoints import (
    CheckpointError,
    export_policy,
    load_policy,
    load_training_state,
    read_checkpoint,
    resolve_checkpoint,
    save_policy,
    shipped_checkpoints,
)
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.trainers.export import main as export_main

TINY_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)
ROOT = Path(__file__).resolve().parents[1]


def tiny_policy(seed: int = 0) -> HybridNetPolicy:
    torch.manual_seed(seed)
    return HybridNetPolicy(**TINY_NET)


def flip_bit_in_largest_tensor(path: Path) -> None:
    """Flip one bit inside the stored bytes of the file's largest tensor (zip layout intact)."""
    with zipfile.ZipFile(path) as archive:
        info = max(
            (i for i in archive.infolist() if "/data/" in i.filename), key=lambda i: i.file_size
        )
    raw = bytearray(path.read_bytes())
    header = info.header_offset
    name_len, extra_len = struct.unpack("<HH", raw[header + 26 : header + 30])
    start = header + 30 + name_len + extra_len
    raw[start + info.file_size // 2] ^= 0x10
    path.write_bytes(bytes(raw))


def test_resolve_names_and_paths(tmp_path):
    names = shipped_checkpoints()
    assert "hybridnet-small" in names
    assert resolve_checkpoint("hybridnet-small").parent.name == "checkpoints"
    path = save_policy(tiny_policy(), tmp_path / "mine.pt")
    assert resolve_checkpoint(path) == path
    with pytest.raises(FileNotFoundError, match="no checkpoint file 'nope'.*shipped:"):
        resolve_checkpoint("nope")


def test_flipped_bit_in_the_weights_is_refused(tmp_path):
    path = save_policy(tiny_policy(), tmp_path / "p.pt")
    assert load_policy(path) is not None
    flip_bit_in_largest_tensor(path)
    # the file still loads as a torch file: only the checksum notices
    torch.load(path, weights_only=True)
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        load_policy(path)
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        export_policy(path, tmp_path / "out.pt", verify=False)  # never accepted


def test_a_file_without_checksum_is_refused_unless_exported_unverified(tmp_path, capsys):
    policy = tiny_policy()
    legacy = tmp_path / "legacy.pt"
    state = {"policy": policy.name, "config": policy.config, "state_dict": policy.state_dict()}
    torch.save(state, legacy)
    with pytest.raises(CheckpointError, match="has no checksum"):
        load_policy(legacy)
    assert export_main([str(legacy), str(tmp_path / "x.pt")]) == 2
    assert "has no checksum" in capsys.readouterr().err
    target = tmp_path / "sealed.pt"
    assert export_main(["--unverified-source", "--full-precision", str(legacy), str(target)]) == 0
    loaded = load_policy(target)
    assert all(torch.equal(loaded.state_dict()[k], v) for k, v in policy.state_dict().items())


@pytest.mark.parametrize("name", shipped_checkpoints())
def test_shipped_checkpoints_verify_and_record_their_training(name):
    state = read_checkpoint(resolve_checkpoint(name))
    assert state["checksum"].startswith("sha256:") and "train_config" in state


def test_export_keeps_train_config_and_provenance(tmp_path):
    init = save_policy(tiny_policy(1), tmp_path / "init.pt", train_config={"seed": 1})
    from hybridnet_rl.checkpoints import provenance

    origin = provenance(read_checkpoint(init), init)
    path = save_policy(tiny_policy(2), tmp_path / "p.pt", train_config={"seed": 2}, init=origin)
    out = read_checkpoint(export_policy(path, tmp_path / "out.pt"))
    assert out["train_config"] == {"seed": 2}
    assert out["init"]["train_config"] == {"seed": 1}
    assert out["init"]["checksum"] == read_checkpoint(init)["checksum"]


# -- kill -9 in the middle of each checkpoint write ---------------------------------------------

CHILD = textwrap.dedent(
    """
    import sys, time, io
    from pathlib import Path
    import torch
    import hybridnet_rl.checkpoints as ckpt
    sys.path.insert(0, {root!r})
    from tests.test_checkpoints import child_trainer

    run, which = Path(sys.argv[1]), sys.argv[2]
    trainer = child_trainer(run)
    real_save = torch.save

    def slow_save(obj, f, *args, **kwargs):
        buffer = io.BytesIO()
        real_save(obj, buffer, *args, **kwargs)
        data = buffer.getvalue()
        handle = open(f, "wb") if isinstance(f, (str, Path)) else f
        handle.write(data[: len(data) // 2])  # half the new file is on disk...
        handle.flush()
        print("writing", flush=True)
        time.sleep(60)  # ...when the kill comes

    torch.save = slow_save
    if which == "last.pt":
        trainer.step = 99
        trainer.save()
    elif which in ("best.pt", "policy.pt"):
        trainer.save_policy(run / which)
    else:
        ckpt.export_policy(run / "last.pt", run / "exported.pt")
    """
)


def child_trainer(run: Path):
    """A tiny trainer in ``run`` (shared by the test and its child process)."""
    from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
    from hybridnet_rl.problem.generator import get_generator
    from hybridnet_rl.trainers import HybridNetTrainer

    generator = get_generator("small", num_tasks=(4, 5))
    env = MultiRoundSchedulingEnv(generator=generator, settings=RunSettings(rounds=2))
    return HybridNetTrainer(
        tiny_policy(), env, num_problems=2, num_samples=2, steps=2, out_dir=run, progress=False
    )


WRITES = ("last.pt", "best.pt", "policy.pt", "exported.pt")


def test_a_write_that_dies_halfway_leaves_the_previous_file(tmp_path, monkeypatch):
    path = save_policy(tiny_policy(0), tmp_path / "best.pt")
    before = path.read_bytes()

    def dies_halfway(obj, f, *args, **kwargs):
        f.write(b"PK half a file")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", dies_halfway)
    with pytest.raises(OSError, match="disk full"):
        save_policy(tiny_policy(1), path)
    assert path.read_bytes() == before
    assert not list(tmp_path.glob(".best.pt.*"))  # the partial temporary file is removed


@pytest.mark.slow  # four child processes importing torch
def test_kill_9_during_each_checkpoint_write_leaves_the_previous_file(tmp_path):
    trainer = child_trainer(tmp_path)
    trainer.fit()  # writes last.pt and policy.pt
    trainer.save_policy(tmp_path / "best.pt")  # (validation writes it; this run has none)
    export_policy(tmp_path / "last.pt", tmp_path / "exported.pt")
    before = {which: (tmp_path / which).read_bytes() for which in WRITES}

    script = tmp_path / "child.py"
    script.write_text(CHILD.format(root=str(ROOT)))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    children = {  # one child per write, in parallel (each spends its time importing torch)
        which: subprocess.Popen(
            [sys.executable, str(script), str(tmp_path), which],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for which in WRITES
    }
    try:
        for which, child in children.items():
            line = child.stdout.readline()
            assert line.strip() == "writing", f"{which}: {child.stderr.read()}"
            child.send_signal(signal.SIGKILL)
            child.wait(timeout=30)
            assert child.returncode == -signal.SIGKILL
    finally:
        for child in children.values():
            if child.poll() is None:
                child.kill()
    for which in WRITES:
        assert (tmp_path / which).read_bytes() == before[which], f"{which} changed"
        read_checkpoint(tmp_path / which)
        assert list(tmp_path.glob(f".{which}.*.tmp"))  # the killed write's partial file...
    assert load_training_state(tmp_path)["step"] == 2
    save_policy(tiny_policy(), tmp_path / "best.pt")
    assert not list(tmp_path.glob(".best.pt.*.tmp"))  # ...is removed by the next write


def test_hybridnet_runs_the_shipped_generalist_by_default(recwarn):
    from hybridnet_rl.checkpoints import METHOD_CHECKPOINTS, default_checkpoint
    from hybridnet_rl.methods import build_method

    assert default_checkpoint("hybridnet") == METHOD_CHECKPOINTS["hybridnet"]
    assert default_checkpoint("hetgat") is None  # no default: an untrained policy
    assert default_checkpoint("hybridnet-search") == "hybridnet"  # hybridnet-search's too
    method = build_method("hybridnet", samples=2)
    assert not [w for w in recwarn if "untrained" in str(w.message)]
    shipped = load_policy(resolve_checkpoint("hybridnet"))
    mine = method.policy.state_dict()
    assert all(torch.equal(mine[k], v) for k, v in shipped.state_dict().items())


def test_provenance_names_a_shipped_checkpoint_without_its_install_path(tmp_path):
    from hybridnet_rl.checkpoints import CHECKPOINT_DIR, provenance

    shipped = resolve_checkpoint("hybridnet-small")
    assert provenance(read_checkpoint(shipped), shipped)["checkpoint"] == "hybridnet-small"
    assert str(CHECKPOINT_DIR) not in str(provenance(read_checkpoint(shipped), shipped))
    own = save_policy(HybridNetPolicy(hidden_dim=16, num_heads=2), tmp_path / "own.pt")
    assert provenance(read_checkpoint(own), own)["checkpoint"] == str(own)
