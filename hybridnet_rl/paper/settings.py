"""What the paper reproduction runs: run settings, table rows, and which checkpoint fills a row.

A :class:`RunSpec` says how to execute one method (rounds, repeats, K, checkpoint); a
:class:`Row` is one line of a table built from a run. Policy rows name a *checkpoint key*
(``"hybridnet/small/batch_mean"``: policy, training scale, training baseline); the mapping
key -> checkpoint name or path is configurable (:data:`DEFAULT_CHECKPOINTS`, overridden per
call), and a row whose checkpoint does not exist is reported as not trained, never as a number.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from hybridnet_rl.checkpoints import (
    CHECKPOINT_DIR,
    read_policy_state,
    resolve_checkpoint,
    training_baseline,
)
from hybridnet_rl.constants import (
    DEFAULT_ROUNDS,
    QUICK_OUT_DIR,  # noqa: F401  (re-exported by hybridnet_rl.paper)
    REFERENCE,
    SCALES,
    SCENARIO_SCALE,
)
from hybridnet_rl.envs import RunSettings

#: The run setting of Tables I-III: the reference's prefix rule, as the paper's numbers were
#: made (Table II adds stochastic humans, Table III sets its rounds).
PAPER_SETTINGS = RunSettings(semantics=REFERENCE)
BASELINE_NAMES: dict[str, str] = {"batch_mean": "batch mean", "greedy_rollout": "greedy rollout"}
#: Checkpoint key -> shipped checkpoint name (``hybridnet_rl/data/checkpoints``) or path; every
#: default names a shipped file. A key whose entry does not exist falls back to the generic
#: ``<policy>-<scale>`` checkpoint when that one's ``train_config`` names the same baseline
#: (see :func:`find_checkpoint`).
DEFAULT_CHECKPOINTS: dict[str, str] = {
    "hybridnet/small/batch_mean": "hybridnet-small",
    "hybridnet/small/greedy_rollout": "hybridnet-small-greedy-rollout",
    "hybridnet/medium/batch_mean": "hybridnet-medium",
    "hybridnet/medium/greedy_rollout": "hybridnet-medium-greedy-rollout",
    "hetgat/small/batch_mean": "hetgat-small-batch-mean",
    "hybridnet/medium-stochastic": "hybridnet-medium-stochastic",
    "hybridnet/gradual": "hybridnet-medium-gradual",
    "hybridnet/generalist": "hybridnet",
    "hybridnet/generalist-stochastic": "hybridnet-stochastic",
}
NOT_TRAINED = "not trained (no checkpoint)"
#: ``trainer.objective`` of a phase that fits the best of K samples (not in the paper).
SELF_IMITATION = "self_imitation"


@dataclass(frozen=True)
class PaperSettings:
    """Sizes of the reproduction (defaults: the paper's; :data:`QUICK` for CI).

    Args:
        problems: problems per set (``None``: all 200 of the shipped sets).
        large_count, large_seed: the generated large set (reference generator).
        repeats: seeds of sampled methods in Table I (policies' sampling, the GA) per scale
            (small, medium, large; fewer on large, where one GA repeat takes ~1.5 min).
        policy_rounds: rounds per problem of the policies (paper: 4).
        ks: best-of-K sample counts (paper: 8 and 16).
        cpsat_time_limit: CP-SAT seconds per problem for the optimum (and for the clairvoyant
            bound, ``clairvoyant_time_limit``).
        cpsat_deterministic: read both limits as CP-SAT deterministic time instead of seconds,
            so CP-SAT's numbers are the same on every run even where the limit stops it (the
            quick mode's large problems); the full run's limits are rarely reached.
        hetgat_repeats: Table I repeats of the step-based HetGAT per scale (it re-encodes the
            graph after every pick: ~20x slower than HybridNet on CPU).
        hetgat_rounds: its rounds per problem (rounds are identical under reference semantics).
        stochastic_repeats: seeds of Table II per scale (stochastic draws, estimator noise,
            sampling); each seed costs one clairvoyant CP-SAT pass (~10 min on large).
        stochastic_k: K of the policies in Table II (paper: 8).
        stochastic_rounds: rounds per problem of every Table II method.
        clairvoyant_time_limit: CP-SAT seconds per problem and draw for the clairvoyant bound.
        timing_problems: problems per scale timed one at a time in Table III.
        timing_ks: K values timed in Table III (paper: 8 and 16).
        train_steps: training steps timed per configuration in Table III.
        train_warmup: untimed training steps before them (lazy initialisation).
        train_scales: scales of the training-time rows (paper: small and medium).
    """

    problems: int | None = None
    large_count: int = 200
    large_seed: int = 0
    repeats: tuple[int, int, int] = (10, 10, 3)
    policy_rounds: int = DEFAULT_ROUNDS
    ks: tuple[int, ...] = (8, 16)
    cpsat_time_limit: float = 20.0
    cpsat_deterministic: bool = False
    hetgat_repeats: tuple[int, int, int] = (3, 1, 1)
    hetgat_rounds: int = 1
    stochastic_repeats: tuple[int, int, int] = (5, 5, 2)
    stochastic_k: int = 8
    stochastic_rounds: int = 1
    clairvoyant_time_limit: float = 20.0
    timing_problems: int = 20
    timing_ks: tuple[int, ...] = (8, 16)
    train_steps: int = 3
    train_warmup: int = 1
    train_scales: tuple[str, ...] = ("small", "medium")


QUICK = PaperSettings(
    problems=5,
    large_count=5,
    repeats=(2, 2, 2),
    ks=(2, 4),
    cpsat_time_limit=1.0,
    cpsat_deterministic=True,
    hetgat_repeats=(1, 1, 1),
    stochastic_repeats=(2, 2, 2),
    stochastic_k=2,
    clairvoyant_time_limit=1.0,
    timing_problems=2,
    timing_ks=(8,),
    train_steps=1,
    train_warmup=0,
    train_scales=("small",),
)


@dataclass(frozen=True)
class RunSpec:
    """How to execute one method: ``rounds`` per problem, ``repeats`` seeds ``0..repeats-1``."""

    method: str
    rounds: int = 1
    repeats: int = 1
    samples: int | None = None
    checkpoint: str | None = None
    options: tuple[tuple[str, float], ...] = ()

    @property
    def key(self) -> str:
        parts = [self.method, f"r{self.rounds}", f"x{self.repeats}"]
        if self.samples is not None:
            parts.append(f"k{self.samples}")
        if self.checkpoint is not None:
            parts.append(Path(self.checkpoint).stem)
        parts += [f"{k}={v}" for k, v in self.options]
        return "|".join(parts)

    def describe(self) -> str:
        """``rounds x repeats`` as the tables print it."""
        return f"{self.rounds} x {self.repeats}"


@dataclass
class Row:
    """One table line: a label, the run it reads, and where its paper number comes from.

    ``run is None`` means a policy row without a checkpoint (printed as :data:`NOT_TRAINED`).
    ``like_paper`` marks a policy row trained as the paper's row it sits beside (REINFORCE
    to the end, no self-imitation phase).
    """

    label: str
    run: RunSpec | None
    paper_key: str | None = None
    scales: tuple[str, ...] = SCALES
    exclude_stalls: bool = False
    note: str = ""
    scale_repeats: dict[str, int] = field(default_factory=dict)
    like_paper: bool = False

    def spec(self, scale: str) -> RunSpec | None:
        """The run of this row on ``scale`` (repeats may depend on the scale)."""
        if self.run is None or scale not in self.scale_repeats:
            return self.run
        return replace(self.run, repeats=self.scale_repeats[scale])


def per_scale(values: tuple[int, ...]) -> dict[str, int]:
    """``(small, medium, large)`` -> ``{scale: value}``."""
    return dict(zip(SCALES, values, strict=True))


# -- checkpoints --------------------------------------------------------------------------------


def checkpoint_objective(path: str | Path) -> str:
    """The objective of a checkpoint's last training phase (``trainer.objective`` of its
    ``train_config``): ``reinforce`` (the paper's, also when not recorded) or
    ``self_imitation`` (fitting the best of K samples, which the paper does not do)."""
    config = read_policy_state(path).get("train_config") or {}
    return str((config.get("trainer") or {}).get("objective") or "reinforce")


def find_checkpoint(key: str, mapping: dict[str, str] | None = None) -> tuple[Path | None, str]:
    """The checkpoint of ``key`` (``policy/scale[/baseline]``) and how it was found.

    Looks up ``mapping`` (default :data:`DEFAULT_CHECKPOINTS`); if that entry is missing or
    does not exist, a generic ``<policy>-<scale>`` shipped checkpoint whose ``train_config``
    names the key's baseline. Returns ``(None, reason)`` when there is none.
    """
    mapping = DEFAULT_CHECKPOINTS if mapping is None else mapping
    name = mapping.get(key)
    if name is not None:
        try:
            return resolve_checkpoint(name), f"{name}"
        except FileNotFoundError:
            pass
    parts = key.split("/")
    if len(parts) == 3:
        policy, scale, baseline = parts
        generic = CHECKPOINT_DIR / f"{policy}-{scale}.pt"
        if generic.is_file():
            recorded = training_baseline(generic)
            if recorded == baseline:
                return generic, f"{generic.stem} (train_config: {baseline})"
            return None, f"{generic.stem} has baseline {recorded or 'unknown'}, not {baseline}"
    return None, f"no checkpoint {name or key!r}"


# -- rows ---------------------------------------------------------------------------------------


def training_label(baseline: str, path: Path | None) -> str:
    """``batch mean``, or ``batch mean, then self-imitation`` when the checkpoint's last phase
    was self-imitation: then it is not the paper's REINFORCE row of that baseline."""
    label = BASELINE_NAMES[baseline]
    if path is not None and checkpoint_objective(path) == SELF_IMITATION:
        label += ", then self-imitation"
    return label


def _policy_row(
    policy: str, scale: str, baseline: str, k: int, s: PaperSettings, mapping, scales
) -> Row:
    key = f"{policy}/{scale}/{baseline}"
    path, how = find_checkpoint(key, mapping)
    name = "HetGAT" if policy == "hetgat" else "HybridNet"
    label = f"{name} {scale.capitalize()} ({training_label(baseline, path)}), K={k}"
    hetgat = policy == "hetgat"
    run = None
    if path is not None:
        rounds = s.hetgat_rounds if hetgat else s.policy_rounds
        run = RunSpec(policy, rounds=rounds, samples=k, checkpoint=str(path))
    repeats = per_scale(s.hetgat_repeats if hetgat else s.repeats)
    like = path is not None and checkpoint_objective(path) != SELF_IMITATION
    return Row(label, run, f"{key}/{k}", scales, note=how, scale_repeats=repeats, like_paper=like)


def table_i_rows(s: PaperSettings, mapping: dict[str, str] | None = None) -> list[Row]:
    """Table I: baselines, step-based HetGAT, HybridNet small/medium x baseline x K, CP-SAT."""
    edf_ref = RunSpec("edf-reference")
    rows = [
        Row(
            "EDF-reference, stalls excluded (as published)",
            edf_ref,
            "edf-reference-excluded",
            exclude_stalls=True,
        ),
        Row("EDF-reference, stalls counted", edf_ref, None),
        Row("EDF (ours)", RunSpec("edf"), None),
        Row("GA (ours)", RunSpec("genetic"), "genetic", scale_repeats=per_scale(s.repeats)),
    ]
    rows += [_policy_row("hetgat", "small", "batch_mean", k, s, mapping, SCALES) for k in s.ks]
    for scale in ("small", "medium"):
        scales = SCALES if scale == "small" else SCALES[1:]
        for baseline in BASELINE_NAMES:
            rows += [_policy_row("hybridnet", scale, baseline, k, s, mapping, scales) for k in s.ks]
    rows += generalist_rows(s, mapping, s.ks, s.policy_rounds, per_scale(s.repeats))
    cpsat = cpsat_spec(s.cpsat_time_limit, s.cpsat_deterministic)
    rows.append(Row("CP-SAT (optimum)", cpsat, None))
    return rows


def generalist_rows(
    s: PaperSettings,
    mapping,
    ks: tuple[int, ...],
    rounds: int,
    repeats: dict[str, int],
    key: str = "hybridnet/generalist",
    training: str = "",
    options: tuple[tuple[str, float], ...] = (),
    ranking: str = "",
) -> list[Row]:
    """A generalist checkpoint (issue 14; not in the paper; default ``hybridnet``) on every
    scale: one set of weights for every task count and team, trained on generated problems
    only. ``training`` names how it was trained in the label (e.g. ``stochastic training``);
    ``options`` go to the method, and ``ranking`` says in the label what they change."""
    path, how = find_checkpoint(key, mapping)
    rows = []
    for k in ks:
        run = None
        if path is not None:
            run = RunSpec(
                "hybridnet", rounds=rounds, samples=k, checkpoint=str(path), options=options
            )
        words = ", ".join(w for w in (training, ranking) if w)
        label = f"HybridNet generalist{', ' + words if words else ''} (not in the paper)"
        rows.append(Row(f"{label}, K={k}", run, None, SCALES, note=how, scale_repeats=repeats))
    return rows


#: Draws of the scenario-ranked generalist row of Table II (benchmarks/robust_ranking.py).
TABLE_II_SCENARIOS = 32

#: Wall-clock safety stop (s) of a CP-SAT run limited by deterministic time.
DETERMINISTIC_WALL_STOP = 3600.0


def cpsat_spec(limit: float, deterministic: bool = False) -> RunSpec:
    """CP-SAT for an optimum: ``limit`` wall seconds per problem, or with ``deterministic``
    ``limit`` units of CP-SAT's deterministic time, so that a search the limit stops ends the
    same on every run (one worker; the wall clock only stops it after an hour)."""
    if deterministic:
        options = (("time_limit", DETERMINISTIC_WALL_STOP), ("deterministic_limit", float(limit)))
    else:
        options = (("time_limit", float(limit)),)
    return RunSpec("cpsat", options=options)


def table_ii_rows(s: PaperSettings, mapping: dict[str, str] | None = None) -> list[Row]:
    """Table II: EDF, GA and the HybridNet checkpoints under stochastic humans."""
    r, n = s.stochastic_rounds, per_scale(s.stochastic_repeats)
    rows = [
        Row("EDF (ours)", RunSpec("edf", rounds=r), "edf", scale_repeats=n),
        Row("GA (ours)", RunSpec("genetic", rounds=r), "genetic", scale_repeats=n),
    ]
    k = s.stochastic_k
    for scale in ("small", "medium"):
        # The paper used deterministically trained greedy-rollout checkpoints
        # (docs/reference-semantics.md §9.12).
        for baseline in ("greedy_rollout", "batch_mean"):
            path, how = find_checkpoint(f"hybridnet/{scale}/{baseline}", mapping)
            if path is not None:
                break
        label = f"HybridNet {scale.capitalize()}, deterministic training"
        run = None
        if path is not None:
            label += f" ({training_label(baseline, path)})"
            run = RunSpec("hybridnet", rounds=r, samples=k, checkpoint=str(path))
        scales = SCALES if scale == "small" else SCALES[1:]
        like = path is not None and checkpoint_objective(path) != SELF_IMITATION
        key = f"hybridnet/{scale}"
        rows.append(
            Row(f"{label}, K={k}", run, key, scales, note=how, scale_repeats=n, like_paper=like)
        )
    path, how = find_checkpoint("hybridnet/medium-stochastic", mapping)
    run = None
    if path is not None:
        run = RunSpec("hybridnet", rounds=r, samples=k, checkpoint=str(path))
    label = f"HybridNet Medium, stochastic training, K={k}"
    rows.append(Row(label, run, None, SCALES[1:], note=how, scale_repeats=n))
    rows += generalist_rows(s, mapping, (k,), r, n, training="deterministic training")
    rows += generalist_rows(
        s, mapping, (k,), r, n, "hybridnet/generalist-stochastic", "stochastic training"
    )
    rows += generalist_rows(
        s,
        mapping,
        (k,),
        r,
        n,
        "hybridnet/generalist-stochastic",
        "stochastic training",
        (("scenarios", TABLE_II_SCENARIOS), ("scenario_scale", SCENARIO_SCALE)),
        f"ranked over {TABLE_II_SCENARIOS} scenarios of the estimator noise x {SCENARIO_SCALE:g}",
    )
    return rows
