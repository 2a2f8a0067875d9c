import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from hybridnet_rl.envs import (
    MultiRoundSchedulingEnv,
    RunSettings,
    priority_schedule,
    settings_from_config,
)
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.problem.humans import human_cells
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from hybridnet_rl.solvers.random import random_schedule


def tiny_generator(**kwargs) -> ProblemGenerator:
    return ProblemGenerator(num_tasks=(4, 6), **kwargs)


def hand_problem(deadline=None, waits=None) -> ProblemSpec:
    """3 tasks; agent 0 a robot, agent 1 a human with c + k = (20, 5, 7)."""
    zeros = np.zeros((3, 2))
    lc = {key: zeros.copy() for key in ("lc_c", "lc_k", "lc_beta")}
    lc["lc_c"][:, 1], lc["lc_k"][:, 1], lc["lc_beta"][:, 1] = [15, 4, 5], [5, 1, 2], 0.5
    return ProblemSpec(
        durations=[[10, 20], [30, 5], [7, 7]],
        deadline=deadline,
        waits=waits,
        is_human=[False, True],
        lc=lc,
    )


def step_once(env, schedule):
    td = env.reset()
    td["action"] = torch.tensor([schedule])
    return env.step(td)["next"]


def fixed_policy(td):
    """Task i on agent i mod M, in task order (the same schedule every round)."""
    n, m = td["task_mask"].shape[-1], td["agent_mask"].shape[-1]
    agent = (torch.arange(n) % m).expand_as(td["task_mask"])
    td["action"] = priority_schedule(
        torch.arange(n).float().expand(agent.shape), agent, td["task_mask"]
    )
    return td


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"stochastic": True},
        {"estimator_noise": True},
        {"semantics": "reference", "stochastic": True, "estimator_noise": True},
        {"semantics": "reference", "restrict_same_time": True, "rounds": 2},
    ],
)
def test_check_env_specs(kwargs):
    env = MultiRoundSchedulingEnv(
        tiny_generator(), batch_size=3, settings=RunSettings(seed=0, **kwargs)
    )
    check_env_specs(env, seed=0)


def test_check_env_specs_fixed_problems():
    problems = tiny_generator(seed=1)(2)
    env = MultiRoundSchedulingEnv(problems=problems, settings=RunSettings(stochastic=True, seed=0))
    assert env.batch_size == (2,)
    check_env_specs(env)


def test_rollout_random_policy():
    env = MultiRoundSchedulingEnv(tiny_generator(), batch_size=4, settings=RunSettings(seed=0))
    gen = torch.Generator().manual_seed(0)
    out = env.rollout(4, lambda td: td.set("action", random_schedule(td, gen)))
    assert out.shape == (4, 4)
    assert out["next", "done"][:, -1].all() and not out["next", "done"][:, :-1].any()
    assert (out["next", "round"][:, -1] == 4).all()
    reward, makespan = out["next", "reward"].squeeze(-1), out["next", "makespan"]
    feasible = out["next", "feasible"]
    assert torch.equal(reward[feasible], -makespan[feasible])
    assert (reward[~feasible] < -makespan[~feasible]).all()


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_reward_hand_made(semantics):
    settings = RunSettings(semantics=semantics)
    feasible_env = MultiRoundSchedulingEnv(
        problems=problem_batch([hand_problem()]), settings=settings
    )
    out = step_once(feasible_env, [[0, 0], [1, 1], [2, 0]])
    assert out["feasible"].item() and out["reward"].item() == -17.0 and out["makespan"].item() == 17

    # Task 0 must finish by 12 but, after task 2 on the robot, ends at 17: the prefix [(2, 0)]
    # (makespan 7) ran; the worst agent for the rest is the robot, 10 + 30.
    late = problem_batch([hand_problem(deadline=[12, np.inf, np.inf])])
    for coef in (2.0, 1.0):
        env = MultiRoundSchedulingEnv(
            problems=late, settings=settings.replace(infeasible_coef=coef)
        )
        out = step_once(env, [[2, 0], [0, 0], [1, 1]])
        expected = -(7 + coef * 40)
        assert not out["feasible"].item() and out["num_executed"].item() == 1
        assert out["reward"].item() == pytest.approx(expected)
        # Only the executed pair counts as a repetition (and only outside reference semantics).
        reps = torch.zeros(1, 3, 2, dtype=torch.int64)
        if semantics == "exact":
            reps[0, 2, 0] = 1
        assert torch.equal(out["repetitions"], reps)


