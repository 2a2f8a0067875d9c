"""The data source of ``trainer.objective=imitation``: labelled problems with their labels.

:class:`LabelSampler` draws labelled problems (those where CP-SAT found a schedule) at random,
with the labelled schedule as one more key, ``schedule``. Several label sets (a size and team
curriculum of labels) take turns by step: each reseed picks one set, uniformly from a stream of
its own, and the batch comes from it alone, because a batch is padded to one task count and team
(see :mod:`hybridnet_rl.problem.mixture`).

:class:`LabelCollector` is the :class:`~hybridnet_rl.trainers.collector.StepCollector` of
imitation: each block draws its problems, builds their first observation and scores their labels
for one round with the env's own round (:mod:`hybridnet_rl.envs.rounds`, seeded as the env
would be), so the batch holds the labels as ``action`` with their reward, feasibility and
makespan; :class:`~hybridnet_rl.trainers.objectives.ImitationLoss` fits the policy to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from hybridnet_rl.envs import RESULT_KEYS, MultiRoundSchedulingEnv
from hybridnet_rl.envs.rounds import first_observation, play_round
from hybridnet_rl.labels import LABEL_KEYS, LabelError, LabelSet
from hybridnet_rl.trainers.collector import StepCollector

#: The label key that travels with the problems (the others stay in the label set).
SCHEDULE_KEY = "schedule"
#: Second word of the label-set choice's seed, so it never shares a stream with the draws.
SET_STREAM: int = 0x736574


def _label_set(labels: LabelSet | str | Path) -> LabelSet:
    return labels if isinstance(labels, LabelSet) else LabelSet(labels)


class LabelSampler:
    """Draws problems of one or more label sets that have a schedule, ``schedule`` included.

    A batch is drawn without replacement when the set is large enough, else with
    replacement; the draws follow :meth:`reseed` (the collector reseeds every block). With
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


class LabelCollector(StepCollector):
    """Yields ``[blocks * B, 1]`` batches of labelled problems, their labels as ``action``.

    Each block reseeds the sampler and the env's stream with the block's seed (as
    :class:`~hybridnet_rl.trainers.collector.EpisodeCollector` reseeds its env), draws ``B``
    labelled problems from the step's label set, builds their first observation (the estimator
    draws from that stream) and plays the labels for one round under ``env``'s settings
    (stochastic draws from the same stream). ``("next", ...)`` holds the round's results
    (:data:`~hybridnet_rl.envs.RESULT_KEYS`) and its ``reward``.

    Args:
        labels: a label folder or set, or a list of them (:class:`LabelSampler`).
        env: the run's env: its settings and duration range.
        num_problems: ``B``, labelled problems per block.
        steps: batches in total.
        seed: seed of every batch's draws.
        device: where the batch lives.
        blocks: blocks of ``B`` problems per batch.
        first_block: index of the first block (a data-parallel rank's offset).
    """

    def __init__(
        self,
        labels: LabelSet | str | Path | Sequence[LabelSet | str | Path],
        env: MultiRoundSchedulingEnv,
        num_problems: int,
        steps: int,
        seed: int = 0,
        device: torch.device | str = "cpu",
        blocks: int = 1,
        first_block: int = 0,
    ) -> None:
        super().__init__(num_problems, 1, 1, steps, seed, blocks, first_block)
        # reseeded by every block; seeded here so that building it draws nothing from torch
        self.sampler = LabelSampler(labels, seed)
        self.num_problems = int(num_problems)
        self.settings = env.settings
        self.duration_range = env.duration_range
        self.device = torch.device(device)
        # the env's stream of estimator and stochastic draws (a CPU generator, as the env's)
        self.rng = torch.Generator()

    def block(self, seed: int, of_step: int) -> tuple[TensorDictBase, TensorDictBase]:
        self.rng.manual_seed(seed)
        self.sampler.reseed(seed)
        # several label sets: every block of the step draws from one
        self.sampler.select(of_step)
        problems = self.sampler(self.num_problems, self.device)
        action = problems.pop(SCHEDULE_KEY)
        reset = first_observation(problems, self.settings, self.rng)
        result = play_round(reset, action, self.settings, self.rng, self.duration_range)
        after = result.select(*RESULT_KEYS)
        after["reward"] = result["reward"].unsqueeze(-1)
        batch = reset.clone(recurse=False)
        batch["action"] = action
        batch["next"] = after
        return reset, batch.unsqueeze(1)
