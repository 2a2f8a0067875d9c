"""The size and team curriculum: problems from a mixture of task ranges and teams.

A :class:`MixtureGenerator` draws a *component* (a task range and a team, :class:`Component`)
and then problems of that component with a
:class:`~hybridnet_rl.problem.generator.ProblemGenerator`, so the reference distributions, the
vectorized drawing and the rejection rules are those of :mod:`hybridnet_rl.problem.generator`.
The component is drawn from the seed of :meth:`reseed` (its own stream, apart from the
problems'), so every training step, whose env is reseeded with the step's seed, plays one
component, and the same seed gives the same component and problems.
Under blocks (data-parallel ranks) the collector pins the step's component with
:meth:`select`, so all blocks of a step share it and each keeps its own problems.

Why one component per step and not every problem its own: a batch is padded to one task count
and team, and the policy's cost grows with the padded size, not the real one (the encoder's
STN shortest paths are cubic in ``2N + 2`` events, the decoder takes ``N`` steps): a 10-task
problem padded to 220 tasks costs as much as a 220-task one. Padding over agents does work
(``agent_mask``; the policy, the decoding masks and the evaluator honour it), so
:func:`~hybridnet_rl.problem.spec.problem_batch` can put problems of several components into one
batch for evaluation, but training on such batches would spend most of its time on padding.

Components come from ranges (``num_tasks``, ``num_robots``, ``num_humans``, the ``mix`` preset:
10-220 tasks, 1-8 robots, 0-8 humans) or from a list (``components``: preset names or
mappings). From ranges: a centre task count ``c`` log-uniform in ``num_tasks`` (each doubling
of the size gets the same share of steps; uniform counts would spend most steps, and most of
the time, above 100 tasks), the task range ``c ± task_spread·c`` clipped to ``num_tasks`` (the
presets' ±10 %), and robots and humans uniform in their ranges, redrawn while the team is
empty. From a list: one entry, uniformly.

Rejection (``rejection=None``, the default): ``"problem"`` (the reference rule) for teams of at
most :data:`PROBLEM_REJECTION_MAX_ROBOTS` robots, ``"task"`` above. Deadlines are drawn from
``1..10N/R``, so the share of first draws the reference rule accepts hardly depends on ``N``
but falls with the robots ``R`` (and rises with the humans, whose shorter durations leave the
deadlines more room): 10-33 % with 1 robot, 2-16 % with 2, 0.7-7 % with 3 and 0-4 % with 4
or more (0 to 8 humans; ``benchmarks/results/mixture_generator.md``). A step of 64 problems of
about 220 tasks then takes 4 s to draw with 2 robots and no humans, 12 s with 3 robots (0.3 s
under ``"task"``), and the reference rule gives up with 8 robots.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from hybridnet_rl.names import MIXTURES, PRESETS
from hybridnet_rl.problem.base import Generator, drawing_bar
from hybridnet_rl.problem.generator import (
    REJECTION_RULES,
    ProblemGenerator,
    counted,
    register_generator,
    team_errors,
)
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch

#: Second word of the component choice's seed, so it never shares a stream with the problems.
MIX_STREAM: int = 0x6D6978
#: Teams with at most this many robots use ``rejection="problem"`` by default, larger ones
#: ``"task"`` (see the module docstring for the measured acceptance).
PROBLEM_REJECTION_MAX_ROBOTS: int = 2
_TEAM_KEYS: tuple[str, ...] = ("num_tasks", "num_robots", "num_humans")


@dataclass(frozen=True)
class Component:
    """One task range and team of a mixture, and how its inconsistent draws are redrawn."""

    num_tasks: tuple[int, int]
    num_robots: int
    num_humans: int
    rejection: str


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _span(value) -> tuple[int, int] | None:
    """``(low, high)`` of an int or a two-item range; ``None`` if it is neither."""
    if _is_int(value):
        return value, value
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
        if all(_is_int(v) for v in value):
            return int(value[0]), int(value[1])
    return None


def _span_text(span: tuple[int, int]) -> str:
    """``a-b``, or ``a`` for a span of one count."""
    low, high = span
    return f"{low}" if low == high else f"{low}-{high}"


def default_rejection(num_robots: int) -> str:
    """The rejection rule a component gets unless one is given (module docstring)."""
    return "problem" if num_robots <= PROBLEM_REJECTION_MAX_ROBOTS else "task"


def _entry(item, rejection: str | None) -> Component | str:
    """A ``components`` entry as a :class:`Component`, or why it is not one."""
    if isinstance(item, str):
        if item not in PRESETS:
            return f"unknown preset {item!r}; choose from {list(PRESETS)}"
        item = PRESETS[item]
    if not isinstance(item, Mapping):
        return f"an entry must be a preset name or a mapping of {list(_TEAM_KEYS)}, got {item!r}"
    unknown = sorted(set(item) - {*_TEAM_KEYS, "rejection"})
    if unknown or set(_TEAM_KEYS) - set(item):
        return f"an entry needs exactly the keys {list(_TEAM_KEYS)} (and rejection), got {item}"
    tasks = _span(item["num_tasks"])
    robots, humans = item["num_robots"], item["num_humans"]
    if tasks is None or not all(_is_int(v) for v in (robots, humans)):
        return f"num_tasks must be [low, high] or one count, the team counts integers: {item}"
    errors = team_errors(tasks, robots, humans)
    if errors:
        return "; ".join(errors.values())
    rule = item.get("rejection") or rejection or default_rejection(robots)
    if rule not in REJECTION_RULES:
        return f"rejection must be one of {REJECTION_RULES}, got {rule!r}"
    return Component(tasks, int(robots), int(humans), rule)


def mixture_errors(
    num_tasks=None,
    num_robots=None,
    num_humans=None,
    components=None,
    task_spread: float = 0.1,
    rejection: str | None = None,
) -> dict[str, str]:
    """Why a mixture cannot be drawn, keyed by argument (empty: it can).

    The one place of these rules: :class:`MixtureGenerator` raises on the first, the config
    schema names the ``env.generator`` key of each.
    """
    errors: dict[str, str] = {}
    if rejection is not None and rejection not in REJECTION_RULES:
        errors["rejection"] = f"must be one of {REJECTION_RULES} or null, got {rejection!r}"
    if isinstance(task_spread, bool) or not isinstance(task_spread, int | float):
        errors["task_spread"] = f"must be a number in [0, 1), got {task_spread!r}"
    elif not 0 <= task_spread < 1:
        errors["task_spread"] = f"must be in [0, 1), got {task_spread}"
    if components is not None:
        if any(v is not None for v in (num_tasks, num_robots, num_humans)):
            errors["components"] = "give either components or num_tasks/num_robots/num_humans"
        elif isinstance(components, str | Mapping) or not isinstance(components, Sequence):
            errors["components"] = f"must be a list of presets or mappings, got {components!r}"
        elif not components:
            errors["components"] = "must not be empty"
        else:
            for item in components:
                entry = _entry(item, rejection if "rejection" not in errors else None)
                if isinstance(entry, str):
                    errors["components"] = entry
                    break
        return errors
    spans = {}
    given = dict(zip(_TEAM_KEYS, (num_tasks, num_robots, num_humans), strict=True))
    for key, low in zip(_TEAM_KEYS, (1, 0, 0), strict=True):
        span = _span(MIXTURES["mix"][key] if given[key] is None else given[key])
        if span is None:
            errors[key] = "must be [low, high] or one count (integers)"
        elif span[0] < low:
            errors[key] = f"the low end must be at least {low}, got {span[0]}"
        elif span[0] > span[1]:
            errors[key] = f"the low end {span[0]} is above the high end {span[1]}"
        else:
            spans[key] = span
    if len(spans) == 3 and spans["num_robots"][1] + spans["num_humans"][1] < 1:
        errors["team"] = "the ranges allow no agent (robot or human) at all"
    return errors


class MixtureGenerator(Generator):
    """Seeded generator of problems from a mixture of task ranges and teams.

    Args:
        num_tasks: ``(low, high)`` range of the component's centre task count.
        num_robots: ``(low, high)`` robots per component (or one count).
        num_humans: ``(low, high)`` humans per component (or one count).
        components: instead of the ranges, a list of presets (``"small"``) or mappings with
            ``num_tasks``, ``num_robots``, ``num_humans`` and optionally ``rejection``.
        task_spread: a component drawn from ranges spans ``c ± task_spread·c`` tasks.
        rejection: every component's rejection rule; ``None``: :func:`default_rejection`.
        seed: seed of the first component and its problems.
        **options: the other :class:`~hybridnet_rl.problem.generator.ProblemGenerator` arguments
            (``learning``, ``duration_range``, ``deadline_prob`` ...), shared by every component.

    See the module docstring for how components are drawn and why one serves a whole batch.
    """

    mixes = True
    team_errors = staticmethod(mixture_errors)

    @classmethod
    def from_options(cls, options: dict, given: dict) -> MixtureGenerator:
        """``components`` replaces the registered ranges; other overrides replace one each."""
        return cls(**{**({} if "components" in given else options), **given})

    def __init__(
        self,
        num_tasks: tuple[int, int] | int | None = None,
        num_robots: tuple[int, int] | int | None = None,
        num_humans: tuple[int, int] | int | None = None,
        components: list | None = None,
        task_spread: float = 0.1,
        rejection: str | None = None,
        seed: int | None = None,
        **options,
    ) -> None:
        errors = mixture_errors(
            num_tasks, num_robots, num_humans, components, task_spread, rejection
        )
        if errors:
            key, reason = next(iter(errors.items()))
            raise ValueError(f"{key}: {reason}")
        clash = sorted(set(options) & {"seed", "rejection", *_TEAM_KEYS})
        if clash:
            raise TypeError(f"options may not set {clash}")
        self.options = dict(options)
        self.task_spread = float(task_spread)
        self.rejection = rejection
        self.components = None if components is None else [_entry(c, rejection) for c in components]
        defaults = MIXTURES["mix"]
        self.num_tasks, self.num_robots, self.num_humans = (
            _span(defaults[key] if value is None else value)
            for key, value in zip(_TEAM_KEYS, (num_tasks, num_robots, num_humans), strict=True)
        )
        self.reseed(seed)  # builds the first component: refuses bad shared options now

    # -- components ---------------------------------------------------------------------------

    def draw_component(self, seed: int | None) -> Component:
        """The component that ``seed`` picks (its own stream: :data:`MIX_STREAM`)."""
        rng = np.random.default_rng(None if seed is None else [int(seed), MIX_STREAM])
        if self.components is not None:
            return self.components[int(rng.integers(len(self.components)))]
        lo, hi = self.num_tasks
        centre = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        tasks = (
            max(lo, min(hi, round(centre * (1 - self.task_spread)))),
            min(hi, max(lo, round(centre * (1 + self.task_spread)))),
        )
        while True:  # a team exists (mixture_errors), so this ends
            robots = int(rng.integers(self.num_robots[0], self.num_robots[1] + 1))
            humans = int(rng.integers(self.num_humans[0], self.num_humans[1] + 1))
            if robots + humans >= 1:
                break
        rule = self.rejection or default_rejection(robots)
        return Component(tasks, robots, humans, rule)

    def _make(self, component: Component, seed: int | None) -> ProblemGenerator:
        return ProblemGenerator(
            num_tasks=component.num_tasks,
            num_robots=component.num_robots,
            num_humans=component.num_humans,
            rejection=component.rejection,
            seed=seed,
            **self.options,
        )

    def reseed(self, seed: int | None) -> None:
        """Restart from ``seed``: the component it picks, and that component's problems."""
        self.seed = seed
        self.component = self.draw_component(seed)
        self.active = self._make(self.component, seed)

    def select(self, seed: int | None) -> None:
        """Draw from the component ``seed`` picks until the next :meth:`reseed`, with the
        problems of the last :meth:`reseed`'s seed (the blocks of one training step)."""
        component = self.draw_component(seed)
        if component != self.component:
            self.component = component
            self.active = self._make(component, self.seed)

    # -- the generator protocol (MultiRoundSchedulingEnv, the trainer) ------------------------

    @property
    def duration_range(self) -> tuple[int, int]:
        return self.active.duration_range

    @property
    def max_tasks(self) -> int:
        """Task count the current component's batches are padded to."""
        return self.active.max_tasks

    @property
    def num_agents(self) -> int:
        return self.active.num_agents

    @property
    def label(self) -> str:
        """``mix`` for the preset's ranges, else ``mix-n10-220-r1-8-h0-8`` (or ``mix-list3``)."""
        if self.components is not None:
            return f"mix-list{len(self.components)}"
        spans = (self.num_tasks, self.num_robots, self.num_humans)
        if spans == tuple(MIXTURES["mix"][key] for key in _TEAM_KEYS):
            return "mix"
        return "mix-n{}-r{}-h{}".format(*(_span_text(span) for span in spans))

    def describe(self) -> str:
        """What the mixture draws and its current component."""
        return f"mixture {self.label}, now {self.active.describe()}"

    def __repr__(self) -> str:
        return f"{type(self).__name__}(label={self.label!r}, component={self.component})"

    def batch(self, specs: list[ProblemSpec], device: torch.device | str = "cpu") -> TensorDict:
        """Pad ``specs`` to the current component's task count and team."""
        return self.active.batch(specs, device)

    def sample(
        self, count: int, on_drawn: Callable[[int], object] | None = None
    ) -> list[ProblemSpec]:
        """``count`` problems of the current component (advances its generator)."""
        return self.active.sample(count, on_drawn)

    def draw_batch(self, count: int, device: torch.device | str = "cpu") -> TensorDict:
        """``count`` problems, each from its own component, padded into one batch (the
        validation set of a mixture run; padded problems cost what the largest one costs).

        Problem ``i`` is drawn with the seed ``(seed, i)``: its component and its problem do
        not depend on ``count``.
        """
        return problem_batch(self.draw(count)).to(device)

    def draw(self, count: int, progress: bool = False) -> list[ProblemSpec]:
        """The problems of :meth:`draw_batch`, unpadded, named ``generated_NNNN``
        (``progress``: a bar as they are drawn)."""
        if count < 1:
            raise ValueError(f"count must be positive, got {count}")
        base = 0 if self.seed is None else int(self.seed)
        specs = []
        with drawing_bar(count, progress) as bar:
            for idx in range(count):  # once per run, not per step: one generator per problem
                seed = int(np.random.SeedSequence([base, idx]).generate_state(1)[0])
                spec = self._make(self.draw_component(seed), seed).sample(1)[0]
                spec.name = f"generated_{idx + 1:04d}"
                specs.append(spec)
                bar.update(1)
        return specs

    def describe_draw(self) -> str:
        """What the mixture draws from, without the current component (a set of problems
        drawn by :meth:`draw` has one component per problem)."""
        if self.components is not None:
            return f"mixture {self.label}: one of {len(self.components)} components per problem"
        spans = (self.num_tasks, self.num_robots, self.num_humans)
        tasks, robots, humans = (
            counted(_span_text(span), noun)
            for span, noun in zip(spans, ("task", "robot", "human"), strict=True)
        )
        return f"mixture {self.label}: {tasks}, {robots}, {humans}, a component per problem"


for _name, _options in MIXTURES.items():
    register_generator(_name, MixtureGenerator, _options)
