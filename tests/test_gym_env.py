import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from hybridnet_rl.constants import GYM_ENV_ID
from hybridnet_rl.envs import RunSettings, priority_schedule
from hybridnet_rl.envs.gym_env import GymSchedulingEnv
from hybridnet_rl.problem.generator import ProblemGenerator


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"stochastic": True, "estimator_noise": True}, {"semantics": "reference"}],
)
def test_check_env(kwargs):
    settings = RunSettings(**kwargs)
    env = gym.make(GYM_ENV_ID, generator=ProblemGenerator(num_tasks=(4, 6)), settings=settings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # inf upper bounds (deadlines) are intended
        check_env(env.unwrapped)


def test_episode_and_seeding():
    def run(seed):
        env = GymSchedulingEnv(generator="small", settings=RunSettings(stochastic=True))
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        rewards, terminated = [], False
        while not terminated:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            rewards.append(reward)
            assert not truncated and env.observation_space.contains(obs)
        return rewards, info

    rewards, info = run(3)
    assert len(rewards) == 4 and info["round"] == 4
    assert rewards == run(3)[0] and rewards != run(4)[0]
    if info["feasible"]:
        assert rewards[-1] == -info["makespan"]


def test_priority_decoding_drops_padding():
    mask = torch.tensor([[True, True, True, False]])
    action = priority_schedule(
        torch.tensor([[0.9, 0.1, 0.5, 0.0]]), torch.tensor([[1, 0, 2, 3]]), mask
    )
    assert action.tolist() == [[[1, 0], [2, 2], [0, 1], [-1, -1]]]


def test_rejects_batches():
    with pytest.raises(ValueError, match="one problem at a time"):
        GymSchedulingEnv(batch_size=4)
    assert np.isinf(GymSchedulingEnv().observation_space["deadline"].high).all()


def test_import_hybridnet_rl_registers_the_id_without_torch():
    """``import hybridnet_rl`` alone makes the id usable; torch loads only at ``make``."""
    code = (
        "import sys, warnings, gymnasium\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "import hybridnet_rl\n"
        "assert 'torch' not in sys.modules, 'import hybridnet_rl pulled in torch'\n"
        f"env = gymnasium.make({GYM_ENV_ID!r})\n"
        "warnings.simplefilter('ignore')\n"
        "check_env(env.unwrapped)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_the_id_is_registered_when_gymnasium_comes_after_hybridnet_rl():
    """``import hybridnet_rl`` does not import gymnasium (the CLI's help stays fast), yet the id
    is there as soon as gymnasium is imported."""
    code = (
        "import importlib.util, sys\n"
        "import hybridnet_rl\n"
        "assert 'gymnasium' not in sys.modules, 'import hybridnet_rl pulled in gymnasium'\n"
        "assert importlib.util.find_spec('gymnasium') is not None  # a check, as torchrl's\n"
        "import gymnasium\n"
        f"assert {GYM_ENV_ID!r} in gymnasium.registry\n"
        f"gymnasium.make({GYM_ENV_ID!r}).reset(seed=0)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
