"""Common interface of the learned scheduling policies.

A policy is an ``nn.Module`` with two halves: :meth:`~SchedulingPolicy.encode` maps the observed
problem tensors to embeddings once per round, and :meth:`~SchedulingPolicy.decode` builds whole
schedules from them (sampling, greedily, or scoring given schedules by teacher forcing).
``policy(td, decode=...)`` writes ``action [B, N, 2]``, ``sample_log_prob``, ``log_prob_agent``,
``log_prob_task`` and ``entropy`` ``[B]`` into ``td``, like a solver writes ``action``;
:meth:`~SchedulingPolicy.make_actor` wraps the same parameters as a torchrl ``ProbabilisticActor``.
"""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.modules import ProbabilisticActor

from hybridnet_rl.policies.actor import make_actor
from hybridnet_rl.policies.decoding import Decoded, best_of
from hybridnet_rl.policies.graph import OBS_KEYS

DECODE_STRATEGIES: tuple[str, ...] = ("sample", "greedy", "best_of_k")
#: Samples per problem of ``best_of_k`` unless told otherwise (the paper evaluates 8 and 16).
DEFAULT_NUM_SAMPLES = 16
DEFAULT_MAX_ROWS = 4096


class SchedulingPolicy(nn.Module, abc.ABC):
    """Base class of HybridNet and the step-based HetGAT scheduler.

    Args:
        deadline_mask: also mask (agent, task) pairs that would miss a deadline or the horizon
            under the estimated durations (an ablation; off in the paper).
        semantics: evaluator semantics used to rank ``best_of_k`` samples.
        num_samples: default ``K`` of ``best_of_k``.
        max_rows: rows decoded at once (larger batches are decoded in chunks).

    Subclasses set ``name``, ``enc_keys`` (the names of :meth:`encode`'s outputs) and
    ``self.config`` (their constructor keyword arguments, for checkpoints).
    """

    name: str = "policy"
    enc_keys: tuple[str, ...] = ()

    def __init__(
        self,
        deadline_mask: bool = False,
        semantics: str = "exact",
        num_samples: int = DEFAULT_NUM_SAMPLES,
        max_rows: int = DEFAULT_MAX_ROWS,
    ) -> None:
        super().__init__()
        if num_samples < 1 or max_rows < 1:
            raise ValueError(
                f"num_samples and max_rows must be >= 1, got {num_samples}, {max_rows}"
            )
        self.deadline_mask = deadline_mask
        self.semantics = semantics
        self.num_samples = num_samples
        self.max_rows = max_rows
        self.config: dict = {}

    @abc.abstractmethod
    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Embeddings (``enc_keys`` -> tensors with leading dim ``B``) of a batch."""

    @abc.abstractmethod
    def decode_rows(
        self,
        obs: dict[str, torch.Tensor],
        enc: dict[str, torch.Tensor],
        mode: str,
        action: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Decoded:
        """Decode one schedule per row: ``mode`` is ``sample``, ``greedy`` or ``teacher``."""

    def decode(
        self,
        obs: dict[str, torch.Tensor],
        enc: dict[str, torch.Tensor],
        mode: str,
        action: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Decoded:
        """:meth:`decode_rows` in chunks of at most ``max_rows`` rows.

        The per-step tensors of a chunk stay cache-sized: decoding 25,600 rows at once is
        about 3x slower per row than in chunks of 4,096.
        """
        rows = obs["task_mask"].shape[0]
        if rows <= self.max_rows:
            return self.decode_rows(obs, enc, mode, action, generator)
        parts = []
        for lo in range(0, rows, self.max_rows):
            part = slice(lo, lo + self.max_rows)
            parts.append(
                self.decode_rows(
                    {k: v[part] for k, v in obs.items()},
                    {k: v[part] for k, v in enc.items()},
                    mode,
                    None if action is None else action[part],
                    generator,
                )
            )
        fields = zip(*(vars(p).values() for p in parts), strict=True)
        return Decoded(*(torch.cat(ts) for ts in fields))

    @staticmethod
    def observe(td: TensorDict) -> dict[str, torch.Tensor]:
        """The observable tensors of a problem batch (never the true ``durations``)."""
        missing = [key for key in OBS_KEYS if key not in td.keys()]
        if missing:
            raise KeyError(f"problem batch lacks observation keys {missing}")
        return {key: td[key] for key in OBS_KEYS}

    def rollout(
        self,
        td: TensorDict,
        mode: str = "sample",
        num_samples: int = 1,
        generator: torch.Generator | None = None,
    ) -> Decoded:
        """Encode once per problem and decode ``num_samples`` schedules for each.

        Rows are problem-major: row ``b * num_samples + k`` is sample ``k`` of problem ``b``.
        """
        obs = self.observe(td)
        enc = self.encode(obs)
        if num_samples > 1:
            obs = {k: v.repeat_interleave(num_samples, 0) for k, v in obs.items()}
            enc = {k: v.repeat_interleave(num_samples, 0) for k, v in enc.items()}
        return self.decode(obs, enc, mode, generator=generator)

    def forward(
        self,
        td: TensorDict,
        decode: str = "sample",
        num_samples: int | None = None,
        generator: torch.Generator | None = None,
    ) -> TensorDict:
        """Schedule every problem of ``td`` and write the policy keys into it.

        Args:
            td: problem batch.
            decode: ``sample``, ``greedy`` or ``best_of_k`` (``K`` samples per problem in one
                batched pass, the best kept by the evaluator under the estimated durations).
            num_samples: ``K`` of ``best_of_k`` (default ``self.num_samples``).
            generator: random generator of the sampling.
        """
        if decode not in DECODE_STRATEGIES:
            raise ValueError(f"decode must be one of {DECODE_STRATEGIES}, got {decode!r}")
        if decode == "best_of_k":
            k = self.num_samples if num_samples is None else num_samples
            out = self.rollout(td, "sample", k, generator)
            obs = {key: v.repeat_interleave(k, 0) for key, v in self.observe(td).items()}
            file_durations = td.get("file_durations", None)
            if file_durations is not None:
                file_durations = file_durations.repeat_interleave(k, 0)
            out = out.index(best_of(obs, out, k, self.semantics, file_durations))
        else:
            out = self.rollout(td, decode, 1, generator)
        td["action"] = out.action
        td["sample_log_prob"] = out.log_prob
        td["log_prob_agent"] = out.log_prob_agent
        td["log_prob_task"] = out.log_prob_task
        td["entropy"] = out.entropy
        return td

    def make_actor(self) -> ProbabilisticActor:
        """A torchrl ``ProbabilisticActor`` sharing this policy's parameters (see ``actor``)."""
        return make_actor(self)
