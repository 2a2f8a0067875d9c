"""Every scheduling method behind one callable: ``method(td) -> td`` writes ``action``.

Solvers (:mod:`hybridnet_rl.solvers`) and learned policies (:mod:`hybridnet_rl.policies`) are
both reachable by name, so the CLI, the benchmarks and the trainer's validation run any of them
through the same environment, evaluator and metrics.
"""

from __future__ import annotations

import inspect
import warnings
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint
from hybridnet_rl.policies import POLICIES, SchedulingPolicy
from hybridnet_rl.solvers.base import SOLVERS, Solver, get_solver


class PolicyMethod:
    """A learned policy used as a scheduler (no gradients, seeded sampling).

    Args:
        policy: the policy module.
        decode: ``best_of_k`` (default), ``sample`` or ``greedy``.
        samples: ``K`` of ``best_of_k``.
        seed: seed of the sampling.
    """

    def __init__(
        self, policy: SchedulingPolicy, decode: str = "best_of_k", samples: int = 16, seed: int = 0
    ) -> None:
        self.policy = policy.eval()
        self.name = policy.name
        self.decode = decode
        self.samples = samples
        self.generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def __call__(self, td: TensorDict) -> TensorDict:
        return self.policy(
            td, decode=self.decode, num_samples=self.samples, generator=self.generator
        )


def method_names() -> list[str]:
    """Names accepted by :func:`build_method`."""
    import hybridnet_rl.solvers  # noqa: F401  (registers the built-in solvers)

    return sorted(SOLVERS) + sorted(POLICIES)


def build_method(
    name: str,
    *,
    semantics: str = "exact",
    samples: int = 16,
    decode: str = "best_of_k",
    checkpoint: str | Path | None = None,
    seed: int = 0,
    warn_ignored: bool = True,
    **solver_options,
):
    """A callable scheduler by name; ``solver_options`` go to solvers that accept them.

    Options a solver does not take are dropped, with a warning if ``warn_ignored``.
    """
    if name in POLICIES:
        if checkpoint is None:
            warnings.warn(f"{name}: no --checkpoint given, using an untrained policy", stacklevel=2)
            policy = POLICIES[name](semantics=semantics)
        else:
            policy = load_policy(resolve_checkpoint(checkpoint), policy=name)
            policy.semantics = semantics
        return PolicyMethod(policy, decode=decode, samples=samples, seed=seed)
    if name not in method_names():
        raise KeyError(f"unknown method {name!r}; choose from {method_names()}")
    if checkpoint is not None:
        raise ValueError(f"method {name!r} takes no checkpoint")
    accepted = _accepted(SOLVERS[name])
    given = {k: v for k, v in solver_options.items() if v is not None}
    ignored = sorted(set(given) - accepted)
    if ignored and warn_ignored:
        warnings.warn(f"{name}: ignoring options it does not take: {ignored}", stacklevel=2)
    kwargs = {k: v for k, v in given.items() if k in accepted}
    return get_solver(name, semantics=semantics, seed=seed, **kwargs)


def _accepted(cls: type[Solver]) -> set[str]:
    names: set[str] = set()
    for klass in cls.__mro__:
        if klass is object:
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        names |= {p.name for p in params if p.kind is p.KEYWORD_ONLY or p.default is not p.empty}
    return names - {"self", "semantics", "seed"}
