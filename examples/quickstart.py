"""Quickstart: the shipped generalist ``hybridnet``, rolled out in the TorchRL env, then a folder.

Usage::

    python examples/quickstart.py [--samples K] [--out FOLDER]

1. ``load_policy("hybridnet")`` loads the shipped checkpoint by name.
2. The policy is a ``tensordict`` module: ``env.rollout`` runs it round after round (one step of
   :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` is one round, its action a schedule).
3. ``run_method`` solves every problem of a folder in the reference file format and summarizes
   the runs with the metrics of the command line (``hybridnet-rl solve --data FOLDER``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

from hybridnet_rl import load_policy
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import PolicyMethod
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data, save_folder
from hybridnet_rl.problem.spec import problem_batch


def main(samples: int = 16, out: Path | None = None) -> dict[str, float]:
    # 1. the shipped generalist, by name
    policy = load_policy("hybridnet").eval()

    # 2. a rollout in the TorchRL env: 4 medium problems, 2 rounds, best of K samples
    settings = RunSettings(rounds=2, seed=0)
    env = MultiRoundSchedulingEnv(generator="medium", batch_size=4, settings=settings)
    env.set_seed(0)

    def actor(td):
        return policy(td, decode="best_of_k", num_samples=samples, semantics=settings.semantics)

    with torch.no_grad():
        episode = env.rollout(settings.rounds, actor)
    print("makespan per round:", episode["next", "makespan"].tolist())
    print("feasible per round:", episode["next", "feasible"].tolist())

    # 3. a folder of problems in the reference format: write 5, solve them all
    folder = out or Path(tempfile.mkdtemp()) / "problems"
    save_folder(get_generator("small", seed=1).sample(5), folder)
    problems = problem_batch(load_data(str(folder)))
    result = run_method(PolicyMethod(policy, settings, samples=samples), problems, settings)
    summary = result.summary()
    print(
        f"{folder}: feasibility {summary['feasibility_pct']:.1f} %, "
        f"adjusted makespan {summary['adjusted_makespan']:.1f}"
    )
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=16, help="K of best-of-K (default 16)")
    parser.add_argument("--out", type=Path, default=None, help="problem folder (default: temp)")
    args = parser.parse_args()
    main(args.samples, args.out)
