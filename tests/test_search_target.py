"""Search-improved self-imitation targets (``trainer.search``): never worse, seeded by the
step, trained with, and refused where nothing reads them."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.envs.actions import random_schedule
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.solvers.local_search import LocalSearch
from hybridnet_rl.trainers.build import compose_config
from hybridnet_rl.trainers.objectives import teacher_forced
from hybridnet_rl.trainers.schema import ConfigError, check_config
from hybridnet_rl.trainers.search_target import SearchTarget
from tests.test_trainer import tiny_trainer


def _problems(seed: int = 0):
    td = get_generator("medium", seed=seed)(8)
    td["estimated_durations"] = td["durations"].clone()
    torch.manual_seed(seed)
    return td, random_schedule(td)


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_targets_are_never_worse_and_some_improve(semantics):
    td, action = _problems()
    target = SearchTarget(RunSettings(semantics=semantics), 10, 8, seed_of_step=lambda: 3)
    improved, changed = target(td, action)
    score = LocalSearch(semantics=semantics)
    before = score.score(score.plan(td), action)
    after = score.score(score.plan(td), improved)
    worse = (after[0] > before[0]) | ((after[0] == before[0]) & (after[1] > before[1]))
    assert not worse.any()
    better = (after[0] < before[0]) | ((after[0] == before[0]) & (after[1] < before[1]))
    assert better.any() and torch.equal(changed, (improved != action).flatten(1).any(-1))


def test_targets_follow_the_step_seed():
    td, action = _problems(1)
    seed = {"value": 5}
    target = SearchTarget(RunSettings(), 4, 8, seed_of_step=lambda: seed["value"])
    first, _ = target(td, action)
    assert torch.equal(first, target(td, action)[0])
    seed["value"] = 6
    assert not torch.equal(first, target(td, action)[0])


def test_self_imitation_with_search_trains_and_reports_the_changed_share(tmp_path):
    search = {"iterations": 3, "neighbours": 4}
    runs = [
        tiny_trainer(tmp_path / name, steps=2, objective="self_imitation", search=search).fit()
        for name in ("a", "b")
    ]
    for row in runs[0].history:
        assert 0.0 <= row["train/improved_pct"] <= 100.0
    assert any(row["train/improved_pct"] > 0 for row in runs[0].history)
    timeless = [
        [{k: v for k, v in row.items() if "per_s" not in k} for row in r.history] for r in runs
    ]
    assert timeless[0] == timeless[1]  # the search is seeded by the step, not the clock


def test_search_is_refused_outside_self_imitation(tmp_path):
    with pytest.raises(ValueError, match="self_imitation targets only"):
        tiny_trainer(tmp_path, objective="reinforce", search={"iterations": 1, "neighbours": 1})


@pytest.mark.parametrize(
    "trainer, message",
    [
        ({"search": {"iterations": 2}}, r"trainer.search=.*the keys \['iterations'"),
        ({"search": {"iterations": 2, "neighbours": 2, "gap": 1}}, r"optionally 'max_nll_gap'"),
        (
            {"search": {"iterations": 2, "neighbours": 2, "max_nll_gap": -1}},
            r"max_nll_gap must be a number >= 0",
        ),
        ({"search": {"iterations": 0, "neighbours": 2}}, r"iterations must be an integer >= 1"),
        ({"search": {"iterations": 2, "neighbours": 2}}, r"self_imitation targets only, not"),
    ],
)
def test_schema_refuses_bad_search_settings(trainer, message):
    cfg = OmegaConf.to_container(compose_config(["experiment=ci"]), resolve=True)
    cfg["trainer"].update(trainer)
    with pytest.raises(ConfigError, match=message) as err:
        check_config(cfg, files=False)
    assert "\n" not in str(err.value)


def reversed_lists(rows, action):
    """A stand-in search: the listed pairs backwards, padding kept last."""
    n = (action[..., 0] >= 0).sum(-1, keepdim=True)
    p = torch.arange(action.shape[1]).expand(len(action), -1)
    index = torch.where(p < n, n - 1 - p, p)
    flipped = action.gather(1, index.unsqueeze(-1).expand_as(action))
    return flipped, torch.ones(len(action), dtype=torch.bool)


def test_targets_the_policy_cannot_decode_are_replaced_by_the_sample(tmp_path):
    trainer = tiny_trainer(tmp_path, steps=1, objective="self_imitation")
    batch = next(iter(trainer.collector))
    policy, loss = trainer.policy, trainer.loss_module
    best = batch[:, 0][:: loss.num_samples]
    flipped = teacher_forced(policy, best, reversed_lists(best, best["action"])[0]).log_prob
    assert not torch.isfinite(flipped).all()  # some reversed lists break the masks
    loss.improve = reversed_lists
    out = loss(batch)
    assert torch.isfinite(out["loss_imitation"])
    assert 0 < out["improved_pct"] < 100


@pytest.mark.parametrize("gap, accepted", [(None, "all"), (1e9, "all"), (0.0, "fewer")])
def test_the_nll_gap_keeps_only_targets_nearly_as_likely_as_the_sample(tmp_path, gap, accepted):
    trainer = tiny_trainer(tmp_path, steps=1, objective="self_imitation")
    batch = next(iter(trainer.collector))
    loss = trainer.loss_module
    loss.improve = reversed_lists
    unbounded = float(loss(batch)["improved_pct"])
    loss.max_nll_gap = gap
    share = float(loss(batch)["improved_pct"])
    assert share == unbounded if accepted == "all" else share < unbounded


def test_the_trainer_passes_the_nll_gap_to_the_loss(tmp_path):
    search = {"iterations": 1, "neighbours": 2, "max_nll_gap": 2.5}
    trainer = tiny_trainer(tmp_path, steps=1, objective="self_imitation", search=search)
    assert trainer.loss_module.max_nll_gap == 2.5
