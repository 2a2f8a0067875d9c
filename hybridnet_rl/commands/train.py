"""``hybridnet-rl train``: train a policy from the Hydra configs, with overrides.

Examples::

    hybridnet-rl train                                   # small, HybridNet, batch-mean baseline
    hybridnet-rl train env=medium trainer.baseline=greedy_rollout logger=wandb
    hybridnet-rl train experiment=hybridnet-small        # the recipe of a shipped checkpoint
    hybridnet-rl train --resume runs/<name>              # continue exactly where it stopped

Ctrl-C (or SIGTERM) stops after the current step and writes ``<run>/last.pt``; ``--resume``
continues from it. A finished run leaves ``policy.pt`` (final weights) and ``best.pt`` (best
validation adjusted makespan), both usable as ``solve --checkpoint``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import TYPE_CHECKING

from hybridnet_rl.configs import GROUPS
from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import acquire_lock, write_atomically
from hybridnet_rl.limits import check_references

if TYPE_CHECKING:  # Hydra, torch and the trainer are imported where they run (fast --help)
    from omegaconf import DictConfig

RUNS_DIR = Path("runs")
#: Files whose presence means a folder already holds a run.
RUN_FILES = ("last.pt", "config.yaml", "csv", "policy.pt")
INTERRUPTED_EXIT = 130


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = (
        "Any further arguments are Hydra overrides of the packaged configs, e.g. env=medium "
        "policy.deadline_mask=true trainer.steps=500 logger=wandb (groups: "
        f"{', '.join(GROUPS)}). Use --print-config to see every key."
    )
    parser.add_argument(
        "--resume", type=Path, default=None, help="continue a run: its folder or a last.pt file"
    )
    parser.add_argument(
        "--print-config", action="store_true", help="print the composed config and exit"
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of the run (config: seed)")
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (config: trainer.progress=false)",
    )


def _one_line(text: str) -> str:
    """Hydra's multi-line message as one line (its hints and option lists kept)."""
    out: list[str] = []
    listing = False  # inside a tab-indented list of options
    for raw in text.split("Config search path:")[0].splitlines():
        line = raw.strip()
        if not line or line.startswith("See https://hydra.cc"):
            continue
        if raw.startswith("\t") and out:
            out[-1] += (", " if listing else " ") + line
            listing = True
        else:
            out.append(line)
            listing = False
    return "; ".join(line.rstrip(".") for line in out)


def _check_syntax(overrides: list[str]) -> None:
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    for item in overrides:
        if item.startswith("-"):
            raise UserError(f"{item}: unknown option of train (see hybridnet-rl train --help)")
        try:
            parser.parse_override(item)
        except HydraException as err:
            raise UserError(f"{item}: not a Hydra override ({_one_line(str(err))})") from None


def _resumed_config(path: Path, overrides: list[str]) -> tuple[DictConfig, str | None]:
    from omegaconf import OmegaConf

    from hybridnet_rl.checkpoints import load_training_state
    from hybridnet_rl.trainers.schema import ConfigError, check_targets

    state = load_training_state(path)
    try:  # a checkpoint is data: refuse what it names before anything is built from it
        check_targets(state["train_config"])
    except ConfigError as err:
        raise UserError(f"{path}: the stored config is refused: {err}") from None
    cfg = OmegaConf.create(state["train_config"])
    groups = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") in GROUPS]
    if groups:
        raise UserError(f"--resume takes key=value overrides only, not config groups: {groups}")
    deletions = [o for o in overrides if o.startswith("~")]
    if deletions:
        raise UserError(f"--resume cannot delete keys: {deletions}")
    cfg.merge_with(OmegaConf.from_dotlist([o.lstrip("+") for o in overrides]))
    return cfg, state.get("wandb_id")


def _compose(args: argparse.Namespace, overrides: list[str]) -> tuple[DictConfig, str | None]:
    from hybridnet_rl.trainers.build import compose_config

    wandb_id = None
    if args.resume is not None:
        cfg, wandb_id = _resumed_config(args.resume, overrides)
        run_dir = args.resume if args.resume.is_dir() else args.resume.parent
        cfg.out_dir = str(run_dir)
    else:
        cfg = compose_config(overrides)
    if args.seed is not None:
        cfg.seed = args.seed
    if args.no_progress:
        cfg.trainer.progress = False
    return cfg, wandb_id


def _save_yaml(cfg: DictConfig, path: Path) -> None:
    """Write ``config.yaml`` atomically (a kill leaves the previous one)."""
    from omegaconf import OmegaConf

    text = OmegaConf.to_yaml(cfg, resolve=True).encode()
    write_atomically(path, lambda handle: handle.write(text))


def run(args: argparse.Namespace) -> int:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    overrides = list(getattr(args, "overrides", []) or [])
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed {args.seed}: must be >= 0")
    _check_syntax(overrides)
    try:
        cfg, wandb_id = _compose(args, overrides)
    except (HydraException, OmegaConfBaseException) as err:
        raise UserError(_one_line(str(err))) from None
    except ValueError as err:  # ConfigError, CheckpointError
        raise UserError(" ".join(str(err).split())) from None
    return launch(cfg, resume=args.resume, wandb_id=wandb_id, print_config=args.print_config)


