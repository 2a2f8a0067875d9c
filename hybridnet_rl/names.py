"""The names the command line offers before torch is imported: presets, mixtures, methods.

Plain data, so that ``hybridnet-rl SUBCOMMAND --help`` lists its choices without importing
torch, torchrl or a registry. :mod:`hybridnet_rl.problem.generator` and
:mod:`hybridnet_rl.problem.mixture` register :data:`PRESETS` and :data:`MIXTURES` from here.
:data:`METHODS` must equal the registries' names (:func:`hybridnet_rl.methods.method_names`,
checked by ``tests/test_cli_help.py``): its solver names are read from the source of
``hybridnet_rl/solvers/`` (:func:`solver_names`), so a new solver module needs no line here.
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
#: A solver's registration as :func:`solver_names` reads it: the decorator at the top level of
#: a module, with the name as one string literal.
_REGISTRATION = re.compile(r"""@register_solver\(\s*(["'])([^"'\\]+)\1\s*\)\s*(#.*)?""")


def solver_names(folder: str | None = None) -> list[str]:
    """The names that the modules of ``folder`` (``hybridnet_rl/solvers/``) register, in file
    order.

    Read from their source (every line that starts with ``@register_solver(``), not by
    importing them, which would import torch: this takes about 2 ms. A registration this cannot
    read (a name that is not one string literal) raises, rather than leaving the name out.
    """
    folder = folder or os.path.join(os.path.dirname(__file__), "solvers")
    names = []
    for file in sorted(f for f in os.listdir(folder) if f.endswith(".py")):
        path = os.path.join(folder, file)
        with open(path, encoding="utf-8") as source:
            for number, line in enumerate(source, start=1):
                if not line.startswith("@register_solver("):
                    continue
                match = _REGISTRATION.fullmatch(line.rstrip())
                if match is None:
                    raise ValueError(
                        f"{path}:{number}: write the solver's name as one string literal, "
                        '@register_solver("NAME") (the command line reads it without importing)'
                    )
                names.append(match[2])
    return names


#: The methods of :mod:`hybridnet_rl.methods` that combine a policy and solvers
#: (``methods.build.COMBINED``).
COMBINED_METHODS: tuple[str, ...] = ("hybridnet-learning", "hybridnet-search")
#: The registered policies (``policies.POLICIES``).
POLICY_NAMES: tuple[str, ...] = ("hetgat", "hybridnet")
#: Every method ``build_method`` knows, solvers and combinations first, then policies (each part
#: sorted, as :func:`hybridnet_rl.methods.method_names` lists them).
METHODS: tuple[str, ...] = (*sorted({*solver_names(), *COMBINED_METHODS}), *sorted(POLICY_NAMES))
