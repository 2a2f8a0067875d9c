"""The names the command line offers before torch is imported: presets, mixtures, methods.

Plain data, so that ``hybridnet-rl SUBCOMMAND --help`` lists its choices without importing
torch, torchrl or a registry. :mod:`hybridnet_rl.problem.generator` and
:mod:`hybridnet_rl.problem.mixture` register :data:`PRESETS` and :data:`MIXTURES` from here;
:data:`METHODS` must equal the registries' names (:func:`hybridnet_rl.methods.method_names`,
checked by ``tests/test_cli_help.py``).
"""

from __future__ import annotations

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
#: Every method ``build_method`` knows, solvers first, then policies (registry order: sorted).
METHODS: tuple[str, ...] = (
    "cpsat",
    "cpsat-edf",
    "cpsat-rolling",
    "cpsat-rounds",
    "edf",
    "edf-reference",
    "genetic",
    "hybridnet-learning",
    "hybridnet-search",
    "random",
    "hetgat",
    "hybridnet",
)
