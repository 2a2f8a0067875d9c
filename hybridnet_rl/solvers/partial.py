"""The partial schedule that list schedulers grow one (task, agent) pair at a time.

EDF and the learned policies' decoding build a schedule the same way: at each step every row of
a batch appends one pair to its list, the pair's task becomes scheduled on its agent, and the
agent's sequence grows. :class:`PartialSchedule` keeps that state, vectorised over ``R`` rows:
which tasks are scheduled and where, which are ready, each agent's last task and, given planning
durations, the earliest start and finish times the list implies (the evaluator's ``exact``
earliest-start times, since each agent runs its tasks in list order).

A task is *ready* when every wait predecessor is scheduled, so waits can never close a cycle. If
a row's waits are themselves cyclic, no unscheduled task may be ready; every unscheduled task then
counts as ready, so a scheduler never stalls and the evaluator reports the cycle.
"""

from __future__ import annotations

import torch

INF = float("inf")


class PartialSchedule:
    """Partial schedules of ``R`` rows, one (task, agent) pair appended per :meth:`place`.

    Args:
        task_mask: ``[R, N]`` bool, real tasks.
        agent_mask: ``[R, M]`` bool, real agents.
        wait: ``[R, N, N]`` ``wait[r, i, j] = w`` means ``s_i >= f_j + w``.
        wait_mask: ``[R, N, N]`` bool, the entries of ``wait`` that hold a constraint.
        durations: ``[R, N, M]`` planning durations; ``None`` = do not track times.

    Attributes:
        action: ``[R, N, 2]`` the pairs placed so far in list order, ``-1`` beyond them.
        assigned: ``[R, N]`` agent of each scheduled task, ``-1`` otherwise.
        last_task: ``[R, M]`` each agent's latest task, ``-1`` if none.
        start, finish: ``[R, N]`` planned times of the scheduled tasks (``nan`` otherwise).
        agent_free: ``[R, M]`` when each agent finishes its latest task (0 if none).
        step: pairs placed so far (list position of the next one).
    """

    def __init__(
        self,
        task_mask: torch.Tensor,
        agent_mask: torch.Tensor,
        wait: torch.Tensor,
        wait_mask: torch.Tensor,
        durations: torch.Tensor | None = None,
    ) -> None:
        r, n = task_mask.shape
        m = agent_mask.shape[1]
        dev = task_mask.device
        self.task_mask, self.agent_mask, self.wait = task_mask, agent_mask, wait
        self.wait_mask = wait_mask & task_mask.unsqueeze(1) & task_mask.unsqueeze(2)
        self.durations = durations
        self.num_tasks = task_mask.sum(-1)
        self.rows = torch.arange(r, device=dev)
        self.pending = self.wait_mask.sum(-1)  # unscheduled wait predecessors per task
        self.assigned = torch.full((r, n), -1, dtype=torch.long, device=dev)
        self.last_task = torch.full((r, m), -1, dtype=torch.long, device=dev)
        self.action = torch.full((r, n, 2), -1, dtype=torch.long, device=dev)
        self.step = 0
        if durations is not None:
            self.start = torch.full((r, n), float("nan"), dtype=durations.dtype, device=dev)
            self.finish = torch.full_like(self.start, float("nan"))
            self.agent_free = durations.new_zeros(r, m)

    @property
    def scheduled(self) -> torch.Tensor:
        """``[R, N]`` bool, tasks placed so far."""
        return self.assigned >= 0

    @property
    def active(self) -> torch.Tensor:
        """``[R]`` bool, rows that still have a task to place."""
        return self.step < self.num_tasks

    def ready(self) -> torch.Tensor:
        """``[R, N]`` bool, unscheduled real tasks whose wait predecessors are all scheduled.

        In a row with unscheduled tasks of which none is ready (cyclic waits), all of them.
        """
        open_ = self.task_mask & ~self.scheduled
        ready = open_ & (self.pending == 0)
        return torch.where(ready.any(-1, keepdim=True), ready, open_)

    def release(self, task: torch.Tensor | None = None) -> torch.Tensor:
        """Earliest start allowed by the scheduled wait predecessors (0 if none).

        Of every task (``[R, N]``), or of ``task[r]`` in each row (``[R]``).
        """
        if task is None:
            done = self.scheduled.unsqueeze(1) & self.wait_mask
            return torch.where(done, self.finish.unsqueeze(1) + self.wait, 0.0).amax(-1)
        done = self.scheduled & self.wait_mask[self.rows, task]
        return torch.where(done, self.finish + self.wait[self.rows, task], 0.0).amax(-1)

    def earliest_start(self, task: torch.Tensor | None = None) -> torch.Tensor:
        """Start on each agent if placed next: ``[R, N, M]``, or ``[R, M]`` for ``task[r]``."""
        release = self.release(task).unsqueeze(-1)
        free = self.agent_free if task is not None else self.agent_free.unsqueeze(1)
        return torch.maximum(release, free)

    def earliest_finish(self, task: torch.Tensor | None = None) -> torch.Tensor:
        """:meth:`earliest_start` plus the duration; ``inf`` on padded agents."""
        start = self.earliest_start(task)
        if task is None:
            dur, real = self.durations, self.agent_mask.unsqueeze(1)
        else:
            dur, real = self.durations[self.rows, task], self.agent_mask
        return torch.where(real, start + dur, INF)

    def place(self, task: torch.Tensor, agent: torch.Tensor, active: torch.Tensor) -> None:
        """Append ``(task[r], agent[r])`` to every ``active`` row (others are left alone)."""
        t, a = task.clamp(min=0), agent.clamp(min=0)
        hit = torch.zeros_like(self.task_mask)
        hit[self.rows, t] = active
        agent_hit = torch.zeros_like(self.agent_mask)
        agent_hit[self.rows, a] = active
        if self.durations is not None:
            start = torch.maximum(self.release(t), self.agent_free[self.rows, a])
            end = start + self.durations[self.rows, t, a]
            self.start = torch.where(hit, start.unsqueeze(-1), self.start)
            self.finish = torch.where(hit, end.unsqueeze(-1), self.finish)
            self.agent_free = torch.where(agent_hit, end.unsqueeze(-1), self.agent_free)
        # the tasks waiting on t lose one unscheduled predecessor
        waiting = self.wait_mask[self.rows, :, t] & active.unsqueeze(-1)
        self.pending = self.pending - waiting.long()
        self.assigned = torch.where(hit, a.unsqueeze(-1), self.assigned)
        self.last_task = torch.where(agent_hit, t.unsqueeze(-1), self.last_task)
        pair = torch.stack([t, a], -1)
        self.action[:, self.step] = torch.where(active.unsqueeze(-1), pair, -1)
        self.step += 1
