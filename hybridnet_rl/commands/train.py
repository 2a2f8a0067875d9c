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
from pathlib import Path

from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from hybridnet_rl.checkpoints import CheckpointError, load_training_state
from hybridnet_rl.configs import GROUPS
from hybridnet_rl.errors import UserError
from hybridnet_rl.trainers.build import build_trainer, compose_config, run_name

RUNS_DIR = Path("runs")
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


def _resumed_config(path: Path, overrides: list[str]):
    state = load_training_state(path)
    cfg = OmegaConf.create(state["train_config"])
    groups = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") in GROUPS]
    if groups:
        raise UserError(f"--resume takes key=value overrides only, not config groups: {groups}")
    cfg.merge_with(OmegaConf.from_dotlist(overrides))
    return cfg, state.get("wandb_id")


def run(args: argparse.Namespace) -> int:
    overrides = list(getattr(args, "overrides", []) or [])
    wandb_id = None
    try:
        if args.resume is not None:
            cfg, wandb_id = _resumed_config(args.resume, overrides)
            run_dir = args.resume if args.resume.is_dir() else args.resume.parent
            cfg.out_dir = str(run_dir)
        else:
            cfg = compose_config(overrides)
            cfg.name = run_name(cfg)
            cfg.out_dir = cfg.out_dir or str(RUNS_DIR / cfg.name)
    except (HydraException, OmegaConfBaseException, CheckpointError) as err:
        raise UserError(str(err).strip().splitlines()[0]) from None
    except ValueError as err:  # a bad env.generator team (run_name checks it before any work)
        raise UserError(str(err)) from None
    if args.print_config:
        print(OmegaConf.to_yaml(cfg), end="")
        return 0
    out_dir = Path(cfg.out_dir)
    if args.resume is None and (out_dir / "last.pt").exists():
        raise UserError(f"{out_dir} already holds a run; pass --resume {out_dir} to continue it")
    out_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, out_dir / "config.yaml", resolve=True)
    try:
        trainer = build_trainer(cfg, out_dir, wandb_id=wandb_id)
        if args.resume is not None:
            trainer.restore(args.resume)
    except (CheckpointError, OmegaConfBaseException, ValueError) as err:  # bad config values
        raise UserError(str(err)) from None
    print(f"training {cfg.name}: {trainer.steps} steps -> {out_dir}")
    result = trainer.fit()
    if result.validation:
        shown = {k: round(v, 2) for k, v in result.validation.items() if "samples" not in k}
        print(f"last validation: {shown}")
    if result.interrupted:
        print(f"interrupted at step {result.step}; continue: hybridnet-rl train --resume {out_dir}")
        return INTERRUPTED_EXIT
    print(f"done: {out_dir / 'policy.pt'} (final), {out_dir / 'best.pt'} (best validation)")
    return 0
