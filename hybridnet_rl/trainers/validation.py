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
from hybridnet_rl.device import resolve_device
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.methods import PolicyMethod, build_method
from hybridnet_rl.policies import DECODE_STRATEGIES, SchedulingPolicy, get_decode_strategy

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
        settings: how the problems are run (rounds, semantics, stochastic durations, estimator
            noise); their seed (0 when ``None``) seeds the sampling and the env. Default
            ``RunSettings(seed=0)``.
        decodes: decode strategies to score (names of
            :data:`~hybridnet_rl.policies.decoding.DECODE_STRATEGIES`, e.g. ``greedy``).
        samples: ``K`` of the ranked strategies (``best_of_k``).
        optimum: compute the CP-SAT optimum of the first round for the gap.
        gantt_dir: if given, draw the first problem's first-round schedule of the last decode
            there at every validation (needs :mod:`hybridnet_rl.problem.gantt`).
        device: where the policy's validation runs (env, evaluator; the policy's own device).
    """

    def __init__(
        self,
        problems: TensorDict,
        settings: RunSettings | None = None,
        decodes: tuple[str, ...] | list[str] = ("greedy", "best_of_k"),
        samples: int = 16,
        optimum: bool = True,
        gantt_dir: str | Path | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        bad = [d for d in decodes if d not in DECODE_STRATEGIES]
        if bad or not decodes:
            raise ValueError(
                f"decodes must be a non-empty subset of {tuple(DECODE_STRATEGIES)}, got {bad}"
            )
        self.problems = problems
        settings = RunSettings(seed=0) if settings is None else settings
        # A fixed seed, so that repeated validations are comparable.
        self.settings = settings.replace(seed=settings.seed or 0)
        self.decodes = tuple(decodes)
        self.samples = int(samples)
        self.want_optimum = bool(optimum)
        self.gantt_dir = None if gantt_dir is None else Path(gantt_dir)
        self._optimum: torch.Tensor | None = None
        self.last_gantt: Path | None = None
        self.device = resolve_device(device)

    def optimum(self) -> torch.Tensor | None:
        """``[P, 1]`` CP-SAT optimum of the first round (expected durations); computed once."""
        if self.want_optimum and self._optimum is None:
            # One deterministic round: the problems as given, before anyone learns.
            first = self.settings.replace(rounds=1, stochastic=False, estimator_noise=False)
            cpsat = build_method("cpsat", first)
            self._optimum = run_method(cpsat, self.problems, first, progress=False).optimum()
        return self._optimum

    def __call__(self, policy: SchedulingPolicy, step: int | None = None) -> dict[str, float]:
        """Metrics ``<decode>/<name>`` of ``policy`` (left in the train/eval mode it had)."""
        was_training = policy.training
        optimum = self.optimum()
        out: dict[str, float] = {}
        result = None
        try:
            for decode in self.decodes:
                k = self.samples if get_decode_strategy(decode).ranked else 1
                method = PolicyMethod(policy, self.settings, decode=decode, samples=k)
                result = run_method(
                    method,
                    self.problems,
                    self.settings,
                    name=decode,
                    progress=False,
                    device=self.device,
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
            from hybridnet_rl.problem.gantt import draw_gantt
        except ImportError:
            return None
        import matplotlib.pyplot as plt

        label = "final" if step is None else f"{step:07d}"
        path = self.gantt_dir / f"gantt_{result.method}_{label}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig = draw_gantt(
            self.problems,
            0,
            result.action[0, 0],
            result.round_result(0),
            path=path,
            title=f"validation problem 0, {result.method}, step {label}",
        )
        plt.close(fig)
        self.last_gantt = path
        return path
