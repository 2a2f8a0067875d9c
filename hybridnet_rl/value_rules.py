"""Value rules: small checks that return the cause of a bad value in words, or ``None``, and
:class:`ConfigError`, the one-line refusal of a config value (the key, its value, the cause).

Shared by the training schema, the trainer options and the checkpoint loader, so that a stored
policy config is held to the same ranges as one given to ``train``.
"""

from __future__ import annotations

import math
from collections.abc import Callable


class ConfigError(ValueError):
    """A training config that cannot be run (one line: the key, its value, the cause)."""


def failure(key: str, value, cause: str) -> ConfigError:
    """The :class:`ConfigError` of ``key=value`` and why it is refused."""
    return ConfigError(f"{key}={show(value)}: {cause}")


def show(value) -> str:
    """A value as the config writes it (``None``: ``null``)."""
    return "null" if value is None else str(value)


def flag(value) -> str | None:
    return None if isinstance(value, bool) else "must be true or false"


def at_least(low: float, integer: bool = True) -> Callable:
    def check(value) -> str | None:
        if integer and not is_int(value):
            return "must be an integer"
        if not integer and not is_number(value):
            return "must be a number"
        if not value >= low or (not integer and math.isinf(value)):
            return f"must be >= {low}" if integer else f"must be a finite number >= {low}"
        return None

    return check


def above(low: float) -> Callable:
    def check(value) -> str | None:
        if not is_number(value):
            return "must be a number"
        if not low < value < math.inf:
            return f"must be a finite number > {low}"
        return None

    return check


def within(low: float, high: float) -> Callable:
    def check(value) -> str | None:
        if not is_number(value) or not low <= value <= high:
            return f"must be a number in [{low}, {high}]"
        return None

    return check


def one_of(choices) -> Callable:
    return lambda value: None if value in choices else f"must be one of {sorted(choices)}"


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    return is_int(value) or isinstance(value, float)


#: Ranges of the policy options (the schema checks them as ``policy.<key>``).
POLICY_RULES: dict[str, Callable] = {
    "hidden_dim": at_least(1),
    "num_heads": at_least(1),
    "num_layers": at_least(1),
    "lstm_dim": at_least(1),
    "embed_dim": at_least(1),
    "selector_hidden": at_least(0),  # 0: linear selectors
    "num_samples": at_least(1),
}
