"""The opt-in ``scale_invariant`` policy features: invariant to the time unit and bounded at any
task count when on; off (and so every shipped checkpoint) as before."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.checkpoints import (
    CheckpointError,
    load_policy,
    load_weights_into,
    read_policy_state,
    resolve_checkpoint,
    save_policy,
)
from hybridnet_rl.policies import get_policy
from hybridnet_rl.policies.graph import OBS_KEYS, build_graph, initial_distances
from hybridnet_rl.problem.generator import get_generator

TIME_KEYS = ("durations", "estimated_durations", "file_durations", "deadline", "wait", "horizon")


def scaled(td, factor: float = 2.0):
    """Every time of the problems multiplied by ``factor`` (learning-curve levels included)."""
    out = td.clone()
    for key in (*TIME_KEYS, "lc_c", "lc_k", "lc_c_std", "lc_k_std"):
        out[key] = td[key] * factor
    return out


def tiny(name: str, scale_invariant: bool):
    torch.manual_seed(0)
    size = {"lstm_dim": 8} if name == "hybridnet" else {"embed_dim": 8}
    return get_policy(name, hidden_dim=8, num_heads=2, scale_invariant=scale_invariant, **size)


@pytest.fixture(scope="module")
def problems():
    return get_generator("small", seed=4)(4)


@pytest.mark.parametrize("name", ["hybridnet", "hetgat"])
def test_scaling_every_time_leaves_logits_and_greedy_schedules_unchanged(name, problems):
    policy = tiny(name, True).eval()
    with torch.no_grad():
        base = policy(problems.clone(), decode="greedy")
        double = policy(scaled(problems), decode="greedy")
    assert torch.equal(base["action"], double["action"])
    # times x 2 is exact in floating point, and so is every division by a time scale
    assert torch.equal(base["sample_log_prob"], double["sample_log_prob"])
    one, two = (graph(td, True) for td in (problems, scaled(problems)))
    assert all(torch.equal(one.x[k], two.x[k]) for k in one.x)
    assert all(torch.equal(one.edge_attr[k], two.edge_attr[k]) for k in one.edge_attr)


def graph(td, scale_invariant: bool):
    obs = {k: td[k] for k in OBS_KEYS}
    return build_graph(obs, initial_distances(obs), scale_invariant=scale_invariant)


def test_without_the_option_scaling_changes_the_logits(problems):
    """The test above can fail: the default features keep the estimator std in time units."""
    policy = tiny("hybridnet", False).eval()
    with torch.no_grad():
        enc = policy.encode(policy.observe(problems))
        enc2 = policy.encode(policy.observe(scaled(problems)))
    assert not torch.allclose(enc["task_embedding"], enc2["task_embedding"])


def test_distance_features_do_not_grow_with_the_task_count():
    def temporal(preset: str, on: bool) -> float:
        return float(graph(get_generator(preset, seed=0)(2), on).edge_attr["temporal"].abs().max())

    assert temporal("small", True) <= 1.0 and temporal("xl", True) <= 1.0
    # relative to the mean duration, the largest distance grows with the task count
    assert temporal("xl", False) > 5 * temporal("small", False)


def test_old_checkpoints_mean_off_and_the_key_is_recorded(tmp_path):
    path = resolve_checkpoint("hybridnet-small")
    assert "scale_invariant" not in read_policy_state(path)["config"]
    loaded = load_policy(path)
    assert loaded.scale_invariant is False and loaded.config["scale_invariant"] is False
    config = {k: v for k, v in loaded.config.items() if k != "scale_invariant"}
    off = get_policy("hybridnet", **config)
    load_weights_into(read_policy_state(path), off, str(path))  # the same policy
    on = get_policy("hybridnet", **config, scale_invariant=True)
    with pytest.raises(CheckpointError, match="scale_invariant: checkpoint False vs run True"):
        load_weights_into(read_policy_state(path), on, str(path))  # other features, not reused
    save_policy(on, tmp_path / "on.pt")
    assert load_policy(tmp_path / "on.pt").scale_invariant is True
