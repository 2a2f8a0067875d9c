"""hybridnet-rl: learning scheduling policies for human-robot teams (HybridNet, IROS 2022).

Importing the package registers the gymnasium id ``hybridnet_rl/MultiRoundScheduling-v0``
(:class:`~hybridnet_rl.envs.gym_env.GymSchedulingEnv`). The registration names the entry point
as a string, so it imports neither torch nor the environment until ``gymnasium.make``; and where
gymnasium is not imported yet, it waits until gymnasium is (importing gymnasium and numpy takes
half a second, which ``hybridnet-rl SUBCOMMAND --help`` does not need).

:func:`load_policy` loads a shipped checkpoint by name (``load_policy("hybridnet")``) or a file.
"""

from __future__ import annotations

import sys

from hybridnet_rl.constants import GYM_ENV_ID


def _register_gym_env() -> None:
    import gymnasium

    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=GYM_ENV_ID, entry_point="hybridnet_rl.envs.gym_env:GymSchedulingEnv")


class _RegisterAfterGymnasium:
    """A ``sys.meta_path`` finder (the protocol, without importlib.abc, whose import is slow)
    that finds nothing itself: for ``gymnasium`` it asks the finders after it and wraps the
    loader of what they find, so that the id is registered as soon as the module has run. It
    stays in place until then, since ``importlib.util.find_spec("gymnasium")`` (an
    availability check, as torchrl makes) finds a spec that is never executed."""

    def find_spec(self, name, path, target=None):
        if name != "gymnasium":
            return None
        spec = None
        for finder in sys.meta_path:  # the finders after this one, as the import would
            find = None if finder is self else getattr(finder, "find_spec", None)
            spec = find(name, path, target) if find is not None else None
            if spec is not None:
                break
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_and_register(module) -> None:
            exec_module(module)
            if self in sys.meta_path:
                sys.meta_path.remove(self)
            _register_gym_env()

        spec.loader.exec_module = exec_and_register
        return spec


def load_policy(name_or_path, **kwargs):
    """A policy from a shipped checkpoint name or a file: see
    :func:`hybridnet_rl.checkpoints.load_policy`."""
    from hybridnet_rl.checkpoints import load_policy as load

    return load(name_or_path, **kwargs)


if "gymnasium" in sys.modules:
    _register_gym_env()
else:
    sys.meta_path.insert(0, _RegisterAfterGymnasium())
