"""Multi-round scheduling environment (TorchRL ``EnvBase``, batched): its specs, its state
across rounds (repetitions, learning curves, the round count) and rendering; one round's
observation and scoring are :mod:`hybridnet_rl.envs.rounds`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from hybridnet_rl.constants import MAX_DURATION, MIN_DURATION
from hybridnet_rl.envs.actions import random_schedule
from hybridnet_rl.envs.render import RENDER_MODES, GanttWindow, check_render_mode, gantt_frame
from hybridnet_rl.envs.rounds import estimate, first_observation, initial_results, play_round
from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.problem.generator import ProblemGenerator, get_generator
from hybridnet_rl.problem.humans import expected_durations

#: Evaluation results written by every step (and their initial values at reset).
RESULT_KEYS: tuple[str, ...] = (
    "makespan",
    "feasible",
    "num_executed",
    "failure",
    "start_time",
    "finish_time",
)


class MultiRoundSchedulingEnv(EnvBase):
    """The paper's multi-round environment: one step is one round, its action a whole schedule.

    The state is a problem batch TensorDict (:mod:`hybridnet_rl.problem.spec`); the observation
    holds
    all of its keys plus the previous round's results (:data:`RESULT_KEYS`; at reset
    ``makespan = 0``, ``feasible = False``, ``num_executed = 0``, times ``nan``) and
    ``realized_durations``, the durations the last round actually executed with (one stochastic
    draw per cell in stochastic mode; at reset, the expected durations). ``durations`` are
    the true expected durations of the current round; policies should plan with
    ``estimated_durations`` (the Learning Curve Estimator's output), which equals ``durations``
    when ``settings.estimator_noise`` is off.

    A step evaluates ``action`` (``[B, N, 2]`` int64, see :mod:`hybridnet_rl.problem.schedule`) with
    ``durations``, or with one stochastic draw per cell when ``settings.stochastic``; writes
    ``reward``
    (:func:`~hybridnet_rl.problem.reward.schedule_reward`, with the round's expected ``durations``
    in
    the penalty term) and the results; adds one repetition for every executed (task, agent) pair;
    moves human ``durations`` along their learning curves; redraws the estimates; and increments
    ``round``. The episode is done after ``settings.rounds`` steps. The round itself (the
    stochastic draw, the evaluation and the reward) is
    :func:`~hybridnet_rl.envs.rounds.play_round`.

    Under ``settings.semantics == "reference"`` the environment behaves as the reference code
    actually ran (docs/reference-semantics.md §3.6): repetitions are never recorded, so human
    durations and the estimator noise never change between rounds; schedules are checked with
    the reference prefix rule. (The reference estimator ignored its noise flag and was always noisy:
    set ``estimator_noise=True`` to match it.)

    The estimator is centred on the expected durations (``durations``), also in stochastic
    mode; the penalty term of an infeasible reward uses them too, since pairs that did not run
    have no realized duration.

    Args:
        generator: draws fresh problems at every reset (a :class:`ProblemGenerator`, a
            :class:`~hybridnet_rl.problem.mixture.MixtureGenerator` or a preset name). The
            environment
            owns it: :meth:`set_seed` reseeds it. Default (when ``problems`` is not given
            either): the ``small`` preset. A mixture's batches change their task count and
            team between resets; the specs follow the last reset.
        problems: a fixed problem batch; every reset restarts from it.
        batch_size: number of parallel problems (default: ``problems``' batch size, or 1).
        settings: the :class:`~hybridnet_rl.envs.RunSettings` (rounds, semantics, stochastic
            durations, estimator noise, execution rule, infeasible coefficient, seed); default
            ``RunSettings()``. Read them back as ``env.settings``.
        duration_range: declared range of stochastic draws (default: the generator's range,
            or ``MIN_DURATION..MAX_DURATION``); each problem's draws are clipped to it widened
            to the problem's own durations (:func:`~hybridnet_rl.humans.problem_duration_range`).
        device: device of all tensors.
        render_mode: ``"rgb_array"`` (:meth:`render` returns the Gantt chart of the last
            round as an ``[H, W, 3]`` uint8 image), ``"human"`` (draws it into a matplotlib
            window) or ``None`` (the default: ``rgb_array`` when :meth:`render` is called).
    """

    batch_locked = True
    #: As gymnasium's ``metadata``: the modes :meth:`render` takes.
    metadata = {"render_modes": list(RENDER_MODES)}

    def __init__(
        self,
        generator: ProblemGenerator | str | None = None,
        problems: TensorDictBase | None = None,
        batch_size: int | Sequence[int] | torch.Size | None = None,
        settings: RunSettings | None = None,
        duration_range: tuple[float, float] | None = None,
        device: torch.device | str = "cpu",
        render_mode: str | None = None,
    ) -> None:
        check_render_mode(render_mode)
        if generator is not None and problems is not None:
            raise ValueError("pass either a generator or a fixed problems batch, not both")
        if settings is None:
            settings = RunSettings()
        elif not isinstance(settings, RunSettings):
            raise TypeError(f"settings must be a RunSettings, got {type(settings).__name__}")
        if isinstance(generator, str):
            generator = get_generator(generator)
        if generator is None and problems is None:
            generator = get_generator("small")
        size = self._batch_size(batch_size, problems)
        super().__init__(device=device, batch_size=size)
        self.render_mode = render_mode
        #: What :meth:`render` draws: the last reset's or step's output and its schedule.
        self._shown: tuple[TensorDictBase, torch.Tensor | None] | None = None
        self._window: GanttWindow | None = None
        self.generator = generator
        self.problems = None if problems is None else problems.clone().to(self.device)
        self.settings = settings
        if duration_range is None:
            duration_range = getattr(generator, "duration_range", (MIN_DURATION, MAX_DURATION))
        self.duration_range = tuple(float(v) for v in duration_range)
        self.rng = torch.Generator()
        if settings.seed is None:
            # Derived from torch's global RNG, so torch.manual_seed controls an unseeded env; a
            # generator passed in keeps its own seed.
            self.rng.manual_seed(int(torch.randint(0, 2**62, (1,))))
        else:
            self.set_seed(settings.seed)
        template = self.problems if generator is None else generator.batch([])
        self._problem_keys = tuple(template.keys())
        self._make_specs(template)

    @staticmethod
    def _batch_size(batch_size, problems: TensorDictBase | None) -> torch.Size:
        if problems is not None and problems.batch_dims != 1:
            raise ValueError(f"problems must have one batch dimension, got {problems.batch_size}")
        if batch_size is None:
            return problems.batch_size if problems is not None else torch.Size([1])
        size = torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)
        if len(size) != 1:
            raise ValueError(f"batch_size must be one-dimensional, got {tuple(size)}")
        if problems is not None and size != problems.batch_size:
            raise ValueError(
                f"batch_size {tuple(size)} does not match problems {tuple(problems.batch_size)}"
            )
        return size

    def _make_specs(self, template: TensorDictBase) -> None:
        b = self.batch_size
        n, m = template["durations"].shape[-2:]

        def leaf(shape: Sequence[int], dtype: torch.dtype):
            shape = (*b, *shape)
            if dtype == torch.bool:
                return Binary(shape=shape, dtype=torch.bool, device=self.device)
            return Unbounded(shape=shape, dtype=dtype, device=self.device)

        obs = {key: leaf(template[key].shape[1:], template[key].dtype) for key in template.keys()}
        obs["round"] = Bounded(
            0, self.settings.rounds, shape=b, dtype=torch.int64, device=self.device
        )
        for key, value in initial_results(template).items():
            obs[key] = leaf(value.shape[1:], value.dtype)
        self.observation_spec = Composite(obs, shape=b, device=self.device)
        high = torch.tensor([n - 1, m - 1], device=self.device).expand(*b, n, 2)
        self.action_spec = Bounded(
            -1, high, shape=(*b, n, 2), dtype=torch.int64, device=self.device
        )
        self.reward_spec = Unbounded(shape=(*b, 1), device=self.device)
        self.done_spec = Composite(
            done=Binary(shape=(*b, 1), dtype=torch.bool, device=self.device),
            terminated=Binary(shape=(*b, 1), dtype=torch.bool, device=self.device),
            shape=b,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        """Reseed the stochastic draws, the estimator and the problem generator."""
        if seed is None:
            seed = int(torch.randint(0, 2**62, (1,)))
        self.rng.manual_seed(int(seed))
        if self.generator is not None:
            self.generator.reseed(int(seed))

    def _fresh_problems(self) -> TensorDictBase:
        if self.generator is None:
            return self.problems.clone()
        return self.generator(self.batch_size[0], self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        out = self._fresh_problems()
        if out["durations"].shape != self.observation_spec["durations"].shape:
            # a mixture generator (hybridnet_rl.problem.mixture) draws another task range or team
            self._make_specs(out)
        out = first_observation(out, self.settings, self.rng)
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is not None and not mask.all():
            keep = ~mask.reshape(self.batch_size)
            old = tensordict.select(*out.keys(), strict=True)
            out = out.apply(
                lambda new, prev: torch.where(_expand(keep, new), prev, new),
                old,
                batch_size=out.batch_size,
            )
        self._shown = (out, None)
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        td = tensordict
        action = td["action"]
        settings = self.settings
        result = play_round(td, action, settings, self.rng, self.duration_range)
        out = td.select(*self._problem_keys, strict=True)
        if settings.semantics != "reference":
            out["repetitions"] = td["repetitions"] + executed_pairs(
                action, result["num_executed"], td["repetitions"].shape[-1]
            )
            out["durations"] = expected_durations(out)
        out["estimated_durations"] = estimate(out, settings, self.rng)
        out["round"] = td["round"] + 1
        out.update(result.select(*RESULT_KEYS))
        out["realized_durations"] = result["realized_durations"]
        out["num_executed"] = out["num_executed"].long()
        done = (out["round"] >= settings.rounds).unsqueeze(-1)
        out["reward"] = result["reward"].unsqueeze(-1)
        out["done"] = done
        out["terminated"] = done.clone()
        self._shown = (out, action)
        return out

    def render(self, index: int = 0) -> np.ndarray | None:
        """The Gantt chart of problem ``index``'s last round (of the last reset or step).

        Returns:
            ``[H, W, 3]`` uint8 under ``render_mode="rgb_array"`` (or ``None``); ``None``
            under ``"human"``, which draws into a matplotlib window instead.
        """
        if self._shown is None:
            raise RuntimeError("render() draws the last round: call reset() first")
        state, action = self._shown
        if not 0 <= index < state.batch_size[0]:
            raise IndexError(f"index {index} is outside the batch of {state.batch_size[0]}")
        if self.render_mode == "human":
            self._window = self._window or GanttWindow()
            self._window.show(state, action, index, self.settings.rounds)
            return None
        return gantt_frame(state, action, index, self.settings.rounds)

    def close(self, *, raise_if_closed: bool = True):
        if self._window is not None:
            self._window.close()
            self._window = None
        return super().close(raise_if_closed=raise_if_closed)

    def rand_action(self, tensordict: TensorDictBase | None = None) -> TensorDictBase:
        """Write a uniformly random *valid* schedule into ``action``.

        Overrides the spec-based default, which would draw invalid schedules; it uses torch's
        global generator, like TorchRL's specs.
        """
        if tensordict is None:
            raise ValueError("rand_action needs the current observation (task and agent masks)")
        tensordict.set("action", random_schedule(tensordict))
        return tensordict


def _expand(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return mask.reshape(mask.shape + (1,) * (like.dim() - mask.dim())).expand_as(like)


def executed_pairs(action: torch.Tensor, num_executed: torch.Tensor, m: int) -> torch.Tensor:
    """``[B, N, M]`` int64: 1 for every (task, agent) pair among the first ``num_executed`` rows."""
    b, n, _ = action.shape
    rows = torch.arange(n, device=action.device)
    ran = (rows < num_executed.unsqueeze(-1)) & (action[..., 0] >= 0)
    flat = (action[..., 0].clamp(0) * m + action[..., 1].clamp(0)).long()
    counts = torch.zeros(b, n * m, dtype=torch.int64, device=action.device)
    counts.scatter_add_(1, flat, ran.long())
    return counts.view(b, n, m)