def test_learning_after_a_round_and_horizon():
    env = MultiRoundSchedulingEnv(problems=problem_batch([hand_problem()]))
    out = step_once(env, [[0, 0], [1, 1], [2, 0]])
    # Human pair (1, 1) ran once: int(4 + 1 * exp(-0.5)) = 4; everything else is unchanged.
    assert out["durations"][0].tolist() == [[10, 20], [30, 4], [7, 7]]
    waits = [[2, 0, 20]]  # s2 >= f0 + 20: the robot ends at 67 > horizon 47
    problems = problem_batch([hand_problem(waits=waits)])
    schedule = [[0, 0], [2, 0], [1, 0]]
    out = step_once(MultiRoundSchedulingEnv(problems=problems), schedule)
    assert not out["feasible"] and out["failure"].item() == 3  # past the horizon


def _round_durations(semantics):
    gen = ProblemGenerator(learning="gradual", deadline_prob=0.0, wait_prob=0.0, seed=5)
    env = MultiRoundSchedulingEnv(
        problems=gen(6), settings=RunSettings(semantics=semantics, seed=0)
    )
    out = env.rollout(4, fixed_policy)
    durations = torch.cat([out["durations"], out["next", "durations"][:, -1:]], dim=1)
    return out, durations  # [B, 5, N, M]: rounds 0..4


def test_durations_fall_round_by_round_gradual():
    out, durations = _round_durations("exact")
    assert out["next", "feasible"].all()
    first = out[:, 0]
    action = first["action"]
    ran = torch.zeros_like(first["task_mask"].unsqueeze(-1).expand_as(first["durations"]))
    valid = action[..., 0] >= 0
    b_idx = torch.arange(6).unsqueeze(-1).expand_as(valid)
    ran[b_idx[valid], action[..., 0][valid], action[..., 1][valid]] = True
    learn = ran & human_cells(first)
    per_round = torch.stack([(durations[:, r] * learn).sum((1, 2)) for r in range(5)], 1)
    assert (per_round[:, 1:] < per_round[:, :-1]).all()  # every round, every problem
    robots = ~human_cells(first)
    assert (durations[:, 1:] == durations[:, :1]).masked_select(robots.unsqueeze(1)).all()
    assert torch.equal(out["next", "repetitions"][:, -1], 4 * ran.long())


def test_durations_unchanged_under_reference():
    out, durations = _round_durations("reference")
    assert (durations == durations[:, :1]).all()
    assert (out["next", "repetitions"] == 0).all()


def _stochastic_run(seed):
    gen = ProblemGenerator(learning="gradual", seed=0)
    settings = RunSettings(stochastic=True, estimator_noise=True, seed=seed)
    env = MultiRoundSchedulingEnv(gen, batch_size=4, settings=settings)
    return env.rollout(4, fixed_policy)


def test_stochastic_reproducible_under_seed():
    a, b, c = _stochastic_run(7), _stochastic_run(7), _stochastic_run(8)
    for key in (("next", "reward"), ("next", "makespan"), "estimated_durations", "durations"):
        assert torch.equal(a[key], b[key])
    assert not torch.equal(a["next", "reward"], c["next", "reward"])
    cells = human_cells(a[:, 0])
    est, true = a["estimated_durations"][:, 0], a["durations"][:, 0]
    assert not torch.equal(est[cells], true[cells]) and torch.equal(est[~cells], true[~cells])


def test_stochastic_realizations_vary_between_rounds():
    problems = tiny_generator(deadline_prob=0.0, wait_prob=0.0, seed=2)(4)
    settings = RunSettings(semantics="reference", stochastic=True, seed=0)
    env = MultiRoundSchedulingEnv(problems=problems, settings=settings)
    out = env.rollout(4, fixed_policy)
    finish = out["next", "finish_time"]  # human tasks' finish times move with the draws
    assert (finish != finish[:, :1]).any()
    assert torch.equal(out["durations"], out["durations"][:, :1].expand_as(out["durations"]))
    realized, cells = out["next", "realized_durations"], human_cells(out[:, 0])
    assert (realized[:, 0][cells] != out["durations"][:, 0][cells]).any()
    assert torch.equal(realized[:, 0][~cells], out["durations"][:, 0][~cells])
    assert realized[:, 0][cells].min() >= env.duration_range[0]
    assert realized[:, 0][cells].max() <= env.duration_range[1]


