"""The problem TensorDict: construction from arrays, validation and padding into batches.

A single problem is a :class:`ProblemSpec` (numpy arrays, 0-based task and agent ids). A batch is a
``tensordict.TensorDict`` with ``batch_size=[B]`` padded to the largest task count, with the keys
of the design's TensorDict contract (see ``docs``/README):

``durations`` ``[B,N,M]``, ``estimated_durations`` ``[B,N,M]``, ``file_durations`` ``[B,N,M]``,
``task_mask`` ``[B,N]``, ``agent_mask`` ``[B,M]``, ``deadline`` ``[B,N]`` (``inf`` where none),
``wait`` / ``wait_mask`` ``[B,N,N]``, ``is_human`` ``[B,M]``, ``horizon`` ``[B]``, learning-curve
parameters ``lc_c``, ``lc_k``, ``lc_beta`` and their ``_std`` ``[B,N,M]``, ``repetitions``
``[B,N,M]``, ``round`` ``[B]`` and ``problem_index`` ``[B]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict

from hybridnet_rl.constants import EXACT_TIME_LIMIT
from hybridnet_rl.problem.humans import curve_fault, curve_range

LC_KEYS: tuple[str, ...] = ("lc_c", "lc_c_std", "lc_k", "lc_k_std", "lc_beta", "lc_beta_std")


class ProblemError(ValueError):
    """A problem's data is malformed; the message names the problem and what is wrong."""


class DurationShape:
    """``num_tasks`` and ``num_agents`` of a one-problem record with a ``durations`` ``[N, M]``
    array (:class:`ProblemSpec` and the reference EDF's per-problem data)."""

    durations: np.ndarray

    @property
    def num_tasks(self) -> int:
        return self.durations.shape[0]

    @property
    def num_agents(self) -> int:
        return self.durations.shape[1]


