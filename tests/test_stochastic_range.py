"""Stochastic human draws are clipped to the problem's own range, not to the global 15..100."""

import numpy as np
import pytest
import torch

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.problem import humans
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch


def one_human(duration: float, tasks: int = 2) -> ProblemSpec:
    """``tasks`` tasks for one human of a fixed duration (learning-curve stds all 0)."""
    dur = np.full((tasks, 1), duration)
    lc = {
        "lc_c": dur.copy(),
        "lc_k": np.zeros_like(dur),
        "lc_beta": np.full_like(dur, 10.0),
        **{k: np.zeros_like(dur) for k in ("lc_c_std", "lc_k_std", "lc_beta_std")},
    }
    return ProblemSpec(dur, np.full(tasks, np.inf), np.zeros((0, 3)), np.array([True]), lc=lc)


@pytest.mark.parametrize("duration", [5.0, 60.0, 500.0])
@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_a_draw_with_no_spread_is_the_expected_duration(duration, semantics):
    settings = RunSettings(semantics=semantics, stochastic=True, seed=0, rounds=1)
    env = MultiRoundSchedulingEnv(problems=problem_batch([one_human(duration)]), settings=settings)
    td = env.reset()
    td["action"] = torch.tensor([[[0, 0], [1, 0]]])
    out = env.step(td)["next"]
    assert out["realized_durations"][0, :, 0].tolist() == [duration, duration]
    assert out["makespan"].item() == 2 * duration  # 500: 1000, not 2 x 100


def test_problems_inside_the_declared_range_keep_it(small_specs):
    td = problem_batch(small_specs[:20])
    low, high = humans.problem_duration_range(td, (15.0, 100.0))
    assert low.unique().tolist() == [15.0] and high.unique().tolist() == [100.0]


def test_wide_draws_are_still_clipped_to_the_problem_range(small_specs):
    td = problem_batch(small_specs[:20])
    td["lc_c_std"] = td["lc_c_std"] * 20
    td["lc_k_std"] = td["lc_k_std"] * 20
    clip = humans.problem_duration_range(td, (15.0, 100.0))
    draw = humans.sample_durations(td, generator=torch.Generator().manual_seed(0), clip=clip)
    real = td["task_mask"].unsqueeze(-1) & td["agent_mask"].unsqueeze(-2)
    assert draw[real].min() == 15 and draw[real].max() == 100
