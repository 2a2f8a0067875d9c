"""Decoding machinery shared by the policies: masks, one categorical pick, best-of-K selection.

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

from dataclasses import dataclass

import torch
from tensordict import TensorDict

from hybridnet_rl.schedule import evaluate_schedule
from hybridnet_rl.solvers.partial import PartialSchedule

MODES: tuple[str, ...] = ("sample", "greedy", "teacher")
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


def pick(
    logits: torch.Tensor,
    mask: torch.Tensor,
    mode: str,
    forced: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One categorical decision per row over ``mask``ed ``logits`` ``[R, C]``.

    Returns the chosen index, its log-probability (``-inf`` if a forced choice is masked) and
    the entropy. Every row's mask must allow at least one choice.
    """
    masked = ~mask
    logp = torch.log_softmax(logits.masked_fill(masked, float("-inf")), dim=-1)
    probs = logp.exp()
    if mode == "sample":
        choice = torch.multinomial(probs, 1, generator=generator).squeeze(-1)
    elif mode == "greedy":
        choice = logp.argmax(-1)
    elif mode == "teacher":
        choice = forced
    else:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    chosen = logp.gather(1, choice.unsqueeze(-1)).squeeze(-1)
    # masked entries have p = 0 and log p = -inf; zero the log first so no inf reaches a gradient
    entropy = -(probs * logp.masked_fill(masked, 0.0)).sum(-1)
    return choice, chosen, entropy


def decode_state(obs: dict[str, torch.Tensor], timed: bool = False) -> PartialSchedule:
    """The empty partial schedules of the rows of ``obs``; ``timed``: track start and finish
    times under the estimated durations (the deadline-aware mask needs them)."""
    durations = obs["estimated_durations"] if timed else None
    return PartialSchedule(
        obs["task_mask"], obs["agent_mask"], obs["wait"], obs["wait_mask"], durations
    )


def decode_masks(
    state: PartialSchedule, limit: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``agent_ok [R, M]`` and ``task_ok [R, N, M]`` for the next decision.

    ``limit`` ``[R, N]`` (each task's deadline, capped at the horizon) enables the deadline-aware
    mask. Rows that are done get a harmless all-real mask, so every row has a valid choice.
    """
    eligible = state.ready()
    done = ~eligible.any(-1, keepdim=True)
    eligible = torch.where(done, state.task_mask, eligible)
    task_ok = eligible.unsqueeze(-1) & state.agent_mask.unsqueeze(1)
    if limit is not None:
        ok = _pair_ok(state, eligible, limit)
        keep = ok.flatten(1).any(-1).view(-1, 1, 1)
        task_ok = torch.where(keep, ok, task_ok)
    return task_ok.any(1), task_ok


def deadline_limit(obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[R, N]`` latest finish of each task: its deadline, capped at the horizon."""
    return torch.minimum(obs["deadline"], obs["horizon"].unsqueeze(-1))


def _pair_ok(state: PartialSchedule, eligible: torch.Tensor, limit: torch.Tensor) -> torch.Tensor:
    est = state.durations
    amask = state.agent_mask.unsqueeze(1)
    finish = state.earliest_finish()  # [R, N, M]
    limit = limit.unsqueeze(-1)
    reachable = (state.task_mask & ~state.scheduled).unsqueeze(-1) & (
        finish.amin(-1, keepdim=True) <= limit
    )
    # a reachable task j needs agent a if no other agent can finish it in time; then a must
    # be free again by limit_j - d(j, a)
    needs = reachable & (_min_of_others(finish, -1) > limit)
    latest_end = torch.where(needs, limit - est, float("inf"))
    others_ok = finish <= _min_of_others(latest_end, 1)  # excluding the candidate itself
    return (finish <= limit) & others_ok & eligible.unsqueeze(-1) & amask


def _min_of_others(x: torch.Tensor, dim: int) -> torch.Tensor:
    """Each entry replaced by the minimum of the other entries along ``dim`` (``inf`` if none)."""
    if x.shape[dim] == 1:
        return torch.full_like(x, float("inf"))
    low, idx = x.topk(2, dim=dim, largest=False)
    first, second = low.narrow(dim, 0, 1), low.narrow(dim, 1, 1)
    shape = [1] * x.dim()
    shape[dim] = x.shape[dim]
    position = torch.arange(x.shape[dim], device=x.device).view(shape)
    return torch.where(position == idx.narrow(dim, 0, 1), second, first)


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
) -> torch.Tensor:
    """Row index ``[B]`` of the best of each problem's ``k`` consecutive samples.

    Scored with :func:`~hybridnet_rl.schedule.evaluate_schedule` under the *estimated* durations,
    so true durations never leak: feasible first, then more executed pairs, then smaller makespan.
    """
    keys = ("task_mask", "agent_mask", "deadline", "wait", "wait_mask", "horizon")
    rows = obs["task_mask"].shape[0]
    td = TensorDict({key: obs[key] for key in keys}, batch_size=[rows])
    if semantics == "reference":
        if file_durations is None:
            raise KeyError("best_of_k under the reference semantics needs file_durations")
        td["file_durations"] = file_durations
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
