"""Trainer: returns and baselines, a short real training, exact resume after a signal,
checkpoint safety, validation, loggers."""

from __future__ import annotations

import os
import signal

import pytest
import torch

from hybridnet_rl.checkpoints import CheckpointError, load_policy, save_policy
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.trainers import (
    HybridNetTrainer,
    TrainingLogger,
    Validator,
    discounted_returns,
    get_baseline,
    normalize_advantage,
    reinforce_loss,
)
from hybridnet_rl.trainers.rollout import _repeated, bare_problems, fixed_env, rollout, training_env

TINY_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)
TINY_TASKS = (4, 5)


def tiny_env(rounds: int = 2, **options) -> MultiRoundSchedulingEnv:
    return MultiRoundSchedulingEnv(
        generator=get_generator("small", num_tasks=TINY_TASKS),
        settings=RunSettings(rounds=rounds, **options),
    )


def tiny_trainer(tmp_path, steps=4, baseline="batch_mean", validator=None, **options):
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)
    options.setdefault(
        "baseline_options", {"update_every": 2} if baseline == "greedy_rollout" else {}
    )
    env = tiny_env(**options.pop("env_options", {}))
    return HybridNetTrainer(
        policy,
        env,
        num_problems=3,
        num_samples=4,
        steps=steps,
        baseline=baseline,
        heldout_size=8,
        validator=validator,
        val_every=2,
        checkpoint_every=2,
        out_dir=tmp_path,
        progress=options.pop("progress", False),
        **options,
    )


def params(policy) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.99, 1.0])
def test_discounted_returns_match_the_definition(gamma):
    rewards = torch.randn(2, 3, 4, generator=torch.Generator().manual_seed(1))
    out = discounted_returns(rewards, gamma)
    for t in range(4):
        expect = sum(gamma ** (u - t) * rewards[..., u] for u in range(t, 4))
        torch.testing.assert_close(out[..., t], expect)
    with pytest.raises(ValueError, match="gamma"):
        discounted_returns(rewards, 1.5)


def test_normalized_advantage_and_loss_gradient_sign():
    adv = normalize_advantage(torch.tensor([[[1.0, 3.0]], [[5.0, 7.0]]]))
    assert abs(adv.mean().item()) < 1e-6 and abs(adv.std().item() - 1) < 1e-5
    log_prob = torch.zeros(2, 1, 2, requires_grad=True)
    reinforce_loss(adv, log_prob).backward()
    # gradient descent raises the log-probability of better-than-baseline episodes
    assert torch.equal(-log_prob.grad > 0, adv > 0)


def test_batch_mean_and_none_baselines():
    returns = torch.arange(24.0).view(2, 3, 4)
    mean = get_baseline("batch_mean")(returns, None, None, 0.99, 0)
    torch.testing.assert_close(
        mean.expand_as(returns), returns.mean(1, keepdim=True).expand(2, 3, 4)
    )
    assert not get_baseline("none")(returns, None, None, 0.99, 0).any()
    with pytest.raises(ValueError, match="unknown baseline"):
        get_baseline("value_net")
    with pytest.raises(ValueError, match="num_samples >= 2"):
        get_baseline("batch_mean").setup(None, None, 1)


def test_best_of_k_baseline_rewards_the_kept_episode_by_its_margin():
    returns = torch.tensor([[1.0, 5.0, 3.0, 5.0], [2.0, 0.0, 9.0, 4.0]]).view(2, 4, 1)
    advantage = returns - get_baseline("best_of_k", weight=2.0)(returns, None, None, 0.9, 0)
    centred = returns - returns.mean(1, keepdim=True)
    bonus = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0 * 5.0, 0.0]]).view(2, 4, 1)
    torch.testing.assert_close(advantage, centred + bonus)  # a tie for the best earns nothing
    with pytest.raises(ValueError, match="weight"):
        get_baseline("best_of_k", weight=-1.0)


