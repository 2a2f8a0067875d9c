"""The data source of ``trainer.objective=imitation``: labelled problems instead of fresh ones.

:class:`LabelSampler` follows the problem-generator protocol of
:class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` (``__call__``, ``batch``, ``reseed``,
``duration_range``), so the trainer's collector, seeding and resume work unchanged: each reset
draws labelled problems (those where CP-SAT found a schedule) at random, with the labelled
schedule as one more problem key, ``schedule``. :class:`LabelPolicy` is what the collector
rolls out: it plays that schedule, so the batch's reward, feasibility and makespan are the
labels' own, and :class:`~hybridnet_rl.trainers.objectives.ImitationLoss` fits the policy to it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from hybridnet_rl.labels import LABEL_KEYS, LabelError, LabelSet

#: The label key that travels with the problems (the others stay in the label set).
SCHEDULE_KEY = "schedule"


class LabelSampler:
    """Draws problems of a label set that have a schedule, ``schedule`` included.

    A batch is drawn without replacement when the set is large enough, else with
    replacement; the draws follow :meth:`reseed` (the collector reseeds every step).

    Args:
        labels: a complete :class:`~hybridnet_rl.labels.LabelSet` (or its folder).
        seed: seed of the draws.

    Raises:
        LabelError: no problem of the set has a schedule.
    """

    def __init__(self, labels: LabelSet | str, seed: int | None = None) -> None:
        self.labels = labels if isinstance(labels, LabelSet) else LabelSet(labels)
        self.rows = self.labels.found().nonzero().squeeze(1)
        if not len(self.rows):
            raise LabelError(f"{self.labels.folder}: CP-SAT found no schedule for any problem")
        template = self.labels.chunks[0]
        self.keys = [k for k in template.keys() if k not in LABEL_KEYS] + [SCHEDULE_KEY]
        self.duration_range = tuple(self.labels.config.generator["duration_range"])
        self.rng = torch.Generator()
        self.reseed(seed)

    def reseed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(torch.randint(0, 2**62, (1,))) if seed is None else int(seed))

    def __call__(self, batch_size: int, device: torch.device | str = "cpu") -> TensorDict:
        count = len(self.rows)
        if batch_size <= count:
            pick = torch.randperm(count, generator=self.rng)[:batch_size]
        else:
            pick = torch.randint(count, (batch_size,), generator=self.rng)
        return self.labels.gather(self.rows[pick]).select(*self.keys).to(device)

    def batch(self, specs: list, device: torch.device | str = "cpu") -> TensorDict:
        """The empty batch (the env's template); a label set draws only its own problems."""
        if specs:
            raise ValueError("a label set holds its own problems; it batches no others")
        return self.labels.gather(self.rows[:0]).select(*self.keys).to(device)


class LabelPolicy:
    """Plays each problem's labelled ``schedule`` (the imitation collector's rollout policy)."""

    def __call__(self, td: TensorDictBase, **kwargs) -> TensorDictBase:
        td["action"] = td[SCHEDULE_KEY].clone()
        return td
