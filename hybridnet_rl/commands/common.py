"""Arguments and helpers shared by the ``solve``, ``benchmark``, ``show`` and ``demo`` commands."""

from __future__ import annotations

import argparse
import json
import math
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from hybridnet_rl.constants import DEFAULT_ROUNDS, EXACT, REFERENCE, SCENARIO_SCALE, SEMANTICS
from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import write_text
from hybridnet_rl.limits import check_evaluation, check_seed_range, most
from hybridnet_rl.names import LEARNING_SETTINGS, METHODS, MIXTURES, PRESETS

if TYPE_CHECKING:  # the heavy modules are imported where they run, so --help stays fast
    from tensordict import TensorDict

    from hybridnet_rl.envs import RunSettings
    from hybridnet_rl.evaluation import RunResult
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
        help=f"generate COUNT problems of a preset ({', '.join(PRESETS)}) or of the training "
        f"mixture ({', '.join(MIXTURES)}: a task range and team drawn per problem), seed 0 by "
        "default",
    )
    parser.add_argument("--limit", type=int, default=None, help="use only the first N problems")
    add_team_arguments(parser)


#: What ``--generate`` and ``generate --scale`` draw from: the presets and the mixtures (the
#: names of :data:`~hybridnet_rl.problem.generator.GENERATORS`, without importing it).
GENERATED: tuple[str, ...] = (*PRESETS, *MIXTURES)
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


def add_method_argument(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--method NAME``, one of :data:`~hybridnet_rl.names.METHODS` (required without a
    ``default``)."""
    parser.add_argument(
        "--method",
        required=default is None,
        default=default,
        metavar="METHOD",
        help=f"solver or policy: {{{','.join(METHODS)}}}"
        + (f" (default {default})" if default else ""),
    )


def add_run_arguments(
    parser: argparse.ArgumentParser, rounds: int | None = None, time_limit: float | None = None
) -> None:
    """The arguments of a run. ``rounds`` and ``time_limit`` replace the defaults (and their
    help) where a command fixes them (``show``, ``demo``)."""
    parser.add_argument("--semantics", choices=SEMANTICS, default=EXACT, help="default exact")
    rounds_help = (
        f"rounds per problem (default {rounds})"
        if rounds is not None
        else f"rounds per problem (default {DEFAULT_ROUNDS}; 1 where every round is the same "
        "problem: reference semantics without stochastic humans or estimator noise)"
    )
    parser.add_argument("--rounds", type=int, default=rounds, help=rounds_help)
    parser.add_argument("--stochastic", action="store_true", help="stochastic human durations")
    parser.add_argument(
        "--estimator-noise", action="store_true", help="noisy Learning Curve Estimator"
    )
    parser.add_argument(
        "--samples",
        type=int,
        default=16,
        help="K of best-of-K for policies and hybridnet-search (default 16)",
    )
    parser.add_argument(
        "--scenarios",
        type=int,
        default=None,
        help="policies: rank the K samples by feasibility over this many draws of the "
        "estimator's noise around the estimates (default 0: under the estimates alone)",
    )
    parser.add_argument(
        "--scenario-scale",
        type=float,
        default=None,
        help=f"std of those draws as a multiple of the estimator's (default {SCENARIO_SCALE:g})",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=time_limit,
        help="seconds per problem of CP-SAT and hybridnet-search (default "
        + (f"{time_limit:g})" if time_limit is not None else "20 and 1)"),
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="CP-SAT search workers (default 1)"
    )
    parser.add_argument(
        "--horizon",
        type=int,
        default=None,
        help="learning-aware methods (cpsat-rounds, cpsat-rolling, hybridnet-learning): rounds "
        "planned for (default: the run's rounds)",
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        help="policy checkpoint path or name (hybridnet: the shipped generalist by default)",
    )
    parser.add_argument("--seed", type=int, default=0, help="default 0")
    parser.add_argument(
        "--device",
        default="cpu",
        help="where policies and the evaluator run: cpu (default), cuda, ...",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def check_seed(seed: int, flag: str = "--seed") -> None:
    # numpy's generators refuse negative seeds deep inside the run, torch's overflow above 2**64
    check_seed_range(seed, flag)


def check_time_limit(time_limit: float) -> None:
    """Refuse a ``--time-limit`` that is not a positive, finite number of seconds."""
    if not 0 < time_limit < math.inf:  # also nan
        raise UserError(f"--time-limit {time_limit}: must be a positive, finite number")


def check_workers(workers: int) -> None:
    """Refuse a ``--workers`` count below 1."""
    if workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")


def _check_parents(path: Path, flag: str) -> None:
    """Refuse ``path`` when its nearest existing ancestor is a file or not writable."""
    parent = next(p for p in path.absolute().parents if p.exists())
    if not parent.is_dir():
        raise UserError(f"{flag} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in {parent} (permission denied)")


def check_out_file(path: Path, flag: str = "--out") -> None:
    """Refuse an output file path that cannot be written, before any work starts."""
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise UserError(f"{flag} {path}: cannot write it (permission denied)")
    _check_parents(path, flag)


def check_out_folder(path: Path, flag: str = "--out") -> None:
    """Refuse an output folder path that cannot be made or written, before any work starts."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: is a file, not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in it (permission denied)")
    _check_parents(path, flag)