@dataclass
class ProblemSpec(DurationShape):
    """One scheduling problem, 0-based task and agent ids.

    Attributes:
        durations: ``[N, M]`` executed duration at zero repetitions (robots constant; humans
            ``c + k``).
        deadline: ``[N]`` absolute finish deadline, ``inf`` where a task has none.
        waits: ``[K, 3]`` rows ``(i, j, w)``: task ``i`` starts at least ``w`` after ``j`` ends.
        is_human: ``[M]`` agent kind.
        file_durations: ``[N, M]`` the reference file matrix (STN bounds and horizon under the
            ``reference`` semantics). Defaults to ``durations``.
        horizon: latest allowed finish. Defaults to the largest column sum of
            ``file_durations`` (the reference ``max_deadline`` with ``C = 1``).
        lc: learning-curve parameters, ``LC_KEYS`` -> ``[N, M]`` arrays (0 for robots). Defaults
            to a flat curve: ``c = durations``, ``k = 0``.
        name: identifier used in error messages and results.

    Exact results: batches hold times in float32, which represents every integer up to
    ``EXACT_TIME_LIMIT = 2**24`` and no further. A spec is therefore refused
    (:class:`ProblemError`) unless every duration (both sets, every round of the learning
    curves), deadline, wait and the horizon is within that limit *and* each task's longest
    duration summed plus every wait is too: every start and finish time is a sum of durations
    and waits along one path, which uses each task and each wait at most once, so this bounds
    every time, makespan included. With integer data (all the reference format holds) every
    time is then computed exactly. Learning curves must also give durations of at least 1 in
    every round (``c + k >= 1`` and, when ``beta > 0``, ``c >= 1``).
    """

    durations: np.ndarray
    deadline: np.ndarray | None = None
    waits: np.ndarray | None = None
    is_human: np.ndarray | None = None
    file_durations: np.ndarray | None = None
    horizon: float | None = None
    lc: dict[str, np.ndarray] = field(default_factory=dict)
    name: str = "problem"

    def __post_init__(self) -> None:
        self.durations = np.asarray(self.durations, dtype=np.float64)
        if self.durations.ndim != 2:
            self._fail(f"durations must be 2-D [tasks, agents], got shape {self.durations.shape}")
        n, m = self.durations.shape
        if n == 0 or m == 0:
            self._fail(f"needs at least one task and one agent, got shape {self.durations.shape}")
        self._check_durations("durations", self.durations)
        self.deadline = self._array("deadline", self.deadline, (n,), np.inf)
        self._check_deadline(self.deadline)
        self.is_human = self._array("is_human", self.is_human, (m,), False).astype(bool)
        self.file_durations = self._array("file_durations", self.file_durations, (n, m), None)
        self._check_durations("file_durations", self.file_durations)
        self.waits = self._check_waits(self.waits, n)
        defaults = {"lc_c": self.durations * self.is_human, "lc_beta": np.zeros((n, m))}
        self.lc = {
            key: self._array(key, self.lc.get(key), (n, m), defaults.get(key, 0.0))
            for key in LC_KEYS
        }
        self._check_learning_curves()
        self._check_exact_range()
        if self.horizon is None:
            self.horizon = float(self.file_durations.sum(axis=0).max())
        if not 0 < self.horizon <= EXACT_TIME_LIMIT:
            self._fail(f"horizon must be in (0, {EXACT_TIME_LIMIT}], got {self.horizon}")

    def _fail(self, what: str) -> None:
        raise ProblemError(f"{self.name}: {what}")

    def _array(self, key: str, value, shape: tuple[int, ...], default) -> np.ndarray:
        if value is None:
            if default is None:
                return self.durations.copy()
            return np.broadcast_to(np.asarray(default, dtype=np.float64), shape).copy()
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != shape:
            self._fail(f"{key} must have shape {shape}, got {arr.shape}")
        return arr

    def _check_durations(self, key: str, arr: np.ndarray) -> None:
        bad = ~((arr > 0) & (arr <= EXACT_TIME_LIMIT))  # catches NaN and inf as well
        if bad.any():
            task, agent = map(int, np.argwhere(bad)[0])
            value = arr[task, agent]
            self._fail(
                f"{key}[task {task}, agent {agent}] = {value} (must be positive, not NaN, and "
                f"at most {EXACT_TIME_LIMIT})"
            )

    def _check_deadline(self, deadline: np.ndarray) -> None:
        bad = ~((np.abs(deadline) <= EXACT_TIME_LIMIT) | (deadline == np.inf))
        if bad.any():
            task = int(np.argmax(bad))
            self._fail(
                f"deadline[task {task}] = {deadline[task]} (must be inf for none, or a number of "
                f"magnitude at most {EXACT_TIME_LIMIT})"
            )

    def _check_learning_curves(self) -> None:
        for key in LC_KEYS:
            if not np.isfinite(self.lc[key]).all():
                self._fail(f"{key} holds a non-finite value (NaN or inf)")
        if (self.lc["lc_beta"] < 0).any() or any((self.lc[k] < 0).any() for k in LC_KEYS[1::2]):
            self._fail("learning-curve beta and standard deviations must be non-negative")
        fault = curve_fault(self.lc["lc_c"], self.lc["lc_k"], self.lc["lc_beta"], self.is_human)
        if fault is not None:
            (task, agent), cause = fault
            self._fail(f"task {task} on human {agent}: {cause}")

    def _check_exact_range(self) -> None:
        """Refuse problems whose times could leave the range float32 holds exactly.

        Every start and finish time is a sum of durations and waits along one path of the
        precedence graph, which visits each task and each wait at most once; so each task's
        longest duration (either duration set, any round) summed, plus every wait, bounds them
        all.
        """
        _, human_high = curve_range(self.lc["lc_c"], self.lc["lc_k"], self.lc["lc_beta"])
        longest = np.maximum(self.durations, self.file_durations)
        longest = np.where(self.is_human, np.maximum(longest, human_high), longest)
        total = float(longest.max(axis=1).sum() + self.waits[:, 2].sum())
        if total > EXACT_TIME_LIMIT:
            self._fail(
                f"times can reach {total:.0f} (each task's longest duration plus every wait), "
                f"beyond {EXACT_TIME_LIMIT} = 2**24, the largest integer the float32 evaluator "
                "holds exactly"
            )

    def _check_waits(self, waits, n: int) -> np.ndarray:
        if waits is None:
            return np.zeros((0, 3))
        arr = np.asarray(waits, dtype=np.float64).reshape(-1, 3) if np.size(waits) else None
        if arr is None:
            return np.zeros((0, 3))
        for i, j, w in arr:
            if not (float(i).is_integer() and float(j).is_integer()):
                self._fail(f"wait ({i}, {j}, {w}) has non-integer task ids")
            if not (0 <= i < n and 0 <= j < n):
                self._fail(f"wait ({int(i)}, {int(j)}, {w}) refers to a missing task (N = {n})")
            if i == j:
                self._fail(f"wait ({int(i)}, {int(j)}, {w}) relates a task to itself")
            if not 0 <= w <= EXACT_TIME_LIMIT:
                self._fail(
                    f"wait ({int(i)}, {int(j)}, {w}) must be in 0..{EXACT_TIME_LIMIT} (negative, "
                    "NaN or too large)"
                )
        pairs = {(int(i), int(j)) for i, j, _ in arr}
        if len(pairs) != len(arr):
            self._fail("more than one wait for the same ordered task pair")
        return arr


