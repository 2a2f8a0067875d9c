"""Human learning curve ``y = c + k * exp(-beta * n)``, stochastic draws, and the estimator.

All functions work on problem batch TensorDicts (see :mod:`hybridnet_rl.problem.spec`) or their
``[B, N, M]`` tensors, and change only *human cells*: real tasks on real human agents. Robot
columns and padding are passed through unchanged, because robots are deterministic and do not
learn.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase

from hybridnet_rl.constants import (
    ESTIMATOR_DECAY,
    ESTIMATOR_STD0,
    EXACT_TIME_LIMIT,
    MAX_DURATION,
    MIN_DURATION,
)


def learning_curve(
    c: torch.Tensor, k: torch.Tensor, beta: torch.Tensor, repetitions: torch.Tensor
) -> torch.Tensor:
    """Duration after ``repetitions`` earlier executions, truncated to an integer (as reference).

    Integer durations keep makespans integral, which the exact CP-SAT model relies on.
    """
    return torch.trunc(c + k * torch.exp(-beta * repetitions.to(c.dtype)))


def curve_range(c, k, beta) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest duration :func:`learning_curve` gives over every number of repetitions.

    ``c + k * exp(-beta * n)`` moves monotonically from ``c + k`` (``n = 0``) towards ``c`` (when
    ``beta > 0``), so its extremes are those two ends. They are computed in float32, the dtype the
    environment evaluates the curve in, where rounding is monotone too, so no round's truncated
    duration lies outside ``[low, high]``. Validation uses this to refuse curves that would give a
    zero or negative duration in some later round.

    Args:
        c, k, beta: array-likes of one shape (learning-curve parameters).

    Returns:
        ``(low, high)`` float64 arrays of truncated durations.
    """
    c32, k32, beta32 = (np.asarray(x, dtype=np.float32) for x in (c, k, beta))
    with np.errstate(over="ignore", invalid="ignore"):  # inf/NaN are reported by the callers
        first = np.trunc(c32 + k32)
    last = np.where(beta32 > 0, np.trunc(c32), first)
    return np.minimum(first, last).astype(np.float64), np.maximum(first, last).astype(np.float64)


def curve_fault(
    c: np.ndarray, k: np.ndarray, beta: np.ndarray, mask: np.ndarray | bool = True
) -> tuple[tuple[int, ...], str] | None:
    """The first curve (where ``mask``) leaving ``1..EXACT_TIME_LIMIT`` in some round, or ``None``.

    Returns:
        ``(index, cause)``: the cell's index into the arrays and a description for an error.
    """
    low, high = curve_range(c, k, beta)
    bad = ~((low >= 1) & (high <= EXACT_TIME_LIMIT)) & mask
    if not bad.any():
        return None
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return idx, (
        f"learning curve (c = {c[idx]:.12g}, k = {k[idx]:.12g}, beta = {beta[idx]:.12g}) gives "
        f"durations from {low[idx]:.12g} to {high[idx]:.12g} over the rounds; every round's "
        f"must be in 1..{EXACT_TIME_LIMIT}"
    )


def human_cells(td: TensorDictBase) -> torch.Tensor:
    """``[B, N, M]`` bool: real tasks on real human agents."""
    agents = td["is_human"] & td["agent_mask"]
    return td["task_mask"].unsqueeze(-1) & agents.unsqueeze(-2)


def expected_durations(td: TensorDictBase, repetitions: torch.Tensor | None = None) -> torch.Tensor:
    """Deterministic durations after ``repetitions`` (default ``td["repetitions"]``).

    Human cells follow the learning curve of ``lc_c``, ``lc_k``, ``lc_beta``; every other cell keeps
    ``td["durations"]``.
    """
    reps = td["repetitions"] if repetitions is None else repetitions
    curve = learning_curve(td["lc_c"], td["lc_k"], td["lc_beta"], reps)
    return torch.where(human_cells(td), curve, td["durations"])


def moved_estimates(
    td: TensorDictBase, estimates: torch.Tensor, repetitions: torch.Tensor
) -> torch.Tensor:
    """``estimates`` moved along each human cell's learning curve from ``td["repetitions"]`` to
    ``repetitions`` (by ``curve(repetitions) - curve(td["repetitions"])``, at least 1); every
    other cell unchanged.

    A planner that only observes estimates predicts later rounds this way: it uses the curves'
    shape, never a true duration.
    """
    curve = learning_curve(td["lc_c"], td["lc_k"], td["lc_beta"], repetitions)
    now = learning_curve(td["lc_c"], td["lc_k"], td["lc_beta"], td["repetitions"])
    return torch.where(human_cells(td), (estimates + curve - now).clamp_min(1.0), estimates)


def _normal(
    mean: torch.Tensor, std: torch.Tensor, generator: torch.Generator | None
) -> torch.Tensor:
    device = generator.device if generator is not None else mean.device
    noise = torch.randn(mean.shape, generator=generator, device=device, dtype=mean.dtype)
    return mean + std * noise.to(mean.device)


