"""HybridNet's opt-in ``dynamic_features`` and ``assignment_features``: the partial schedule's
times on each pick, in mean durations; they start at zero, so a trained checkpoint extended with
them decodes as before."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.checkpoints import (
    CheckpointError,
    load_weights_into,
    read_policy_state,
    save_policy,
)
from hybridnet_rl.policies import get_policy
from hybridnet_rl.policies.decoding import decode_state
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.trainers.objectives import teacher_forced
from tests.test_scale_invariance import scaled

TINY = dict(hidden_dim=8, num_heads=2, lstm_dim=8, selector_hidden=16)


#: Each option with the module that holds its parameters.
OPTIONS = {"dynamic_features": "dynamic", "assignment_features": "assignment"}


def tiny(dynamic: bool, **options):
    torch.manual_seed(0)
    return get_policy("hybridnet", **{**TINY, "dynamic_features": dynamic, **options}).eval()


@pytest.fixture(scope="module")
def problems():
    return get_generator("medium", seed=5)(3)


def sample(policy, td, seed: int = 1):
    with torch.inference_mode():
        return policy.rollout(td, "sample", 4, torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("deadline_mask", [False, True])
@pytest.mark.parametrize(
    ("start", "added"),
    [
        ({}, {"dynamic_features": True}),
        ({"dynamic_features": True}, {"assignment_features": True}),
        ({}, {"dynamic_features": True, "assignment_features": True}),
    ],
)
def test_an_extended_checkpoint_decodes_as_before_until_trained(
    tmp_path, problems, deadline_mask, start, added
):
    path = save_policy(tiny(False, deadline_mask=deadline_mask, **start), tmp_path / "plain.pt")
    extended = tiny(False, deadline_mask=deadline_mask, **start, **added)
    load_weights_into(read_policy_state(path), extended, str(path), extend=True)
    before, after = (
        sample(tiny(False, deadline_mask=deadline_mask, **start), problems),
        sample(extended, problems),
    )
    assert torch.equal(before.action, after.action)
    assert torch.equal(before.log_prob, after.log_prob)
    for option in added:
        with torch.no_grad():
            for weight in getattr(extended, OPTIONS[option]).parameters():
                weight.normal_()
        assert not torch.equal(sample(extended, problems).log_prob, before.log_prob)


def test_extending_is_only_for_training_starts_and_only_adds_the_features(tmp_path):
    path = save_policy(tiny(False), tmp_path / "plain.pt")
    with pytest.raises(CheckpointError, match="dynamic_features: checkpoint False vs run True"):
        load_weights_into(read_policy_state(path), tiny(True), str(path))
    other = save_policy(tiny(False, selector_hidden=8), tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="selector_hidden"):
        load_weights_into(read_policy_state(other), tiny(True), str(other), extend=True)
    extended = save_policy(tiny(True), tmp_path / "extended.pt")
    with pytest.raises(CheckpointError, match="dynamic_features: checkpoint True vs run False"):
        load_weights_into(read_policy_state(extended), tiny(False), str(extended), extend=True)
    with pytest.raises(CheckpointError, match="assignment_features: checkpoint False vs run True"):
        load_weights_into(
            read_policy_state(extended), tiny(True, assignment_features=True), str(extended)
        )


def test_the_features_do_not_change_with_the_time_unit(problems):
    policy = tiny(True)
    agent = torch.tensor([0, 1, 0])
    features = []
    for td in (problems, scaled(problems, 4.0)):
        obs = policy.observe(td)
        state = decode_state(obs, timed=True)
        carry = policy.start_decoding(obs, policy.encode(obs), state)
        state.place(torch.tensor([2, 0, 1]), agent, state.active)
        features.append(
            (policy._task_features(carry, state, agent), policy._agent_features(carry, state))
        )
    for ours, theirs in zip(*features, strict=True):
        assert torch.allclose(ours, theirs, atol=1e-6)
    task_features = features[0][0]
    assert task_features.abs().max() <= 4.0 and task_features[..., 1].gt(0).any()


def test_the_assignment_features_compare_the_agent_with_the_team(problems):
    policy = tiny(False, assignment_features=True)
    scale = 4.0
    features, per_duration = [], []
    agent = torch.tensor([1, 0, 2])
    for td in (problems, scaled(problems, scale)):
        obs = policy.observe(td)
        state = decode_state(obs, timed=True)
        carry = policy.start_decoding(obs, policy.encode(obs), state)
        state.place(torch.tensor([2, 0, 1]), torch.tensor([0, 1, 0]), state.active)
        features.append(policy._assignment_features(carry, state, agent))
        per_duration.append(carry["per_duration"])
    assert torch.allclose(features[0], features[1], atol=1e-6)
    # by hand on the unscaled problems: finish on the agent minus the best finish, and minus
    # the latest free time of a real agent
    obs = policy.observe(problems)
    state = decode_state(obs, timed=True)
    state.place(torch.tensor([2, 0, 1]), torch.tensor([0, 1, 0]), state.active)
    release, free, real = state.release(), state.agent_free, state.agent_mask
    finish = torch.maximum(release.unsqueeze(1), free.unsqueeze(-1)) + state.durations.mT
    finish = torch.where(real.unsqueeze(-1), finish, float("inf"))
    own = finish[torch.arange(3), agent]
    makespan = torch.where(real, free, 0.0).amax(-1, keepdim=True)
    expected = torch.stack([own - finish.amin(1), own - makespan], -1)
    expected = expected * per_duration[0].unsqueeze(-1)
    assert torch.allclose(features[0], expected.clamp(-4.0, 4.0))
    assert features[0][..., 0].ge(0).all() and features[0][..., 0].eq(0).any()


@pytest.mark.parametrize("option", list(OPTIONS))
def test_the_features_are_trained(problems, option):
    policy = tiny(False, **{option: True}).train()
    out = sample(policy, problems)
    loss = -teacher_forced(policy, problems.repeat_interleave(4), out.action).log_prob.mean()
    loss.backward()
    weights = list(getattr(policy, OPTIONS[option]).parameters())
    assert weights and all(w.grad is not None and w.grad.abs().sum() > 0 for w in weights)


@pytest.mark.parametrize("option", list(OPTIONS))
def test_the_hetgat_scheduler_refuses_them(option):
    with pytest.raises(ValueError, match=f"{option} is a HybridNet option"):
        get_policy("hetgat", **{option: True})
