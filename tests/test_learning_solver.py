"""``hybridnet-learning``: best-of-K HybridNet samples ranked by the rounds they leave."""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.methods.learning import practice_order, predicted_estimates
from hybridnet_rl.metrics import execution_value
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.humans import expected_durations
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import problem_batch

SETTINGS = RunSettings(semantics="exact", rounds=3)


@pytest.fixture(scope="module")
def observed():
    env = MultiRoundSchedulingEnv(
        generator=get_generator("medium", learning="gradual", seed=9),
        batch_size=32,
        settings=SETTINGS,
    )
    td = env.reset()
    torch.manual_seed(0)
    env.rand_action(td)
    return td


def test_the_practice_order_executes_what_each_agent_reaches_and_keeps_the_times(observed):
    td, action = observed, observed["action"]
    relisted = practice_order(td, action)
    before = evaluate_schedule(td, action, durations=td["estimated_durations"])
    after = evaluate_schedule(td, relisted, durations=td["estimated_durations"])
    assert torch.equal(before["feasible"], after["feasible"])
    assert torch.allclose(before["finish_time"], after["finish_time"], equal_nan=True)
    assert (after["num_executed"] >= before["num_executed"]).all()
    assert (after["num_executed"] > before["num_executed"]).any()
    # by hand: a task runs unless it or an earlier task of its agent is late
    limit = torch.minimum(td["deadline"], td["horizon"].unsqueeze(-1))
    late = ~(before["finish_time"] <= limit)
    for b in range(td.batch_size[0]):
        reached, blocked = 0, set()
        for task, agent in action[b].tolist():
            if task < 0:
                break
            if agent in blocked or late[b, task]:
                blocked.add(agent)
            else:
                reached += 1
        assert int(after["num_executed"][b]) == reached
    feasible = before["feasible"]
    assert torch.equal(relisted[feasible], action[feasible])
    for b in range(td.batch_size[0]):  # each agent keeps its order
        for agent in range(td["agent_mask"].shape[-1]):
            own = [t for t, a in action[b].tolist() if a == agent]
            assert own == [t for t, a in relisted[b].tolist() if a == agent]


def test_predicted_estimates_follow_the_learning_curve(observed):
    reps = observed["repetitions"] + torch.randint(0, 3, observed["repetitions"].shape)
    # without estimator noise the estimates are the expected durations
    assert torch.equal(predicted_estimates(observed, reps), expected_durations(observed, reps))


@pytest.fixture(scope="module")
def problems():
    return problem_batch(get_generator("small", learning="gradual", seed=3).sample(4))


def test_it_runs_as_a_method_and_plans_for_the_run_by_default(problems):
    method = build_method("hybridnet-learning", SETTINGS, samples=4)
    assert method.horizon == 3
    assert build_method("hybridnet-learning", SETTINGS, samples=4, horizon=7).horizon == 7
    result = run_method(method, problems, SETTINGS, progress=False)
    assert result.makespan.shape == (4, 3)
    assert torch.isfinite(result.runtime_s).all()


def test_with_one_round_left_it_picks_the_best_value_of_this_round(problems):
    env = MultiRoundSchedulingEnv(problems=problems, settings=SETTINGS.replace(rounds=1))
    td = env.reset()
    method = build_method("hybridnet-learning", SETTINGS, samples=8, horizon=1, reorder=False)
    picked = method(td.clone())["action"]
    method.generator.manual_seed(method.seed)
    sampled = method.policy.rollout(td, "sample", 8, method.generator).action
    many = td.repeat_interleave(8, 0)
    res = evaluate_schedule(many, sampled, durations=many["estimated_durations"])
    value = execution_value(res["makespan"], res["feasible"], many["horizon"]).view(4, 8)
    res = evaluate_schedule(td, picked, durations=td["estimated_durations"])
    mine = execution_value(res["makespan"], res["feasible"], td["horizon"])
    assert torch.equal(mine, value.amin(-1))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"horizon": 0}, "horizon >= 1"),
        ({"samples": 0}, "samples must be >= 1"),
        ({"lookahead": "oracle"}, "lookahead must be one of"),
        ({"depth": -1}, "depth must be >= 0"),
        ({"practice": (0,)}, "practice levels"),
    ],
)
def test_bad_options_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        build_method("hybridnet-learning", SETTINGS, **options)


def test_it_refuses_the_reference_semantics():
    with pytest.raises(ValueError, match="exact semantics only"):
        build_method("hybridnet-learning", SETTINGS.replace(semantics="reference"))
