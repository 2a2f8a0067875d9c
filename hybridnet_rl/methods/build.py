"""What a user runs, by name: solvers, policies and their combinations, built for one run.

Owns the name -> method table (:func:`build_method`, :func:`method_names`) and
:class:`PolicyMethod`. Every method is built from the run's
:class:`~hybridnet_rl.envs.RunSettings` and keeps them as ``method.settings`` (no solver or
policy holds its own copy of the semantics or the seed), and
:func:`~hybridnet_rl.evaluation.run_method` refuses a method built for other settings. Solvers
(:mod:`hybridnet_rl.solvers`), learned policies (:mod:`hybridnet_rl.policies`) and the
combinations of this package (:data:`COMBINED`) run through the same environment, evaluator and
metrics in the CLI, the benchmarks and the trainer's validation.
"""

from __future__ import annotations

import inspect
import warnings
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.checkpoints import default_checkpoint, load_policy
from hybridnet_rl.constants import SCENARIO_SCALE
from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.methods.learning import LearningAwareSolver
from hybridnet_rl.methods.search import PolicySearchSolver
from hybridnet_rl.policies import POLICIES, SchedulingPolicy
from hybridnet_rl.policies.decoding import check_scenarios
from hybridnet_rl.solvers.base import SOLVERS, Solver

#: Methods that combine a policy with solvers (they live above both).
COMBINED: dict[str, type[Solver]] = {
    cls.name: cls for cls in (PolicySearchSolver, LearningAwareSolver)
}


class PolicyMethod:
    """A learned policy used as a scheduler (no gradients, seeded sampling).

    Args:
        policy: the policy module.
        settings: the run's settings; ``best_of_k`` ranks its samples under their semantics,
            and their seed (0 when ``None``) seeds the sampling.
        decode: ``best_of_k`` (default), ``sample`` or ``greedy``.
        samples: ``K`` of ``best_of_k``.
        scenarios, scenario_scale: ``best_of_k`` ranks its samples by feasibility over this
            many draws of the estimator's noise (0: under the estimates alone; see
            :func:`~hybridnet_rl.policies.decoding.best_of`).
    """

    #: A policy's schedules need no special execution rule (see ``Solver.restrict_same_time``).
    restrict_same_time: bool = False

    def __init__(
        self,
        policy: SchedulingPolicy,
        settings: RunSettings | None = None,
        decode: str = "best_of_k",
        samples: int = 16,
        scenarios: int = 0,
        scenario_scale: float = SCENARIO_SCALE,
    ) -> None:
        check_scenarios(scenarios, scenario_scale, decode)
        self.policy = policy.eval()
        self.name = policy.name
        self.settings = RunSettings() if settings is None else settings
        self.decode = decode
        self.samples = samples
        self.scenarios, self.scenario_scale = int(scenarios), float(scenario_scale)
        # sampling draws where the policy runs
        device = next(policy.parameters()).device
        self.generator = torch.Generator(device=device).manual_seed(self.settings.seed or 0)

    def to(self, device: torch.device | str) -> PolicyMethod:
        """Run the policy (and its seeded sampling) on ``device``; returns ``self``."""
        self.policy.to(device)
        self.generator = torch.Generator(device=device).manual_seed(self.settings.seed or 0)
        return self

    @torch.no_grad()
    def __call__(self, td: TensorDict) -> TensorDict:
        # a policy with learning features plans for the rounds of the run it is in
        self.policy.plan_rounds = self.settings.rounds
        return self.policy(
            td,
            decode=self.decode,
            num_samples=self.samples,
            generator=self.generator,
            semantics=self.settings.semantics,
            scenarios=self.scenarios,
            scenario_scale=self.scenario_scale,
        )


#: The options :func:`build_method` passes to a policy, with their types.
POLICY_OPTIONS: dict[str, type] = {"scenarios": int, "scenario_scale": float}


def method_names() -> list[str]:
    """Names accepted by :func:`build_method`."""
    import hybridnet_rl.solvers  # noqa: F401  (registers the built-in solvers)

    return sorted({**SOLVERS, **COMBINED}) + sorted(POLICIES)


def check_method_name(name: str) -> None:
    """Raise ``KeyError`` (one line) unless :func:`build_method` knows ``name``."""
    if name not in method_names():
        raise KeyError(f"unknown method {name!r}; choose from {method_names()}")


def build_method(
    name: str,
    settings: RunSettings | None = None,
    *,
    samples: int = 16,
    decode: str = "best_of_k",
    checkpoint: str | Path | None = None,
    warn_ignored: bool = True,
    **solver_options,
):
    """A callable scheduler by name for runs under ``settings`` (default ``RunSettings()``).

    The method keeps ``settings`` (``method.settings``) and plans under them.
    ``solver_options`` go to solvers that accept them; options a solver does not take are
    dropped, with a warning if ``warn_ignored``; a policy takes :data:`POLICY_OPTIONS` (the
    scenario ranking) alone.
    """
    settings = RunSettings() if settings is None else settings
    if name in POLICIES:
        given = {k: v for k, v in solver_options.items() if v is not None}
        ignored = sorted(set(given) - set(POLICY_OPTIONS))
        if ignored and warn_ignored:
            warnings.warn(f"{name}: ignoring options it does not take: {ignored}", stacklevel=2)
        checkpoint = checkpoint if checkpoint is not None else default_checkpoint(name)
        if checkpoint is None:
            warnings.warn(f"{name}: no --checkpoint given, using an untrained policy", stacklevel=2)
            policy = POLICIES[name]()
        else:
            policy = load_policy(checkpoint, policy=name)
        options = {k: kind(given[k]) for k, kind in POLICY_OPTIONS.items() if k in given}
        return PolicyMethod(policy, settings, decode=decode, samples=samples, **options)
    check_method_name(name)
    cls = _solver_class(name)
    accepted = _accepted(cls)
    if checkpoint is not None and "checkpoint" not in accepted:
        raise ValueError(f"method {name!r} takes no checkpoint")
    # a solver that runs a policy (hybridnet-search) takes its K and checkpoint too
    policy_options = {"samples": samples, "checkpoint": checkpoint}
    policy_options = {k: v for k, v in policy_options.items() if k in accepted}
    given = {k: v for k, v in {**solver_options, **policy_options}.items() if v is not None}
    ignored = sorted(set(given) - accepted)
    if ignored and warn_ignored:
        warnings.warn(f"{name}: ignoring options it does not take: {ignored}", stacklevel=2)
    kwargs = {k: v for k, v in given.items() if k in accepted}
    return cls(settings=settings, **kwargs)


def takes_checkpoint(name: str) -> bool:
    """Whether method ``name`` runs a policy checkpoint (a policy, or a solver that uses one)."""
    if name in POLICIES:
        return True
    return name in method_names() and "checkpoint" in _accepted(_solver_class(name))


def _solver_class(name: str) -> type[Solver]:
    return COMBINED[name] if name in COMBINED else SOLVERS[name]


def _accepted(cls: type[Solver]) -> set[str]:
    """Keyword options of ``cls``: its constructor's, and its bases' as far as ``**kwargs``
    passes them on."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if klass is object:
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        names |= {p.name for p in params if p.kind is p.KEYWORD_ONLY or p.default is not p.empty}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return names - {"self", "settings"}