def sample_durations(
    td: TensorDictBase,
    repetitions: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    clip: tuple[float, float] | None = (MIN_DURATION, MAX_DURATION),
) -> torch.Tensor:
    """One stochastic draw of every human duration (stochastic human proficiency).

    Each of ``c``, ``k``, ``beta`` is drawn independently per cell from ``Normal(mean, std)``
    (``lc_*`` and ``lc_*_std``); ``beta`` is floored at 0 so that practice never slows a human
    down. The duration ``int(c + k * exp(-beta * n))`` is then clipped to ``clip`` (the paper
    clips to the task-duration range). ``clip=None`` is the reference's unclipped draw, except
    that durations are kept at least 1 so schedules stay evaluable.

    Args:
        td: problem batch with the learning-curve keys.
        repetitions: ``[B, N, M]`` earlier executions (default ``td["repetitions"]``).
        generator: source of randomness (default: torch's global generator).
        clip: ``(low, high)`` duration range (numbers, or ``[B, 1, 1]`` tensors: one range per
            problem, see :func:`problem_duration_range`) or ``None``.

    Returns:
        ``[B, N, M]`` durations; robot and padding cells equal ``td["durations"]``.
    """
    reps = td["repetitions"] if repetitions is None else repetitions
    c = _normal(td["lc_c"], td["lc_c_std"], generator)
    k = _normal(td["lc_k"], td["lc_k_std"], generator)
    beta = _normal(td["lc_beta"], td["lc_beta_std"], generator).clamp_min(0.0)
    drawn = learning_curve(c, k, beta, reps)
    low, high = clip if clip is not None else (1.0, float("inf"))
    low_t = torch.as_tensor(low, device=drawn.device)
    if not bool((0 < low_t).all() and (low_t <= torch.as_tensor(high, device=drawn.device)).all()):
        raise ValueError(f"clip must satisfy 0 < low <= high, got {clip}")
    drawn = drawn.clamp(low, high)
    return torch.where(human_cells(td), drawn, td["durations"])


def problem_duration_range(
    td: TensorDictBase, declared: tuple[float, float]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per problem, the range its stochastic draws are clipped to: the ``declared`` range (the
    generator's, or the reference's 15..100) widened to cover the problem's own durations.

    The own durations are every real cell's expected and file duration and, for humans, the
    learning curve's floor ``c``. A problem inside the declared range keeps it exactly; one with
    a 500-unit task or 5-unit tasks is not pulled to 100 or 15.

    Returns:
        ``low``, ``high``: ``[B, 1, 1]`` tensors.
    """
    real = td["task_mask"].unsqueeze(-1) & td["agent_mask"].unsqueeze(-2)
    cells = [td["durations"], td["file_durations"]]
    floor = torch.where(human_cells(td) & (td["lc_c"] > 0), td["lc_c"], td["durations"])
    inf = torch.tensor(float("inf"), device=real.device)
    own_low = torch.stack([*cells, floor]).amin(0).where(real, inf)
    own_high = torch.stack(cells).amax(0).where(real, -inf)
    low = own_low.flatten(1).amin(1).clamp(max=declared[0]).clamp(min=1.0)
    high = own_high.flatten(1).amax(1).clamp(min=declared[1])
    return low.view(-1, 1, 1), high.view(-1, 1, 1)


def estimator_std(repetitions: torch.Tensor) -> torch.Tensor:
    """Learning Curve Estimator noise: ``ESTIMATOR_STD0 * exp(-ESTIMATOR_DECAY * n)``."""
    return ESTIMATOR_STD0 * torch.exp(-ESTIMATOR_DECAY * repetitions.float())


def estimate_durations(
    td: TensorDictBase,
    durations: torch.Tensor | None = None,
    repetitions: torch.Tensor | None = None,
    noise: bool = True,
    generator: torch.Generator | None = None,
    std_scale: float = 1.0,
) -> torch.Tensor:
    """The Learning Curve Estimator: what a scheduler observes of the durations.

    A human cell's estimate is ``Normal(d, estimator_std(n))`` around its true duration ``d``,
    truncated to an integer (as the reference stores it) and kept at least 1 so durations stay
    positive; the noise shrinks exponentially with the repetitions ``n`` of that (task, human)
    pair. Robots and padding are exact. With ``noise=False`` the estimate is exact everywhere.

    Args:
        td: problem batch (masks, ``is_human``, ``durations``, ``repetitions``).
        durations: ``[B, N, M]`` true durations (default ``td["durations"]``).
        repetitions: ``[B, N, M]`` (default ``td["repetitions"]``).
        noise: switch the estimator noise on or off.
        generator: source of randomness (default: torch's global generator).
        std_scale: multiple of :func:`estimator_std` (1: the estimator's; best-of-K's scenario
            ranking draws around the estimates with more).
    """
    dur = td["durations"] if durations is None else durations
    if not noise:
        return dur.clone()
    reps = td["repetitions"] if repetitions is None else repetitions
    std = (std_scale * estimator_std(reps)).to(dur.dtype)
    est = torch.trunc(_normal(dur, std, generator).clamp_min(1.0))
    return torch.where(human_cells(td), est, dur)
