"""``render()`` of the TorchRL env and the gymnasium env: the Gantt chart of the last round."""

from __future__ import annotations

import gymnasium as gym
import matplotlib
import numpy as np
import pytest

from hybridnet_rl.constants import GYM_ENV_ID
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.envs.render import RENDER_MODES
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.solvers import get_solver

matplotlib.use("Agg")  # headless: human mode draws into an Agg figure


def _ink(frame: np.ndarray) -> float:
    """Share of pixels that are not white."""
    return float((frame < 250).any(-1).mean())


def test_torchrl_env_renders_the_last_round_as_an_image():
    env = MultiRoundSchedulingEnv(
        generator=ProblemGenerator(num_tasks=(5, 6), seed=0),
        batch_size=2,
        settings=RunSettings(rounds=2, seed=0),
        render_mode="rgb_array",
    )
    assert env.metadata["render_modes"] == list(RENDER_MODES)
    td = env.reset()
    empty = env.render()
    assert empty.dtype == np.uint8 and empty.ndim == 3 and empty.shape[-1] == 3
    out = env.step(get_solver("edf")(td))
    frames = [env.render(index=i) for i in range(2)]
    # the bars of a scheduled round add ink to the empty lanes; the two problems differ
    assert all(_ink(f) > _ink(empty) + 0.02 for f in frames)
    assert not np.array_equal(frames[0], frames[1])
    assert out["next", "round"].tolist() == [1, 1]
    with pytest.raises(IndexError, match="outside the batch"):
        env.render(index=2)


def test_render_needs_a_reset_and_a_known_mode():
    with pytest.raises(ValueError, match="render_mode must be one of"):
        MultiRoundSchedulingEnv(render_mode="ascii")
    with pytest.raises(RuntimeError, match="reset"):
        MultiRoundSchedulingEnv().render()


@pytest.mark.parametrize("mode", RENDER_MODES)
def test_gym_env_renders_in_both_modes(mode):
    import matplotlib.pyplot as plt

    plt.close("all")  # figures other tests left open are not this env's
    env = gym.make(GYM_ENV_ID, generator=ProblemGenerator(num_tasks=(4, 5)), render_mode=mode)
    assert env.unwrapped.metadata["render_modes"] == list(RENDER_MODES)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    if mode == "rgb_array":
        assert frame.dtype == np.uint8 and frame.shape[-1] == 3 and _ink(frame) > 0.02
    else:  # drawn into one pyplot figure, reused at every step
        assert frame is None and len(plt.get_fignums()) == 1
        env.step(env.action_space.sample())
        assert len(plt.get_fignums()) == 1
    env.close()
    assert plt.get_fignums() == []