def check_run_arguments(args: argparse.Namespace) -> None:
    """Check the arguments of :func:`add_run_arguments` that :class:`RunSettings` does not."""
    if args.samples < 1:
        raise UserError(f"--samples must be at least 1, got {args.samples}")
    if args.scenarios is not None and args.scenarios < 0:
        raise UserError(f"--scenarios must be at least 0, got {args.scenarios}")
    if args.scenario_scale is not None and not 0 < args.scenario_scale < math.inf:
        raise UserError(
            f"--scenario-scale must be a positive, finite number, got {args.scenario_scale}"
        )
    check_seed(args.seed)
    if args.time_limit is not None:
        check_time_limit(args.time_limit)
    if args.workers is not None:
        check_workers(args.workers)
    if args.horizon is not None and args.horizon < 1:
        raise UserError(f"--horizon {args.horizon}: must be at least 1")
    if getattr(args, "chunk_size", None) is not None and args.chunk_size < 1:
        raise UserError(f"--chunk-size {args.chunk_size}: must be at least 1")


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


def identical_rounds(args: argparse.Namespace) -> bool:
    """Whether every round poses the same problem: the reference semantics never lets humans
    learn, and without stochastic durations or estimator noise nothing else changes."""
    return args.semantics == REFERENCE and not (args.stochastic or args.estimator_noise)


def rounds_of(args: argparse.Namespace) -> int:
    """``--rounds``, or its default: 1 where :func:`identical_rounds`, else the paper's 4."""
    if args.rounds is not None:
        return args.rounds
    return 1 if identical_rounds(args) else DEFAULT_ROUNDS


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
    sampled = any(takes_checkpoint(name.split(":")[0]) for name in names)
    samples = getattr(args, "samples", 1) if sampled else 1
    scenarios = (getattr(args, "scenarios", None) or 0) if sampled else 0
    check_evaluation(count, tasks, agents, samples, scenarios, rounds)


def run_settings(args: argparse.Namespace) -> RunSettings:
    """The :class:`~hybridnet_rl.envs.RunSettings` of the command line (build it once, first).

    The other run arguments are checked here too, so that a command refuses them before any work.
    """
    from hybridnet_rl.envs import RunSettings

    check_run_arguments(args)
    rounds = rounds_of(args)
    if rounds < 1:
        raise UserError(f"--rounds must be at least 1, got {rounds}")
    try:
        return RunSettings(
            rounds=rounds,
            semantics=args.semantics,
            stochastic=args.stochastic,
            estimator_noise=args.estimator_noise,
            seed=args.seed,
        )
    except ValueError as err:
        raise UserError(str(err)) from None


