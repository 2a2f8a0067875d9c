"""Label sets (``hybridnet-rl label``), their canonical order and the imitation objective."""

from __future__ import annotations

import re

import pytest
import torch
from omegaconf import OmegaConf

from hybridnet_rl.cli import main
from hybridnet_rl.labels import (
    LABEL_KEYS,
    LabelConfig,
    LabelError,
    LabelSet,
    chunk_name,
    problem_seed,
    write_label_set,
)
from hybridnet_rl.outcomes import SolverStatus, found_schedule
from hybridnet_rl.policies import get_policy
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.problem.schedule import earliest_start_order, evaluate_schedule
from hybridnet_rl.trainers.build import build_trainer, compose_config
from hybridnet_rl.trainers.imitation import LabelSampler
from hybridnet_rl.trainers.objectives import ImitationLoss, SelfImitationLoss
from hybridnet_rl.trainers.schema import ConfigError, check_config

#: Tiny problems (CP-SAT proves each optimal or infeasible in milliseconds, so runs repeat).
TEAM = ["--tasks", "4:7", "--robots", "2", "--humans", "1"]


def _config(num: int = 8, chunk: int = 3, seed: int = 0) -> LabelConfig:
    generator = ProblemGenerator(num_tasks=(4, 7), num_robots=2, num_humans=1)
    return LabelConfig.of(generator, seed=seed, num=num, time_limit=10.0, chunk_size=chunk)


@pytest.fixture(scope="module")
def label_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("labels") / "set"
    write_label_set(folder, _config(), progress=False)
    return folder


def _same(a, b) -> None:
    """Equal label sets: every key but the wall-clock solve time, bit for bit (nan = nan)."""
    assert set(a.keys()) == set(b.keys())
    for key in a.keys():
        if key != "solve_time":
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True)


def test_labels_round_trip_through_memmap(label_dir):
    labels = LabelSet(label_dir)
    assert len(labels) == 8 and len(labels.chunks) == 3
    assert [len(c) for c in labels.chunks] == [3, 3, 2]
    td = labels.to_tensordict()
    assert set(LABEL_KEYS) <= set(td.keys())
    assert td["schedule"].dtype == torch.int64 and td["optimal"].dtype == torch.bool
    assert torch.equal(td["problem_index"], torch.arange(8))
    # problem i is the generator's draw from (seed, i) alone, padded to the largest task count
    generator = _config().make_generator()
    for i in (0, 5):
        generator.reseed(problem_seed(0, i))
        problem = generator.batch(generator.sample(1))
        for key in problem.keys():
            if key != "problem_index":
                torch.testing.assert_close(td[key][i], problem[key][0], equal_nan=True)
    assert td["task_mask"].shape[-1] == 7
    found = found_schedule(td["status"])
    assert found.any()
    assert (td["schedule"][~found] == -1).all()
    assert torch.equal(td["optimal"], td["status"] == SolverStatus.OPTIMAL)
    # gather reads rows from the chunks holding them, in the order asked
    picked = labels.gather(torch.tensor([7, 0, 4, 4]))
    assert picked["problem_index"].tolist() == [7, 0, 4, 4]
    _same(picked, td[torch.tensor([7, 0, 4, 4])])


def test_canonical_order_reproduces_cpsat_makespan(label_dir):
    td = LabelSet(label_dir).to_tensordict()
    found = found_schedule(td["status"])
    problems, schedule = td[found], td["schedule"][found]
    res = evaluate_schedule(problems, schedule, "exact")
    assert res["feasible"].all()
    torch.testing.assert_close(res["makespan"], problems["makespan"])
    optimal = problems["optimal"]
    assert optimal.any()
    # where CP-SAT proved optimality its bound is its objective: the order loses nothing
    torch.testing.assert_close(res["makespan"][optimal], problems["bound"][optimal])
    assert (problems["bound"] <= res["makespan"]).all()
    # the order is a function of the schedule, not of its listing: relisted agent by agent
    # (same agent sequences, so the same exact-semantics times) it comes back unchanged
    assert torch.equal(earliest_start_order(problems, schedule), schedule)
    agent = schedule[..., 1].masked_fill(schedule[..., 0] < 0, 99)
    by_agent = schedule.gather(1, agent.argsort(dim=1, stable=True)[..., None].expand_as(schedule))
    assert not torch.equal(by_agent, schedule)
    assert torch.equal(earliest_start_order(problems, by_agent), schedule)
    # and it lists every task by its start time
    start = res["start_time"].gather(1, schedule[..., 0].clamp(min=0))
    start = start.masked_fill(schedule[..., 0] < 0, float("inf"))
    assert (start[:, 1:] >= start[:, :-1]).all()


