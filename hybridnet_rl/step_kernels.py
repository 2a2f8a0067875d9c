"""Compiled per-step kernels of the decode loop: the partial schedule's update, the eligible tasks
and the deadline-aware mask, and the dynamic and assignment features.

A decode step is ``N`` times a few dozen small tensor operations on ``[R, N]`` and
``[R, M, N]`` tensors; on a CPU their per-call overhead, not their arithmetic, is most of the
time. With numba installed (``pip install numba``, wheels only) each group of them is one
compiled loop over the rows, writing into the caller's buffers. Each kernel does the same IEEE
single operations in the same order as the torch code it stands for (max, add, subtract,
multiply, clamp, comparisons; no reduction whose order could round differently), so the results
are bit for bit the torch code's; the torch code stays the fallback, used without numba, on
other devices and inside :func:`torch_only` (the tests run both).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import numpy as np
import torch

try:  # an optional accelerator: the torch code is the fallback
    import numba
except ImportError:  # pragma: no cover - depends on the install
    numba = None

#: ``HYBRIDNET_RL_KERNELS=0`` turns the kernels off for the process.
_ENABLED = [numba is not None and os.environ.get("HYBRIDNET_RL_KERNELS", "1") != "0"]


def available(*tensors: torch.Tensor) -> bool:
    """Whether the compiled kernels run on these tensors: numba is installed, they are not
    turned off, and every tensor is on the CPU."""
    return _ENABLED[0] and all(t.device.type == "cpu" for t in tensors)


@contextlib.contextmanager
def torch_only() -> Iterator[None]:
    """Decode with the torch code alone inside the block (the fallback, for comparisons)."""
    saved = _ENABLED[0]
    _ENABLED[0] = False
    try:
        yield
    finally:
        _ENABLED[0] = saved


def np_view(t: torch.Tensor) -> np.ndarray:
    """The numpy array sharing ``t``'s memory (``t`` on the CPU). A view costs about as much as
    a small tensor operation: the kernels' callers make those of their lasting buffers once."""
    return (t.detach() if t.requires_grad else t).numpy()


def _jit(fn):
    return numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn


def _inline(fn):
    """A helper of the kernels, inlined into them (a call per row with array slices costs more
    than the row's arithmetic)."""
    return numba.njit(inline="always")(fn) if numba is not None else fn


@_jit
def place_kernel(
    task, agent, active, n, m, assigned, last_task, open_, pending, waiting,
    timed, release, free, durations, wait_after, start, finish,
):  # fmt: skip
    """:meth:`PartialSchedule.place` for the active rows (flat buffers, rows of ``n``/``m``)."""
    for r in range(task.shape[0]):
        if not active[r]:
            continue
        t, a = task[r], agent[r]
        at, ag = r * n + t, r * m + a
        if timed:
            begin = max(release[at], free[ag])
            end = begin + durations[at * m + a]
            free[ag] = end
            for i in range(n):
                after = end + wait_after[at, i]
                if after > release[r * n + i]:
                    release[r * n + i] = after
            start[at], finish[at] = begin, end
        assigned[at] = a
        last_task[ag] = t
        open_[at] = False
        for i in range(n):
            pending[r * n + i] -= waiting[at, i]


@_jit
def eligible_kernel(open_, pending, task_mask, done, out):
    """:meth:`PartialSchedule.eligible` into ``out`` ``[R, N]``."""
    rows, n = open_.shape
    for r in range(rows):
        any_ready = False
        for i in range(n):
            ready = open_[r, i] and pending[r, i] == 0
            out[r, i] = ready
            any_ready |= ready
        if not any_ready:
            for i in range(n):
                out[r, i] = task_mask[r, i] if done[r] else open_[r, i]


