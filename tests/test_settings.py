"""One RunSettings object: methods, run_method and the policies read it; nothing keeps a copy."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.checkpoints import load_policy, read_checkpoint, save_policy, write_checkpoint
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import PolicyMethod, build_method
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.policies.decoding import best_of
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.schedule import evaluate_schedule

TINY_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)


@pytest.fixture(scope="module")
def problems():
    td = get_generator("small", seed=2)(6)
    # The reference rule reads the file matrix (horizon, unscheduled tasks); doubling it makes
    # the two semantics rank these samples differently, so the tests can see which one ran.
    td["file_durations"] = 2 * td["file_durations"]
    return td


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_best_of_k_ranks_under_the_semantics_it_is_given(problems, semantics):
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)
    assert not hasattr(policy, "semantics") and "semantics" not in policy.config
    k = 16
    out = PolicyMethod(policy, RunSettings(semantics=semantics, seed=3), samples=k)(
        problems.clone()
    )
    rows = policy.rollout(problems, "sample", k, torch.Generator().manual_seed(3))
    obs = {key: v.repeat_interleave(k, 0) for key, v in policy.observe(problems).items()}
    file_durations = problems["file_durations"].repeat_interleave(k, 0)
    chosen = best_of(obs, rows, k, semantics, file_durations)
    assert torch.equal(out["action"], rows.action[chosen])


def test_best_of_k_semantics_changes_the_choice_somewhere(problems):
    """The two semantics rank the same samples differently on these problems (so the test
    above can tell whether the argument is used)."""
    torch.manual_seed(0)
    policy = HybridNetPolicy(**TINY_NET)
    k = 16
    rows = policy.rollout(problems, "sample", k, torch.Generator().manual_seed(3))
    obs = {key: v.repeat_interleave(k, 0) for key, v in policy.observe(problems).items()}
    fd = problems["file_durations"].repeat_interleave(k, 0)
    assert not torch.equal(
        best_of(obs, rows, k, "exact", fd), best_of(obs, rows, k, "reference", fd)
    )


def test_older_checkpoints_with_a_semantics_key_still_load(tmp_path):
    policy = HybridNetPolicy(**TINY_NET)
    path = save_policy(policy, tmp_path / "old.pt")
    state = read_checkpoint(path)
    state["config"]["semantics"] = "reference"  # what checkpoints recorded before RunSettings
    write_checkpoint(state, path)
    loaded = load_policy(path)
    assert loaded.config == policy.config and not hasattr(loaded, "semantics")


def test_build_method_takes_semantics_and_seed_from_the_settings():
    ga = build_method("genetic", RunSettings(semantics="reference", seed=9))
    assert ga.semantics == "reference" and ga.seed == 9 and not ga.restrict_same_time
    assert build_method("edf-reference").restrict_same_time  # its rule, whatever the settings
    with pytest.warns(UserWarning, match="ignoring options"):
        build_method("edf-reference", time_limit=3.0)


def test_run_method_executes_a_solver_under_its_own_rule(problems):
    """edf-reference declares the list-order start rule; run_method applies it, and the same
    schedules executed without it can only start earlier (never a larger makespan)."""
    settings = RunSettings(rounds=1, semantics="reference")
    result = run_method(build_method("edf-reference", settings), problems, settings, progress=False)
    action = result.action[:, 0]
    with_rule = evaluate_schedule(problems, action, semantics="reference", restrict_same_time=True)
    without = evaluate_schedule(problems, action, semantics="reference")
    assert torch.equal(result.feasible[:, 0], with_rule["feasible"])
    both = with_rule["feasible"] & without["feasible"]
    assert (without["makespan"][both] <= with_rule["makespan"][both]).all()


def test_run_method_is_reproducible_under_the_settings_seed(problems):
    settings = RunSettings(rounds=2, stochastic=True, estimator_noise=True, seed=4)
    edf = build_method("edf", settings)
    a = run_method(edf, problems, settings, progress=False)
    b = run_method(edf, problems, settings, progress=False)
    other = settings.replace(seed=5)
    c = run_method(build_method("edf", other), problems, other, progress=False)
    assert torch.equal(a.realized_durations, b.realized_durations)
    assert not torch.equal(a.realized_durations, c.realized_durations)
    assert a.makespan.shape == (6, 2)


@pytest.mark.parametrize(
    "built, run, words",
    [
        (RunSettings(), RunSettings(semantics="reference"), "semantics 'exact' vs 'reference'"),
        (RunSettings(seed=1), RunSettings(seed=2), "seed 1 vs 2"),
        (RunSettings(), RunSettings(rounds=1), "rounds 4 vs 1"),
    ],
)
@pytest.mark.parametrize("name", ["cpsat", "edf", "hybridnet"])
def test_run_method_refuses_a_method_built_for_other_settings(problems, name, built, run, words):
    method = build_method(name, built, samples=2)
    with pytest.raises(ValueError, match="built for other run settings") as err:
        run_method(method, problems, run, progress=False)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_run_method_rejects_a_bare_callable(problems):
    with pytest.raises(TypeError, match="run_method runs a Method"):
        run_method(lambda td: td, problems, RunSettings(rounds=1), progress=False)
