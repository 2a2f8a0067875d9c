"""Periodic validation on a fixed problem set, through the one evaluation path.

Each decode strategy runs with :func:`~hybridnet_rl.evaluation.run_method` (the CLI's and the
benchmarks' path) and is summarized with :mod:`hybridnet_rl.metrics`. The CP-SAT optimum of the
first round is computed once; the gap is reported on the first round only, because later
rounds' problems depend on the earlier schedules (human learning) and so differ per method.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl import metrics
from hybridnet_rl.constants import DEFAULT_ROUNDS
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.methods import PolicyMethod, build_method
from hybridnet_rl.policies import DECODE_STRATEGIES, SchedulingPolicy

#: Metrics of one decode strategy, logged as ``val/<decode>/<name>``.
VALIDATION_METRICS: tuple[str, ...] = (
    "feasibility_pct",
    "adjusted_makespan",
    "feasible_makespan",
    "gap_to_optimum_pct",
    "samples_per_s",
)


class Validator:
    """Scores a policy on fixed problems (seeded sampling, so repeated calls are comparable).

    Args:
        problems: the validation problem batch.
        rounds: rounds per problem.
        semantics: evaluator semantics.
        stochastic: stochastic human durations (the env's seeded draws).
        estimator_noise: noisy Learning Curve Estimator.
        decodes: decode strategies to score (``greedy``, ``sample``, ``best_of_k``).
        samples: ``K`` of ``best_of_k``.
        seed: seed of the sampling and of the env.
        optimum: compute the CP-SAT optimum of the first round for the gap.
        gantt_dir: if given, draw the first problem's first-round schedule of the last decode
            there at every validation (needs :mod:`hybridnet_rl.gantt`).
    """

    def __init__(
        self,
        problems: TensorDict,
        rounds: int = DEFAULT_ROUNDS,
        semantics: str = "exact",
        stochastic: bool = False,
        estimator_noise: bool = False,
        decodes: tuple[str, ...] | list[str] = ("greedy", "best_of_k"),
        samples: int = 16,
        seed: int = 0,
        optimum: bool = True,
        gantt_dir: str | Path | None = None,
    ) -> None:
        bad = [d for d in decodes if d not in DECODE_STRATEGIES]
        if bad or not decodes:
            raise ValueError(
                f"decodes must be a non-empty subset of {DECODE_STRATEGIES}, got {bad}"
            )
        self.problems = problems
        self.rounds = int(rounds)
        self.semantics = semantics
        self.stochastic = bool(stochastic)
        self.estimator_noise = bool(estimator_noise)
        self.decodes = tuple(decodes)
        self.samples = int(samples)
        self.seed = int(seed)
        self.want_optimum = bool(optimum)
        self.gantt_dir = None if gantt_dir is None else Path(gantt_dir)
        self._optimum: torch.Tensor | None = None
        self.last_gantt: Path | None = None

    def _run(self, method, name: str, rounds: int, **options) -> RunResult:
        return run_method(
            method,
            self.problems,
            name=name,
            rounds=rounds,
            semantics=self.semantics,
            seed=self.seed,
            progress=False,
            **options,
        )

    def optimum(self) -> torch.Tensor | None:
        """``[P, 1]`` CP-SAT optimum of the first round (expected durations); computed once."""
        if self.want_optimum and self._optimum is None:
            cpsat = build_method("cpsat", semantics=self.semantics)
            self._optimum = self._run(cpsat, "cpsat", 1).optimum()
        return self._optimum

    def __call__(self, policy: SchedulingPolicy, step: int | None = None) -> dict[str, float]:
        """Metrics ``<decode>/<name>`` of ``policy`` (left in the train/eval mode it had)."""
        was_training = policy.training
        optimum = self.optimum()
        out: dict[str, float] = {}
        result = None
        try:
            for decode in self.decodes:
                k = self.samples if decode == "best_of_k" else 1
                method = PolicyMethod(policy, decode=decode, samples=k, seed=self.seed)
                result = self._run(
                    method,
                    decode,
                    self.rounds,
                    stochastic=self.stochastic,
                    estimator_noise=self.estimator_noise,
                )
                for key, value in self._summarize(result, optimum, k).items():
                    out[f"{decode}/{key}"] = value
        finally:
            policy.train(was_training)
        if self.gantt_dir is not None and result is not None:
            self._gantt(result, step)
        return out

    def _summarize(self, result: RunResult, optimum: torch.Tensor | None, k: int) -> dict:
        summary = result.summary()
        out = {key: summary[key] for key in VALIDATION_METRICS if key in summary}
        if optimum is not None:
            first = slice(0, 1)
            out["gap_to_optimum_pct"] = metrics.gap_to_optimum_pct(
                result.makespan[:, first], result.feasible[:, first], result.horizon, optimum
            )
        seconds = float(result.runtime_s.sum())
        out["samples_per_s"] = k * result.makespan.numel() / seconds if seconds > 0 else math.nan
        return out

    def _gantt(self, result: RunResult, step: int | None) -> Path | None:
        try:
            from hybridnet_rl.gantt import draw_gantt
        except ImportError:
            return None
        import matplotlib.pyplot as plt

        first = {
            key: getattr(result, key)[:, 0]
            for key in ("start_time", "finish_time", "feasible", "failure", "makespan")
        }
        label = "final" if step is None else f"{step:07d}"
        path = self.gantt_dir / f"gantt_{result.method}_{label}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig = draw_gantt(
            self.problems,
            0,
            result.action[0, 0],
            first,
            path=path,
            title=f"validation problem 0, {result.method}, step {label}",
        )
        plt.close(fig)
        self.last_gantt = path
        return path
