"""hybridnet-rl: learning scheduling policies for human-robot teams (HybridNet, IROS 2022).

Importing the package registers the gymnasium id ``hybridnet_rl/MultiRoundScheduling-v0``
(:class:`~hybridnet_rl.envs.gym_env.GymSchedulingEnv`). The registration names the entry point
as a string, so it imports neither torch nor the environment until ``gymnasium.make``.
"""

from __future__ import annotations


def _register_gym_env() -> None:
    import gymnasium

    from hybridnet_rl.constants import GYM_ENV_ID

    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=GYM_ENV_ID, entry_point="hybridnet_rl.envs.gym_env:GymSchedulingEnv")


_register_gym_env()