def check_methods(names: list[str]) -> None:
    """Refuse unknown method names before any problem is made (building comes later)."""
    from hybridnet_rl.methods import check_method_name

    for name in names:
        try:
            check_method_name(name)
        except KeyError as err:
            raise UserError(err.args[0]) from None


def make_method(
    name: str,
    args: argparse.Namespace,
    settings: RunSettings,
    warn_ignored: bool = True,
    checkpoint: str | None = None,
):
    """The method ``name`` for runs under ``settings``, with the command line's options;
    ``checkpoint`` (for policies) replaces ``--checkpoint``."""
    from hybridnet_rl.methods import PolicyMethod, build_method, takes_checkpoint

    checkpoint = checkpoint or args.checkpoint
    device = run_device(args)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            method = build_method(
                name,
                settings,
                samples=args.samples,
                # In a multi-method run the checkpoint is meant for the policies among them.
                checkpoint=checkpoint if warn_ignored or takes_checkpoint(name) else None,
                warn_ignored=warn_ignored,
                time_limit=args.time_limit,
                num_workers=args.workers,
                horizon=args.horizon,
                scenarios=args.scenarios,
                scenario_scale=args.scenario_scale,
            )
    except (KeyError, ValueError) as err:
        raise UserError(err.args[0] if err.args else str(err)) from None
    return method.to(device) if isinstance(method, PolicyMethod) else method


def run_device(args: argparse.Namespace):
    """The ``--device`` of a run (the CPU for commands without one)."""
    from hybridnet_rl.device import resolve_device

    try:
        return resolve_device(getattr(args, "device", None))
    except ValueError as err:
        raise UserError(f"--device: {err}") from None


def run_from_args(
    method,
    problems: TensorDict,
    settings: RunSettings,
    args: argparse.Namespace,
    name: str,
    progress: bool = True,
) -> RunResult:
    """:func:`~hybridnet_rl.evaluation.run_method` with progress bars unless ``--no-progress``
    or ``progress=False``, on the Ray cluster of ``--ray`` where the method can be spread."""
    from hybridnet_rl.evaluation import run_method

    progress = progress and not args.no_progress
    ray, chunk_size = getattr(args, "ray", None), getattr(args, "chunk_size", None)
    if ray is not None:
        from hybridnet_rl.distributed_ray import spread_or_note

        ray = spread_or_note(method, name, ray, run_device(args))
    options = {} if chunk_size is None else {"chunk_size": chunk_size}
    return run_method(
        method,
        problems,
        settings,
        name=name,
        progress=progress,
        device=run_device(args),
        ray=ray,
        **options,
    )


def write_json(path: Path, payload: dict) -> None:
    """Write ``payload`` as JSON that stays readable at hundreds of problems: one key per line
    down to the lists, and one line per list item (a per-problem record, a schedule). Strict
    JSON (NaN and infinities as ``null``), written atomically: a failed write keeps the old file."""
    write_text(path, _json(payload, 0) + "\n")


def _json(value, depth: int, in_list: bool = False) -> str:
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(value, dict) and value and not _one_line(value, in_list):
        items = [f"{inner}{json.dumps(str(k))}: {_json(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and value and any(isinstance(v, dict) for v in value):
        items = [f"{inner}{_json(v, depth + 1, in_list=True)}" for v in value]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(_rounded(value), allow_nan=False)


def _one_line(value: dict, in_list: bool) -> bool:
    """A dict without nested dicts goes on one line when it is a list item (a record) or short."""
    if any(_has_dict(v) for v in value.values()):
        return False
    return in_list or len(json.dumps(_rounded(value))) <= 100


def _has_dict(value) -> bool:
    if isinstance(value, dict):
        return True
    return isinstance(value, list) and any(_has_dict(v) for v in value)


def _rounded(value):
    """Floats to 7 significant digits (float32 results print as 224.88, not 224.8800048...);
    NaN and infinities become ``None`` (strict JSON has no such numbers)."""
    if isinstance(value, float):
        return float(f"{value:.7g}") if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    return value
