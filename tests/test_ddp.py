"""Data-parallel training: 2 gloo ranks of P problems step like 1 process of 2P in 2 blocks."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest
import torch
import torch.multiprocessing as mp

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.trainers import HybridNetTrainer
from hybridnet_rl.trainers.collector import EpisodeCollector, block_seed, step_seed
from hybridnet_rl.trainers.rollout import training_env

TINY_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)
# every source of randomness on: problems, stochastic durations, estimator noise, sampling
SETTINGS = dict(rounds=2, stochastic=True, estimator_noise=True)
P, K, STEPS = 2, 3, 2


def tiny_env() -> MultiRoundSchedulingEnv:
    # one task count, so that blocks concatenate without re-padding
    return MultiRoundSchedulingEnv(
        generator=get_generator("small", num_tasks=(5, 5)), settings=RunSettings(**SETTINGS)
    )


def tiny_trainer(out_dir, num_problems: int, num_blocks: int) -> HybridNetTrainer:
    torch.manual_seed(0)
    return HybridNetTrainer(
        HybridNetPolicy(**TINY_NET),
        tiny_env(),
        num_problems=num_problems,
        num_blocks=num_blocks,
        num_samples=K,
        steps=STEPS,
        grad_clip=0.05,  # small enough to clip: the clip must act on the averaged gradient
        out_dir=out_dir,
        progress=False,
    )


def _worker(rank: int, world: int, port: int, out_dir: str) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank)
    )
    torch.set_num_threads(1)
    trainer = tiny_trainer(os.path.join(out_dir, f"rank{rank}"), P, 1)
    trainer.fit()
    torch.save(
        {k: v.detach().clone() for k, v in trainer.policy.state_dict().items()},
        os.path.join(out_dir, f"params{rank}.pt"),
    )
    torch.distributed.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_two_ranks_match_one_process_of_both_blocks(tmp_path):
    mp.spawn(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    ranks = [torch.load(tmp_path / f"params{r}.pt") for r in range(2)]
    single = tiny_trainer(tmp_path / "single", 2 * P, 2)
    start = {k: v.clone() for k, v in single.policy.state_dict().items()}
    single.fit()
    moved = False
    for name, value in single.policy.state_dict().items():
        for params in ranks:
            torch.testing.assert_close(params[name], value, rtol=1e-4, atol=1e-6)
        moved |= not torch.allclose(start[name], value)
    assert moved  # the steps changed the weights (the comparison is not of untouched inits)
    # only rank 0 writes checkpoints
    assert (tmp_path / "rank0" / "last.pt").exists()
    assert (tmp_path / "rank0" / "policy.pt").exists()
    assert not (tmp_path / "rank1").exists() or not any((tmp_path / "rank1").iterdir())


def test_one_block_run_is_unchanged_and_blocks_are_seeded_by_index():
    assert block_seed(7, 3, 0) == step_seed(7, 3)
    assert len({block_seed(7, 3, b) for b in range(4)} | {block_seed(7, 4, 0)}) == 5
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)

    def collect(blocks: int, first: int):
        env = training_env(tiny_env(), P, K)
        with torch.no_grad():
            return EpisodeCollector(
                env, policy, K, 1, seed=5, grad=False, blocks=blocks, first_block=first
            ).next_batch()

    both = collect(2, 0)
    halves = [collect(1, 0), collect(1, 1)]
    assert both.shape[0] == 2 * P * K
    for key in ("action", ("next", "reward"), "durations"):
        torch.testing.assert_close(both[key], torch.cat([h[key] for h in halves]))
    assert not torch.equal(halves[0]["durations"], halves[1]["durations"])


def test_num_blocks_must_divide_the_problems(tmp_path):
    with pytest.raises(ValueError, match="num_blocks must be >= 1 and divide num_problems=3"):
        tiny_trainer(tmp_path, 3, 2)


def test_torchrun_train_writes_once_and_the_cli_resumes(tmp_path):
    run = tmp_path / "run"
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
    torchrun += ["--nproc_per_node", "2", "-m"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    options = ["experiment=ci", f"out_dir={run}", "trainer.steps=2", "trainer.progress=false"]
    first = [*torchrun, "hybridnet_rl.train", *options]
    out = subprocess.run(first, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("training ") == 1  # rank 0 reports, rank 1 stays quiet
    assert torch.load(run / "last.pt", weights_only=False)["step"] == 2
    resume = ["--resume", str(run), "trainer.steps=3", "--no-progress"]
    again = [*torchrun, "hybridnet_rl.cli", "train", *resume]
    out = subprocess.run(again, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert torch.load(run / "last.pt", weights_only=False)["step"] == 3


@pytest.mark.parametrize("rank, refused", [("0", True), ("1", False)])
def test_only_rank_zero_refuses_a_folder_rank_zero_has_begun(tmp_path, monkeypatch, rank, refused):
    from hybridnet_rl.commands.train import refuse_a_used_folder
    from hybridnet_rl.errors import UserError

    (tmp_path / "config.yaml").write_text("name: x\n")  # what rank 0 writes before training
    monkeypatch.setenv("RANK", rank)
    if refused:
        with pytest.raises(UserError, match="already holds a run"):
            refuse_a_used_folder(tmp_path, None)
    else:
        refuse_a_used_folder(tmp_path, None)
    refuse_a_used_folder(tmp_path, tmp_path)  # a resume is never refused here
