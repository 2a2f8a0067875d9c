"""The training data source: a torchrl collector of ``K`` episodes of fresh problems per batch.

:class:`EpisodeCollector` is a :class:`torchrl.collectors.BaseCollector` over the training
:class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` (``B`` fresh problems per reset, each
repeated ``K`` times, rows ``b * K + k``). Each batch is one whole episode of every row,
``[B * K, R]``, seeded from ``(seed, step)`` so that a resumed run repeats an uninterrupted one.

A batch may be drawn as several *blocks* of problems, block ``j`` seeded from
``(seed, step, j)`` (problems, stochastic draws and sampling), and a process may start at any
block: under data-parallel training rank ``r`` collects blocks ``r * n .. r * n + n - 1``, so
the union of the ranks' batches is the batch one process draws with all the blocks. The
generator is told the step's seed after each block's reseed (``Generator.select``: a mixture
pins its component), so that every block of a step draws the same task range
and team (blocks are concatenated, so they must have one shape).

Why not torchrl's ``Collector``: it runs the policy under ``torch.no_grad`` and steps the env
frame by frame with its own seeding. The paper's policy gradient differentiates the
log-probabilities of the sampled schedules, so the rollout has to keep its graph (re-scoring
the episodes by teacher forcing would cost another forward pass per step), and exact resume
needs every batch seeded by its step. The rollout itself is torchrl's ``env.rollout``.
"""

from __future__ import annotations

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


class EpisodeCollector(BaseCollector):
    """Yields ``[blocks * B * K, R]`` batches of sampled episodes, one per training step.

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

    Attributes:
        step: batches yielded so far (the training step; set it to resume).
        seed_of_step: seed of the last batch's first block.
        reset_td: the reset observation the last batch started from (all its rows).
        started: ``time.perf_counter()`` when the last batch's collection began.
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
        super().__init__()
        self.env = env
        self.policy = policy
        self.num_samples = int(num_samples)
        self.steps = int(steps)
        self.seed = int(seed)
        self.grad = bool(grad)
        if blocks < 1 or first_block < 0:
            raise ValueError(f"need blocks >= 1 and first_block >= 0, got {blocks}, {first_block}")
        self.blocks, self.first_block = int(blocks), int(first_block)
        self.frames_per_batch = self.requested_frames_per_batch = (
            self.blocks * env.batch_size[0] * env.settings.rounds
        )
        self.total_frames = self.steps * self.frames_per_batch
        self.init_random_frames = 0
        self.step = 0
        self.seed_of_step = block_seed(self.seed, 0, self.first_block)
        self.reset_td: TensorDictBase | None = None
        self.started = time.perf_counter()
        self._sampler = torch.Generator(device=env.device)

    def next_batch(self) -> TensorDictBase:
        """Collect the episodes of step ``self.step + 1`` (and advance ``step``)."""
        step = self.step + 1
        self.started = time.perf_counter()
        resets, batches = [], []
        for block in range(self.first_block, self.first_block + self.blocks):
            seed = block_seed(self.seed, step, block)
            self.env.set_seed(seed)
            # a mixture: every block of the step draws one component
            self.env.generator.select(step_seed(self.seed, step))
            self._sampler.manual_seed(seed)
            resets.append(self.env.reset())
            with torch.set_grad_enabled(self.grad):
                batches.append(
                    rollout(
                        self.env, self.policy, resets[-1], "sample", self._sampler, self.num_samples
                    )
                )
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