def test_resume_after_partial_run_equals_one_run(label_dir, tmp_path):
    folder = tmp_path / "resumed"
    assert write_label_set(folder, _config(), progress=False, max_chunks=1) == 1
    with pytest.raises(LabelError, match="incomplete, 1 of 3 chunks"):
        LabelSet(folder)
    # a run killed while writing chunk 1 left its temporary folder behind
    stale = folder / f".{chunk_name(1)}.tmp"
    stale.mkdir()
    (stale / "junk.memmap").write_bytes(b"x")
    assert write_label_set(folder, _config(), workers=2, progress=False) == 2
    assert not stale.exists()
    assert write_label_set(folder, _config(), progress=False) == 0  # complete: nothing to do
    _same(LabelSet(folder).to_tensordict(), LabelSet(label_dir).to_tensordict())


def test_cli_labels_and_refuses_a_changed_command(tmp_path, capsys):
    out = str(tmp_path / "cli")
    argv = ["label", *TEAM, "--num", "4", "--chunk-size", "2", "--out", out, "--no-progress"]
    assert main(argv) == 0
    assert re.search(r"labelled 4 n4-7-r2-h1 problems .* \d+ optimal", capsys.readouterr().out)
    assert main(argv) == 0
    assert "already labelled 4" in capsys.readouterr().out
    assert main([*argv, "--time-limit", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "holds labels of another command (time_limit 10.0 -> 3.0)" in err[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--num", "0"], r"--num 0: must be at least 1$"),
        (["--seed", "-1"], r"--seed -1: a seed must be a non-negative integer$"),
        (["--time-limit", "0"], r"--time-limit 0.0: must be a positive, finite number$"),
        (["--time-limit", "inf"], r"--time-limit inf: must be a positive, finite number$"),
        (["--workers", "0"], r"--workers 0: must be at least 1$"),
        (["--chunk-size", "0"], r"--chunk-size 0: must be at least 1$"),
        (["--tasks", "9:3"], r"--tasks 9:3: the low end 9 is above the high end 3$"),
        (["--robots", "x"], r"--robots 'x': wants an integer$"),
        (["--robots", "0", "--humans", "0"], r"0 robots \+ 0 humans: a team needs"),
    ],
)
def test_cli_bad_arguments_one_line_exit_2(extra, message, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["label", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hybridnet-rl label: error: "), err
    assert re.search(message, err[0]), err[0]
    assert not out.exists()


def test_cli_refuses_an_out_that_is_not_a_label_folder(tmp_path, capsys):
    (tmp_path / "other.txt").write_text("x")
    assert main(["label", *TEAM, "--num", "2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty and not a label folder" in err[0]


def _tiny_policy(**options):
    torch.manual_seed(0)
    return get_policy(
        "hybridnet", hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16, **options
    )


def test_imitation_loss_decreases_on_a_tiny_labelled_set(label_dir):
    sampler = LabelSampler(label_dir, seed=0)
    batch = sampler(len(sampler.rows))
    batch["action"] = batch["schedule"]
    policy = _tiny_policy(deadline_mask=True)
    loss_fn = ImitationLoss(policy)
    optim = torch.optim.Adam(policy.parameters(), lr=1e-2)
    losses = []
    for _ in range(6):
        out = loss_fn(batch.unsqueeze(1))  # [rows, R = 1], as the collector yields it
        assert torch.isfinite(out["loss_imitation"])  # a label is never masked, deadline mask on
        optim.zero_grad()
        out["loss_imitation"].backward()
        optim.step()
        losses.append(out["loss_imitation"].item())
    assert losses[-1] < 0.9 * losses[0], losses  # per pair, so relative
    # the same teacher-forcing path as self-imitation: its loss of one sample is the same
    batch["next", "reward"] = torch.zeros(len(batch), 1)
    batch["next", "feasible"] = torch.ones(len(batch), 1, dtype=torch.bool)
    with torch.no_grad():
        mine = loss_fn(batch.unsqueeze(1))["loss_imitation"]
        theirs = torch.stack(
            [
                SelfImitationLoss(policy, num_samples=1)(row.unsqueeze(0).unsqueeze(1))[
                    "loss_imitation"
                ]
                / row["task_mask"].sum()
                for row in batch
            ]
        ).mean()
    torch.testing.assert_close(mine, theirs)  # ImitationLoss is per pair


def test_sampler_draws_only_problems_with_a_schedule(label_dir):
    sampler = LabelSampler(label_dir, seed=3)
    first = sampler(4)
    assert found_schedule(LabelSet(label_dir).column("status")[first["problem_index"]]).all()
    sampler.reseed(3)
    assert torch.equal(sampler(4)["problem_index"], first["problem_index"])
    assert len(sampler(50)) == 50  # more than the set: drawn with replacement
    problem_keys = set(LabelSet(label_dir).chunks[0].keys()) - set(LABEL_KEYS)
    assert set(first.keys()) == problem_keys | {"schedule"}  # the other label keys stay behind


@pytest.fixture(scope="module")
def other_label_dir(tmp_path_factory):
    """A second set of another task range and team (a curriculum of two label sets)."""
    folder = tmp_path_factory.mktemp("labels") / "other"
    generator = ProblemGenerator(num_tasks=(3, 4), num_robots=1, num_humans=1)
    write_label_set(folder, LabelConfig.of(generator, 0, 4, 10.0, 4), progress=False)
    return folder


def test_sampler_takes_turns_over_label_sets(label_dir, other_label_dir):
    sampler = LabelSampler([label_dir, other_label_dir], seed=0)
    widths = set()
    for seed in range(12):
        sampler.reseed(seed)
        batch = sampler(3)
        width = batch["durations"].shape[-2]
        assert width == sampler.labels.chunks[0]["durations"].shape[-2]  # one set per batch
        widths.add(width)
    assert widths == {7, 4}  # both sets are drawn
    sampler.reseed(5)
    sampler.select(6)  # a block of step 6 draws from step 6's set
    assert sampler.current == sampler.pick_set(6)


def test_sampler_refuses_sets_of_different_duration_ranges(label_dir, tmp_path):
    generator = ProblemGenerator(num_tasks=3, num_robots=1, num_humans=1, duration_range=(2, 9))
    write_label_set(tmp_path / "d", LabelConfig.of(generator, 0, 2, 10.0, 2), progress=False)
    with pytest.raises(LabelError, match="duration ranges differ"):
        LabelSampler([label_dir, tmp_path / "d"])
    with pytest.raises(LabelError, match="no label folder"):
        LabelSampler([])


def test_imitation_recipe_smoke_run(label_dir, tmp_path):
    cfg = compose_config(
        [
            "experiment=hybridnet-imitation-large",
            f"trainer.labels={label_dir}",
            "env.generator.num_tasks=[4,7]",
            "env.generator.num_robots=2",
            "env.generator.num_humans=1",
            "trainer.steps=3",
            "trainer.num_problems=4",
            "trainer.val_every=0",
            "trainer.progress=false",
            "trainer.validation.num_problems=2",
            "trainer.validation.samples=2",
            "trainer.validation.optimum=false",
            "logger=none",
        ]
    )
    trainer = build_trainer(cfg, tmp_path / "run")
    result = trainer.fit()
    assert result.step == 3 and not result.interrupted
    steps = [row for row in result.history if "train/loss" in row]
    assert len(steps) == 3
    # the batch scores the labels as the env would: CP-SAT's schedules are feasible
    assert all(row["train/feasibility_pct"] == 100.0 for row in steps)
    assert all(row["train/nll_per_pair"] > 0 for row in steps)
    assert (tmp_path / "run" / "policy.pt").is_file()


def _run_config(**trainer) -> dict:
    cfg = OmegaConf.to_container(compose_config(["experiment=ci"]), resolve=True)
    cfg["trainer"].update(trainer)
    return cfg


@pytest.mark.parametrize(
    "trainer, message",
    [
        ({"objective": "imitation"}, r"trainer.labels=null: trainer.objective=imitation fits"),
        ({"labels": "x"}, r"trainer.labels=x: only read by trainer.objective=imitation"),
        ({"objective": "imitation", "labels": 3}, r"trainer.labels=3: must be a folder or a"),
        ({"objective": "imitation", "labels": []}, r"trainer.labels=\[\]: must be a folder or"),
        ({"objective": "imitation", "labels": "{tmp}/none"}, r"none: not a label folder"),
        ({"objective": "imitating"}, r"trainer.objective=imitating: must be one of"),
    ],
)
def test_schema_refuses_bad_label_settings(trainer, message, tmp_path):
    trainer = {k: v.format(tmp=tmp_path) if isinstance(v, str) else v for k, v in trainer.items()}
    with pytest.raises(ConfigError, match=message) as err:
        check_config(_run_config(**trainer))
    assert "\n" not in str(err.value)


def test_schema_refuses_an_incomplete_label_set(tmp_path):
    folder = tmp_path / "part"
    write_label_set(folder, _config(), progress=False, max_chunks=1)
    with pytest.raises(ConfigError, match=r"incomplete, 1 of 3 chunks labelled; rerun"):
        check_config(_run_config(objective="imitation", labels=str(folder)))