@_jit
def deadline_kernel(
    eligible, open_, release, free, real, duration, limit, latest_end, finish, task_ok, agent_ok
):  # fmt: skip
    """:class:`~hybridnet_rl.policies.decoding.DeadlineMask` into ``task_ok`` ``[R, M, N]`` and
    ``agent_ok`` ``[R, M]`` (its ``any`` over the tasks), with the earliest finish ``[R, M, N]``
    left in ``finish``."""
    rows, m, n = duration.shape
    inf = np.float32(np.inf)
    count = np.zeros(n, np.int64)
    for r in range(rows):
        for i in range(n):
            count[i] = 0
        for a in range(m):
            for i in range(n):
                f = max(release[r, i], free[r, a]) + duration[r, a, i]
                finish[r, a, i] = f
                ok = f <= limit[r, i]
                task_ok[r, a, i] = ok
                count[i] += ok
        for a in range(m):
            # min over j != i of latest_end where only a can still make j: the lowest two
            low, second, where = inf, inf, -1
            for j in range(n):
                if task_ok[r, a, j] and count[j] == 1 and open_[r, j]:
                    x = latest_end[r, a, j]
                    if x < low:
                        low, second, where = x, low, j
                    elif x < second:
                        second = x
            if where >= 0:
                for i in range(n):
                    bound = second if i == where else low
                    task_ok[r, a, i] = task_ok[r, a, i] and finish[r, a, i] <= bound
        passed = False
        for a in range(m):
            for i in range(n):
                ok = task_ok[r, a, i] and eligible[r, i] and real[r, a]
                task_ok[r, a, i] = ok
                passed |= ok
        for a in range(m):
            any_task = False
            for i in range(n):
                if not passed:
                    task_ok[r, a, i] = eligible[r, i] and real[r, a]
                any_task |= task_ok[r, a, i]
            agent_ok[r, a] = any_task


if numba is not None:
    from llvmlite import ir
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):
        """``a * b + c`` rounded once (LLVM's ``fma``, in hardware where there is one)."""

        def codegen(context, builder, signature, args):
            single = ir.FloatType()
            kind = ir.FunctionType(single, [single] * 3)
            fn = builder.module.declare_intrinsic("llvm.fma", [single], kind)
            return builder.call(fn, args)

        return numba.float32(numba.float32, numba.float32, numba.float32), codegen

else:  # pragma: no cover - the kernels are not used without numba

    def fma(a, b, c):
        return a * b + c


@_inline
def _clip(x, clip):
    return min(max(x, -clip), clip)


@_inline
def _agent_features(free, real, scale, clip, r, out):
    """``HybridNetPolicy._agent_features`` of row ``r`` into ``out`` ``[M]``."""
    m = free.shape[1]
    first = np.float32(np.inf)
    for a in range(m):
        if real[r, a] and free[r, a] < first:
            first = free[r, a]
    for a in range(m):
        out[a] = min((free[r, a] - first) * scale, clip)


@_jit
def agent_features_kernel(free, real, per_duration, clip, out):
    """``HybridNetPolicy._agent_features`` into ``out`` ``[R, M, 1]``."""
    for r in range(free.shape[0]):
        _agent_features(free, real, per_duration[r, 0], clip, r, out[r, :, 0])


@_jit
def agent_pre_kernel(linear, v, free, real, per_duration, clip, dynamic, weight, out):
    """The agent selector's hidden layer after its ReLU into ``out`` ``[R, M, H]``:
    ``relu(linear + v + features x weight)``, the features' product (one input, so one
    rounding) added as the torch code adds ``F.linear``'s."""
    rows, m, width = linear.shape
    zero = np.float32(0.0)
    features = np.zeros(m, np.float32)
    for r in range(rows):
        if dynamic:
            _agent_features(free, real, per_duration[r, 0], clip, r, features)
        row = v[r]
        for a in range(m):
            lin, o, f = linear[r, a], out[r, a], features[a]
            if dynamic:
                for h in range(width):
                    x = lin[h] + row[h]
                    x = x + f * weight[0, h]
                    o[h] = zero if x < zero else x
            else:
                for h in range(width):
                    x = lin[h] + row[h]
                    o[h] = zero if x < zero else x


