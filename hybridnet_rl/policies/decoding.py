"""Decoding machinery shared by the policies: masks, the categorical picks, best-of-K selection.

A schedule is decoded in ``N`` steps over a batch of ``R`` rows (problems, or problems times
samples): pick an agent, then a task for it. A row with ``N_b < N`` real tasks is done after
``N_b`` steps; its remaining action rows are ``-1``.

Masks: padded agents are never selectable, padded and scheduled tasks never eligible, and a task
whose wait predecessors are not all scheduled is masked (so waits never close a cycle). If a row's
waits are themselves cyclic, nothing is eligible; every unscheduled task is then allowed and the
evaluator reports the cycle.

The optional deadline-aware mask (off by default, an ablation) uses the estimated durations and
the earliest finish ``f(i, a) = max(agent a free, waits of i ready) + d(i, a)``. It drops a pair
``(i, a)`` if ``i`` would miss its deadline or the horizon, or if some other unscheduled task that
can still make its limit could then make it on no agent (it needs ``a`` and ``a`` would be busy too
long). Waits of unscheduled tasks count only through their scheduled predecessors, so ``f`` is a
lower bound and only certain misses are masked. A row where no pair passes keeps the plain masks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from hybridnet_rl import step_kernels
from hybridnet_rl.constants import SCENARIO_SCALE
from hybridnet_rl.metrics import execution_value
from hybridnet_rl.problem.humans import estimate_durations
from hybridnet_rl.problem.partial import PartialSchedule
from hybridnet_rl.problem.schedule import evaluate_schedule


@dataclass(frozen=True)
class DecodeStrategy:
    """How a policy turns its step distributions into a run's schedule.

    Args:
        mode: the per-step decision rule of :data:`MODES` the decoder runs with.
        ranked: draw ``K`` schedules per problem and keep the best by the evaluator
            (:func:`best_of`); otherwise one schedule per problem.
    """

    mode: str
    ranked: bool = False


#: The one registry of decode strategies (``--decode``, ``trainer.validation.decodes``).
DECODE_STRATEGIES: dict[str, DecodeStrategy] = {
    "sample": DecodeStrategy("sample"),
    "greedy": DecodeStrategy("greedy"),
    "best_of_k": DecodeStrategy("sample", ranked=True),
}


def get_decode_strategy(name: str) -> DecodeStrategy:
    """The strategy registered as ``name`` (``ValueError``, one line, for an unknown one)."""
    if name not in DECODE_STRATEGIES:
        raise ValueError(f"decode must be one of {tuple(DECODE_STRATEGIES)}, got {name!r}")
    return DECODE_STRATEGIES[name]


INF = float("inf")
#: Key of the whole schedule's log-probability (torchrl's default ``log_prob_key``).
LOG_PROB_KEY = "sample_log_prob"


@dataclass
class Decoded:
    """Schedules decoded for ``R`` rows.

    Attributes:
        action: ``[R, N, 2]`` int64 ``(task, agent)`` pairs, padding rows ``-1``.
        log_prob_agent: ``[R]`` summed log-probabilities of the agent picks.
        log_prob_task: ``[R]`` summed log-probabilities of the task picks.
        entropy: ``[R]`` summed entropies of the per-step agent and task distributions (the chain
            rule estimate of the schedule entropy along this trajectory).
    """

    action: torch.Tensor
    log_prob_agent: torch.Tensor
    log_prob_task: torch.Tensor
    entropy: torch.Tensor

    @property
    def log_prob(self) -> torch.Tensor:
        return self.log_prob_agent + self.log_prob_task

    def index(self, rows: torch.Tensor) -> Decoded:
        return Decoded(*(t[rows] for t in vars(self).values()))

    @classmethod
    def cat(cls, parts: list[Decoded]) -> Decoded:
        """The rows of ``parts``, one after another."""
        fields = zip(*(vars(p).values() for p in parts), strict=True)
        return cls(*(torch.cat(ts) for ts in fields))

    def write(self, td: TensorDict) -> TensorDict:
        """Write ``action``, ``sample_log_prob``, ``log_prob_agent``, ``log_prob_task`` and
        ``entropy`` into ``td`` (rows = its batch) and return it."""
        td["action"] = self.action
        td[LOG_PROB_KEY] = self.log_prob
        td["log_prob_agent"] = self.log_prob_agent
        td["log_prob_task"] = self.log_prob_task
        td["entropy"] = self.entropy
        return td


#: Elements of one block of the per-step records and the sampling noise (8 MB in float32): the
#: records of a whole decode at K = 16 and N = 200, a few steps of 4,096 rows.
BLOCK_ELEMENTS = 1 << 21
#: Elements per step from which the records are summed at every step: there the memory passes
#: of stacking them cost more than the operations that blocks save.
STEP_ELEMENTS = 1 << 15


def block_steps(rows: int, width: int, steps: int) -> int:
    """Steps per block when each step records ``rows x width`` elements."""
    if rows * width >= STEP_ELEMENTS:
        return 1
    return max(1, min(steps, BLOCK_ELEMENTS // max(rows * width, 1)))


class StepNoise:
    """The ``Exp(1)`` noise of the sampling picks, drawn for a block of steps at a time.

    ``torch.multinomial(p, 1)`` draws ``q ~ Exp(1)`` in ``p``'s shape and returns
    ``argmax(p / q)``. On the CPU the draws of a tensor are sequential in the generator, so
    drawing the agent and then the task noise of every step of a block in one call (in that
    order) takes the numbers one call per pick would have: the picks are those of
    ``multinomial``, bit for bit. Other devices' generators advance by call, not by number, so
    there each pick draws its own noise, as ``multinomial`` did.

    Args:
        rows: ``R``.
        widths: the choices of each pick of a step (``M`` agents, ``N`` tasks).
        steps: steps of the decode.
        like: a tensor of the logits' dtype and device.
        generator: the sampling's random generator (``None``: torch's default one).
    """

    def __init__(
        self,
        rows: int,
        widths: tuple[int, ...],
        steps: int,
        like: torch.Tensor,
        generator: torch.Generator | None,
    ) -> None:
        self.rows, self.widths, self.left = rows, widths, steps
        self.like, self.generator = like, generator
        self.per_pick = like.device.type != "cpu"
        self.block = block_steps(rows, sum(widths), steps)
        self._queue: list[tuple[torch.Tensor, ...]] = []

    def _draw(self, *shape: int) -> torch.Tensor:
        return self.like.new_empty(shape).exponential_(generator=self.generator)

    def next(self) -> tuple[torch.Tensor, ...]:
        """One ``[R, width]`` noise tensor per pick of the next step."""
        if self.per_pick:
            return tuple(self._draw(self.rows, w) for w in self.widths)
        if not self._queue:
            count = min(self.block, self.left)
            self.left -= count
            sizes = [self.rows * w for w in self.widths]
            self._queue = [
                tuple(
                    part.view(self.rows, w)
                    for part, w in zip(row.split(sizes), self.widths, strict=True)
                )
                for row in self._draw(count, sum(sizes)).unbind(0)
            ][::-1]
        return self._queue.pop()


def choose(
    logp: torch.Tensor, mode: str, noise: torch.Tensor | None, forced: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One categorical decision per row from masked log-probabilities ``logp`` ``[R, C]``: a
    sample (``multinomial``'s, given its ``noise``), the mode, or the ``forced`` choice; and
    the probabilities where sampling computed them."""
    if mode not in _CHOICES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return _CHOICES[mode](logp, noise, forced)


