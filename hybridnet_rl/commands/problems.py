"""Which problems a command runs on: ``--data`` / ``--generate``, the team flags, drawing.

The arguments that select or draw problems (:func:`add_problem_arguments`,
:func:`add_draw_arguments`, :func:`add_team_arguments`), the generator they name
(:func:`generator_from_args`), and loading the batch (:func:`load_problems`,
:func:`generated_problems`), refused in one line before any work when it would not fit memory.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, NamedTuple

from hybridnet_rl.commands.runs import check_seed, rounds_of
from hybridnet_rl.errors import UserError
from hybridnet_rl.limits import check_evaluation, most
from hybridnet_rl.names import GENERATED, LEARNING_SETTINGS, MIXTURES, PRESETS

if TYPE_CHECKING:  # the heavy modules are imported where they run, so --help stays fast
    from tensordict import TensorDict

    from hybridnet_rl.problem.base import Generator
    from hybridnet_rl.problem.spec import ProblemSpec


def add_problem_arguments(parser: argparse.ArgumentParser, required: bool = True) -> None:
    source = parser.add_mutually_exclusive_group(required=required)
    source.add_argument(
        "--data",
        metavar="SPEC",
        help="paper:small, paper:medium (bundled sets), paper:SET/problem_NNNN, or a folder or "
        "problem_NNNN.txt file of the reference format",
    )
    source.add_argument(
        "--generate",
        metavar="SCALE:COUNT[:SEED]",
        help=f"generate COUNT problems of a preset ({', '.join(PRESETS)}), of the training "
        f"mixture ({', '.join(MIXTURES)}: a task range and team drawn per problem)"
        + "".join(f" or of {name}" for name in GENERATED if name not in (*PRESETS, *MIXTURES))
        + ", seed 0 by default",
    )
    parser.add_argument("--limit", type=int, default=None, help="use only the first N problems")
    add_team_arguments(parser)


#: The team flags and the generator argument each sets.
_TEAM_FLAGS: dict[str, str] = {"tasks": "num_tasks", "robots": "num_robots", "humans": "num_humans"}


def add_draw_arguments(
    parser: argparse.ArgumentParser,
    scales: tuple[str, ...],
    scale_dest: str = "scale",
    count_dest: str = "count",
) -> None:
    """What ``generate`` and ``label`` draw: ``--scale`` (one of ``scales``), ``--count``,
    ``--seed`` and ``--learning``, then the team flags. ``--preset`` and ``--num`` are the
    older names of the first two."""
    kind = "preset or mixture" if set(scales) - set(PRESETS) else "preset"
    parser.add_argument(
        "--scale",
        "--preset",
        dest=scale_dest,
        choices=list(scales),
        default="small",
        help=f"generator {kind} (default small)",
    )
    parser.add_argument(
        "--count",
        "--num",
        dest=count_dest,
        type=int,
        default=200,
        metavar="COUNT",
        help="problems (default 200)",
    )
    parser.add_argument("--seed", type=int, default=0, help="default 0")
    parser.add_argument(
        "--learning",
        choices=LEARNING_SETTINGS,
        default="reference",
        help="how humans learn: never (reference, the default) or gradually",
    )
    add_team_arguments(parser)


def add_team_arguments(parser: argparse.ArgumentParser) -> None:
    """``--tasks LO:HI``, ``--robots R``, ``--humans H``: override the preset's size and team."""
    group = parser.add_argument_group("team and size of generated problems (override the preset)")
    group.add_argument("--tasks", metavar="LO:HI", help="task count range, e.g. 90:110, or one N")
    group.add_argument("--robots", metavar="R", help="robots per problem")
    group.add_argument("--humans", metavar="H", help="humans per problem")


def _team_overrides(args: argparse.Namespace) -> dict[str, int | tuple[int, int]]:
    """The generator arguments the team flags give (flags left out keep the preset's)."""
    out: dict[str, int | tuple[int, int]] = {}
    for flag, key in _TEAM_FLAGS.items():
        text = getattr(args, flag)
        if text is None:
            continue
        parts = text.split(":") if flag == "tasks" else [text]
        try:
            values = [int(part) for part in parts]
        except ValueError:
            values = []
        if not 1 <= len(values) <= 2:
            wanted = "LO:HI or N (integers)" if flag == "tasks" else "an integer"
            raise UserError(f"--{flag} {text!r}: wants {wanted}")
        out[key] = (values[0], values[-1]) if flag == "tasks" else values[0]
    return out


