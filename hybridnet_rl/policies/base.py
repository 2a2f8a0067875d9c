"""The learned policies' base class (:class:`SchedulingPolicy`, which owns the decode loop) and
their registry (:func:`register_policy`, :data:`POLICIES`).

A policy is an ``nn.Module`` with two halves: :meth:`~SchedulingPolicy.encode` maps the observed
problem tensors to embeddings once per round, and :meth:`~SchedulingPolicy.decode` builds whole
schedules from them (sampling, greedily, or scoring given schedules by teacher forcing).
``policy(td, decode=...)`` writes ``action [B, N, 2]``, ``sample_log_prob``, ``log_prob_agent``,
``log_prob_task`` and ``entropy`` ``[B]`` into ``td``, like a solver writes ``action``;
:meth:`~SchedulingPolicy.make_actor` wraps the same parameters as a torchrl ``ProbabilisticActor``.
"""

from __future__ import annotations

import abc
import functools
import inspect
from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import Tensor, nn
from torchrl.modules import ProbabilisticActor

from hybridnet_rl.constants import SCENARIO_SCALE
from hybridnet_rl.policies.actor import make_actor
from hybridnet_rl.policies.decoding import (
    DeadlineMask,
    Decoded,
    PickLog,
    StepNoise,
    best_of,
    block_steps,
    check_forced,
    check_scenarios,
    choose,
    deadline_limit,
    decode_state,
    get_decode_strategy,
)
from hybridnet_rl.policies.graph import OBS_KEYS
from hybridnet_rl.policies.hetgat import HetGATEncoder
from hybridnet_rl.policies.learning import LEARNING_OBS_KEYS, learning_observation
from hybridnet_rl.problem.partial import PartialSchedule
from hybridnet_rl.registry import name_registry

#: Samples per problem of ``best_of_k`` unless told otherwise (the paper evaluates 8 and 16).
DEFAULT_NUM_SAMPLES = 16
DEFAULT_MAX_ROWS = 4096


def _records_config(init: Callable) -> Callable:
    """Wrap a policy constructor so that its named arguments, defaults included, join
    ``self.config`` (``**kwargs`` it forwards are recorded by the constructor they reach)."""
    signature = inspect.signature(init)
    named = [
        name
        for name, param in list(signature.parameters.items())[1:]
        if param.kind not in (param.VAR_POSITIONAL, param.VAR_KEYWORD)
    ]

    @functools.wraps(init)
    def wrapper(self, *args, **kwargs) -> None:
        bound = signature.bind(self, *args, **kwargs)
        bound.apply_defaults()
        init(self, *args, **kwargs)
        inner = getattr(self, "config", {})
        self.config = {**{name: bound.arguments[name] for name in named}, **inner}

    return wrapper


