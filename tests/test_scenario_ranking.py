"""best_of_k's scenario ranking: samples ranked by feasibility over draws of the estimator's
noise around the estimates (``scenarios > 0``), seeded by the sampling generator."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.methods import PolicyMethod, build_method
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.policies.decoding import best_of, scenario_durations
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.schedule import evaluate_schedule

TINY_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)
K = 8


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET).eval()
    td = get_generator("small", seed=4)(5)
    with torch.no_grad():
        rows = policy.rollout(td, "sample", K, torch.Generator().manual_seed(1))
    obs = {key: v.repeat_interleave(K, 0) for key, v in policy.observe(td).items()}
    return policy, td, obs, rows


def feasible_draws(obs, rows, scenarios: int, scale: float, seed: int) -> torch.Tensor:
    """``[R]`` how many of the draws each row's schedule is feasible in, draw by draw."""
    generator = torch.Generator().manual_seed(seed)
    draws = scenario_durations(obs, scenarios, scale, generator).view(
        scenarios, *rows.action.shape[:1], *obs["estimated_durations"].shape[1:]
    )
    keys = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")
    td = TensorDict({k: obs[k] for k in keys}, batch_size=[len(rows.action)])
    counts = torch.zeros(len(rows.action), dtype=torch.long)
    for draw in draws:
        counts += evaluate_schedule(td, rows.action, durations=draw)["feasible"].long()
    return counts


def test_the_draws_move_only_human_cells_around_the_estimates(setup):
    _, _, obs, _ = setup
    draws = scenario_durations(obs, 4, 2.0, torch.Generator().manual_seed(0)).view(
        4, *obs["estimated_durations"].shape
    )
    human = obs["is_human"].unsqueeze(1) & obs["task_mask"].unsqueeze(-1)
    same = draws == obs["estimated_durations"]
    assert same[:, ~human & obs["agent_mask"].unsqueeze(1)].all()
    assert not same[:, human].all() and (draws >= 1).all()


@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_the_kept_sample_is_feasible_in_the_most_draws(setup, scale):
    _, _, obs, rows = setup
    scenarios = 16
    generator = torch.Generator().manual_seed(7)
    pick = best_of(obs, rows, K, scenarios=scenarios, scenario_scale=scale, generator=generator)
    counts = feasible_draws(obs, rows, scenarios, scale, seed=7).view(-1, K)
    chosen = counts.flatten()[pick]
    assert torch.equal(chosen, counts.amax(-1))
    # the draws matter: some problem's counts differ between its samples
    assert (counts.amax(-1) > counts.amin(-1)).any()


def test_the_ranking_differs_from_the_estimates_somewhere(setup):
    _, _, obs, rows = setup
    plain = best_of(obs, rows, K)
    generator = torch.Generator().manual_seed(0)
    robust = best_of(obs, rows, K, scenarios=32, scenario_scale=3.0, generator=generator)
    assert not torch.equal(plain, robust)


def test_the_method_is_seeded_and_passes_the_options(setup):
    policy, td, _, _ = setup
    settings = RunSettings(seed=2)
    method = build_method("hybridnet", settings, samples=K, scenarios=8, scenario_scale=2.0)
    assert (method.scenarios, method.scenario_scale) == (8, 2.0)
    first = PolicyMethod(policy, settings, samples=K, scenarios=8)(td.clone())["action"]
    again = PolicyMethod(policy, settings, samples=K, scenarios=8)(td.clone())["action"]
    assert torch.equal(first, again)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"scenarios": -1}, "scenarios must be >= 0"),
        ({"scenarios": 4, "scenario_scale": 0.0}, "scenario_scale > 0"),
        ({"scenarios": 4, "decode": "greedy"}, "rank best_of_k's samples"),
    ],
)
def test_bad_options_are_refused(setup, options, match):
    policy = setup[0]
    with pytest.raises(ValueError, match=match):
        PolicyMethod(policy, **options)


def test_a_policy_warns_about_options_it_does_not_take():
    with pytest.warns(UserWarning, match="ignoring options it does not take: \\['time_limit'\\]"):
        build_method("hybridnet", samples=2, time_limit=1.0)
