"""HybridNet's opt-in ``learning_features``: what practice is worth (the learning curves'
predicted saving over the rounds left, the gap to the asymptote); zero-initialised, so the
generalist extended with them decodes as before until they are trained."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.checkpoints import (
    CheckpointError,
    load_weights_into,
    read_policy_state,
    save_policy,
)
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.policies import get_policy
from hybridnet_rl.policies.graph import time_scale
from hybridnet_rl.policies.learning import cell_features
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.humans import human_cells, learning_curve
from hybridnet_rl.trainers.objectives import teacher_forced

TINY = dict(hidden_dim=8, num_heads=2, lstm_dim=8, selector_hidden=16)


def tiny(**options):
    torch.manual_seed(0)
    return get_policy("hybridnet", **{**TINY, **options}).eval()


@pytest.fixture(scope="module")
def problems():
    """Round 2 of gradual-learning problems: some pairs practised once."""
    env = MultiRoundSchedulingEnv(
        generator=get_generator("small", learning="gradual", seed=5),
        batch_size=3,
        settings=RunSettings(semantics="exact", rounds=4),
    )
    td = env.reset()
    env.rand_action(td)
    td = env.step(td)["next"].exclude("reward", "done", "terminated")
    td["rounds_left"] = torch.tensor([3, 1, 2])
    return td


def sample(policy, td, seed: int = 1):
    with torch.inference_mode():
        return policy.rollout(td, "sample", 4, torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("start", [{}, {"dynamic_features": True, "assignment_features": True}])
def test_an_extended_checkpoint_decodes_as_before_until_trained(tmp_path, problems, start):
    path = save_policy(tiny(**start), tmp_path / "plain.pt")
    extended = tiny(**start, learning_features=True)
    load_weights_into(read_policy_state(path), extended, str(path), extend=True)
    before, after = sample(tiny(**start), problems), sample(extended, problems)
    assert torch.equal(before.action, after.action)
    assert torch.equal(before.log_prob, after.log_prob)
    with torch.no_grad():
        for weight in extended.learning.parameters():
            weight.normal_()
    assert not torch.equal(sample(extended, problems).log_prob, before.log_prob)


def test_extending_only_adds_the_features(tmp_path):
    path = save_policy(tiny(), tmp_path / "plain.pt")
    with pytest.raises(CheckpointError, match="learning_features: checkpoint False vs run True"):
        load_weights_into(read_policy_state(path), tiny(learning_features=True), str(path))


def test_the_features_by_hand(problems):
    policy = tiny(learning_features=True)
    obs = policy.observe(problems)
    per_duration = 1.0 / time_scale(obs).unsqueeze(-1)
    cells, rounds = cell_features(obs, per_duration, 4.0)  # [B, M, N, 3]
    c, k, beta, n = (problems[key] for key in ("lc_c", "lc_k", "lc_beta", "repetitions"))
    later = torch.tensor([2.0, 0.0, 1.0]).view(-1, 1, 1)
    saving = (learning_curve(c, k, beta, n) - learning_curve(c, k, beta, n + 1)) * later
    gap = learning_curve(c, k, beta, n) - torch.trunc(c)
    human = human_cells(problems)
    expected = torch.stack([saving, gap], -1) * per_duration.view(-1, 1, 1, 1)
    expected = torch.where(human.unsqueeze(-1), expected.clamp(-4.0, 4.0), 0.0)
    assert torch.allclose(cells[..., :2], expected.transpose(1, 2))
    assert torch.allclose(rounds.squeeze(-1), torch.log1p(later.flatten()))
    assert cells[1, ..., 0].eq(0).all()  # one round left: practice saves nothing
    assert cells[0, ..., 0].gt(0).any() and cells[..., 1].gt(0).any()


def test_rounds_left_come_from_the_batch_or_the_plan(problems):
    policy = tiny(learning_features=True)
    td = problems.exclude("rounds_left")
    with pytest.raises(KeyError, match="rounds_left"):
        policy.observe(td)
    policy.plan_rounds = 4  # the env's round counter is 1 after one step
    assert policy.observe(td)["rounds_left"].tolist() == [3, 3, 3]
    with pytest.raises(KeyError, match="lc_c"):
        policy.observe(problems.exclude("lc_c"))


def test_the_features_are_trained(problems):
    policy = tiny(learning_features=True).train()
    out = sample(policy, problems)
    loss = -teacher_forced(policy, problems.repeat_interleave(4), out.action).log_prob.mean()
    loss.backward()
    grads = [p.grad for p in policy.learning.parameters()]
    assert all(g is not None and g.abs().sum() > 0 for g in grads)


def test_the_hetgat_scheduler_refuses_them():
    with pytest.raises(ValueError, match="learning_features is a HybridNet option"):
        get_policy("hetgat", learning_features=True)