def problem_batch(specs: Sequence[ProblemSpec]) -> TensorDict:
    """Pad problems of different sizes into one batch TensorDict (``batch_size=[B]``)."""
    if not specs:
        raise ProblemError("cannot build a batch from zero problems")
    b = len(specs)
    n = max(s.num_tasks for s in specs)
    m = max(s.num_agents for s in specs)
    f32 = dict(dtype=torch.float32)
    dur = torch.ones(b, n, m, **f32)
    file_dur = torch.ones(b, n, m, **f32)
    lc = {key: torch.zeros(b, n, m, **f32) for key in LC_KEYS}
    deadline = torch.full((b, n), float("inf"), **f32)
    wait = torch.zeros(b, n, n, **f32)
    wait_mask = torch.zeros(b, n, n, dtype=torch.bool)
    task_mask = torch.zeros(b, n, dtype=torch.bool)
    agent_mask = torch.zeros(b, m, dtype=torch.bool)
    is_human = torch.zeros(b, m, dtype=torch.bool)
    horizon = torch.zeros(b, **f32)
    for idx, s in enumerate(specs):
        nt, na = s.num_tasks, s.num_agents
        dur[idx, :nt, :na] = torch.from_numpy(s.durations)
        file_dur[idx, :nt, :na] = torch.from_numpy(s.file_durations)
        for key in LC_KEYS:
            lc[key][idx, :nt, :na] = torch.from_numpy(s.lc[key])
        deadline[idx, :nt] = torch.from_numpy(s.deadline)
        if len(s.waits):
            i, j = s.waits[:, 0].astype(int), s.waits[:, 1].astype(int)
            wait[idx, i, j] = torch.from_numpy(s.waits[:, 2]).float()
            wait_mask[idx, i, j] = True
        task_mask[idx, :nt] = True
        agent_mask[idx, :na] = True
        is_human[idx, :na] = torch.from_numpy(s.is_human)
        horizon[idx] = s.horizon
    return TensorDict(
        {
            "durations": dur,
            "estimated_durations": dur.clone(),
            "file_durations": file_dur,
            **lc,
            "deadline": deadline,
            "wait": wait,
            "wait_mask": wait_mask,
            "task_mask": task_mask,
            "agent_mask": agent_mask,
            "is_human": is_human,
            "horizon": horizon,
            "repetitions": torch.zeros(b, n, m, dtype=torch.int64),
            "round": torch.zeros(b, dtype=torch.int64),
            "problem_index": torch.arange(b, dtype=torch.int64),
        },
        batch_size=[b],
    )


def problem_spec(td: TensorDict, index: int, name: str | None = None) -> ProblemSpec:
    """Extract problem ``index`` of a batch back into a :class:`ProblemSpec` (padding removed)."""
    row = td[index]
    nt = int(row["task_mask"].sum())
    na = int(row["agent_mask"].sum())
    waits = torch.nonzero(row["wait_mask"][:nt, :nt])
    wait_rows = [(int(i), int(j), float(row["wait"][i, j])) for i, j in waits]
    return ProblemSpec(
        durations=row["durations"][:nt, :na].double().numpy(),
        deadline=row["deadline"][:nt].double().numpy(),
        waits=np.array(wait_rows).reshape(-1, 3),
        is_human=row["is_human"][:na].numpy(),
        file_durations=row["file_durations"][:nt, :na].double().numpy(),
        horizon=float(row["horizon"]),
        lc={key: row[key][:nt, :na].double().numpy() for key in LC_KEYS},
        name=name or f"problem_{index}",
    )
