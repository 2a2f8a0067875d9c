"""Imitation's data source (:class:`LabelCollector`): labelled problems with their labels as the
action, scored by the env's own round, seeded by step and block as the episode collector."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.envs import RESULT_KEYS, MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.labels import LabelConfig, write_label_set
from hybridnet_rl.problem.generator import ProblemGenerator, get_generator
from hybridnet_rl.trainers.collector import block_seed, step_seed
from hybridnet_rl.trainers.imitation import LabelCollector, LabelSampler
from tests.algorithm_runs import make_labels

SEED = 7


@pytest.fixture(scope="module")
def label_sets(tmp_path_factory):
    """Two label sets of different task ranges and teams (a curriculum takes turns by step)."""
    root = tmp_path_factory.mktemp("collector-labels")
    other = ProblemGenerator(num_tasks=(3, 4), num_robots=1, num_humans=1)
    write_label_set(root / "other", LabelConfig.of(other, 0, 4, 10.0, 4), progress=False)
    return [make_labels(root / "tiny"), root / "other"]


def _env(**options) -> MultiRoundSchedulingEnv:
    generator = get_generator("small", num_tasks=(4, 5))
    return MultiRoundSchedulingEnv(generator=generator, settings=RunSettings(rounds=3, **options))


def _assert_same(got, want) -> None:
    assert set(got.keys(True, True)) == set(want.keys(True, True))
    for key in want.keys(True, True):
        torch.testing.assert_close(got[key], want[key], rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize(
    "options",
    [{}, {"stochastic": True, "estimator_noise": True}, {"semantics": "reference"}],
)
def test_the_batch_is_what_the_env_makes_of_the_labels(label_sets, options):
    env = _env(**options)
    collector = LabelCollector(label_sets[0], env, num_problems=4, steps=2, seed=SEED)
    batch = collector.next_batch()
    assert batch.shape == (4, 1) and collector.step == 1
    # the same problems, reset and stepped with their labels by an env seeded as the block
    seed = block_seed(SEED, 1, 0)
    drawn = LabelSampler(label_sets[0], seed=seed)(4)
    schedule = drawn.pop("schedule")
    settings = env.settings.replace(rounds=1, seed=seed)
    stepped = MultiRoundSchedulingEnv(
        problems=drawn, settings=settings, duration_range=env.duration_range
    )
    # torchrl's reset adds the done flags, which no batch of one labelled round reads
    start = stepped.reset().exclude("done", "terminated")
    _assert_same(collector.reset_td, start)
    after = stepped.step(start.clone().set("action", schedule))["next"]
    first = batch[:, 0]
    _assert_same(
        first,
        start.clone().set("action", schedule).set("next", after.select("reward", *RESULT_KEYS)),
    )
    assert first["next", "feasible"].all()  # CP-SAT's schedules, scored as the env scores them


def test_blocks_are_the_union_of_ranks_and_a_resume_repeats_a_step(label_sets):
    env = _env(stochastic=True, estimator_noise=True)

    def collector(**kwargs) -> LabelCollector:
        return LabelCollector(label_sets, env, num_problems=2, steps=6, seed=SEED, **kwargs)

    whole = collector(blocks=2)
    ranks = [collector(first_block=0), collector(first_block=1)]
    widths = set()
    for _ in range(6):
        batch = whole.next_batch()
        parts = [rank.next_batch() for rank in ranks]
        _assert_same(batch, torch.cat(parts))
        assert whole.seed_of_step == ranks[0].seed_of_step
        widths.add(batch["durations"].shape[-2])
    assert widths == {4, 5}  # both label sets are drawn, each step from one
    resumed = collector(blocks=2)
    resumed.step = 5
    again = resumed.next_batch()
    _assert_same(again, batch)
    assert whole.step == resumed.step == 6 and not list(resumed)  # steps done: nothing more


def test_every_step_draws_anew(label_sets):
    collector = LabelCollector(label_sets[0], _env(), num_problems=3, steps=2, seed=SEED)
    first, second = collector.next_batch(), collector.next_batch()
    assert not torch.equal(first["problem_index"], second["problem_index"])
    assert [step_seed(SEED, 2)] == [collector.seed_of_step]
