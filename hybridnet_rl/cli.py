"""``hybridnet-rl`` command line: generate | solve | benchmark | label | train | plot | show | demo.

Each sub-command lives in ``hybridnet_rl/commands/<name>.py`` and exposes ``add_arguments(parser)``
and ``run(args) -> int``. Errors a user can fix (bad arguments, missing folders, malformed data)
end in a one-line message and exit code 2, not a traceback.

Only the chosen sub-command's module is imported, and a command module imports torch, torchrl
and the registries inside ``run``, so ``hybridnet-rl SUBCOMMAND --help`` answers without loading
them.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys

from hybridnet_rl.errors import UserError

COMMANDS: dict[str, str] = {
    "generate": "write random problems in the reference file format",
    "solve": "run one method on a problem set and write results JSON",
    "benchmark": "run several methods and write a markdown table and a plot",
    "label": "solve generated problems with CP-SAT into a label set (resumable)",
    "train": "train a policy (Hydra overrides, e.g. env=medium trainer.baseline=greedy_rollout)",
    "show": "draw the Gantt chart of one problem's schedule",
    "demo": "generate problems, solve them with every method, print the table, draw a Gantt",
    "plot": "draw a training run's reward, validation and gap-to-CP-SAT curves (PNG + CSV)",
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage block only with ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


class _Version(argparse.Action):
    """``--version``: looks the version up only when asked (importlib.metadata is not free)."""

    def __init__(self, option_strings, dest, **kwargs) -> None:
        # no attribute on the namespace (solve records every argument in its results JSON)
        super().__init__(
            option_strings,
            argparse.SUPPRESS,
            default=argparse.SUPPRESS,
            nargs=0,
            help="print the version and exit",
        )

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            text = version("hybridnet-rl")
        except PackageNotFoundError:  # a source tree that was never installed
            text = "unknown (not installed)"
        print(f"{parser.prog} {text}")  # stdout, as argparse's own version action
        parser.exit()


def build_parser(commands: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser. Only the sub-commands in ``commands`` (default: all) get their arguments (and
    their module imported); the others are listed with their help line."""
    parser = _Parser(
        prog="hybridnet-rl", description="Learn and benchmark schedules for human-robot teams."
    )
    parser.add_argument("--version", action=_Version)
    parser.add_argument(
        "--max-memory",
        metavar="SIZE",
        default=None,
        help="refuse runs whose estimated memory exceeds SIZE (8G, 512M; default: this "
        "machine's memory)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (default 1: these small tensors gain nothing from more)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text in COMMANDS.items():
        cmd = sub.add_parser(name, help=help_text, description=help_text)
        if commands is None or name in commands:
            module = importlib.import_module(f"hybridnet_rl.commands.{name}")
            module.add_arguments(cmd)
            cmd.set_defaults(_run=module.run, _torch=getattr(module, "USES_TORCH", True))
    return parser


def _chosen(argv: list[str]) -> list[str]:
    """The sub-command named in ``argv`` (the first word that is one; options before it take
    numbers, never a command name), as a list: empty when there is none (``--help``)."""
    return [word for word in argv if word in COMMANDS][:1]


#: Errors of bad input (module, class) beside UserError: one line and exit status 2.
_INPUT_ERRORS: tuple[tuple[str, str], ...] = (
    ("hybridnet_rl.problem.spec", "ProblemError"),
    ("hybridnet_rl.problem.io", "ReferenceFormatError"),
    ("hybridnet_rl.problem.generator", "GenerationError"),
)


def _input_errors() -> tuple[type[BaseException], ...]:
    """UserError and the :data:`_INPUT_ERRORS` of the modules the command loaded (a module it
    never imported raised none of its errors)."""
    loaded = [getattr(sys.modules[m], name) for m, name in _INPUT_ERRORS if m in sys.modules]
    return (UserError, *loaded)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(_chosen(argv))
    args, extra = parser.parse_known_args(argv)
    if extra and args.command != "train":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.overrides = extra
    from hybridnet_rl import limits

    try:
        limits.check_threads(args.threads)
        limits.set_memory_limit(
            None if args.max_memory is None else limits.parse_size(args.max_memory)
        )
    except UserError as err:
        parser.exit(2, f"hybridnet-rl: error: {err}\n")
    if args._torch:  # plot draws from CSV files alone
        import torch

        torch.set_num_threads(args.threads)
    try:
        return int(args._run(args) or 0)
    except OSError as err:
        if isinstance(err, FileNotFoundError):
            return _refuse(args, str(err))
        if err.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES):
            raise
        # the writes are atomic (hybridnet_rl.fileio): earlier files are left as they were
        where = f" ({err.filename})" if err.filename else ""
        return _refuse(args, f"{err.strerror}{where}")
    except MemoryError:
        return _refuse(
            args,
            "out of memory; lower the problem count, size, --samples or --scenarios (or "
            "--max-memory to be refused earlier)",
        )
    except Exception as err:
        if not isinstance(err, _input_errors()):
            raise
        return _refuse(args, " ".join(str(err).split()))
    except KeyboardInterrupt:
        print(f"hybridnet-rl {args.command}: interrupted", file=sys.stderr)
        return 130


def _refuse(args: argparse.Namespace, message: str) -> int:
    print(f"hybridnet-rl {args.command}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
