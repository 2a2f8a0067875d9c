"""The names the command line offers before torch is imported: presets, mixtures, methods.

Plain data, so that ``hybridnet-rl SUBCOMMAND --help`` lists its choices without importing
torch, torchrl or a registry. :mod:`hybridnet_rl.problem.generator` and
:mod:`hybridnet_rl.problem.mixture` register :data:`PRESETS` and :data:`MIXTURES` from here.
:data:`METHODS` must equal the registries' names (:func:`hybridnet_rl.methods.method_names`,
checked by ``tests/test_cli_help.py``), and :data:`GENERATED` the generators' names. The
names of solvers, policies, and generators beyond the presets and mixtures are read from the
source of ``hybridnet_rl/solvers/``, ``policies/`` and ``problem/`` (:func:`registered_names`),
so a new module there needs no line here.
"""

from __future__ import annotations

import os
import re

#: Named task ranges and teams (reference distributions). small, medium and large are the paper's
#: scales; xl and xxl the size of real cells and warehouses.
PRESETS: dict[str, dict] = {
    "small": {"num_tasks": (9, 11), "num_robots": 2, "num_humans": 2},
    "medium": {"num_tasks": (18, 22), "num_robots": 2, "num_humans": 2},
    "large": {"num_tasks": (36, 44), "num_robots": 2, "num_humans": 2},
    "xl": {"num_tasks": (90, 110), "num_robots": 4, "num_humans": 4},
    "xxl": {"num_tasks": (180, 220), "num_robots": 8, "num_humans": 8, "rejection": "task"},
}
#: Named mixtures (``env.generator.name``), keyword arguments of
#: :class:`~hybridnet_rl.problem.mixture.MixtureGenerator`.
MIXTURES: dict[str, dict] = {
    "mix": {"num_tasks": (10, 220), "num_robots": (1, 8), "num_humans": (0, 8)},
}
#: How humans learn in generated problems: never (the reference) or gradually.
LEARNING_SETTINGS: tuple[str, ...] = ("reference", "gradual")


def registered_names(folder: str, register: str) -> list[str]:
    """The names that the modules of ``folder`` register by a call of ``register`` at their top
    level (``@register_solver("NAME")``, ``register_generator("NAME", ...)``), in file order.

    Read from their source, not by importing them, which would import torch: about 1 ms for
    ``hybridnet_rl/solvers/``. A registration at the top level whose name is not one string
    literal raises, rather than leaving the name out; indented calls (a loop over a table of
    this module, as the presets' and mixtures') are not read.
    """
    call = re.compile(rf"^@?{register}\(", re.MULTILINE)
    literal = re.compile(r"""\s*(["'])([^"'\\\n]+)\1\s*[,)]""")
    names = []
    for file in sorted(f for f in os.listdir(folder) if f.endswith(".py")):
        path = os.path.join(folder, file)
        with open(path, encoding="utf-8") as source:
            text = source.read()
        for found in call.finditer(text):
            name = literal.match(text, found.end())
            if name is None:
                line = text.count("\n", 0, found.start()) + 1
                raise ValueError(
                    f"{path}:{line}: give {register} the name as one string literal "
                    "(the command line reads it without importing the module)"
                )
            names.append(name[2])
    return names


_HERE = os.path.dirname(__file__)
#: What ``--generate`` and ``generate --scale`` draw from: the presets, the mixtures and the
#: generators that modules of ``hybridnet_rl/problem/`` register by name (the names of
#: :data:`~hybridnet_rl.problem.generator.GENERATORS`, without importing it).
GENERATED: tuple[str, ...] = (
    *PRESETS,
    *MIXTURES,
    *registered_names(os.path.join(_HERE, "problem"), "register_generator"),
)
#: The methods of :mod:`hybridnet_rl.methods` that combine a policy and solvers
#: (``methods.build.COMBINED``).
COMBINED_METHODS: tuple[str, ...] = ("hybridnet-learning", "hybridnet-search")
#: Every method ``build_method`` knows, solvers and combinations first, then policies (each part
#: sorted, as :func:`hybridnet_rl.methods.method_names` lists them).
METHODS: tuple[str, ...] = (
    *sorted(
        {*registered_names(os.path.join(_HERE, "solvers"), "register_solver"), *COMBINED_METHODS}
    ),
    *sorted(registered_names(os.path.join(_HERE, "policies"), "register_policy")),
)
