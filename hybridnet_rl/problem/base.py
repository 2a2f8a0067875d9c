"""The interface every problem generator offers (:class:`Generator`).

The env, the trainer and the command line draw problems through this interface only, so a
preset (:class:`~hybridnet_rl.problem.generator.ProblemGenerator`) and a mixture
(:class:`~hybridnet_rl.problem.mixture.MixtureGenerator`) are interchangeable.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from hybridnet_rl.problem.spec import ProblemSpec


class Generator(abc.ABC):
    """What every problem generator offers (the env, the trainer, the CLI use only this).

    Subclasses register their named configurations in
    :data:`~hybridnet_rl.problem.generator.GENERATORS` (``register_generator``), and
    :func:`~hybridnet_rl.problem.generator.get_generator` builds any of them by name.
    """

    #: Whether one batch holds one task range and team while a set of problems drawn by
    #: :meth:`draw` mixes several (a mixture). The one answer to "is this a mixture?".
    mixes: ClassVar[bool] = False

    @staticmethod
    @abc.abstractmethod
    def team_errors(num_tasks, num_robots, num_humans) -> dict[str, str]:
        """Why a task range and team cannot be drawn, keyed by argument (empty: they can)."""

    @property
    @abc.abstractmethod
    def max_tasks(self) -> int:
        """Task count every batch is padded to."""

    @property
    @abc.abstractmethod
    def num_agents(self) -> int:
        """Agents of every batch."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """What this generator draws, for run and problem names."""

    @abc.abstractmethod
    def describe(self) -> str:
        """What the next batch holds, in words."""

    @abc.abstractmethod
    def reseed(self, seed: int | None) -> None:
        """Restart the random sequence from ``seed``."""

    @abc.abstractmethod
    def sample(
        self, count: int, on_drawn: Callable[[int], object] | None = None
    ) -> list[ProblemSpec]:
        """Draw ``count`` problems of one batch's shape (advances the generator); ``on_drawn``
        is told how many were drawn as they come (a progress bar's ``update``)."""

    @abc.abstractmethod
    def batch(self, specs: list[ProblemSpec], device: torch.device | str = "cpu") -> TensorDict:
        """Pad ``specs`` into one batch TensorDict of this generator's shape."""

    @classmethod
    def from_options(cls, options: dict, given: dict) -> Generator:
        """Build from a registered configuration ``options`` with the overrides ``given``."""
        return cls(**{**options, **given})

    def __call__(self, batch_size: int, device: torch.device | str = "cpu") -> TensorDict:
        """A problem batch TensorDict of ``batch_size`` fresh problems."""
        return self.batch(self.sample(batch_size), device)

    def select(self, seed: int | None) -> None:  # noqa: B027 (a no-op unless overridden)
        """Pin what the blocks of one training step draw (a mixture's component); a single
        task range and team has nothing to pin."""

    def draw(self, count: int, progress: bool = False) -> list[ProblemSpec]:
        """A fixed set of ``count`` problems (validation, the CLI): :meth:`sample`'s
        (``progress``: a bar as they are drawn)."""
        with drawing_bar(count, progress) as bar:
            return self.sample(count, on_drawn=bar.update)

    def describe_draw(self) -> str:
        """What :meth:`draw` draws, in words."""
        return self.describe()

    def draw_batch(self, count: int, device: torch.device | str = "cpu") -> TensorDict:
        """:meth:`draw`'s problems as one batch TensorDict."""
        return self(count, device)


def drawing_bar(count: int, progress: bool) -> tqdm:
    """The bar of :meth:`Generator.draw` (off unless ``progress``)."""
    return tqdm(total=count, desc="drawing", unit="problem", leave=False, disable=not progress)
