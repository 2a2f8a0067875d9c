"""Shared fixtures: the paper's test sets, bundled in the package as ``paper:small``/``medium``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hybridnet_rl.data import extract_paper_set
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import ProblemSpec

# The suite works on small tensors, where intra-op threads only add overhead; on a busy 2-core
# machine that overhead grows by two orders of magnitude.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def reference_folders(tmp_path_factory) -> dict[str, Path]:
    """The bundled sets as plain folders, for tests of folder paths and of edited files."""
    root = tmp_path_factory.mktemp("paper")
    return {
        name: extract_paper_set(name, root / f"{name}_test_set") for name in ("small", "medium")
    }


@pytest.fixture(scope="session")
def small_specs() -> list[ProblemSpec]:
    return load_data("paper:small")


@pytest.fixture(scope="session")
def medium_specs() -> list[ProblemSpec]:
    return load_data("paper:medium")


def random_spec(rng: np.random.Generator, n: int, m: int, name: str = "random") -> ProblemSpec:
    """A small random problem with deadlines and waits (file durations differ from executed)."""
    durations = rng.integers(5, 40, size=(n, m)).astype(float)
    file_durations = np.clip(durations + rng.integers(-10, 10, size=(n, m)), 1, None)
    deadline = np.where(rng.random(n) < 0.3, rng.integers(20, 40 * n // m + 40, size=n), np.inf)
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j and rng.random() < 1.5 / n]
    waits = [(i, j, float(rng.integers(0, 10))) for i, j in pairs]
    is_human = np.arange(m) >= m // 2
    return ProblemSpec(
        durations=durations,
        deadline=deadline.astype(float),
        waits=np.array(waits).reshape(-1, 3),
        is_human=is_human,
        file_durations=file_durations,
        name=name,
    )


def policy_specs(sizes, seed: int = 0, agents: int = 4) -> list[ProblemSpec]:
    """Problems of the given task counts for the policy tests: deadlines on a quarter of the
    tasks, about one wait of 5 per problem, the second half of the agents human."""
    rng = np.random.default_rng(seed)
    specs = []
    for n in sizes:
        dur = rng.integers(15, 101, size=(n, agents)).astype(float)
        deadline = np.where(rng.random(n) < 0.25, rng.integers(30, 30 + 20 * n, size=n), np.inf)
        waits = [(i, j, 5) for i in range(n) for j in range(i) if rng.random() < 0.5 / n]
        human = np.arange(agents) >= agents // 2
        specs.append(ProblemSpec(dur, deadline, np.array(waits).reshape(-1, 3), human))
    return specs
