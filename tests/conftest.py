"""Shared fixtures: the paper's reference test sets (in ../shared next to the repository)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hybridnet_rl.io import load_folder
from hybridnet_rl.problem import ProblemSpec

# The suite works on small tensors, where intra-op threads only add overhead; on a busy 2-core
# machine that overhead grows by two orders of magnitude.
torch.set_num_threads(1)

REFERENCE_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "reference"


def reference_set(name: str) -> Path:
    path = REFERENCE_DATA / f"{name}_test_set"
    if not path.is_dir():
        pytest.skip(f"reference data not found at {path}")
    return path


@pytest.fixture(scope="session")
def small_specs() -> list[ProblemSpec]:
    return load_folder(reference_set("small"))


@pytest.fixture(scope="session")
def medium_specs() -> list[ProblemSpec]:
    return load_folder(reference_set("medium"))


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