def test_greedy_rollout_baseline_is_the_greedy_return_on_the_same_problems():
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)
    env = tiny_env(rounds=3)
    base = get_baseline("greedy_rollout", ttest=False, update_every=1)
    base.setup(policy, env, num_samples=2)
    reset = MultiRoundSchedulingEnv(
        problems=get_generator("small", num_tasks=TINY_TASKS, seed=3)(2).repeat_interleave(2, 0),
        settings=RunSettings(rounds=3),
    ).reset()
    value = base(torch.zeros(2, 2, 3), reset, env, 0.9, seed=5)
    assert value.shape == (2, 1, 3)
    own = fixed_env(env, bare_problems(reset[::2]), seed=5)
    with torch.no_grad():
        episodes = rollout(own, policy, own.reset(), decode="greedy")
    rewards = episodes["next", "reward"].squeeze(-1)
    torch.testing.assert_close(value[:, 0], discounted_returns(rewards, 0.9))


@pytest.mark.parametrize(
    "semantics, noise", [("exact", False), ("reference", False), ("exact", True)]
)
def test_rollout_with_shared_encodings_scores_like_the_plain_policy(semantics, noise):
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)
    k = 3
    env = training_env(tiny_env(rounds=2, semantics=semantics, estimator_noise=noise), 2, k)
    env.set_seed(4)
    episodes = rollout(env, policy, env.reset(), generator=torch.Generator(), num_samples=k)
    for r in range(2):
        td = episodes[:, r]
        assert _repeated(policy.observe(td), k) == (not noise and (r == 0 or semantics != "exact"))
        obs = policy.observe(td)
        with torch.no_grad():
            teacher = policy.decode(obs, policy.encode(obs), "teacher", action=td["action"])
        torch.testing.assert_close(
            td["sample_log_prob"].detach(), teacher.log_prob, atol=1e-4, rtol=0
        )
    assert episodes["sample_log_prob"].requires_grad


@pytest.mark.parametrize(
    "baseline, objective",
    [
        ("batch_mean", "reinforce"),
        ("greedy_rollout", "reinforce"),
        ("none", "reinforce"),
        ("best_of_k", "reinforce"),
        ("none", "self_imitation"),
    ],
)
def test_short_training_is_finite_and_changes_parameters(tmp_path, baseline, objective):
    trainer = tiny_trainer(tmp_path, steps=3, baseline=baseline, objective=objective)
    before = params(trainer.policy)
    result = trainer.fit()
    assert result.step == 3 and not result.interrupted
    assert len(result.history) == 3
    for row in result.history:
        assert all(torch.isfinite(torch.tensor(v)) for v in row.values()), row
    after = trainer.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)
    assert (tmp_path / "last.pt").is_file() and (tmp_path / "policy.pt").is_file()
    reloaded = load_policy(tmp_path / "policy.pt")
    assert all(torch.equal(reloaded.state_dict()[k], after[k]) for k in after)


def _stop_at(step: int, sig: int):
    def callback(trainer, current, values):
        if current == step:
            os.kill(os.getpid(), sig)

    return callback


@pytest.mark.parametrize(
    "baseline, sig",
    [("batch_mean", signal.SIGTERM), ("greedy_rollout", signal.SIGINT)],
)
def test_interrupted_and_resumed_run_equals_uninterrupted_run(tmp_path, baseline, sig):
    full = tiny_trainer(tmp_path / "full", steps=5, baseline=baseline)
    reference = full.fit()

    first = tiny_trainer(tmp_path / "cut", steps=5, baseline=baseline, callbacks=[_stop_at(3, sig)])
    cut = first.fit()
    assert cut.interrupted and cut.step == 3
    assert signal.getsignal(sig) is not None  # handlers restored
    second = tiny_trainer(tmp_path / "cut", steps=5, baseline=baseline)
    second.restore(tmp_path / "cut")
    resumed = second.fit()
    assert resumed.step == 5 and not resumed.interrupted
    combined = cut.history + resumed.history
    assert [row["step"] for row in combined] == [1, 2, 3, 4, 5]
    for a, b in zip(reference.history, combined, strict=True):
        a = {k: v for k, v in a.items() if "samples_per_s" not in k}
        b = {k: v for k, v in b.items() if "samples_per_s" not in k}
        assert a == b
    final, again = full.policy.state_dict(), second.policy.state_dict()
    assert all(torch.equal(final[k], again[k]) for k in final)