@_jit
def _row_features(
    agent, release, free, durations, limit, by_agent, real, per_duration, clip, dynamic,
    assignment, r, out,
):  # fmt: skip
    """Each task of row ``r`` on the row's chosen agent into ``out`` ``[N, 5]``: the three
    dynamic features, then the two assignment features (each where asked). One call per row:
    a call per task, with its array arguments, costs more than the task's arithmetic."""
    a = agent[r]
    scale, here = per_duration[r, 0], free[r, a]
    makespan = np.float32(0.0)
    for b in range(free.shape[1]):
        makespan = max(makespan, free[r, b] if real[r, b] else np.float32(0.0))
    for i in range(out.shape[0]):
        if dynamic:
            begin = max(release[r, i], here)
            duration = durations[r, i, a]
            out[i, 0] = _clip((begin - here) * scale, clip)
            out[i, 1] = _clip(duration * scale, clip)
            out[i, 2] = _clip((limit[r, i] - begin - duration) * scale, clip)
        if assignment:
            first = np.float32(np.inf)
            own = first
            for b in range(free.shape[1]):
                f = max(release[r, i], free[r, b]) + by_agent[r, b, i]
                first = min(first, f)
                if b == a:
                    own = f
            out[i, 3] = _clip((own - first) * scale, clip)
            out[i, 4] = _clip((own - makespan) * scale, clip)


@_jit
def task_features_kernel(
    agent, release, free, durations, limit, by_agent, real, per_duration, clip,
    dynamic, assignment, task_out, assignment_out,
):  # fmt: skip
    """``HybridNetPolicy._task_features`` into ``task_out`` ``[R, N, 3]`` and
    ``_assignment_features`` into ``assignment_out`` ``[R, N, 2]``, each if asked."""
    rows, n = release.shape
    row = np.zeros((n, 5), np.float32)
    for r in range(rows):
        _row_features(
            agent, release, free, durations, limit, by_agent, real, per_duration, clip,
            dynamic, assignment, r, row,
        )  # fmt: skip
        for i in range(n):
            if dynamic:
                task_out[r, i, 0], task_out[r, i, 1], task_out[r, i, 2] = (
                    row[i, 0],
                    row[i, 1],
                    row[i, 2],
                )
            if assignment:
                assignment_out[r, i, 0], assignment_out[r, i, 1] = row[i, 3], row[i, 4]


@_jit
def task_pre_kernel(
    base, v, agent, release, free, durations, limit, by_agent, real, per_duration, clip,
    dynamic, assignment, dynamic_weight, assignment_weight, out,
):  # fmt: skip
    """The task selector's hidden layer after its ReLU into ``out`` ``[R, N, H]``:
    ``relu(base + v + dynamic x dynamic_weight + assignment x assignment_weight)`` with the
    features of :func:`task_features_kernel`. Each product is added as ``addmm_`` adds it on
    the CPU (its products summed first, as a chain of fused multiply-adds from the first
    product, then added to the sum so far), so the bits are ``addmm_``'s."""
    rows, n, width = base.shape
    zero = np.float32(0.0)
    # the weights' rows, sliced once (per-element 2-d indexing keeps the loops scalar)
    d0, d1, d2 = dynamic_weight[0], dynamic_weight[-1], dynamic_weight[-1]
    if dynamic:
        d1, d2 = dynamic_weight[1], dynamic_weight[2]
    a0, a1 = assignment_weight[0], assignment_weight[-1]
    features = np.zeros((n, 5), np.float32)
    for r in range(rows):
        if dynamic or assignment:
            _row_features(
                agent, release, free, durations, limit, by_agent, real, per_duration, clip,
                dynamic, assignment, r, features,
            )  # fmt: skip
        row = v[r]
        for i in range(n):
            f0, f1, f2, g0, g1 = (
                features[i, 0],
                features[i, 1],
                features[i, 2],
                features[i, 3],
                features[i, 4],
            )
            b, o = base[r, i], out[r, i]
            if dynamic and assignment:
                for h in range(width):
                    x = b[h] + row[h]
                    x = x + fma(f2, d2[h], fma(f1, d1[h], f0 * d0[h]))
                    x = x + fma(g1, a1[h], g0 * a0[h])
                    o[h] = zero if x < zero else x
            elif dynamic:
                for h in range(width):
                    x = b[h] + row[h]
                    x = x + fma(f2, d2[h], fma(f1, d1[h], f0 * d0[h]))
                    o[h] = zero if x < zero else x
            elif assignment:
                for h in range(width):
                    x = b[h] + row[h]
                    x = x + fma(g1, a1[h], g0 * a0[h])
                    o[h] = zero if x < zero else x
            else:
                for h in range(width):
                    x = b[h] + row[h]
                    o[h] = zero if x < zero else x
