"""The one way a class registers by name: :func:`name_registry`, the class decorator factory
behind ``@register_solver("NAME")`` and ``@register_policy("NAME")``.

The decorated class gets ``name`` set, so that what records it (results, checkpoints) and what
builds it by name agree; a name registered twice is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T", bound=type)


def name_registry(table: dict[str, T], kind: str) -> Callable[[str], Callable[[T], T]]:
    """A decorator factory that adds a class to ``table`` under a name and sets its ``name``
    (``kind``, e.g. ``"solver"``, names it in the error of a name registered twice)."""

    def register(name: str) -> Callable[[T], T]:
        def wrap(cls: T) -> T:
            if name in table:
                raise ValueError(f"{kind} {name!r} is registered twice")
            cls.name = name
            table[name] = cls
            return cls

        return wrap

    return register
