"""The training data sources: one batch per step, drawn as blocks seeded by ``(seed, step)``.

:class:`StepCollector` is a :class:`torchrl.collectors.BaseCollector` that owns what every
training algorithm's data shares: the step count, the seeding, the blocks and their
concatenation. Each batch is ``[rows, R]`` (rows problem-major, ``b * K + k``; one column per
round) with the schedules as ``action`` and the rounds' ``("next", "reward")``, ``("next",
"feasible")`` and ``("next", "makespan")``. A subclass says how one block is drawn
(:meth:`StepCollector.block`):

* :class:`EpisodeCollector` rolls out ``K`` episodes of fresh problems through the training
  :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` (``B`` fresh problems per reset, each
  repeated ``K`` times);
* :class:`~hybridnet_rl.trainers.imitation.LabelCollector` draws labelled problems and scores
  their labels as the env would.

A batch may be drawn as several *blocks* of problems, block ``j`` seeded from
``(seed, step, j)`` (problems, stochastic draws and sampling), and a process may start at any
block: under data-parallel training rank ``r`` collects blocks ``r * n .. r * n + n - 1``, so
the union of the ranks' batches is the batch one process draws with all the blocks. Every
block of a step is also told the step's seed (a mixture or a list of label sets pins its
component with it), so that every block of a step draws the same task range and team (blocks
are concatenated, so they must have one shape). A resumed run repeats an uninterrupted one.

Why not torchrl's ``Collector``: it runs the policy under ``torch.no_grad`` and steps the env
frame by frame with its own seeding. The paper's policy gradient differentiates the
log-probabilities of the sampled schedules, so the rollout has to keep its graph (re-scoring
the episodes by teacher forcing would cost another forward pass per step), and exact resume
needs every batch seeded by its step. The rollout itself is torchrl's ``env.rollout``.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Iterator

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector

from hybridnet_rl.envs import MultiRoundSchedulingEnv
from hybridnet_rl.trainers.rollout import rollout


def step_seed(seed: int, step: int) -> int:
    """Seed of training step ``step`` (independent streams per step, 32 bits)."""
    return int(np.random.SeedSequence([seed, step]).generate_state(1)[0])


def block_seed(seed: int, step: int, block: int) -> int:
    """Seed of block ``block`` of step ``step`` (block 0: :func:`step_seed`, as unblocked runs)."""
    if block == 0:
        return step_seed(seed, step)
    return int(np.random.SeedSequence([seed, step, block]).generate_state(1)[0])


class StepCollector(BaseCollector, abc.ABC):
    """Yields one batch per training step, ``blocks`` blocks of ``rows`` rows of ``rounds``
    rounds each, block ``j`` of step ``t`` seeded with :func:`block_seed` ``(seed, t, j)``.

    Args:
        rows: rows of one block (problems times episodes per problem).
        rounds: rounds per row (columns of the batch).
        num_samples: ``K``, episodes per problem (rows ``b * K + k``).
        steps: batches in total (the collector stops after step ``steps``).
        seed: seed of every batch.
        blocks: blocks per batch (drawn one after another).
        first_block: index of the first block (a data-parallel rank's offset).

    Attributes:
        env: the env the episodes are rolled out in (``None``: the batch is built without one).
        step: batches yielded so far (the training step; set it to resume).
        seed_of_step: seed of the last batch's first block.
        reset_td: the observation the last batch started from (all its rows, ``[rows]``).
        started: ``time.perf_counter()`` when the last batch's collection began.
    """

    env: MultiRoundSchedulingEnv | None = None

    def __init__(
        self,
        rows: int,
        rounds: int,
        num_samples: int,
        steps: int,
        seed: int = 0,
        blocks: int = 1,
        first_block: int = 0,
    ) -> None:
        super().__init__()
        self.num_samples = int(num_samples)
        self.steps = int(steps)
        self.seed = int(seed)
        if blocks < 1 or first_block < 0:
            raise ValueError(f"need blocks >= 1 and first_block >= 0, got {blocks}, {first_block}")
        self.blocks, self.first_block = int(blocks), int(first_block)
        self.frames_per_batch = self.requested_frames_per_batch = self.blocks * rows * rounds
        self.total_frames = self.steps * self.frames_per_batch
        self.init_random_frames = 0
        self.step = 0
        self.seed_of_step = block_seed(self.seed, 0, self.first_block)
        self.reset_td: TensorDictBase | None = None
        self.started = time.perf_counter()

    @abc.abstractmethod
    def block(self, seed: int, of_step: int) -> tuple[TensorDictBase, TensorDictBase]:
        """Block seeded with ``seed`` of the step seeded with ``of_step`` (:func:`step_seed`,
        the same for every block of the step): its start observation ``[rows]`` and its batch
        ``[rows, rounds]``."""

    def next_batch(self) -> TensorDictBase:
        """Collect the batch of step ``self.step + 1`` (and advance ``step``)."""
        step = self.step + 1
        self.started = time.perf_counter()
        resets, batches = [], []
        for block in range(self.first_block, self.first_block + self.blocks):
            seeds = block_seed(self.seed, step, block), step_seed(self.seed, step)
            reset, batch = self.block(*seeds)
            resets.append(reset)
            batches.append(batch)
        self.seed_of_step = block_seed(self.seed, step, self.first_block)
        self.reset_td, batch = _cat(resets), _cat(batches)
        self.step = step
        return batch

    def iterator(self) -> Iterator[TensorDictBase]:
        while self.step < self.steps:
            yield self.next_batch()

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        self.seed = int(seed)
        return self.seed

    def shutdown(self, *args, **kwargs) -> None:
        """Nothing runs in the background."""

    def state_dict(self) -> dict:
        return {"step": self.step, "seed": self.seed}

    def load_state_dict(self, state_dict: dict, **kwargs) -> None:
        self.step = int(state_dict["step"])
        self.seed = int(state_dict.get("seed", self.seed))


class EpisodeCollector(StepCollector):
    """Yields ``[blocks * B * K, R]`` batches of sampled episodes of fresh problems.

    Args:
        env: the training env of one block (``B * K`` rows per reset, see
            :func:`~hybridnet_rl.trainers.rollout.training_env`).
        policy: the policy that samples (a tensordict module writing ``action`` etc.).
        num_samples: ``K``, episodes per problem.
        steps: batches in total (the collector stops after step ``steps``).
        seed: seed of every batch's problems, stochastic draws and sampling.
        grad: keep the rollout's graph (needed by the policy-gradient loss).
        blocks: blocks of ``B`` problems per batch (rolled out one after another).
        first_block: index of the first block (a data-parallel rank's offset).
    """

    def __init__(
        self,
        env: MultiRoundSchedulingEnv,
        policy: torch.nn.Module,
        num_samples: int,
        steps: int,
        seed: int = 0,
        grad: bool = True,
        blocks: int = 1,
        first_block: int = 0,
    ) -> None:
        super().__init__(
            env.batch_size[0], env.settings.rounds, num_samples, steps, seed, blocks, first_block
        )
        self.env = env
        self.policy = policy
        self.grad = bool(grad)
        self._sampler = torch.Generator(device=env.device)

    def block(self, seed: int, of_step: int) -> tuple[TensorDictBase, TensorDictBase]:
        self.env.set_seed(seed)
        # a mixture: every block of the step draws one component
        self.env.generator.select(of_step)
        self._sampler.manual_seed(seed)
        reset = self.env.reset()
        with torch.set_grad_enabled(self.grad):
            episodes = rollout(
                self.env, self.policy, reset, "sample", self._sampler, self.num_samples
            )
        return reset, episodes


def _cat(parts: list[TensorDictBase]) -> TensorDictBase:
    if len(parts) == 1:
        return parts[0]
    shapes = {part["task_mask"].shape[-1] for part in parts}
    if len(shapes) > 1:
        raise ValueError(
            f"blocks of one step were padded to different task counts {sorted(shapes)}; "
            "draw the step in one block or use a generator with a fixed task count"
        )
    return torch.cat(parts, dim=0)
