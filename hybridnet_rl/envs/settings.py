"""Run settings: the one object that says how schedules are executed and rewarded.

:class:`RunSettings` is owned by :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` and passed,
as one object, to everything that runs methods (``run_method``, the validator, the paper runner,
the CLI). Problems and methods are separate; the settings say how many rounds a problem is
played, under which semantics, with which randomness.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hybridnet_rl.constants import DEFAULT_ROUNDS, SEMANTICS, TRAIN_INFEASIBLE_COEF

#: Env config keys that older runs recorded, with the only value they may still hold: the
#: options were removed (nothing used them), and these values are what the code now always does
#: (no ``/3`` reward factor; each problem's own horizon).
RETIRED_ENV_OPTIONS: dict[str, Any] = {"reference_reward": False, "horizon_coef": None}


@dataclass(frozen=True)
class RunSettings:
    """How a run executes and rewards schedules (immutable; validated on construction).

    Args:
        rounds: rounds per episode; humans learn between rounds (paper: 4).
        semantics: ``"exact"`` (complete-schedule feasibility, the default) or ``"reference"``
            (the reference code's prefix rule and file horizon; docs/reference-semantics.md §3).
        stochastic: execute one random draw of every human duration per round.
        estimator_noise: the Learning Curve Estimator adds its noise to ``estimated_durations``.
        restrict_same_time: the reference EDF/GA execution rule that a later-listed task never
            starts before an earlier-listed one (see :mod:`hybridnet_rl.problem.schedule`). A method
            whose schedules are meant for it (``edf_reference``) turns it on by itself.
        infeasible_coef: ``C_i`` of the infeasible reward (paper: 2.0 in training).
        seed: seed of the environment's randomness (fresh problems, stochastic draws, estimator
            noise). ``None``: derived from torch's global RNG where an env is built.

    Raises:
        ValueError: a value of the wrong type or out of range, naming the field.
    """

    rounds: int = DEFAULT_ROUNDS
    semantics: str = "exact"
    stochastic: bool = False
    estimator_noise: bool = False
    restrict_same_time: bool = False
    infeasible_coef: float = TRAIN_INFEASIBLE_COEF
    seed: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise ValueError(f"RunSettings.rounds must be an integer >= 1, got {self.rounds!r}")
        if self.semantics not in SEMANTICS:
            raise ValueError(
                f"RunSettings.semantics must be one of {SEMANTICS}, got {self.semantics!r}"
            )
        for name in ("stochastic", "estimator_noise", "restrict_same_time"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"RunSettings.{name} must be true or false, got {getattr(self, name)!r}"
                )
        coef = self.infeasible_coef
        if isinstance(coef, bool) or not isinstance(coef, int | float) or not math.isfinite(coef):
            raise ValueError(f"RunSettings.infeasible_coef must be a finite number, got {coef!r}")
        if coef < 0:
            raise ValueError(f"RunSettings.infeasible_coef must be >= 0, got {coef!r}")
        seed = self.seed
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise ValueError(f"RunSettings.seed must be an integer or None, got {seed!r}")
        object.__setattr__(self, "infeasible_coef", float(coef))

    def replace(self, **changes: Any) -> RunSettings:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any], source: str = "settings") -> RunSettings:
        """Settings from a mapping of field names (a config group), rejecting unknown keys.

        Keys of :data:`RETIRED_ENV_OPTIONS` are accepted only with their retired value, so that
        configs recorded before the options were removed still load.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        given = dict(options)
        for key, value in RETIRED_ENV_OPTIONS.items():
            if key in given and given.pop(key) != value:
                raise ValueError(
                    f"{source}.{key} was removed (nothing used it); only {value!r}, what the "
                    "environment now always does, is accepted"
                )
        unknown = sorted(set(given) - names)
        if unknown:
            raise ValueError(f"{source}: unknown keys {unknown}; known: {sorted(names)}")
        return cls(**given)