def launch(
    cfg: DictConfig,
    resume: Path | None = None,
    wandb_id: str | None = None,
    print_config: bool = False,
    command: str = "hybridnet-rl train",
) -> int:
    """Check the run config ``cfg``, build its trainer with torchrl's ``instantiate_trainer``
    (the factory of :class:`~hybridnet_rl.trainers.config.HybridNetTrainerConfig`) and train.

    ``hybridnet-rl train`` and ``python -m hybridnet_rl.train`` both end here.

    Raises:
        UserError: ``cfg`` breaks the schema, or ``resume`` does not fit it (nothing written).
    """
    from hydra.errors import HydraException, InstantiationException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException
    from torchrl.trainers.algorithms.configs import instantiate_trainer

    from hybridnet_rl.trainers.build import prechecked, run_name
    from hybridnet_rl.trainers.config import entry_config
    from hybridnet_rl.trainers.distributed import launch_rank
    from hybridnet_rl.trainers.schema import check_config

    try:
        # --print-config shows a recipe whose init_checkpoint is not trained yet
        checked = check_config(OmegaConf.to_container(cfg, resolve=True), files=not print_config)
        if resume is None:  # after the check: the name describes the generator
            cfg.name = run_name(cfg)
            cfg.out_dir = cfg.out_dir or str(RUNS_DIR / cfg.name)
            checked = checked.named(cfg.name, cfg.out_dir)
    except (HydraException, OmegaConfBaseException) as err:
        raise UserError(_one_line(str(err))) from None
    except ValueError as err:  # ConfigError, CheckpointError, a bad env.generator team
        raise UserError(" ".join(str(err).split())) from None
    if print_config:
        print(with_docs(OmegaConf.to_yaml(cfg)), end="")
        return 0
    out_dir = Path(cfg.out_dir)
    # held until this process ends: a second run on the folder is refused, not interleaved
    lock = acquire_lock(out_dir, "run folder") if launch_rank() == 0 else None
    refuse_a_used_folder(out_dir, resume)
    check_references(cfg)
    extra = {"resume": str(resume), "wandb_id": wandb_id} if resume is not None else {}
    try:
        with prechecked(checked):  # the factory builds from this check, not a second one
            trainer = instantiate_trainer(entry_config(cfg, **extra))
    except InstantiationException as err:  # Hydra wraps what the factory raised
        cause = err.__cause__
        if isinstance(cause, ValueError):  # ConfigError, CheckpointError
            raise UserError(" ".join(str(cause).split())) from None
        raise
    if not trainer.is_main:  # another torchrun rank: rank 0 writes and reports the run
        trainer.fit()
        return 0
    # only now: a resume refused above leaves the run folder as it was
    _save_yaml(cfg, out_dir / "config.yaml")
    print(f"training {cfg.name}: {trainer.steps} steps -> {out_dir}")
    result = trainer.fit()
    if result.validation:
        shown = {k: round(v, 2) for k, v in result.validation.items() if "samples" not in k}
        print(f"last validation: {shown}")
    if result.interrupted:
        print(f"interrupted at step {result.step}; continue: {command} --resume {out_dir}")
        return INTERRUPTED_EXIT
    print(f"done: {out_dir / 'policy.pt'} (final), {out_dir / 'best.pt'} (best validation)")
    del lock
    return 0


def with_docs(text: str) -> str:
    """A composed config's YAML with each trainer option's doc (the first sentence of its
    :class:`~hybridnet_rl.trainers.options.TrainerOptions` doc) as a comment on its line."""
    from hybridnet_rl.trainers.options import TrainerOptions

    out, in_trainer = [], False
    for line in text.splitlines():
        if line and not line.startswith(" "):
            in_trainer = line == "trainer:"
        option = re.match(r"  (\w+):", line) if in_trainer else None
        if option and option[1] in TrainerOptions.names():
            line = f"{line}  # {TrainerOptions.doc(option[1]).split('. ')[0].rstrip('.')}"
        out.append(line)
    return "".join(f"{line}\n" for line in out)


def refuse_a_used_folder(out_dir: Path, resume: Path | None) -> None:
    """Refuse a fresh run on a folder that already holds one (rank 0 only).

    Other torchrun ranks skip the check: rank 0 may already have written this run's own
    ``config.yaml`` when a slower rank gets here, and rank 0's refusal stops them all.

    Raises:
        UserError: ``out_dir`` holds a run and ``resume`` is None.
    """
    from hybridnet_rl.trainers.distributed import launch_rank

    if launch_rank() != 0 or resume is not None:
        return
    if any((out_dir / name).exists() for name in RUN_FILES):
        raise UserError(f"{out_dir} already holds a run; pass --resume {out_dir} to continue it")
