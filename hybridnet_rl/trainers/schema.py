"""The training config's schema: what ``hybridnet-rl train`` accepts, checked before any work.

A config is data, also when it comes out of a checkpoint (``--resume``): it may name only the
project's own classes as ``_target_`` (:data:`TARGETS`, at the places listed there), and it is
built by :func:`build_node` from those, never by importing whatever a string names. Every other
key must be an argument of the class it configures, of that argument's type, within its range
(:data:`RULES`; the trainer options: :class:`~hybridnet_rl.trainers.options.TrainerOptions`).
:func:`check_config` raises :class:`ConfigError` with one line naming the key, its value and the
cause, or returns a :class:`CheckedConfig`: the config with its trainer options and the files
they name, read once.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from hybridnet_rl.envs import (
    RETIRED_ENV_OPTIONS,
    MultiRoundSchedulingEnv,
    RunSettings,
    settings_from_config,
)
from hybridnet_rl.limits import name_error
from hybridnet_rl.policies import POLICIES, RETIRED_CONFIG_KEYS, current_config
from hybridnet_rl.problem.generator import GENERATORS, ProblemGenerator, get_generator
from hybridnet_rl.trainers.baselines import BASELINES
from hybridnet_rl.trainers.loggers import LOGGER_BACKENDS
from hybridnet_rl.trainers.options import TrainerInputs, TrainerOptions
from hybridnet_rl.trainers.validation import Validator
from hybridnet_rl.value_rules import POLICY_RULES, ConfigError, flag
from hybridnet_rl.value_rules import at_least as _at_least
from hybridnet_rl.value_rules import failure as _fail
from hybridnet_rl.value_rules import is_int as _is_int
from hybridnet_rl.value_rules import is_number as _is_number


def _names(*objects: Callable) -> dict[str, Callable]:
    out = {}
    for obj in objects:
        out[f"{obj.__module__}.{obj.__qualname__}"] = obj
        public = obj.__module__.split(".")
        for depth in range(2, len(public)):  # the package that re-exports it
            out[".".join(public[:depth]) + f".{obj.__qualname__}"] = obj
    return out


#: Targets recorded by older checkpoints (the module has moved since) -> today's name.
RETIRED_TARGETS: dict[str, str] = {
    "hybridnet_rl.generator.get_generator": "hybridnet_rl.problem.generator.get_generator",
}
#: Config node -> the ``_target_`` names it may hold -> what they build.
TARGETS: dict[str, dict[str, Callable]] = {
    "env": _names(MultiRoundSchedulingEnv),
    "env.generator": {**_names(get_generator), **dict.fromkeys(RETIRED_TARGETS, get_generator)},
    "policy": _names(*POLICIES.values()),
}
#: Hydra's other instantiation keys: never accepted (they change what gets called and how).
_HYDRA_KEYS = ("_target_", "_args_", "_partial_", "_recursive_", "_convert_")
TOP_LEVEL = ("env", "policy", "trainer", "logger", "name", "out_dir", "seed")
VALIDATION_KEYS = ("num_problems", "seed", "data", "rounds", "decodes", "samples", "optimum")
VALIDATION_KEYS += ("gantt",)
LOGGER_KEYS = ("backends", "project", "offline")


#: Value rules of keys whose constructors would reject them late, unclearly or not at all (the
#: trainer options carry their own: :class:`~hybridnet_rl.trainers.options.TrainerOptions`).
RULES: dict[str, Callable] = {
    "name": name_error,  # the run folder runs/<name> stays inside runs/
    "seed": _at_least(0),
    "env.rounds": _at_least(1),
    **{f"policy.{key}": rule for key, rule in POLICY_RULES.items()},
    "trainer.validation.num_problems": _at_least(1),
    "trainer.validation.samples": _at_least(1),
    "trainer.validation.rounds": _at_least(1),
    "logger.backends": lambda v: (
        None
        if isinstance(v, list) and set(v) <= set(LOGGER_BACKENDS)
        else f"must be a list of {list(LOGGER_BACKENDS)}"
    ),
}


def _parameters(fn: Callable) -> dict[str, inspect.Parameter]:
    """Keyword arguments of ``fn`` (a class: its ``__init__``, through ``**kwargs`` passed on
    to base classes)."""
    chain = (
        [k.__init__ for k in fn.__mro__ if "__init__" in vars(k)] if inspect.isclass(fn) else [fn]
    )
    out: dict[str, inspect.Parameter] = {}
    for init in chain:
        params = inspect.signature(init).parameters
        out.update({k: p for k, p in params.items() if k not in out and k != "self"})
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
    return {k: p for k, p in out.items() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}


def _type_error(value, default) -> str | None:
    """The type rule a constructor default implies (``None`` and containers: no rule)."""
    if isinstance(default, bool):
        return flag(value)
    if isinstance(default, int):
        return None if _is_int(value) else "must be an integer"
    if isinstance(default, float):
        return None if _is_number(value) else "must be a number"
    if isinstance(default, str):
        return None if isinstance(value, str) else "must be a string"
    return None


def _check_keys(
    node: Mapping,
    prefix: str,
    allowed: dict[str, inspect.Parameter | None],
    nullable: bool = False,
) -> None:
    """Unknown keys, and values against :data:`RULES` or their default's type (``nullable``:
    ``None`` means "the default" and is always accepted)."""
    for key, value in node.items():
        name = f"{prefix}{key}"
        if key not in allowed:
            group = prefix.rstrip(".") or "the config"
            raise _fail(name, value, f"unknown option; {group} takes {sorted(allowed)}")
        param = allowed[key]
        if nullable and value is None:
            cause = None
        elif name in RULES:
            cause = RULES[name](value)
        elif param is not None and param.default is not param.empty:
            cause = _type_error(value, param.default)
        else:
            cause = None
        if cause is not None:
            raise _fail(name, value, cause)


def check_targets(tree, path: str = "") -> None:
    """Refuse any Hydra instantiation key but a ``_target_`` of :data:`TARGETS` at its place."""
    if isinstance(tree, Mapping):
        for key, value in tree.items():
            where = f"{path}.{key}" if path else str(key)
            if key in _HYDRA_KEYS and (key != "_target_" or path not in TARGETS):
                raise _fail(
                    where,
                    value,
                    "not allowed here; a config may only name the "
                    "project's own classes as env, env.generator and policy targets",
                )
            if key == "_target_" and value not in TARGETS[path]:
                raise _fail(
                    where,
                    value,
                    f"not one of the project's classes ({', '.join(sorted(set(TARGETS[path])))})",
                )
            check_targets(value, where)
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            check_targets(value, f"{path}[{i}]")


def _need_node(config: Mapping, key: str) -> Mapping:
    node = config.get(key)
    if not isinstance(node, Mapping):
        raise _fail(key, node, "must be a config group (a mapping)")
    return node


@dataclass(frozen=True)
class CheckedConfig:
    """A run config that passed :func:`check_config`, with what the check built and read, so
    that the build neither checks nor reads it again.

    Attributes:
        config: the resolved run config (plain dicts).
        options: its ``trainer`` options.
        inputs: the label sets and init checkpoint the options name, read and verified
            (``None``: checked without its files).
    """

    config: dict
    options: TrainerOptions
    inputs: TrainerInputs | None

    def named(self, name: str, out_dir: str) -> CheckedConfig:
        """The same config in run folder ``out_dir`` under ``name`` (only ``name`` is checked:
        nothing else changed)."""
        cause = RULES["name"](name)
        if cause is not None:
            raise _fail("name", name, cause)
        return dataclasses.replace(self, config={**self.config, "name": name, "out_dir": out_dir})


def check_config(config: Mapping, files: bool = True) -> CheckedConfig:
    """Check a resolved training config (plain dicts) against the schema (``files``: also read
    and verify the label sets and the init checkpoint it names).

    Raises:
        ConfigError: the first problem found, naming its key and value.
    """
    check_targets(config)
    _check_keys(config, "", dict.fromkeys(TOP_LEVEL))
    env, policy = _need_node(config, "env"), _need_node(config, "policy")
    trainer, logger = _need_node(config, "trainer"), _need_node(config, "logger")
    for key, node in (("env", env), ("env.generator", env.get("generator")), ("policy", policy)):
        if not isinstance(node, Mapping) or "_target_" not in node:
            raise _fail(key, node, "needs a _target_ naming one of the project's classes")
    env_keys = {f.name: None for f in dataclasses.fields(RunSettings)}
    _check_keys(
        env,
        "env.",
        {"_target_": None, "generator": None, **env_keys, **dict.fromkeys(RETIRED_ENV_OPTIONS)},
    )
    try:
        settings_from_config(env)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    _check_generator(env["generator"])
    policy_cls = TARGETS["policy"][policy["_target_"]]
    policy_params = _parameters(policy_cls)
    retired = dict.fromkeys(RETIRED_CONFIG_KEYS)  # recorded by older runs, ignored
    _check_keys(policy, "policy.", {"_target_": None, **retired, **policy_params})
    _check_keys(trainer, "trainer.", dict.fromkeys([*TrainerOptions.names(), "validation"]))
    options = TrainerOptions.from_config(trainer)  # checks every option's value
    _check_keys(
        _need_node(trainer, "validation"),
        "trainer.validation.",
        {k: _parameters(Validator).get(k) for k in VALIDATION_KEYS},
    )
    for name, baseline_options in (options.baselines or {}).items():
        if name not in BASELINES:
            raise _fail(
                f"trainer.baselines.{name}",
                baseline_options,
                f"unknown baseline; choose from {sorted(BASELINES)}",
            )
        _check_keys(
            baseline_options or {}, f"trainer.baselines.{name}.", _parameters(BASELINES[name])
        )
    _check_keys(logger, "logger.", dict.fromkeys(LOGGER_KEYS))
    return CheckedConfig(dict(config), options, options.read_inputs() if files else None)


def _check_generator(node: Mapping) -> None:
    """``env.generator``: a preset's keys, or a mixture's, whose ranges and components are
    checked here (``null``: the preset's value)."""
    keys = {"_target_": None, "name": None, **_parameters(ProblemGenerator)}
    cls = GENERATORS[node["name"]][0] if node.get("name") in GENERATORS else ProblemGenerator
    if not cls.mixes:
        _check_keys(node, "env.generator.", keys, nullable=True)
        return
    _check_keys(node, "env.generator.", {**keys, **_parameters(cls)}, nullable=True)
    check = cls.team_errors
    given = {k: node.get(k) for k in inspect.signature(check).parameters if k in node}
    for key, cause in check(**given).items():
        key = "num_humans" if key == "team" else key
        raise _fail(f"env.generator.{key}", node.get(key), cause)


def build_env(node: Mapping) -> MultiRoundSchedulingEnv:
    """The environment of a checked ``env`` node: its generator and its :class:`RunSettings`."""
    generator = build_node(node["generator"], "env.generator")
    try:
        return MultiRoundSchedulingEnv(generator=generator, settings=settings_from_config(node))
    except ValueError as err:
        raise ConfigError(f"env: {err}") from None


def build_node(node: Mapping, where: str, **extra):
    """Build config node ``where`` (``env.generator``, ``policy``) from its checked ``_target_``;
    :class:`ConfigError` if the class rejects its options."""
    target = TARGETS[where].get(node.get("_target_"))
    if target is None:
        raise _fail(f"{where}._target_", node.get("_target_"), "not one of the project's classes")
    kwargs = {k: v for k, v in node.items() if k != "_target_"}
    if where == "policy":
        kwargs = current_config(kwargs)
    try:
        return target(**kwargs, **extra)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: {err}") from None
