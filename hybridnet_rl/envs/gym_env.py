"""Gymnasium adapter: one problem at a time over :class:`MultiRoundSchedulingEnv` (``B = 1``).

Registered as ``hybridnet_rl/MultiRoundScheduling-v0``
(:data:`~hybridnet_rl.constants.GYM_ENV_ID`) by ``import hybridnet_rl``::

    import gymnasium as gym
    import hybridnet_rl  # registers the id
    from hybridnet_rl.envs import RunSettings

    settings = RunSettings(stochastic=True, estimator_noise=True, seed=0)
    env = gym.make("hybridnet_rl/MultiRoundScheduling-v0", generator="medium", settings=settings)

Actions use a random-key encoding so that every sample of the action space is a valid schedule:
``{"priority": Box(0, 1, (N,)), "agent": MultiDiscrete([M] * N)}``; real tasks are listed by
increasing priority, task ``i`` on agent ``agent[i]``, padding tasks dropped
(:func:`~hybridnet_rl.envs.actions.priority_schedule`). Observations are a ``Dict`` of ``Box``
spaces, one per problem key (``problem_index`` left out); the round's results (makespan,
feasibility, failure, start and finish times, ``-1`` for tasks that did not run) are in ``info``.

``render_mode="rgb_array"`` makes :meth:`~GymSchedulingEnv.render` return the last round's
Gantt chart as an image; ``"human"`` draws it into a matplotlib window at every step
(:mod:`hybridnet_rl.envs.render`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from hybridnet_rl.envs.actions import priority_schedule
from hybridnet_rl.envs.multi_round import RESULT_KEYS, MultiRoundSchedulingEnv
from hybridnet_rl.envs.render import RENDER_MODES, check_render_mode

_HIDDEN = ("problem_index",)


def _box(value: torch.Tensor) -> spaces.Box:
    shape = tuple(value.shape)
    if value.dtype == torch.bool:
        return spaces.Box(0, 1, shape=shape, dtype=np.bool_)
    if value.dtype == torch.int64:
        return spaces.Box(0, np.iinfo(np.int64).max, shape=shape, dtype=np.int64)
    # Every float problem key is non-negative; deadlines are ``inf`` where a task has none.
    return spaces.Box(0.0, np.inf, shape=shape, dtype=np.float32)


class GymSchedulingEnv(gym.Env):
    """Single-instance gymnasium environment; keyword arguments go to the TorchRL env.

    Args:
        render_mode: ``"rgb_array"``, ``"human"`` or ``None`` (see the module docstring).
        **kwargs: :class:`MultiRoundSchedulingEnv` arguments (``generator``, ``problems`` with
            one problem, ``settings``, ...); ``batch_size`` is always 1.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 2}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if kwargs.get("batch_size", 1) not in (1, [1], (1,)):
            raise ValueError("the gymnasium adapter runs one problem at a time (batch_size=1)")
        check_render_mode(render_mode)
        kwargs["batch_size"] = 1
        self.render_mode = render_mode
        self.env = MultiRoundSchedulingEnv(render_mode=render_mode, **kwargs)
        self._td = None
        template = self.env.observation_spec.zero()[0]
        self._obs_keys = tuple(
            k for k in self.env._problem_keys if k not in _HIDDEN and k in template.keys()
        )
        self.observation_space = spaces.Dict({k: _box(template[k]) for k in self._obs_keys})
        n, m = template["durations"].shape
        self.action_space = spaces.Dict(
            {
                "priority": spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32),
                "agent": spaces.MultiDiscrete([m] * n),
            }
        )

    def _observation(self, td) -> dict[str, np.ndarray]:
        return {k: td[k][0].cpu().numpy().copy() for k in self._obs_keys}

    @staticmethod
    def _info(td) -> dict[str, Any]:
        # -1 instead of nan for tasks that did not run, so that infos compare equal.
        info = {k: td[k][0].cpu().nan_to_num(-1.0).numpy().copy() for k in RESULT_KEYS}
        info["round"] = int(td["round"][0])
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(seed)
        self._td = self.env.reset()
        if self.render_mode == "human":
            self.env.render()
        return self._observation(self._td), self._info(self._td)

    def decode(self, action: dict[str, np.ndarray]) -> torch.Tensor:
        """The ``[1, N, 2]`` schedule of a random-key ``action``."""
        device = self.env.device
        priority = torch.as_tensor(np.asarray(action["priority"]), device=device).reshape(1, -1)
        agent = torch.as_tensor(np.asarray(action["agent"]), device=device).reshape(1, -1)
        return priority_schedule(priority, agent, self._td["task_mask"])

    def step(
        self, action: dict[str, np.ndarray]
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        self._td["action"] = self.decode(action)
        out = self.env.step(self._td)["next"]
        self._td = out.exclude("reward", "done", "terminated")
        reward = float(out["reward"][0, 0])
        terminated = bool(out["terminated"][0, 0])
        if self.render_mode == "human":
            self.env.render()
        return self._observation(out), reward, terminated, False, self._info(out)

    def render(self) -> np.ndarray | None:
        """The last round's Gantt chart: an ``[H, W, 3]`` uint8 image under ``rgb_array``,
        ``None`` under ``human`` (drawn into a window at every step) or without a mode."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode=...")
            return None
        if self._td is None:
            raise RuntimeError("call reset() before render()")
        return self.env.render()

    def close(self) -> None:
        self.env.close()