def _sample(logp, noise, forced):
    probs = logp.exp()
    return (probs / noise).argmax(-1), probs


#: Per-step decision rule of each of :data:`MODES`.
_CHOICES: dict[str, Callable] = {
    "sample": _sample,
    "greedy": lambda logp, noise, forced: (logp.argmax(-1), None),
    "teacher": lambda logp, noise, forced: (forced, None),
}

#: The per-step decision rules a decode runs with.
MODES: tuple[str, ...] = tuple(_CHOICES)


def _stack(tensors: tuple[torch.Tensor, ...]) -> torch.Tensor:
    return tensors[0].unsqueeze(0) if len(tensors) == 1 else torch.stack(tensors)


class PickLog:
    """The picks of a decode, summed into its log-probabilities and entropy.

    A step adds each pick's masked log-probabilities ``[R, C]``, its probabilities if sampling
    computed them, its mask (``None``: the fixed ``agent_mask``) and the choice; the chosen
    log-probability and the entropy ``-sum p log p`` of every pick are then computed for a
    block of steps at once (they are per-row reductions, equal in a stacked tensor), and the
    rows' totals add them up step by step, in the order one sum per step would (a masked choice
    has log-probability ``-inf``; rows that are done add nothing).

    Args:
        like: ``[R]`` tensor of the totals' dtype and device.
        agent_mask: ``[R, M]`` the mask of the agent picks that add ``None``.
        block: steps per block.
    """

    def __init__(self, like: torch.Tensor, agent_mask: torch.Tensor, block: int) -> None:
        self.totals = like.new_zeros(3, like.shape[0])
        self.agent_mask, self.block = agent_mask, block
        self._steps: list[tuple] = []

    def add(self, active: torch.Tensor, agent: tuple, task: tuple) -> None:
        """Record one step: ``active`` ``[R]`` and per pick ``(logp, probs, mask, choice)``."""
        self._steps.append((active, agent, task))
        if len(self._steps) == self.block:
            self._flush()

    def _flush(self) -> None:
        if not self._steps:
            return
        actives, agents, tasks = zip(*self._steps, strict=True)
        self._steps = []
        chosen, entropy = [], []
        for picks in (agents, tasks):
            logp, probs, masks, choice = zip(*picks, strict=True)
            logp = _stack(logp)  # [G, R, C]
            probs = logp.exp() if probs[0] is None else _stack(probs)
            mask = self.agent_mask if masks[0] is None else _stack(masks)
            chosen.append(logp.gather(2, _stack(choice).unsqueeze(-1)).squeeze(-1))
            # masked entries have p = 0 and log p = -inf; zero the log first so no inf
            # reaches a gradient
            entropy.append(-(probs * logp.masked_fill(~mask, 0.0)).sum(-1))
        per_step = torch.stack([chosen[0], chosen[1], entropy[0] + entropy[1]], 1)
        per_step = torch.where(_stack(actives).unsqueeze(1), per_step, 0.0)
        for row in per_step.unbind(0):
            self.totals = self.totals + row

    def result(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``log_prob_agent``, ``log_prob_task`` and ``entropy`` ``[R]``."""
        self._flush()
        return tuple(self.totals.unbind(0))


def decode_state(obs: dict[str, torch.Tensor], timed: bool = False) -> PartialSchedule:
    """The empty partial schedules of the rows of ``obs``; ``timed``: track start and finish
    times under the estimated durations (the deadline-aware mask needs them)."""
    durations = obs["estimated_durations"] if timed else None
    return PartialSchedule(
        obs["task_mask"], obs["agent_mask"], obs["wait"], obs["wait_mask"], durations
    )


def deadline_limit(obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[R, N]`` latest finish of each task: its deadline, capped at the horizon."""
    return torch.minimum(obs["deadline"], obs["horizon"].unsqueeze(-1))


def agent_durations(state: PartialSchedule) -> torch.Tensor:
    """``[R, M, N]`` the estimated durations agent-major, ``inf`` on padded agents (so that
    :func:`earliest_finish` is ``inf`` there)."""
    real = state.agent_mask.unsqueeze(-1)  # [R, M, 1]
    return torch.where(real, state.durations.transpose(1, 2), INF)


def earliest_finish(state: PartialSchedule, durations: torch.Tensor) -> torch.Tensor:
    """``[R, M, N]`` ``f(i, a) = max(release_i, free_a) + d(i, a)`` for the
    :func:`agent_durations` ``durations``: the earliest finish of each task on each agent."""
    finish = torch.maximum(state.release().unsqueeze(1), state.agent_free.unsqueeze(-1))
    return finish + durations


def check_scenarios(scenarios: int, scale: float, decode: str = "best_of_k") -> None:
    """Refuse a scenario ranking (:func:`best_of`) that cannot run: ``scenarios < 0``,
    ``scale <= 0``, or scenarios for a decode that ranks no samples (``best_of_k`` does)."""
    if scenarios < 0 or not scale > 0:
        raise ValueError(f"scenarios must be >= 0 and scenario_scale > 0, got {scenarios}, {scale}")
    if scenarios and not get_decode_strategy(decode).ranked:
        raise ValueError(f"scenarios rank best_of_k's samples; decode is {decode!r}")


class DeadlineMask:
    """The deadline-aware mask of a decode's rows, agent-major: ``[R, M, N]`` pairs.

    With ``fin_ok(i, a)``: ``f(i, a) <= limit_i`` (deadline capped at the horizon), a pair passes
    if ``fin_ok(i, a)``, ``a`` would still be free in time for every other open task ``j`` that
    only ``a`` can finish in time (``f(i, a) <= limit_j - d(j, a)``) and ``i`` is eligible. "Only
    ``a``" is ``fin_ok(j, a)`` on exactly one agent, an exact count of comparisons; no such task
    (the usual case) passes every pair, so that test is then skipped.

    Args:
        state: the decode's timed partial schedule.
        limit: ``[R, N]`` (:func:`deadline_limit`).
    """

    def __init__(self, state: PartialSchedule, limit: torch.Tensor) -> None:
        self.state = state
        self._duration = agent_durations(state)
        self._limit = limit.unsqueeze(1)
        self._latest_end = self._limit - state.durations.transpose(1, 2)
        self._real = state.agent_mask.unsqueeze(-1)  # [R, M, 1]
        self._kernel = step_kernels.available(limit)
        if self._kernel:
            # the compiled mask's inputs that do not change, and its scratch for the finish times
            view = step_kernels.np_view
            self._finish = torch.empty_like(self._duration)
            fixed = (state.agent_mask, self._duration, limit, self._latest_end, self._finish)
            self._fixed = tuple(view(t.contiguous()) for t in fixed)
            # views of the state's buffers, which it updates in place
            self._times = tuple(view(t) for t in (state.open, state.release(), state.agent_free))

    def pairs(self, eligible: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``task_ok [R, M, N]`` (:meth:`__call__`) and ``agent_ok [R, M]``, its ``any`` over
        the tasks."""
        if not self._kernel:
            task_ok = self(eligible)
            return task_ok, task_ok.any(-1)
        view = step_kernels.np_view
        task_ok = torch.empty_like(self._duration, dtype=torch.bool)
        agent_ok = torch.empty_like(self.state.agent_mask)
        step_kernels.deadline_kernel(
            view(eligible), *self._times, *self._fixed, view(task_ok), view(agent_ok)
        )
        return task_ok, agent_ok

    def __call__(self, eligible: torch.Tensor) -> torch.Tensor:
        """``task_ok [R, M, N]`` for the ``eligible`` tasks ``[R, N]``: the pairs that pass, or in
        a row where none does, every eligible task on every real agent."""
        state = self.state
        finish = earliest_finish(state, self._duration)
        fin_ok = finish <= self._limit
        needs = fin_ok & (fin_ok.sum(1, keepdim=True) == 1) & state.open.unsqueeze(1)
        if bool(needs.any()):
            latest_end = torch.where(needs, self._latest_end, INF)
            fin_ok = fin_ok & (finish <= _min_of_others(latest_end))
        plain = eligible.unsqueeze(1) & self._real
        ok = fin_ok & plain
        return torch.where(ok.any((1, 2), keepdim=True), ok, plain)


def _min_of_others(x: torch.Tensor) -> torch.Tensor:
    """Each entry replaced by the minimum of the other entries along the last dim (``inf`` if
    none)."""
    if x.shape[-1] == 1:
        return torch.full_like(x, INF)
    low, idx = x.topk(2, dim=-1, largest=False)
    position = torch.arange(x.shape[-1], device=x.device)
    return torch.where(position == idx[..., :1], low[..., 1:], low[..., :1])


def check_forced(action: torch.Tensor, state: PartialSchedule) -> torch.Tensor:
    """Check a teacher-forcing ``action`` ``[R, N, 2]``: real rows hold ids, padding ``-1``."""
    n, m = action.shape[1], state.agent_mask.shape[1]
    used = torch.arange(n, device=action.device) < state.num_tasks.unsqueeze(-1)
    task, agent = action[..., 0], action[..., 1]
    out_of_range = (task < 0) | (agent < 0) | (task >= n) | (agent >= m)
    bad = (used & out_of_range) | (~used & ((task != -1) | (agent != -1)))
    if bad.any():
        row = int(torch.nonzero(bad.any(-1))[0, 0])
        raise ValueError(
            f"row {row}: action is not a schedule of its {int(state.num_tasks[row])} tasks "
            f"(pairs first, then -1 padding): {action[row].tolist()}"
        )
    return action.long()


def best_of(
    obs: dict[str, torch.Tensor],
    decoded: Decoded,
    k: int,
    semantics: str = "exact",
    file_durations: torch.Tensor | None = None,
    scenarios: int = 0,
    scenario_scale: float = SCENARIO_SCALE,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Row index ``[B]`` of the best of each problem's ``k`` consecutive samples.

    Scored with :func:`~hybridnet_rl.problem.schedule.evaluate_schedule` under the *estimated*
    durations,
    so true durations never leak: feasible first, then more executed pairs, then smaller makespan.

    With ``scenarios = S > 0`` the samples are ranked by how they hold up when the estimates are
    off: each is evaluated under ``S`` draws of the Learning Curve Estimator's noise around the
    estimates (human cells, std ``scenario_scale`` times the estimator's; robots exact; drawn
    from ``generator``), and the best is feasible in the most draws, then has the smallest mean
    execution value (makespan if feasible, else the horizon). Still only the estimates and the
    estimator's own noise model are used.
    """
    keys = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")
    rows = obs["task_mask"].shape[0]
    td = TensorDict({key: obs[key] for key in keys}, batch_size=[rows])
    if semantics == "reference":
        if file_durations is None:
            raise KeyError("best_of_k under the reference semantics needs file_durations")
        td["file_durations"] = file_durations
    if scenarios:
        return _most_robust(obs, td, decoded, k, semantics, scenarios, scenario_scale, generator)
    res = evaluate_schedule(
        td, decoded.action, semantics=semantics, durations=obs["estimated_durations"]
    )
    feasible = res["feasible"].view(-1, k)
    executed = res["num_executed"].view(-1, k)
    makespan = torch.nan_to_num(res["makespan"], nan=0.0).view(-1, k)
    best = feasible == feasible.amax(-1, keepdim=True)
    executed = torch.where(best, executed, -1)
    best &= executed == executed.amax(-1, keepdim=True)
    choice = torch.where(best, makespan, float("inf")).argmin(-1)
    return torch.arange(feasible.shape[0], device=choice.device) * k + choice


def scenario_durations(
    obs: dict[str, torch.Tensor],
    scenarios: int,
    scale: float = SCENARIO_SCALE,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """``[S x R, N, M]``: ``S`` draws of the estimator's noise (std times ``scale``) around the
    estimates of the ``R`` rows of ``obs``, draw-major (row ``s * R + r``)."""
    cells = {key: obs[key].repeat(scenarios, *(1,) * (obs[key].dim() - 1)) for key in _CELL_KEYS}
    return estimate_durations(
        cells,
        cells["estimated_durations"],
        cells["repetitions"],
        generator=generator,
        std_scale=scale,
    )


def _most_robust(obs, td, decoded, k, semantics, scenarios, scale, generator) -> torch.Tensor:
    """:func:`best_of`'s scenario ranking: all ``S x R`` evaluations in one batch."""
    check_scenarios(scenarios, scale)
    rows = td.batch_size[0]
    many = td.expand(scenarios, rows).reshape(scenarios * rows)
    draws = scenario_durations(obs, scenarios, scale, generator)
    action = decoded.action.repeat(scenarios, 1, 1)
    res = evaluate_schedule(many, action, semantics=semantics, durations=draws)
    feasible = res["feasible"].view(scenarios, -1, k).sum(0)
    value = execution_value(res["makespan"], res["feasible"], many["horizon"])
    value = value.view(scenarios, -1, k).mean(0)
    best = feasible == feasible.amax(-1, keepdim=True)
    choice = torch.where(best, value, float("inf")).argmin(-1)
    return torch.arange(feasible.shape[0], device=choice.device) * k + choice


#: What a scenario draw reads (:func:`~hybridnet_rl.problem.humans.estimate_durations`).
_CELL_KEYS = ("task_mask", "agent_mask", "is_human", "estimated_durations", "repetitions")
