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

A placement is a handful of in-place updates of flat buffers (the decoders place ``N`` pairs in
``N`` small steps, where the count of tensor operations is the cost): each buffer has one spare
slot past its ``R`` rows where the rows that are not active write, so no update needs a mask,
and a wait predecessor's finish raises its successors' release times once, when it is placed,
instead of every task's release being recomputed from all its predecessors at every step. On
the CPU with numba, the placement, :meth:`~PartialSchedule.eligible` and the start and finish
times are one compiled loop each (:mod:`~hybridnet_rl.step_kernels`), on the same buffers and
with the same results.
"""

from __future__ import annotations

import torch

from hybridnet_rl import step_kernels

INF = float("inf")


class PartialSchedule:
    """Partial schedules of ``R`` rows, one (task, agent) pair appended per :meth:`place`.

    Args:
        task_mask: ``[R, N]`` bool, real tasks.
        agent_mask: ``[R, M]`` bool, real agents.
        wait: ``[R, N, N]`` ``wait[r, i, j] = w`` means ``s_i >= f_j + w``.
        wait_mask: ``[R, N, N]`` bool, the entries of ``wait`` that hold a constraint.
        durations: ``[R, N, M]`` planning durations; ``None`` = do not track times.

    Attributes (``assigned`` to ``agent_free`` are views of the state that :meth:`place`
    updates in place; ``action``, ``start`` and ``finish`` are built when first read after a
    placement, and shared by later reads until the next):
        assigned: ``[R, N]`` agent of each scheduled task, ``-1`` otherwise.
        open: ``[R, N]`` bool, real tasks not scheduled yet.
        pending: ``[R, N]`` unscheduled wait predecessors of each task.
        last_task: ``[R, M]`` each agent's latest task, ``-1`` if none.
        agent_free: ``[R, M]`` when each agent finishes its latest task (0 if none).
        action: ``[R, N, 2]`` the pairs placed so far in list order, ``-1`` beyond them.
        start, finish: ``[R, N]`` planned times of the scheduled tasks (``nan`` otherwise).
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
        self.step = 0
        # flat buffers of R rows and one spare slot (index R * N, R * M) for inactive rows
        self._task_base, self._agent_base = self.rows * n, self.rows * m
        self._spare_task = torch.tensor(r * n, device=dev)
        self._spare_agent = torch.tensor(r * m, device=dev)

        def rows_of(flat: torch.Tensor, width: int) -> torch.Tensor:
            return flat[:-1].view(r, width)

        def buffer(size: int, fill, dtype) -> torch.Tensor:
            return torch.full((size + 1,), fill, dtype=dtype, device=dev)

        self._assigned = buffer(r * n, -1, torch.long)
        self._last_task = buffer(r * m, -1, torch.long)
        self._open = torch.cat([task_mask.flatten(), task_mask.new_zeros(1)])
        self._pending = torch.cat([self.wait_mask.sum(-1).flatten(), self.num_tasks.new_zeros(1)])
        self.assigned, self.open = rows_of(self._assigned, n), rows_of(self._open, n)
        self.pending, self.last_task = rows_of(self._pending, n), rows_of(self._last_task, m)
        # row (r, t): the tasks that wait on task t (uint8: a long copy would be 8 x [R, N, N])
        waiting = self.wait_mask.transpose(1, 2).reshape(r * n, n)
        self._waiting = torch.cat([waiting, waiting.new_zeros(1, n)]).to(torch.uint8)
        self._picks: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        self._action: torch.Tensor | None = None
        self._planned: tuple[torch.Tensor, torch.Tensor] | None = None
        if durations is not None:
            dtype = durations.dtype
            self._agent_free = buffer(r * m, 0.0, dtype)
            self._release = buffer(r * n, 0.0, dtype)
            self.agent_free, self._release_rows = (
                rows_of(self._agent_free, m),
                rows_of(self._release, n),
            )
            # the spare row of M cells serves the spare task
            self._durations = torch.cat([durations.flatten(), durations.new_zeros(m)])
            # row (r, t): w_it for the tasks i that wait on t, -inf for the others
            after = torch.where(self.wait_mask, wait, -INF).transpose(1, 2).reshape(r * n, n)
            self._wait_after = torch.cat([after, after.new_full((1, n), -INF)])
            # (flat task, start, end) of each placement, for start and finish
            self._times: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        # the compiled update writes the same buffers (and start and finish as it goes)
        self._kernel = step_kernels.available(task_mask)
        if self._kernel:
            self._times_flat = None
            if durations is not None:
                self._times_flat = self._release.new_full((2, r * n + 1), float("nan"))
            self._np = self._kernel_views()
            self._np_ready = tuple(
                step_kernels.np_view(t) for t in (self.open, self.pending, self.task_mask)
            )

    def _kernel_views(self) -> tuple:
        """The arguments of :func:`~hybridnet_rl.step_kernels.place_kernel` after the pair."""
        n, m = self.task_mask.shape[1], self.agent_mask.shape[1]
        views = [self._assigned, self._last_task, self._open, self._pending, self._waiting]
        timed = self.durations is not None
        if timed:
            times = self._times_flat
            views += [self._release, self._agent_free, self._durations, self._wait_after]
            views += [times[0], times[1]]
        else:  # typed stand-ins the kernel does not touch (the kernels run on the CPU only)
            empty = torch.zeros(1, device="cpu")
            views += [empty, empty, empty, torch.zeros(1, 1, device="cpu"), empty, empty]
        arrays = [step_kernels.np_view(t) for t in views]
        return (n, m, *arrays[:5], timed, *arrays[5:])

    @property
    def action(self) -> torch.Tensor:
        if self._action is None:
            r, n = self.task_mask.shape
            action = torch.full((r, n, 2), -1, dtype=torch.long, device=self.task_mask.device)
            if self._picks:
                task, agent, active = (torch.stack(p, 1) for p in zip(*self._picks, strict=True))
                pairs = torch.stack([task, agent], -1)
                action[:, : self.step] = torch.where(active.unsqueeze(-1), pairs, -1)
            self._action = action
        return self._action

    def _start_finish(self) -> tuple[torch.Tensor, torch.Tensor]:
        if self._planned is None and self._kernel:
            # copies: the kernel writes its buffers in place at the next placement
            r, n = self.task_mask.shape
            self._planned = tuple(t[:-1].view(r, n).clone() for t in self._times_flat)
        elif self._planned is None:
            r, n = self.task_mask.shape
            start = self._release.new_full((r * n + 1,), float("nan"))
            finish = start.clone()
            for at, begin, end in self._times:  # in order: a task placed twice keeps its last
                start.index_copy_(0, at, begin)
                finish.index_copy_(0, at, end)
            self._planned = start[:-1].view(r, n), finish[:-1].view(r, n)
        return self._planned

    @property
    def start(self) -> torch.Tensor:
        return self._start_finish()[0]

    @property
    def finish(self) -> torch.Tensor:
        return self._start_finish()[1]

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
        ready = self.open & (self.pending == 0)
        return torch.where(ready.any(-1, keepdim=True), ready, self.open)

    def eligible(self, done: torch.Tensor) -> torch.Tensor:
        """:meth:`ready`, but every real task in the rows that are ``done`` (``[R, 1]`` bool):
        a list scheduler that keeps deciding for finished rows gets a valid, ignored choice."""
        if self._kernel:
            out = torch.empty_like(self.open)
            view = step_kernels.np_view
            step_kernels.eligible_kernel(*self._np_ready, view(done).ravel(), view(out))
            return out
        ready = self.open & (self.pending == 0)
        fallback = torch.where(done, self.task_mask, self.open)
        return torch.where(ready.any(-1, keepdim=True), ready, fallback)

    def release(self, task: torch.Tensor | None = None) -> torch.Tensor:
        """Earliest start allowed by the scheduled wait predecessors (0 if none).

        Of every task (``[R, N]``, a view of the state), or of ``task[r]`` in each row (``[R]``).
        """
        if task is None:
            return self._release_rows
        return self._release.index_select(0, self._task_base + task)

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
        """Append ``(task[r], agent[r])`` to every ``active`` row. Other rows are left alone;
        their ids are not used, but must be ids or ``-1``. The tensors are kept, not copied."""
        self._picks.append((task, agent, active))
        self._action = self._planned = None
        self.step += 1
        if self._kernel:
            view = step_kernels.np_view
            step_kernels.place_kernel(view(task), view(agent), view(active), *self._np)
            return
        at = torch.where(active, self._task_base + task, self._spare_task)
        ag = torch.where(active, self._agent_base + agent, self._spare_agent)
        if self.durations is not None:
            start = torch.maximum(
                self._release.index_select(0, at), self._agent_free.index_select(0, ag)
            )
            # an inactive row reads a cell of the spare row, or the last real one for agent -1
            end = start + self._durations.index_select(0, at * self.agent_mask.shape[1] + agent)
            self._agent_free.index_copy_(0, ag, end)
            # the tasks waiting on this one may start w after its end
            after = end.unsqueeze(-1) + self._wait_after.index_select(0, at)
            torch.maximum(self._release_rows, after, out=self._release_rows)
            self._times.append((at, start, end))
        self._assigned.index_copy_(0, at, agent)
        self._last_task.index_copy_(0, ag, task)
        self._open.index_fill_(0, at, False)
        self.pending.sub_(self._waiting.index_select(0, at))  # one predecessor less
