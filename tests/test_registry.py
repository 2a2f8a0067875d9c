"""Registration by name: ``@register_solver`` and ``@register_policy`` share one decorator."""

from __future__ import annotations

import pytest

from hybridnet_rl.policies import POLICIES
from hybridnet_rl.policies.base import register_policy
from hybridnet_rl.solvers import SOLVERS
from hybridnet_rl.solvers.base import register_solver


@pytest.mark.parametrize(
    ("register", "table", "kind", "taken"),
    [(register_solver, SOLVERS, "solver", "edf"), (register_policy, POLICIES, "policy", "hetgat")],
)
def test_a_class_registers_once_under_its_name(register, table, kind, taken):
    before = dict(table)
    try:
        cls = register("scratch-name")(type("Scratch", (), {}))
        assert cls.name == "scratch-name" and table["scratch-name"] is cls
        with pytest.raises(ValueError, match=f"{kind} '{taken}' is registered twice"):
            register(taken)(type("Other", (), {}))
        assert table[taken] is before[taken]
    finally:
        table.pop("scratch-name", None)
    assert table == before