def test_training_checkpoint_loads_with_weights_only_and_rejects_mismatches(tmp_path):
    trainer = tiny_trainer(tmp_path, steps=2)
    trainer.fit()
    state = torch.load(tmp_path / "last.pt", weights_only=True)
    assert state["step"] == 2 and state["format"] == "hybridnet-rl-training"
    # a training checkpoint is also a policy checkpoint
    assert isinstance(load_policy(tmp_path / "last.pt"), HybridNetPolicy)

    other = HybridNetTrainer(
        HybridNetPolicy(**{**TINY_NET, "hidden_dim": 8}),
        tiny_env(),
        num_problems=2,
        num_samples=2,
        out_dir=tmp_path / "other",
        progress=False,
    )
    with pytest.raises(CheckpointError, match="hidden_dim: checkpoint 16 vs run 8"):
        other.restore(tmp_path / "last.pt")
    with pytest.raises(CheckpointError, match="not a training checkpoint"):
        other.restore(save_policy(other.policy, tmp_path / "policy_only.pt"))
    with pytest.raises(CheckpointError, match="baseline 'batch_mean'"):
        tiny_trainer(tmp_path / "g", baseline="none").restore(tmp_path / "last.pt")


def test_init_checkpoint_starts_from_saved_weights(tmp_path):
    torch.manual_seed(1)
    source = HybridNetPolicy(**TINY_NET, deadline_mask=True)
    path = save_policy(source, tmp_path / "init.pt")
    trainer = tiny_trainer(tmp_path / "run", steps=0, init_checkpoint=path)
    loaded = trainer.policy.state_dict()
    assert all(torch.equal(loaded[k], v) for k, v in source.state_dict().items())