def generator_from_args(args: argparse.Namespace, scale: str, seed: int, **options) -> Generator:
    """The generator of preset or mixture ``scale`` with the ``--tasks/--robots/--humans`` of
    ``args`` (for a mixture they replace its ranges: one count is a range of one).

    A bad task range or team ends in one line naming the flag; the rules are the generator's
    (:meth:`Generator.team_errors`).
    """
    from hybridnet_rl.problem.generator import counted, generator_entry, get_generator

    cls, defaults = generator_entry(scale)
    team = {**defaults, **_team_overrides(args)}
    errors = cls.team_errors(team["num_tasks"], team["num_robots"], team["num_humans"])
    if errors:
        key, reason = next(iter(errors.items()))
        flag = next((f for f, k in _TEAM_FLAGS.items() if k == key), None)
        if flag is None:  # the team as a whole
            robots, humans = team["num_robots"], team["num_humans"]
            shown = f"{counted(robots, 'robot')} + {counted(humans, 'human')}"
        else:
            shown = f"--{flag} {getattr(args, flag)}"
        raise UserError(f"{shown}: {reason}")
    return get_generator(scale, seed=seed, **team, **options)


def draw_problems(
    generator: Generator, count: int, progress: bool = False
) -> tuple[list[ProblemSpec], str]:
    """``count`` problems of :func:`generator_from_args`'s generator and a line saying what it
    draws (a mixture: one component per problem, :meth:`Generator.draw`)."""
    return generator.draw(count, progress=progress), generator.describe_draw()


def parse_generate(spec: str) -> tuple[str, int, int]:
    parts = spec.split(":")
    if len(parts) not in (2, 3) or parts[0] not in GENERATED:
        raise UserError(f"--generate wants SCALE:COUNT[:SEED] with SCALE in {list(GENERATED)}")
    try:
        count, seed = int(parts[1]), int(parts[2]) if len(parts) == 3 else 0
    except ValueError:
        raise UserError(f"--generate {spec!r}: COUNT and SEED must be integers") from None
    if count < 1:
        raise UserError(f"--generate {spec!r}: COUNT must be at least 1")
    check_seed(seed, flag=f"--generate {spec}: SEED")
    return parts[0], count, seed


class ProblemSet(NamedTuple):
    """The problems a command runs on: the batch, the problem names and a line saying where
    they came from (``paper:small``, ``generated small:20 (...)``)."""

    batch: TensorDict
    names: list[str]
    source: str


def generated_problems(
    args: argparse.Namespace, scale: str, count: int, seed: int, limit: int | None = None
) -> ProblemSet:
    """``count`` problems of preset or mixture ``scale`` with the team flags of ``args``, named
    ``<generator label>_<seed>_NNNN`` (the first ``limit`` of them)."""
    from hybridnet_rl.problem.spec import problem_batch

    generator = generator_from_args(args, scale, seed)
    specs, what = draw_problems(generator, count)
    specs = specs[:limit]
    for idx, spec in enumerate(specs, start=1):
        spec.name = f"{generator.label}_{seed}_{idx:04d}"
    source = f"generated {scale}:{count}:{seed} ({what})"
    return ProblemSet(problem_batch(specs), [s.name for s in specs], source)


def load_problems(args: argparse.Namespace) -> ProblemSet:
    """The problems selected by ``--data`` / ``--generate`` (and ``--limit``)."""
    from hybridnet_rl.problem.io import load_data
    from hybridnet_rl.problem.spec import problem_batch

    if args.data is None and args.generate is None:
        raise UserError("one of --data or --generate is required")
    if args.limit is not None and args.limit < 1:
        raise UserError("--limit must be at least 1")
    if args.data is None:
        scale, count, seed = parse_generate(args.generate)
        generator = generator_from_args(args, scale, seed)
        agents = most(generator.num_robots) + most(generator.num_humans)
        _check_size(args, count, most(generator.num_tasks), agents)
        return generated_problems(args, scale, count, seed, args.limit)
    given = [f"--{flag}" for flag in _TEAM_FLAGS if getattr(args, flag) is not None]
    if given:
        raise UserError(f"{', '.join(given)}: only for --generate, not --data")
    try:
        specs = load_data(args.data, limit=args.limit)
    except FileNotFoundError as err:
        raise UserError(f"--data {err}") from None
    tasks, agents = max(s.num_tasks for s in specs), max(s.num_agents for s in specs)
    _check_size(args, len(specs), tasks, agents)
    return ProblemSet(problem_batch(specs), [s.name for s in specs], str(args.data))


def _check_size(args: argparse.Namespace, count: int, tasks: int, agents: int) -> None:
    """Refuse, before any work, a run whose problems, samples and rounds would not fit memory."""
    from hybridnet_rl.methods import takes_checkpoint

    count = min(count, args.limit or count)
    rounds = rounds_of(args) if hasattr(args, "semantics") else 1
    names = [
        getattr(args, "method", None) or "",
        *(getattr(args, "methods", None) or "").split(","),
    ]
    # K samples and scenarios weigh only on the methods that run a policy
    sampled = any(takes_checkpoint(name.strip().split(":")[0]) for name in names)
    samples = getattr(args, "samples", 1) if sampled else 1
    scenarios = (getattr(args, "scenarios", None) or 0) if sampled else 0
    check_evaluation(count, tasks, agents, samples, scenarios, rounds)