class SchedulingPolicy(nn.Module, abc.ABC):
    """Base class of HybridNet and the step-based HetGAT scheduler: the decode loop.

    A schedule is decoded in ``N`` steps (see :mod:`~hybridnet_rl.policies.decoding`): pick an
    agent from :meth:`agent_logits`, then one of its eligible tasks from :meth:`task_logits`,
    then :meth:`advance` the policy's own decoder state and place the pair on the
    :class:`~hybridnet_rl.problem.partial.PartialSchedule`.

    Args:
        hidden_dim: per-head hidden size of the HetGAT encoder (paper: 64).
        num_heads: encoder attention heads (paper: 8; reference code: 4).
        num_layers: encoder layers (paper: 3).
        deadline_mask: also mask (agent, task) pairs that would miss a deadline or the horizon
            under the estimated durations (an ablation; off in the paper).
        num_samples: default ``K`` of ``best_of_k``.
        scale_invariant: graph features that do not grow with the task count and do not change
            when every time is scaled (:func:`~hybridnet_rl.policies.graph.build_graph`); a
            checkpoint recorded without the key was trained without them.
        dynamic_features: also score each pick on the partial schedule's times under the
            estimated durations, in mean durations (see the subclass); a checkpoint recorded
            without the key was trained without them.
        assignment_features: also score each task on the chosen agent by what the assignment
            costs the schedule: its finish beyond the earliest finish any agent could give it,
            and beyond the current makespan (see the subclass); a checkpoint recorded without
            the key was trained without them.

    Subclasses are registered by :func:`register_policy` (which sets ``name``) and set
    ``enc_keys`` (the names of :meth:`encode`'s outputs).
    ``self.config`` holds the constructor's keyword arguments, defaults included, for
    checkpoints: every constructor in the hierarchy records its own named arguments.
    """

    name: str = "policy"
    enc_keys: tuple[str, ...] = ()
    #: Rows decoded at once (larger batches are decoded in chunks); not part of the config.
    max_rows: int = DEFAULT_MAX_ROWS

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "__init__" in cls.__dict__:
            cls.__init__ = _records_config(cls.__init__)

    @_records_config
    def __init__(
        self,
        hidden_dim: int = 64,
        num_heads: int = 8,
        num_layers: int = 3,
        deadline_mask: bool = False,
        num_samples: int = DEFAULT_NUM_SAMPLES,
        scale_invariant: bool = False,
        dynamic_features: bool = False,
        assignment_features: bool = False,
        learning_features: bool = False,
    ) -> None:
        super().__init__()
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        self.hidden_dim, self.num_heads, self.num_layers = hidden_dim, num_heads, num_layers
        self.deadline_mask = deadline_mask
        self.num_samples = num_samples
        self.scale_invariant = bool(scale_invariant)
        self.dynamic_features = bool(dynamic_features)
        self.assignment_features = bool(assignment_features)
        self.learning_features = bool(learning_features)
        #: Rounds to plan for when an observation has no ``rounds_left`` (its ``round``
        #: counts from 0); set by whoever runs the policy, not part of the config.
        self.plan_rounds: int | None = None

    def make_encoder(self, out_dim: int) -> HetGATEncoder:
        """The HetGAT encoder with this policy's sizes and ``out_dim`` outputs per node."""
        return HetGATEncoder(self.hidden_dim, out_dim, self.num_heads, self.num_layers)

    @abc.abstractmethod
    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Embeddings (``enc_keys`` -> tensors with leading dim ``B``) of a batch."""

    @abc.abstractmethod
    def start_decoding(self, obs: dict, enc: dict, state: PartialSchedule) -> dict:
        """The decoder state (``carry``) before the first pick; the hooks below update it."""

    @abc.abstractmethod
    def agent_logits(self, carry: dict, state: PartialSchedule) -> Tensor:
        """``[R, M]`` scores of the agents for the next pick."""

    @abc.abstractmethod
    def task_logits(self, carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        """``[R, N]`` scores of the tasks for the picked ``agent`` ``[R]``."""

    @abc.abstractmethod
    def advance(self, carry: dict, state: PartialSchedule, task: Tensor, agent: Tensor) -> None:
        """Update ``carry`` for the pair picked in the ``state.active`` rows, before
        ``state`` places it."""

    def decode(
        self,
        obs: dict[str, torch.Tensor],
        enc: dict[str, torch.Tensor],
        mode: str,
        action: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Decoded:
        """Decode one schedule per row: ``mode`` is ``sample``, ``greedy`` or ``teacher``
        (score the given ``action``).

        Rows are decoded in chunks of at most ``max_rows``: the per-step tensors of a chunk stay
        cache-sized (decoding 25,600 rows at once is about 3x slower per row than in chunks of
        4,096).
        """
        rows = obs["task_mask"].shape[0]
        if rows > self.max_rows:
            parts = []
            for lo in range(0, rows, self.max_rows):
                part = slice(lo, lo + self.max_rows)
                chunk = None if action is None else action[part]
                obs_part = {k: v[part] for k, v in obs.items()}
                enc_part = {k: v[part] for k, v in enc.items()}
                parts.append(self.decode(obs_part, enc_part, mode, chunk, generator))
            return Decoded.cat(parts)
        timed = self.deadline_mask or self.dynamic_features or self.assignment_features
        state = decode_state(obs, timed=timed)
        n, m = state.task_mask.shape[1], state.agent_mask.shape[1]
        forced = check_forced(action, state) if mode == "teacher" else None
        if forced is not None:  # rows that are done are forced to (0, 0), which nothing reads
            forced_task = forced[..., 0].clamp(min=0).unbind(1)
            forced_agent = forced[..., 1].clamp(min=0).unbind(1)
        deadline = DeadlineMask(state, deadline_limit(obs)) if self.deadline_mask else None
        carry = self.start_decoding(obs, enc, state)
        noise = (
            StepNoise(rows, (m, n), n, obs["estimated_durations"], generator)
            if mode == "sample"
            else None
        )
        like = obs["estimated_durations"].new_zeros(rows)
        log = PickLog(like, state.agent_mask, block_steps(rows, n + m, n))
        steps = torch.arange(n, device=like.device).unsqueeze(-1)
        active_at = steps < state.num_tasks  # state.active of every step
        done_at = (~active_at).unsqueeze(-1).unbind(0)  # [R, 1] per step
        active_at = active_at.unbind(0)
        agent_closed = ~state.agent_mask
        agent_base = state.rows * m
        for step in range(n):
            active = active_at[step]
            noise_agent, noise_task = noise.next() if noise is not None else (None, None)
            f_agent = forced_agent[step] if forced is not None else None
            f_task = forced_task[step] if forced is not None else None
            eligible = state.eligible(done_at[step])
            if deadline is None:
                # some task is always eligible, so the agent mask is the real agents
                agent_ok, closed = None, agent_closed
            else:
                task_ok, agent_ok = deadline.pairs(eligible)  # [R, M, N], [R, M]
                closed = ~agent_ok
            logits = self.agent_logits(carry, state)
            lpa = torch.log_softmax(logits.masked_fill(closed, float("-inf")), -1)
            agent, pa = choose(lpa, mode, noise_agent, f_agent)
            logits = self.task_logits(carry, state, agent)
            if deadline is not None:
                task_open = task_ok.flatten(0, 1).index_select(0, agent_base + agent)
            elif forced is not None:  # a forced agent may be one the mask closes
                task_open = eligible & state.agent_mask.gather(1, agent.unsqueeze(-1))
            else:
                task_open = eligible
            lpt = torch.log_softmax(torch.where(task_open, logits, float("-inf")), -1)
            task, pt = choose(lpt, mode, noise_task, f_task)
            log.add(active, (lpa, pa, agent_ok, agent), (lpt, pt, task_open, task))
            self.advance(carry, state, task, agent)
            state.place(task, agent, active)
        lp_a, lp_t, ent = log.result()
        if mode == "sample" and not bool(torch.isfinite(lp_a + lp_t).all()):
            # multinomial refused such probabilities; argmax(p / q) would pick silently
            raise RuntimeError("sampling from probabilities that hold nan or inf")
        return Decoded(state.action, lp_a, lp_t, ent)

    @property
    def obs_keys(self) -> tuple[str, ...]:
        """The keys of :meth:`observe`'s output."""
        return OBS_KEYS + (LEARNING_OBS_KEYS if self.learning_features else ())

    def observe(self, td: TensorDict) -> dict[str, torch.Tensor]:
        """The observable tensors of a problem batch (never the true ``durations``); with
        ``learning_features`` also the learning curves and ``rounds_left`` (``td``'s own, else
        ``plan_rounds - round``, at least 1)."""
        missing = [key for key in OBS_KEYS if key not in td.keys()]
        if missing:
            raise KeyError(f"problem batch lacks observation keys {missing}")
        obs = {key: td[key] for key in OBS_KEYS}
        if self.learning_features:
            obs.update(learning_observation(td, self.plan_rounds))
        return obs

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
        return self._rollout(td, mode, num_samples, generator)[1]

    def _rollout(
        self, td: TensorDict, mode: str, num_samples: int, generator: torch.Generator | None
    ) -> tuple[dict[str, torch.Tensor], Decoded]:
        """:meth:`rollout`, and the observations of its rows."""
        obs = self.observe(td)
        enc = self.encode(obs)
        if num_samples > 1:
            obs = {k: v.repeat_interleave(num_samples, 0) for k, v in obs.items()}
            enc = {k: v.repeat_interleave(num_samples, 0) for k, v in enc.items()}
        return obs, self.decode(obs, enc, mode, generator=generator)

    def forward(
        self,
        td: TensorDict,
        decode: str = "sample",
        num_samples: int | None = None,
        generator: torch.Generator | None = None,
        semantics: str = "exact",
        scenarios: int = 0,
        scenario_scale: float = SCENARIO_SCALE,
    ) -> TensorDict:
        """Schedule every problem of ``td`` and write the policy keys into it.

        Args:
            td: problem batch.
            decode: ``sample``, ``greedy`` or ``best_of_k`` (``K`` samples per problem in one
                batched pass, the best kept by the evaluator under the estimated durations).
            num_samples: ``K`` of ``best_of_k`` (default ``self.num_samples``).
            generator: random generator of the sampling.
            semantics: the run's semantics (``RunSettings.semantics``), under which
                ``best_of_k`` ranks its samples; the policy keeps no copy of its own.
            scenarios, scenario_scale: ``best_of_k`` ranks by feasibility over this many draws
                of the estimator's noise (see :func:`~hybridnet_rl.policies.decoding.best_of`;
                0: under the estimates alone), drawn from ``generator``.
        """
        strategy = get_decode_strategy(decode)
        check_scenarios(scenarios, scenario_scale, decode)
        if strategy.ranked:
            k = self.num_samples if num_samples is None else num_samples
            obs, out = self._rollout(td, strategy.mode, k, generator)
            file_durations = td.get("file_durations", None)
            if file_durations is not None:
                file_durations = file_durations.repeat_interleave(k, 0)
            pick = best_of(
                obs, out, k, semantics, file_durations, scenarios, scenario_scale, generator
            )
            out = out.index(pick)
        else:
            out = self.rollout(td, strategy.mode, 1, generator)
        return out.write(td)

    def make_actor(self) -> ProbabilisticActor:
        """A torchrl ``ProbabilisticActor`` sharing this policy's parameters (see ``actor``)."""
        return make_actor(self)


#: Every policy by name (:func:`register_policy`); :func:`~hybridnet_rl.policies.get_policy`
#: builds one, and checkpoints record and load a policy by its name.
POLICIES: dict[str, type[SchedulingPolicy]] = {}


#: Class decorator: ``@register_policy("NAME")`` makes a policy available by ``NAME`` (and sets
#: its ``name``).
register_policy: Callable[[str], Callable[[type[SchedulingPolicy]], type[SchedulingPolicy]]] = (
    name_registry(POLICIES, "policy")
)
