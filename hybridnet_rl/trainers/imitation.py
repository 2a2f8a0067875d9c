"""The data source of ``trainer.objective=imitation``: labelled problems instead of fresh ones.

:class:`LabelSampler` follows the problem-generator protocol of
:class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` (``__call__``, ``batch``, ``reseed``,
``duration_range``), so the trainer's collector, seeding and resume work unchanged: each reset
draws labelled problems (those where CP-SAT found a schedule) at random, with the labelled
schedule as one more problem key, ``schedule``. Several label sets (a size and team
curriculum of labels) take turns by step: each reseed picks one set, uniformly from a stream of
its own, and the batch comes from it alone, because a batch is padded to one task count and team
(see :mod:`hybridnet_rl.problem.mixture`). :class:`LabelPolicy` is what the collector
rolls out: it plays that schedule, so the batch's reward, feasibility and makespan are the
labels' own, and :class:`~hybridnet_rl.trainers.objectives.ImitationLoss` fits the policy to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from hybridnet_rl.labels import LABEL_KEYS, LabelError, LabelSet

#: The label key that travels with the problems (the others stay in the label set).
SCHEDULE_KEY = "schedule"
#: Second word of the label-set choice's seed, so it never shares a stream with the draws.
SET_STREAM: int = 0x736574


def _label_set(labels: LabelSet | str | Path) -> LabelSet:
    return labels if isinstance(labels, LabelSet) else LabelSet(labels)


class LabelSampler:
    """Draws problems of one or more label sets that have a schedule, ``schedule`` included.

    A batch is drawn without replacement when the set is large enough, else with
    replacement; the draws follow :meth:`reseed` (the collector reseeds every step). With
    several sets, each reseed also picks the set of the step (uniformly), and :meth:`select`
    pins it so that every block of a data-parallel step draws from the same set.

    Args:
        labels: a complete :class:`~hybridnet_rl.labels.LabelSet` (or its folder), or a list of
            them with the same duration range.
        seed: seed of the draws.

    Raises:
        LabelError: a set has no problem with a schedule, the list is empty, or the sets'
            duration ranges differ.
    """

    def __init__(
        self,
        labels: LabelSet | str | Path | Sequence[LabelSet | str | Path],
        seed: int | None = None,
    ) -> None:
        given = [labels] if isinstance(labels, (LabelSet, str, Path)) else list(labels)
        if not given:
            raise LabelError("no label folder given")
        self.sets = [_label_set(item) for item in given]
        self.rows = []
        for label_set in self.sets:
            rows = label_set.found().nonzero().squeeze(1)
            if not len(rows):
                raise LabelError(f"{label_set.folder}: CP-SAT found no schedule for any problem")
            self.rows.append(rows)
        ranges = {tuple(s.config.generator["duration_range"]) for s in self.sets}
        if len(ranges) > 1:
            raise LabelError(f"the label sets' duration ranges differ: {sorted(ranges)}")
        self.duration_range = ranges.pop()
        template = self.sets[0].chunks[0]
        self.keys = [k for k in template.keys() if k not in LABEL_KEYS] + [SCHEDULE_KEY]
        self.current = 0
        self.rng = torch.Generator()
        self.reseed(seed)

    @property
    def labels(self) -> LabelSet:
        """The label set the next batch comes from."""
        return self.sets[self.current]

    def pick_set(self, seed: int) -> int:
        """Index of the label set of the step seeded with ``seed``."""
        if len(self.sets) == 1:
            return 0
        sequence = np.random.SeedSequence(int(seed), spawn_key=(SET_STREAM,))
        return int(np.random.default_rng(sequence).integers(len(self.sets)))

    def reseed(self, seed: int | None) -> None:
        seed = int(torch.randint(0, 2**62, (1,))) if seed is None else int(seed)
        self.rng.manual_seed(seed)
        self.current = self.pick_set(seed)

    def select(self, seed: int | None) -> None:
        """Draw from the set of step seed ``seed`` (the draws keep their own seed)."""
        if seed is not None:
            self.current = self.pick_set(int(seed))

    def __call__(self, batch_size: int, device: torch.device | str = "cpu") -> TensorDict:
        rows = self.rows[self.current]
        count = len(rows)
        if batch_size <= count:
            pick = torch.randperm(count, generator=self.rng)[:batch_size]
        else:
            pick = torch.randint(count, (batch_size,), generator=self.rng)
        return self.labels.gather(rows[pick]).select(*self.keys).to(device)

    def batch(self, specs: list, device: torch.device | str = "cpu") -> TensorDict:
        """The empty batch (the env's template); a label set draws only its own problems."""
        if specs:
            raise ValueError("a label set holds its own problems; it batches no others")
        return self.labels.gather(self.rows[self.current][:0]).select(*self.keys).to(device)


class LabelPolicy:
    """Plays each problem's labelled ``schedule`` (the imitation collector's rollout policy)."""

    def __call__(self, td: TensorDictBase, **kwargs) -> TensorDictBase:
        td["action"] = td[SCHEDULE_KEY].clone()
        return td
