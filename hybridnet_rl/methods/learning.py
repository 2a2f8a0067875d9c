"""``hybridnet-learning``: HybridNet best-of-K ranked by the rounds it leaves, not this one alone.

Every shipped method is myopic: it picks the schedule with the best makespan of the round it
plans. When humans learn (``y = c + k * exp(-beta * n)``), a schedule that gives a human a task
now makes later rounds faster, and in a problem that is infeasible today the executed prefix of
a failed round is practice that can make it feasible later. This solver samples ``K`` schedules
from a HybridNet checkpoint (one batched pass) and ranks each by its value over the rounds left
in the planning horizon:

* this round: its execution value under the estimated durations (makespan, or the horizon when
  infeasible, the reported metric);
* each later round: the value of a simulated round on the durations the practice so far
  leaves. The repetitions grow by the pairs the simulated rounds execute (before the first
  violation, as the environment counts them); the predicted estimate of a human cell moves
  along its learning curve by ``curve(n') - curve(n)`` from today's estimate, so only the
  estimates and the curves' shape are used, never a true duration. With ``lookahead="replan"``
  each simulated round runs the best of the problem's ``K`` candidates under that state (a
  re-plan among them, ``K x K`` evaluations in one batch); with ``lookahead="repeat"`` the
  candidate's own schedule is run again. No network call: a greedy policy rollout of the later
  rounds (encoding every candidate state) measured 0.3 s per medium round at one simulated
  round, three times the budget, and ranked no better.
* rounds beyond ``depth`` simulated ones count as the last simulated round's value each.

Every list run, simulated or returned, is in its *practice order* (:func:`practice_order`,
``reorder``): under the exact semantics an infeasible round executes the rows before its first
violation, so listing first every task its agent reaches before a violation gives the most
practice a failed schedule can; the times, and so a feasible schedule, do not change.

The horizon (rounds to plan for) is an input, default the run's rounds; the rounds left are
``horizon - round`` (the environment's round counter), at least 1. With one round left the
ranking is best-of-K's by value. Ties keep the sample with the better value this round.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from tensordict import TensorDict

from hybridnet_rl.checkpoints import default_checkpoint, load_policy
from hybridnet_rl.envs.multi_round import executed_pairs
from hybridnet_rl.metrics import execution_value
from hybridnet_rl.policies.decoding import deadline_limit
from hybridnet_rl.policies.graph import OBS_KEYS
from hybridnet_rl.problem.humans import human_cells, moved_estimates
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.solvers.base import Solver

LOOKAHEADS: tuple[str, ...] = ("replan", "repeat")
#: What a simulated round reads besides the observation: the learning curves.
_CURVE_KEYS = ("lc_c", "lc_k", "lc_beta")
#: Weight of this round's value in the tie-break (far below one time unit of the total).
_TIE_WEIGHT = 1e-6


def practice_order(td: TensorDict, action: torch.Tensor) -> torch.Tensor:
    """``action`` relisted so that every row before its agent's first violating task comes
    first (stable; each agent keeps its order, so no start or finish time changes).

    Under the exact semantics a schedule's times depend on each agent's order alone, and a
    failed round executes the rows before the first violating one: this order executes every
    task that its agent reaches before a violation, which is all the practice the schedule can
    give. A feasible schedule is unchanged.
    """
    res = evaluate_schedule(td, action, durations=td["estimated_durations"])
    finish = res["finish_time"]  # [B, N] per task, nan on or behind a cycle
    late = ~(finish <= deadline_limit(td))  # nan counts as a violation
    task, agent = action[..., 0], action[..., 1]
    real = task >= 0
    row_late = late.gather(1, task.clamp(min=0)) & real
    m = td["agent_mask"].shape[-1]
    per_agent = torch.nn.functional.one_hot(agent.clamp(min=0), m) * row_late.unsqueeze(-1)
    after = per_agent.cumsum(1).gather(2, agent.clamp(min=0).unsqueeze(-1)).squeeze(-1) > 0
    n = action.shape[1]
    position = torch.arange(n, device=action.device)
    key = torch.where(real, after.long(), 2) * n + position
    order = key.argsort(-1)
    return action.gather(1, order.unsqueeze(-1).expand_as(action))


def rounds_left(td: TensorDict, horizon: int) -> torch.Tensor:
    """``[B]`` rounds still to plan for, this one included (at least 1)."""
    return (horizon - td["round"].long()).clamp(min=1)


def predicted_estimates(sim: TensorDict, reps: torch.Tensor) -> torch.Tensor:
    """Estimates after the repetitions ``reps``: today's estimate moved along each human cell's
    learning curve from ``sim["repetitions"]`` to ``reps`` (at least 1); other cells unchanged."""
    return moved_estimates(sim, sim["estimated_durations"], reps)


class LearningAwareSolver(Solver):
    """Best-of-K HybridNet samples ranked by their value over the rounds left (see the module).

    Args:
        samples: ``K`` schedules sampled per problem.
        checkpoint: HybridNet checkpoint path or shipped name (default: the generalist).
        horizon: rounds to plan for (``None``: the run's, ``settings.rounds``).
        lookahead: ``replan`` (each simulated round runs the best of the ``K`` candidates
            under that state) or ``repeat`` (the candidate's schedule run again).
        depth: later rounds simulated at most (``None``: all that are left).
        practice: also sample ``K / (len + 1)`` candidates on the estimates after each of these
            numbers of extra repetitions of every human cell (``()``: today's estimates only).
        reorder: list every schedule in its :func:`practice_order`.
        **kwargs: see :class:`~hybridnet_rl.solvers.base.Solver`; the settings' seed seeds the
            sampling, their rounds are the default horizon.
    """

    name = "hybridnet-learning"

    def __init__(
        self,
        samples: int = 16,
        checkpoint: str | Path | None = None,
        horizon: int | None = None,
        lookahead: str = "replan",
        depth: int | None = None,
        practice: tuple[int, ...] | list[int] = (),
        reorder: bool = True,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        plan_for = horizon if horizon is not None else self.settings.rounds
        if int(plan_for) < 1:
            raise ValueError(f"hybridnet-learning needs a horizon >= 1, got {plan_for}")
        if samples < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        if lookahead not in LOOKAHEADS:
            raise ValueError(f"lookahead must be one of {LOOKAHEADS}, got {lookahead!r}")
        if depth is not None and depth < 0:
            raise ValueError(f"depth must be >= 0, got {depth}")
        if self.semantics != "exact":
            raise ValueError("hybridnet-learning plans for learning humans: exact semantics only")
        self.horizon = int(plan_for)
        self.samples = int(samples)
        self.lookahead = lookahead
        self.depth = depth
        self.reorder = bool(reorder)
        self.practice = tuple(int(r) for r in practice)
        if any(r < 1 for r in self.practice) or len(self.practice) >= samples:
            raise ValueError(f"practice levels must be >= 1 and fewer than samples, got {practice}")
        self.checkpoint = str(checkpoint or default_checkpoint(self.name) or "hybridnet")
        self.policy = load_policy(self.checkpoint, policy="hybridnet").eval()
        self.generator = torch.Generator().manual_seed(self.seed)

    @torch.no_grad()
    def solve(self, td: TensorDict) -> TensorDict:
        tic = time.perf_counter()
        b, k = td.batch_size[0], self.samples
        sim = td.select(*OBS_KEYS, *_CURVE_KEYS, "round").repeat_interleave(k, 0)
        left = rounds_left(sim, self.horizon)
        sim["rounds_left"] = left
        candidates = self._candidates(sim, b)
        played, first, executed = self._run_round(sim, candidates)
        chosen = played
        total = first.clone()
        later = left - 1
        depth = int(later.max())
        if self.depth is not None:
            depth = min(self.depth, depth)
        value = first
        agents = sim["repetitions"].shape[-1]
        for step in range(depth):
            reps = sim["repetitions"] + executed_pairs(chosen, executed, agents)
            sim["estimated_durations"] = predicted_estimates(sim, reps)
            sim["repetitions"] = reps
            if self.lookahead == "replan":
                chosen, value, executed = self._replan(sim, candidates, k)
            else:
                chosen, value, executed = self._run_round(sim, candidates)
            total += torch.where(later > step, value, 0.0)
        total += value * (later - depth).clamp(min=0)
        score = (total + _TIE_WEIGHT * first).view(b, k)
        pick = torch.arange(b, device=score.device) * k + score.argmin(-1)
        action = played[pick]  # this round's list as simulated (its practice order when reorder)
        wall = (time.perf_counter() - tic) / b
        return TensorDict({"action": action, "solve_time": torch.full((b,), wall)}, batch_size=[b])

    def _replan(self, sim: TensorDict, candidates: torch.Tensor, k: int):
        """A simulated round in which each candidate state ``c`` (row ``b * K + c``) runs the best
        of its problem's ``K`` candidates under its own predicted estimates (``K x K``
        evaluations in one batch)."""
        rows = sim.batch_size[0]
        n = candidates.shape[1:]
        # row (b * K + c) * K + j: candidate j of problem b under the state of candidate c
        many = sim.repeat_interleave(k, 0)
        lists = candidates.view(-1, 1, k, *n).expand(-1, k, k, *n).reshape(rows * k, *n)
        chosen, value, executed = self._run_round(many, lists)
        best = value.view(rows, k).argmin(-1) + torch.arange(rows, device=value.device) * k
        return chosen[best], value[best], executed[best]

    def _run_round(self, sim: TensorDict, action: torch.Tensor):
        """A simulated round of ``action`` (in its practice order when ``reorder``): the list
        run, its execution value and the pairs it executes."""
        if self.reorder:
            action = practice_order(sim, action)
        value, executed = self._value(sim, action)
        return action, value, executed

    def _candidates(self, sim: TensorDict, b: int) -> torch.Tensor:
        """``[B * K, N, 2]``: per problem, ``K / L`` samples on each of the ``L`` views: today's
        estimates, and those after ``r`` more repetitions of every human cell for each ``r`` of
        ``practice`` (schedules for the humans they could become)."""
        k = self.samples
        views = [0, *self.practice]
        share = k // len(views)
        counts = [k - share * (len(views) - 1)] + [share] * (len(views) - 1)
        base = sim[::k]
        parts = []
        for extra, count in zip(views, counts, strict=True):
            view = base
            if extra:
                view = base.clone()
                reps = base["repetitions"] + extra * human_cells(base).long()
                view["estimated_durations"] = predicted_estimates(base, reps)
            parts.append(self.policy.rollout(view, "sample", count, self.generator).action)
        n = parts[0].shape[1:]
        return torch.cat([p.view(b, -1, *n) for p in parts], 1).reshape(b * k, *n)

    @staticmethod
    def _value(sim: TensorDict, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Execution value ``[rows]`` of ``action`` under the simulated estimates, and the pairs
        it executes before its first violation."""
        res = evaluate_schedule(sim, action, durations=sim["estimated_durations"])
        value = execution_value(res["makespan"], res["feasible"], sim["horizon"])
        return value, res["num_executed"].long()
