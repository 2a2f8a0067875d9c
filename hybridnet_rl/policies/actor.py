"""TorchRL integration: a policy as ``ProbabilisticActor(encoder module, schedule distribution)``.

The encoder ``TensorDictModule`` writes the policy's embeddings; the
``ProbabilisticTensorDictModule`` then builds a :class:`ScheduleDistribution` from them and the
observations. The distribution samples whole schedules (``sample_and_log_prob`` decodes once and
scores the same draw), returns the greedy schedule as its ``deterministic_sample``/``mode``, and
scores given schedules by teacher-forced decoding, so losses that call
``actor.get_dist(td).log_prob(td["action"])`` (``ClipPPOLoss``, ...) work unchanged.
``entropy()`` is the summed per-step entropy along the last decoded trajectory (the scored
action if ``log_prob`` was called, else a fresh sample).

The policy is registered once, as a submodule of the encoder module; the distribution holds a
plain reference to it, so functional parameter swaps (``params.to_module(actor)``) reach both.
"""

from __future__ import annotations

import math

import torch
import torch.distributions as D
from tensordict.nn import InteractionType, TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor

from hybridnet_rl.policies.decoding import LOG_PROB_KEY, Decoded


def _flatten(tensors: dict[str, torch.Tensor], batch_dims: int) -> dict[str, torch.Tensor]:
    return {k: v.reshape(-1, *v.shape[batch_dims:]) for k, v in tensors.items()}


class _Encoder(nn.Module):
    """``policy.encode`` with positional tensors in and out, for a ``TensorDictModule``."""

    def __init__(self, policy: nn.Module):
        super().__init__()
        self.policy = policy

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        obs = dict(zip(self.policy.obs_keys, tensors, strict=True))
        batch = obs["task_mask"].shape[:-1]
        enc = self.policy.encode(_flatten(obs, len(batch)))
        return tuple(enc[k].reshape(*batch, *enc[k].shape[1:]) for k in self.policy.enc_keys)


class ScheduleDistribution(D.Distribution):
    """Distribution over whole schedules ``[*batch, N, 2]`` of a scheduling policy.

    Args:
        policy: the :class:`~hybridnet_rl.policies.base.SchedulingPolicy` that decodes.
        **tensors: the observations (``OBS_KEYS``) and the policy's embeddings (``enc_keys``).
    """

    arg_constraints: dict = {}
    has_rsample = False

    def __init__(self, policy, **tensors: torch.Tensor):
        self.policy = policy
        mask = tensors["task_mask"]
        batch_shape = mask.shape[:-1]
        flat = _flatten(tensors, len(batch_shape))
        self._obs = {k: flat[k] for k in policy.obs_keys}
        self._enc = {k: flat[k] for k in policy.enc_keys}
        self._last: Decoded | None = None
        super().__init__(batch_shape, torch.Size([mask.shape[-1], 2]), validate_args=False)

    def _run(self, mode: str, extra=torch.Size(), action: torch.Tensor | None = None) -> Decoded:
        """Decode ``prod(extra)`` schedules per row (sample-major, as ``extra + batch_shape``)."""
        extra = torch.Size(extra)
        k = math.prod(extra)
        obs, enc = self._obs, self._enc
        if k != 1:
            obs = {key: v.repeat(k, *[1] * (v.dim() - 1)) for key, v in obs.items()}
            enc = {key: v.repeat(k, *[1] * (v.dim() - 1)) for key, v in enc.items()}
        flat_action = None if action is None else action.reshape(-1, *self.event_shape)
        out = self.policy.decode(obs, enc, mode, action=flat_action)
        shape = extra + self.batch_shape
        self._last = Decoded(
            out.action.view(*shape, *self.event_shape) if action is None else action,
            out.log_prob_agent.view(shape),
            out.log_prob_task.view(shape),
            out.entropy.view(shape),
        )
        return self._last

    def sample_and_log_prob(self, sample_shape=torch.Size()) -> tuple[torch.Tensor, torch.Tensor]:
        out = self._run("sample", sample_shape)
        return out.action, out.log_prob

    def sample(self, sample_shape=torch.Size()) -> torch.Tensor:
        return self._run("sample", sample_shape).action

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self._run("greedy").action

    @property
    def mode(self) -> torch.Tensor:
        return self.deterministic_sample

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        last = self._last
        # reuse the decode that produced this very tensor, unless it lacks a needed graph
        if last is not None and last.action is value:
            if last.log_prob.requires_grad or not torch.is_grad_enabled():
                return last.log_prob
        tail = self.batch_shape + self.event_shape
        extra = value.shape[: value.dim() - len(tail)]
        if value.dim() < len(tail) or value.shape[len(extra) :] != tail:
            raise ValueError(
                f"expected schedules of shape [..., {', '.join(map(str, tail))}], "
                f"got {list(value.shape)}"
            )
        return self._run("teacher", extra, value).log_prob

    def entropy(self) -> torch.Tensor:
        if self._last is None:
            self._run("sample")
        return self._last.entropy


def make_actor(policy) -> ProbabilisticActor:
    """Wrap ``policy`` as ``ProbabilisticActor(encoder module, ScheduleDistribution)``.

    Reads the observation keys, writes the embeddings, ``action`` and ``sample_log_prob``;
    samples by default (``set_interaction_type("deterministic")`` gives the greedy schedule).
    """
    encoder = TensorDictModule(
        _Encoder(policy), in_keys=list(policy.obs_keys), out_keys=list(policy.enc_keys)
    )
    keys = list(policy.obs_keys) + list(policy.enc_keys)
    return ProbabilisticActor(
        module=encoder,
        in_keys={k: k for k in keys},
        out_keys=["action"],
        distribution_class=ScheduleDistribution,
        distribution_kwargs={"policy": policy},
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
        default_interaction_type=InteractionType.RANDOM,
    )
