"""How a command runs a method: the run arguments, their checks, the settings and the run.

The ``--method`` and run arguments of ``solve``, ``benchmark``, ``show`` and ``demo``
(:func:`add_method_argument`, :func:`add_run_arguments`), their checks, the run's
:class:`~hybridnet_rl.envs.RunSettings` (:func:`run_settings`), the method built with the
command line's options (:func:`make_method`) and its run (:func:`run_from_args`).
"""

from __future__ import annotations

import argparse
import math
import warnings
from typing import TYPE_CHECKING

from hybridnet_rl.constants import DEFAULT_ROUNDS, EXACT, REFERENCE, SCENARIO_SCALE, SEMANTICS
from hybridnet_rl.errors import UserError
from hybridnet_rl.limits import check_seed
from hybridnet_rl.names import METHODS

if TYPE_CHECKING:  # the heavy modules are imported where they run, so --help stays fast
    from tensordict import TensorDict

    from hybridnet_rl.envs import RunSettings
    from hybridnet_rl.evaluation import RunResult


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


def check_time_limit(time_limit: float) -> None:
    """Refuse a ``--time-limit`` that is not a positive, finite number of seconds."""
    if not 0 < time_limit < math.inf:  # also nan
        raise UserError(f"--time-limit {time_limit}: must be a positive, finite number")


def check_workers(workers: int) -> None:
    """Refuse a ``--workers`` count below 1."""
    if workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")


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


def identical_rounds(args: argparse.Namespace) -> bool:
    """Whether every round poses the same problem: the reference semantics never lets humans
    learn, and without stochastic durations or estimator noise nothing else changes."""
    return args.semantics == REFERENCE and not (args.stochastic or args.estimator_noise)


def rounds_of(args: argparse.Namespace) -> int:
    """``--rounds``, or its default: 1 where :func:`identical_rounds`, else the paper's 4."""
    if args.rounds is not None:
        return args.rounds
    return 1 if identical_rounds(args) else DEFAULT_ROUNDS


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
    device = run_device(args)
    if ray is not None:
        from hybridnet_rl.distributed_ray import spread_or_note

        ray = spread_or_note(method, name, ray, device)
    options = {} if chunk_size is None else {"chunk_size": chunk_size}
    return run_method(
        method,
        problems,
        settings,
        name=name,
        progress=progress,
        device=device,
        ray=ray,
        **options,
    )
