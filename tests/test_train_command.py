"""``hybridnet-rl train``: bad input is one line and exit status 2 before any work; a resume that
is refused leaves the run as it was; a checkpoint's stored config cannot run code."""

from __future__ import annotations

import pytest

from hybridnet_rl.checkpoints import load_training_state, write_checkpoint
from hybridnet_rl.cli import main

CI = ["experiment=ci", "logger=none", "trainer.validation.optimum=false"]


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    status = main(["train", *argv])
    return status, capsys.readouterr().err


def assert_one_line_error(status: int, err: str, *needles: str) -> None:
    assert status == 2, err
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    assert err.startswith("hybridnet-rl train: error: "), err
    for needle in needles:
        assert needle in err, err


@pytest.fixture(scope="module")
def text_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("bad") / "weights.pt"
    path.write_text("not a checkpoint\n")
    return path


BAD_OVERRIDES = [
    # (arguments, what the message must name)
    (["trainer.steps=-1"], ["trainer.steps=-1", ">= 0"]),
    (["trainer.steps=abc"], ["trainer.steps=abc", "integer"]),
    (["trainer.lr=-1"], ["trainer.lr=-1", "> 0"]),
    (["trainer.num_problems=0"], ["trainer.num_problems=0", ">= 1"]),
    (["trainer.checkpoint_every=0"], ["trainer.checkpoint_every=0", ">= 1"]),
    (["policy.num_heads=0"], ["policy.num_heads=0", ">= 1"]),
    (["trainer.baseline=foo"], ["trainer.baseline=foo", "batch_mean"]),
    (["env.rounds=0"], ["env.rounds=0", ">= 1"]),
    (["trainer.init_checkpoint={text}"], ["trainer.init_checkpoint=", "not a checkpoint file"]),
    (["+trainer.unknown=1"], ["trainer.unknown=1", "unknown option"]),
    (["trainer.unknown=1"], ["trainer.unknown", "use +trainer.unknown=1"]),  # Hydra's hint kept
    (["policy.deadline_mask=maybe"], ["policy.deadline_mask=maybe", "true or false"]),
    (["seed=-1"], ["seed=-1", ">= 0"]),
    (["--seed", "-1"], ["--seed -1", ">= 0"]),
    (["env=no_such_env"], ["env/no_such_env", "tiny"]),
    (["trainer.steps=1=2"], ["trainer.steps=1=2"]),
    (["--progress-off"], ["--progress-off", "unknown option"]),
]


@pytest.mark.parametrize(("argv", "needles"), BAD_OVERRIDES)
def test_bad_training_input_is_one_line_exit_2_before_any_work(
    argv, needles, tmp_path, capsys, text_file
):
    run = tmp_path / "run"
    argv = [a.format(text=text_file) for a in argv]
    status, err = run_cli([*CI, f"out_dir={run}", *argv], capsys)
    assert_one_line_error(status, err, *needles)
    assert not run.exists()  # refused before the run folder was made


def test_no_progress_option_turns_the_bar_off(capsys):
    assert main(["train", *CI, "--no-progress", "--print-config"]) == 0
    assert "progress: false" in capsys.readouterr().out


def test_print_config_shows_a_recipe_whose_init_checkpoint_is_not_trained_yet(tmp_path, capsys):
    missing = tmp_path / "phase1" / "best.pt"
    argv = ["experiment=hybridnet-small", f"trainer.init_checkpoint={missing}"]
    assert main(["train", *argv, "--print-config"]) == 0
    assert str(missing) in capsys.readouterr().out
    status, err = run_cli([*argv, f"out_dir={tmp_path / 'run'}"], capsys)
    assert_one_line_error(status, err, "trainer.init_checkpoint=", "no checkpoint file")


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("train") / "run"
    assert main(["train", *CI, f"out_dir={run}", "trainer.steps=2", "--no-progress"]) == 0
    return run


def snapshot(run) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["trainer.steps=-1"], ["trainer.steps=-1"]),
        (["policy.num_heads=0"], ["policy.num_heads=0"]),
        (["+trainer.unknown=1"], ["trainer.unknown=1"]),
        (["env=medium"], ["config groups"]),
        (["--seed", "-1"], ["--seed -1"]),
        (["policy.hidden_dim=32"], ["hidden_dim: checkpoint 16 vs run 32"]),
    ],
)
def test_a_refused_resume_leaves_the_run_folder_as_it_was(finished_run, argv, needles, capsys):
    before = snapshot(finished_run)
    status, err = run_cli(["--resume", str(finished_run), *argv], capsys)
    assert_one_line_error(status, err, *needles)
    assert snapshot(finished_run) == before


@pytest.mark.parametrize("reseal", [True, False])
def test_a_tampered_checkpoint_config_runs_no_code(finished_run, tmp_path, capsys, reseal):
    marker = tmp_path / "created-by-the-checkpoint"
    state = load_training_state(finished_run)
    # Hydra's instantiate would call open(marker, "w") while building the policy
    state["train_config"]["policy"] = {
        "_target_": "builtins.open",
        "file": str(marker),
        "mode": "w",
    }
    run = tmp_path / "tampered"
    run.mkdir()
    if reseal:  # a checksum is no signature: whoever edits the file can recompute it
        write_checkpoint(state, run / "last.pt")
    else:
        import torch

        torch.save(state, run / "last.pt")  # the old checksum no longer matches
    status, err = run_cli(["--resume", str(run)], capsys)
    needle = "policy._target_=builtins.open" if reseal else "checksum mismatch"
    assert_one_line_error(status, err, needle)
    assert not marker.exists()
    assert sorted(p.name for p in run.iterdir()) == ["last.pt"]


def test_stored_config_may_not_use_other_hydra_keys(finished_run, tmp_path, capsys):
    state = load_training_state(finished_run)
    state["train_config"]["env"]["generator"]["_partial_"] = True
    run = tmp_path / "tampered"
    write_checkpoint(state, run / "last.pt")
    status, err = run_cli(["--resume", str(run)], capsys)
    assert_one_line_error(status, err, "env.generator._partial_", "not allowed")
