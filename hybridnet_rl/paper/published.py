"""The numbers the paper prints (IROS 2022, Tables I-III), keyed by this package's row names.

Values are the paper's, not the reference logs'; where the two differ, docs/reference-semantics.md
§8 and §9 explain why (typos, HetGAT rows that do not match the shipped logs). The paper's
"large" set was never shipped: our large column is a generated set, so its paper values only
indicate the scale. Every entry is ``(mean, std)``; ``std`` is ``None`` where none was printed.
"""

from __future__ import annotations

from hybridnet_rl.constants import SCALES
from hybridnet_rl.paper.tables import Stat

#: ``{row key: {scale: {"feasibility_pct": Stat, "adjusted_makespan": Stat}}}``.
Table = dict[str, dict[str, dict[str, Stat]]]


def _row(*cells: tuple[Stat, Stat] | None) -> dict[str, dict[str, Stat]]:
    """``(makespan, feasibility)`` per scale in :data:`SCALES` order; ``None`` = not reported."""
    out = {}
    for scale, cell in zip(SCALES, cells, strict=True):
        if cell is not None:
            out[scale] = {"adjusted_makespan": cell[0], "feasibility_pct": cell[1]}
    return out


#: Table I (deterministic human proficiency). The EDF row excludes stalled problems from the
#: makespan average (docs/reference-semantics.md §7.1); "step-based" is the batch-mean baseline.
TABLE_I: Table = {
    "edf-reference-excluded": _row(
        ((239.31, None), (73.00, None)),
        ((1109.85, None), (15.00, None)),
        ((2535.89, None), (1.00, None)),
    ),
    "genetic": _row(
        ((302.42, 0.77), (74.10, 0.30)),
        ((1180.07, 2.54), (16.60, 0.70)),
        ((2542.79, 0.06), (1.00, 0.00)),
    ),
    "hetgat/small/batch_mean/8": _row(
        ((257.20, 0.18), (86.29, 0.08)),
        ((751.27, 1.29), (50.17, 0.14)),
        ((2123.96, 5.66), (17.12, 0.27)),
    ),
    "hetgat/small/batch_mean/16": _row(
        ((249.69, 0.30), (86.51, 0.09)),
        ((723.57, 0.94), (50.29, 0.11)),
        ((2081.65, 5.45), (17.15, 0.16)),
    ),
    "hetgat/small/greedy_rollout/8": _row(
        ((261.15, 0.09), (85.59, 0.10)),
        ((784.32, 0.52), (53.28, 0.17)),
        ((2017.25, 2.16), (23.98, 0.14)),
    ),
    "hetgat/small/greedy_rollout/16": _row(
        ((255.70, 0.23), (86.05, 0.15)),
        ((765.79, 0.96), (53.41, 0.08)),
        ((1983.73, 1.59), (23.84, 0.01)),
    ),
    "hybridnet/small/batch_mean/8": _row(
        ((260.22, 0.15), (86.93, 0.10)),
        ((770.48, 1.07), (59.11, 0.35)),
        ((2005.80, 2.33), (30.65, 0.39)),
    ),
    "hybridnet/small/batch_mean/16": _row(
        ((252.57, 0.49), (87.08, 0.10)),
        ((746.35, 0.52), (60.89, 0.36)),
        ((1953.65, 3.76), (33.24, 0.61)),
    ),
    "hybridnet/small/greedy_rollout/8": _row(
        ((266.74, 0.31), (84.65, 0.32)),
        ((758.96, 2.27), (61.09, 0.43)),
        ((2049.32, 3.73), (28.74, 0.45)),
    ),
    "hybridnet/small/greedy_rollout/16": _row(
        ((258.17, 0.45), (85.13, 0.20)),
        ((723.35, 1.70), (63.68, 0.49)),
        ((1973.15, 2.91), (32.46, 0.40)),
    ),
    "hybridnet/medium/batch_mean/8": _row(
        None,
        ((722.85, 0.61), (64.69, 0.29)),
        ((2010.86, 1.97), (30.86, 0.45)),
    ),
    "hybridnet/medium/batch_mean/16": _row(
        None,
        ((697.40, 2.04), (66.25, 0.51)),
        ((1944.72, 4.10), (33.88, 0.49)),
    ),
    "hybridnet/medium/greedy_rollout/8": _row(
        None,
        ((692.01, 3.69), (68.33, 0.66)),
        ((2011.78, 5.08), (30.58, 0.87)),
    ),
    "hybridnet/medium/greedy_rollout/16": _row(
        None,
        ((659.01, 0.89), (71.00, 0.45)),
        ((1936.97, 4.68), (34.66, 0.74)),
    ),
}

#: EDF with the stalled problems counted at the horizon, computed from the reference logs
#: (docs/reference-semantics.md §7.1); the paper prints no such row.
EDF_STALLS_COUNTED_FROM_LOGS: dict[str, float] = {
    "small": 312.57,
    "medium": 1186.76,
    "large": 2542.83,
}

#: Table II (stochastic human proficiency). The paper's HybridNet rows are deterministically
#: trained greedy-rollout checkpoints sampled with K = 8 (docs/reference-semantics.md §8, §9.12).
TABLE_II: Table = {
    "edf": _row(
        ((227.81, 6.17), (75.65, 1.21)),
        ((1071.02, 20.65), (17.30, 1.12)),
        ((2524.92, 8.95), (1.15, 0.23)),
    ),
    "genetic": _row(
        ((283.79, 10.39), (77.45, 2.05)),
        ((1149.42, 12.14), (19.55, 1.31)),
        ((2541.20, 3.54), (1.05, 0.15)),
    ),
    "hybridnet/small": _row(
        ((298.81, 0.96), (79.54, 0.52)),
        ((881.16, 2.89), (48.89, 1.09)),
        ((2141.80, 5.12), (23.51, 0.96)),
    ),
    "hybridnet/medium": _row(
        None,
        ((859.99, 4.82), (51.94, 1.32)),
        ((2174.57, 8.53), (22.31, 0.94)),
    ),
}

#: Table III, training time (s) per the paper's unit (one Quadro RTX 8000 GPU; the paper does
#: not say per what: most likely per training epoch of one problem x 8 rollouts x 4 rounds).
TABLE_III_TRAIN: dict[str, dict[str, Stat]] = {
    "hetgat/8": {"small": (184.52, 18.00), "medium": (354.77, 38.31)},
    "hybridnet/8": {"small": (19.97, 0.91), "medium": (22.40, 6.52)},
}
#: Table III, evaluation seconds per problem and round (logs agree: docs/reference-semantics.md §8).
TABLE_III_EVAL: dict[str, dict[str, Stat]] = {
    "hetgat/8": {"small": (22.91, 5.85), "medium": (70.12, 8.67), "large": (123.76, 32.32)},
    "hybridnet/8": {"small": (10.94, 0.99), "medium": (14.77, 1.42), "large": (18.84, 7.38)},
    "hybridnet/16": {"small": (18.95, 3.53), "medium": (22.30, 7.55), "large": (27.78, 16.52)},
}

#: The CP-SAT optimum of the shipped sets (docs/reference-semantics.md §1.6): feasibility ceiling
#: and adjusted makespan. The one copy of these numbers: the tests and the benchmarks read them
#: from here; the tables recompute them.
KNOWN_OPTIMUM: dict[str, tuple[float, float]] = {
    "small": (87.5, 206.05),
    "medium": (77.0, 489.73),
}
