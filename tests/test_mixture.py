"""The size and team curriculum: :class:`MixtureGenerator` components, draws, env and trainer."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.policies import get_policy
from hybridnet_rl.problem.generator import ProblemGenerator, get_generator
from hybridnet_rl.problem.mixture import (
    MIXTURES,
    PROBLEM_REJECTION_MAX_ROBOTS,
    Component,
    MixtureGenerator,
    mixture_errors,
)
from hybridnet_rl.problem.spec import problem_spec
from hybridnet_rl.trainers.build import compose_config
from hybridnet_rl.trainers.collector import EpisodeCollector, step_seed
from hybridnet_rl.trainers.rollout import training_env
from hybridnet_rl.trainers.schema import ConfigError, check_config

#: A mixture of small problems, so that draws and rollouts stay fast.
SMALL = dict(num_tasks=(4, 12), num_robots=(1, 3), num_humans=(0, 2))


def test_components_cover_the_ranges_and_follow_the_rules():
    gen = get_generator("mix")
    comps = [gen.draw_component(seed) for seed in range(600)]
    lo, hi = MIXTURES["mix"]["num_tasks"]
    assert all(lo <= c.num_tasks[0] <= c.num_tasks[1] <= hi for c in comps)
    assert min(c.num_tasks[0] for c in comps) == lo and max(c.num_tasks[1] for c in comps) == hi
    assert {c.num_robots for c in comps} == set(range(1, 9))
    assert {c.num_humans for c in comps} == set(range(0, 9))
    assert all(c.num_robots + c.num_humans >= 1 for c in comps)
    for c in comps:  # the rule the measured acceptance picked
        assert c.rejection == (
            "problem" if c.num_robots <= PROBLEM_REJECTION_MAX_ROBOTS else "task"
        )
    # log-uniform centres: each doubling of the size gets a similar share of the steps
    centre = np.array([sum(c.num_tasks) / 2 for c in comps])
    low, high = (centre < 2 * lo).mean(), (centre > hi / 2).mean()
    assert 0.15 < low < 0.4 and 0.15 < high < 0.4, (low, high)


def test_draws_are_deterministic_per_seed():
    a, b = MixtureGenerator(**SMALL, seed=5), MixtureGenerator(**SMALL, seed=5)
    assert a.component == b.component
    one, two = a(3), b(3)
    assert all(torch.equal(one[k], two[k]) for k in one.keys())
    a.reseed(6)
    b.reseed(6)
    assert a.component == b.component and torch.equal(a(2)["durations"], b(2)["durations"])
    assert len({MixtureGenerator(**SMALL, seed=s).component for s in range(20)}) > 5


def test_problems_follow_their_component_and_reuse_the_problem_generator():
    gen = MixtureGenerator(**SMALL, seed=11)
    c = gen.component
    td = gen(4)
    assert td["durations"].shape == (4, c.num_tasks[1], c.num_robots + c.num_humans)
    counts = td["task_mask"].sum(-1)
    assert ((counts >= c.num_tasks[0]) & (counts <= c.num_tasks[1])).all()
    assert td["is_human"][0].tolist() == [False] * c.num_robots + [True] * c.num_humans
    same = ProblemGenerator(c.num_tasks, c.num_robots, c.num_humans, rejection=c.rejection, seed=11)
    assert torch.equal(same(4)["durations"], td["durations"])  # the same drawing code


def test_select_pins_the_component_and_keeps_the_reseeded_problems():
    gen = MixtureGenerator(**SMALL)
    gen.reseed(1)
    gen.select(2)
    assert gen.component == gen.draw_component(2)
    c = gen.component
    same = ProblemGenerator(c.num_tasks, c.num_robots, c.num_humans, rejection=c.rejection, seed=1)
    assert torch.equal(gen(2)["durations"], same(2)["durations"])


def test_a_list_of_components():
    gen = get_generator(
        "mix", components=["small", {"num_tasks": [5, 6], "num_robots": 3, "num_humans": 0}]
    )
    seen = {gen.draw_component(s) for s in range(40)}
    assert seen == {
        Component((9, 11), 2, 2, "problem"),
        Component((5, 6), 3, 0, "task"),
    }
    assert gen.label == "mix-list2"


def test_mixed_batch_pads_components_together():
    gen = MixtureGenerator(**SMALL, seed=3)
    three, two = gen.draw_batch(3), gen.draw_batch(2)
    assert (
        len({int(m) for m in three["agent_mask"].sum(-1)}) > 1
        or len({int(n) for n in three["task_mask"].sum(-1)}) > 1
    )
    first, again = problem_spec(three, 1), problem_spec(two, 1)  # independent of the count
    assert np.array_equal(first.durations, again.durations)


def test_env_specs_follow_the_component_and_the_collector_shares_it_over_blocks():
    env = MultiRoundSchedulingEnv(
        generator=MixtureGenerator(**SMALL, seed=0), settings=RunSettings(rounds=1, seed=0)
    )
    policy = get_policy("hybridnet", hidden_dim=8, num_heads=1, lstm_dim=4, selector_hidden=4)
    train = training_env(env, num_problems=2, num_samples=2)
    collector = EpisodeCollector(train, policy, 2, steps=4, seed=0, grad=False, blocks=2)
    shapes = set()
    for step in range(1, 5):
        batch = collector.next_batch()  # blocks of one step must share a shape to concatenate
        want = train.generator.base.draw_component(step_seed(0, step))
        n, m = batch["durations"].shape[-2:]
        assert (n, m) == (want.num_tasks[1], want.num_robots + want.num_humans)
        assert tuple(train.observation_spec["durations"].shape[-2:]) == (n, m)
        shapes.add((n, m))
    assert len(shapes) > 1


BAD = [
    (["env.generator.num_robots=[3,1]"], "env.generator.num_robots=[3, 1]: the low end"),
    (["env.generator.num_tasks=[0,5]"], "env.generator.num_tasks=[0, 5]: the low end"),
    (["env.generator.num_robots=0", "env.generator.num_humans=0"], "no agent"),
    (["env.generator.num_humans=abc"], "env.generator.num_humans=abc: must be [low, high]"),
    (["env.generator.components=[small,huge]"], "unknown preset 'huge'"),
    (["env.generator.components=[small]", "env.generator.num_tasks=[4,5]"], "either"),
    (["env.generator.task_spread=2"], "env.generator.task_spread=2: must be in [0, 1)"),
    (["env.generator.rejection=maybe"], "env.generator.rejection=maybe"),
    (["+env.generator.bogus=1"], "env.generator.bogus=1: unknown option"),
    (["policy.scale_invariant=maybe"], "policy.scale_invariant=maybe: must be true or false"),
]


@pytest.mark.parametrize(("overrides", "needle"), BAD)
def test_bad_mixture_config_is_refused_in_one_line(overrides, needle):
    cfg = OmegaConf.to_container(compose_config(["env=mix", *overrides]), resolve=True)
    with pytest.raises(ConfigError) as err:
        check_config(cfg, files=False)
    assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_mixture_errors_and_constructor_name_the_argument():
    assert mixture_errors() == {}
    assert set(mixture_errors(num_robots=(0, 0), num_humans=0)) == {"team"}
    with pytest.raises(ValueError, match="^num_tasks: "):
        MixtureGenerator(num_tasks=(30, 20))
    with pytest.raises(ValueError, match="deadline_prob"):
        MixtureGenerator(deadline_prob=2.0)


def test_generalist_smoke_recipe_trains_on_the_mixture(tmp_path):
    from hybridnet_rl.checkpoints import read_policy_state
    from hybridnet_rl.trainers.build import build_trainer

    cfg = compose_config(
        [
            "experiment=hybridnet-generalist-smoke",
            "logger=none",
            "policy=tiny",
            "env.generator.num_tasks=[4,16]",  # the recipe's 10-220 tasks, kept small here
            "trainer.steps=2",
            "trainer.validation.num_problems=2",
        ]
    )
    assert cfg.env.generator.name == "mix" and cfg.policy.scale_invariant is True
    trainer = build_trainer(cfg, tmp_path)
    result = trainer.fit()
    assert result.step == 2 and not result.interrupted
    steps = [h for h in result.history if "train/reward" in h]
    assert len(steps) == 2 and all(np.isfinite(h["train/reward"]) for h in steps)
    state = read_policy_state(tmp_path / "policy.pt")
    assert state["config"]["scale_invariant"] is True
    assert state["train_config"]["env"]["generator"]["name"] == "mix"