def test_partial_reset_keeps_other_problems():
    env = MultiRoundSchedulingEnv(tiny_generator(), batch_size=3, settings=RunSettings(seed=0))
    first = env.reset()
    again = env.reset(first.clone().set("_reset", torch.tensor([[True], [False], [True]])))
    assert torch.equal(again["durations"][1], first["durations"][1])
    assert not torch.equal(again["durations"][0], first["durations"][0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"generator": tiny_generator(), "problems": tiny_generator()(2)},
        {"problems": tiny_generator()(2), "batch_size": 3},
    ],
)
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        MultiRoundSchedulingEnv(**kwargs)


def test_settings_must_be_run_settings():
    with pytest.raises(TypeError, match="RunSettings"):
        MultiRoundSchedulingEnv(settings={"rounds": 2})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rounds", 0),
        ("rounds", 2.5),
        ("rounds", True),
        ("semantics", "fast"),
        ("stochastic", "yes"),
        ("estimator_noise", 1),
        ("restrict_same_time", None),
        ("infeasible_coef", -1.0),
        ("infeasible_coef", float("nan")),
        ("seed", 1.5),
    ],
)
def test_run_settings_reject_bad_values(field, value):
    with pytest.raises(ValueError, match=f"RunSettings.{field} must be"):
        RunSettings(**{field: value})


def test_run_settings_are_frozen_and_replace_validates():
    settings = RunSettings(rounds=2, seed=3)
    with pytest.raises(AttributeError):
        settings.rounds = 5
    assert settings.replace(semantics="reference") == RunSettings(2, "reference", seed=3)
    with pytest.raises(ValueError, match="rounds"):
        settings.replace(rounds=-1)


def test_env_reads_everything_from_its_settings():
    """The env keeps no second copy: rounds bound the episode, the seed fixes its draws."""
    problems = tiny_generator(seed=4)(3)
    settings = RunSettings(rounds=2, stochastic=True, estimator_noise=True, seed=11)
    env = MultiRoundSchedulingEnv(problems=problems, settings=settings)
    assert env.settings is settings
    out = env.rollout(5, fixed_policy)  # stops when done, after settings.rounds steps
    assert out.shape == (3, 2) and out["next", "done"][:, -1].all()
    again = MultiRoundSchedulingEnv(problems=problems, settings=settings).rollout(5, fixed_policy)
    assert torch.equal(out["next", "realized_durations"], again["next", "realized_durations"])


def test_settings_from_the_hydra_config_keys():
    config = {
        "_target_": "hybridnet_rl.envs.MultiRoundSchedulingEnv",
        "generator": {"_target_": "hybridnet_rl.problem.generator.get_generator", "name": "small"},
        "rounds": 3,
        "semantics": "reference",
        "stochastic": True,
        "estimator_noise": False,
        "infeasible_coef": 1.5,
        # Keys older runs recorded, with the value that is now always used.
        "reference_reward": False,
        "horizon_coef": None,
    }
    settings = settings_from_config(config)
    assert settings == RunSettings(3, "reference", True, False, infeasible_coef=1.5)
    module_name = {**config, "_target_": "hybridnet_rl.envs.multi_round.MultiRoundSchedulingEnv"}
    assert settings_from_config(module_name) == settings


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"horizon_coef": 2.0}, "env.horizon_coef was removed"),
        ({"reference_reward": True}, "env.reference_reward was removed"),
        ({"round": 3}, r"env: unknown keys \['round'\]"),
        ({"rounds": 0}, "RunSettings.rounds"),
        ({"_target_": "torchrl.envs.GymEnv"}, "env._target_"),
    ],
)
def test_env_config_errors_name_the_key(changes, match):
    with pytest.raises(ValueError, match=match):
        settings_from_config({"rounds": 4, **changes})
