"""Executing the reproduction's runs: problem sets, repeats, optional cache, aggregation.

Every run goes through :func:`hybridnet_rl.evaluation.run_method` (one evaluation path); this
module only adds seeds (repeat ``i`` builds the method and the environment with seed ``i``),
a results cache keyed by everything a run depends on, and the clairvoyant CP-SAT bound of
stochastic runs.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import asdict
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.paper.settings import PAPER_SETTINGS, PaperSettings, RunSpec, cpsat_spec
from hybridnet_rl.paper.tables import Stat
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import problem_batch

#: Metrics aggregated over repeats (keys of :meth:`RunResult.summary`).
METRICS: tuple[str, ...] = (
    "feasibility_pct",
    "adjusted_makespan",
    "adjusted_makespan_excluding_stalls",
    "gap_to_optimum_pct",
    "feasibility_vs_ceiling_pct",
    "runtime_per_problem_s",
)


def load_sets(settings: PaperSettings, data_dir: str | Path | None = None) -> dict[str, TensorDict]:
    """``small``/``medium``: the bundled sets (``data_dir/<scale>_test_set`` if given);
    ``large``: generated (reference generator)."""
    sets = {}
    for scale in ("small", "medium"):
        spec = f"paper:{scale}" if data_dir is None else Path(data_dir) / f"{scale}_test_set"
        sets[scale] = problem_batch(load_data(spec, limit=settings.problems))
    specs = get_generator("large", seed=settings.large_seed).sample(settings.large_count)
    sets["large"] = problem_batch(specs[: settings.problems])
    return sets


def fingerprint(*tensors: torch.Tensor) -> str:
    """Short content hash of tensors (cache keys)."""
    digest = hashlib.sha1()
    for t in tensors:
        digest.update(t.detach().contiguous().cpu().numpy().tobytes())
    return digest.hexdigest()[:16]


def problems_fingerprint(problems: TensorDict) -> str:
    """Content hash of what a problem batch's results depend on (cache keys)."""
    return fingerprint(problems["durations"], problems["file_durations"], problems["deadline"])


def cache_key(payload: dict) -> str:
    """File name stem of a cached result: a hash of everything the result depends on."""
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]


def _file_fingerprint(path: str | None) -> str | None:
    if path is None:
        return None
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:16]


class Runner:
    """Runs :class:`RunSpec` s on problem batches, repeat by repeat, optionally cached on disk.

    Args:
        cache_dir: folder of cached results (``None``: no cache). A cached result is reused only
            when the method, its options, the checkpoint's bytes, the problems and the run
            settings are all the same.
        progress: show progress bars.
    """

    def __init__(self, cache_dir: str | Path | None = None, progress: bool = False) -> None:
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.progress = progress
        self._memory: dict[str, list[RunResult]] = {}

    def run(
        self, spec: RunSpec, problems: TensorDict, settings: RunSettings | None = None
    ) -> list[RunResult]:
        """One :class:`RunResult` per repeat: ``settings`` (default: reference semantics) with
        ``spec.rounds`` rounds and seed ``i`` for repeat ``i``."""
        settings = PAPER_SETTINGS if settings is None else settings
        key = self._key(spec, problems, settings)
        if key in self._memory:
            return self._memory[key]
        results = self._load(key)
        if results is None:
            results = []
            for seed in range(spec.repeats):
                repeat = settings.replace(rounds=spec.rounds, seed=seed)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    method = build_method(
                        spec.method,
                        repeat,
                        samples=spec.samples or 1,
                        checkpoint=spec.checkpoint,
                        warn_ignored=False,
                        **dict(spec.options),
                    )
                results.append(
                    run_method(method, problems, repeat, name=spec.key, progress=self.progress)
                )
            self._save(key, results)
        self._memory[key] = results
        return results

    def _key(self, spec: RunSpec, problems: TensorDict, settings: RunSettings) -> str:
        payload = {
            "spec": spec.key,
            "options": spec.options,
            "checkpoint": _file_fingerprint(spec.checkpoint),
            "problems": problems_fingerprint(problems),
            # Rounds and seeds come from the spec; every other setting can change a result.
            "settings": {k: v for k, v in asdict(settings).items() if k not in ("rounds", "seed")},
        }
        return cache_key(payload)

    def _load(self, key: str) -> list[RunResult] | None:
        if self.cache_dir is None or not (self.cache_dir / f"{key}.pt").is_file():
            return None
        stored = torch.load(self.cache_dir / f"{key}.pt", weights_only=True)
        return [RunResult(**item) for item in stored]

    def _save(self, key: str, results: list[RunResult]) -> None:
        if self.cache_dir is None:
            return
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        stored = [r.state() for r in results]
        torch.save(stored, self.cache_dir / f"{key}.pt")


def elapsed_note(seconds: float, cache_dir: str | Path | None) -> str:
    """``"12.3 min"``, saying when cached runs were reused (a results file's timing line)."""
    note = f"{seconds / 60:.1f} min"
    if cache_dir is not None:
        note += f" (reusing any cached runs in `{cache_dir}`; from scratch it takes longer)"
    return note


def aggregate(summaries: list[dict[str, float]]) -> dict[str, Stat]:
    """Mean and population std over repeats of every metric (std ``None`` for one repeat)."""
    out: dict[str, Stat] = {}
    for key in METRICS:
        values = [s[key] for s in summaries if key in s and not math.isnan(s[key])]
        if not values:
            continue
        t = torch.tensor(values, dtype=torch.float64)
        std = float(t.std(unbiased=False)) if len(values) > 1 else None
        out[key] = (float(t.mean()), std)
    return out


def clairvoyant_optimum(
    problems: TensorDict,
    realized: torch.Tensor,
    time_limit: float,
    settings: RunSettings | None = None,
    runner: Runner | None = None,
    deterministic: bool = False,
) -> RunResult:
    """CP-SAT on durations known after the fact: every problem with ``realized`` ``[P, N, M]``.

    The batch's ``durations`` and ``estimated_durations`` are both set to the realized ones and
    the run is deterministic (``settings``' stochastic draws and estimator noise are turned
    off; default: reference semantics), so CP-SAT plans with exactly what was executed and the
    evaluator checks its schedule with it: the result's :meth:`RunResult.optimum` bounds every
    method that executed under these draws. ``time_limit`` and
    ``deterministic``: see :func:`~hybridnet_rl.paper.settings.cpsat_spec`.
    """
    settings = PAPER_SETTINGS if settings is None else settings
    known_settings = settings.replace(stochastic=False, estimator_noise=False)
    known = problems.clone()
    known["durations"] = realized.to(known["durations"].dtype).clone()
    known["estimated_durations"] = known["durations"].clone()
    spec = cpsat_spec(time_limit, deterministic)
    return (runner or Runner()).run(spec, known, known_settings)[0]