def test_validation_metrics_gantt_and_csv_logs(tmp_path):
    problems = get_generator("small", num_tasks=TINY_TASKS, seed=7)(4)
    validator = Validator(problems, RunSettings(rounds=2), samples=3, gantt_dir=tmp_path / "gantt")
    logger = TrainingLogger(["csv"], tmp_path, "test")
    trainer = tiny_trainer(tmp_path, steps=2, validator=validator, logger=logger)
    result = trainer.fit()
    for decode in ("greedy", "best_of_k"):
        for key in ("feasibility_pct", "adjusted_makespan", "gap_to_optimum_pct", "samples_per_s"):
            assert torch.isfinite(torch.tensor(result.validation[f"{decode}/{key}"]))
        assert result.validation[f"{decode}/gap_to_optimum_pct"] >= -1e-6
    assert sorted(p.name for p in (tmp_path / "gantt").glob("*.png"))
    scalars = tmp_path / "csv" / "scalars"
    assert (scalars / "train" / "loss.csv").read_text().count("\n") == 2
    val_rows = (scalars / "val" / "best_of_k" / "adjusted_makespan.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in val_rows] == ["0", "2"]  # at the start and at step 2
    assert (tmp_path / "best.pt").is_file()


def test_cli_train_runs_resumes_and_rejects_bad_input(tmp_path, capsys):
    from hybridnet_rl.cli import main

    run = tmp_path / "run"
    assert main(["train", "experiment=ci", f"out_dir={run}", "trainer.steps=2"]) == 0
    assert torch.load(run / "last.pt", weights_only=True)["step"] == 2
    assert (run / "config.yaml").is_file() and (run / "policy.pt").is_file()
    recorded = torch.load(run / "policy.pt", weights_only=True)["train_config"]
    assert recorded["trainer"]["steps"] == 2 and recorded["out_dir"] == str(run)
    assert main(["train", "experiment=ci", f"out_dir={run}"]) == 2  # would overwrite a run
    with pytest.warns(UserWarning, match="trainer.steps: 2 -> 3"):
        assert main(["train", "--resume", str(run), "trainer.steps=3"]) == 0
    assert torch.load(run / "last.pt", weights_only=True)["step"] == 3
    assert main(["train", "--resume", str(run), "env=medium"]) == 2
    assert main(["train", "experiment=ci", "trainer.no_such_key=1"]) == 2
    assert main(["train", "env=no_such_env"]) == 2
    assert "error" in capsys.readouterr().err


def test_training_takes_any_team_without_plus(tmp_path, capsys):
    from hybridnet_rl.cli import main
    from hybridnet_rl.trainers.build import compose_config, run_name

    cfg = compose_config(["env=xl"])
    assert run_name(cfg).startswith("xl-hybridnet-")
    assert cfg.env.generator.num_robots is None  # documented key: null keeps the preset's team
    team = ["env.generator.num_robots=3", "env.generator.num_humans=1"]
    assert run_name(compose_config(["env=tiny", *team])).startswith("n4-5-r3-h1-")
    run = tmp_path / "run"
    assert main(["train", "experiment=ci", *team, f"out_dir={run}", "trainer.steps=1"]) == 0
    assert torch.load(run / "last.pt", weights_only=True)["step"] == 1
    assert main(["train", "experiment=ci", "env.generator.num_robots=-1"]) == 2
    assert "env.generator.num_robots: must be 0 or more" in capsys.readouterr().err


def test_configs_compose_with_overrides_and_instantiate():
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from hybridnet_rl.trainers.build import compose_config
    from hybridnet_rl.trainers.schema import build_env

    cfg = compose_config(["env=medium", "trainer.baseline=greedy_rollout", "logger=wandb"])
    assert cfg.env.generator.name == "medium" and cfg.logger.backends == ["csv", "wandb"]
    assert cfg.trainer.baseline == "greedy_rollout"
    stochastic = compose_config(["env=medium_stochastic", "policy=tiny"])
    env = build_env(OmegaConf.to_container(stochastic.env, resolve=True))
    assert env.settings == RunSettings(stochastic=True, estimator_noise=True)
    assert env.generator.num_tasks == (18, 22)
    policy = instantiate(stochastic.policy)
    assert isinstance(policy, HybridNetPolicy) and policy.config["hidden_dim"] == 16


def test_built_trainer_is_seeded_by_the_config(tmp_path):
    from hybridnet_rl.trainers.build import build_trainer, compose_config

    cfg = compose_config(["experiment=ci", "logger=none"])
    a = build_trainer(cfg, tmp_path / "a").policy.state_dict()
    b = build_trainer(cfg, tmp_path / "b").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    cfg.seed = 1
    c = build_trainer(cfg, tmp_path / "c").policy.state_dict()
    assert any(not torch.equal(a[k], c[k]) for k in a)


def test_exported_checkpoint_is_half_size_and_schedules_the_same(tmp_path):
    from hybridnet_rl.checkpoints import export_policy

    torch.manual_seed(2)
    policy = HybridNetPolicy(**TINY_NET)
    full = save_policy(policy, tmp_path / "full.pt")
    small = export_policy(full, tmp_path / "small.pt")
    assert small.stat().st_size < 0.7 * full.stat().st_size
    state = torch.load(small, weights_only=True)
    assert all(v.dtype == torch.float16 for v in state["state_dict"].values())
    loaded = load_policy(small)
    assert all(p.dtype == torch.float32 for p in loaded.parameters())
    td = get_generator("small", num_tasks=TINY_TASKS, seed=3)(6)
    a = policy(td.clone(), decode="greedy")["action"]
    b = loaded(td.clone(), decode="greedy")["action"]
    assert torch.equal(a, b)


def test_self_imitation_sets_up_and_refreshes_no_baseline(tmp_path):
    # greedy_rollout would build a frozen copy, a held-out set and run t-tests every 2 steps
    trainer = tiny_trainer(tmp_path, steps=4, baseline="greedy_rollout", objective="self_imitation")
    assert trainer.baseline.name == "none"
    result = trainer.fit()
    assert not [k for row in result.history for k in row if k.startswith("baseline/")]
    reinforce = tiny_trainer(tmp_path / "r", steps=2, baseline="greedy_rollout").fit()
    assert "baseline/updated" in reinforce.history[-1]  # the same baseline refreshes here


class _Killed(Exception):
    """Stands in for kill -9: the loop stops with no final checkpoint."""


def _kill_at(step: int):
    def callback(trainer, current, values):
        if current == step:
            raise _Killed

    return callback


def test_resume_after_a_kill_between_checkpoints_logs_each_step_once(tmp_path):
    def logged(run) -> list[tuple[int, str]]:
        rows = (run / "csv" / "scalars" / "train" / "loss.csv").read_text().splitlines()
        return [(int(step), value) for step, value in (row.split(",") for row in rows)]

    full = tmp_path / "full"
    tiny_trainer(full, steps=5, logger=TrainingLogger(["csv"], full, "full")).fit()
    cut = tmp_path / "cut"
    first = tiny_trainer(cut, steps=5, logger=TrainingLogger(["csv"], cut, "cut"))
    first.callbacks.append(_kill_at(3))  # last.pt holds step 2, the log already step 3
    with pytest.raises(_Killed):
        first.fit()
    assert [step for step, _ in logged(cut)] == [1, 2, 3]
    second = tiny_trainer(cut, steps=5, logger=TrainingLogger(["csv"], cut, "cut"))
    second.restore(cut)
    second.fit()
    assert logged(cut) == logged(full)  # steps 1..5 once each, the replayed 3 bit-equal


def test_policy_gradient_loss_reads_its_declared_keys():
    from tensordict import TensorDict

    from hybridnet_rl.trainers import PolicyGradientLoss

    loss = PolicyGradientLoss(torch.nn.Linear(1, 1), entropy_coef=0.5)
    loss.set_keys(advantage="adv")
    log_prob = torch.zeros(4, 2, requires_grad=True)
    batch = TensorDict(
        {
            "adv": torch.tensor([[1.0, -1.0], [2.0, 0.0], [-3.0, 1.0], [0.0, 0.0]]),
            "log_prob_task": log_prob,
            "log_prob_agent": torch.zeros(4, 2),
            "entropy": torch.ones(4, 2),
        },
        batch_size=[4, 2],
    )
    out = loss(batch)
    assert sorted(k for k in out.keys() if k.startswith("loss_")) == [
        "loss_entropy",
        "loss_objective",
    ]
    torch.testing.assert_close(out["loss_entropy"], torch.tensor(-0.5 * 2))
    out["loss_objective"].backward()
    assert torch.equal(-log_prob.grad > 0, batch["adv"] > 0)
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(no_such_key="x")


def test_trainer_is_a_torchrl_trainer_that_runs_user_hooks(tmp_path):
    from torchrl.trainers import Trainer

    trainer = tiny_trainer(tmp_path, steps=2)
    assert isinstance(trainer, Trainer)
    seen = []

    def scale_advantage(batch):
        seen.append(("batch", batch["advantage"].shape))
        return batch

    trainer.register_op("batch_process", scale_advantage)

    def log(batch):
        seen.append(("log", trainer.step, "train/loss" in trainer.step_log))

    trainer.register_op("post_steps_log", log)
    trainer.fit()
    assert seen == [("batch", (12, 2)), ("log", 1, True), ("batch", (12, 2)), ("log", 2, True)]


def test_progress_bar_counts_optimizer_steps(tmp_path):
    """torchrl ticks its bar by frames (problems x samples); ours shows optimizer steps."""
    trainer = tiny_trainer(tmp_path, steps=3, progress=True)
    assert trainer.collector.frames_per_batch > 3  # frames and steps would read differently
    trainer.fit()
    assert (trainer._pbar.total, trainer._pbar.n, trainer._pbar.unit) == (3, 3, "step")


def test_an_algorithm_whose_loss_reads_an_advantage_needs_a_baseline(tmp_path):
    from hybridnet_rl.trainers.algorithms import ALGORITHMS, Reinforce, register_algorithm

    @register_algorithm
    class NoAdvantage(Reinforce):
        name = "scratch_no_advantage"
        uses_baseline = False

    try:
        with pytest.raises(ValueError, match="reads 'advantage', which only a baseline writes"):
            tiny_trainer(tmp_path, objective="scratch_no_advantage")
    finally:
        ALGORITHMS.pop("scratch_no_advantage")
