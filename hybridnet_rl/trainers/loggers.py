"""Training loggers: torchrl's ``CSVLogger`` and ``WandbLogger`` behind one small fan-out.

W&B runs offline unless ``offline=False`` or the environment says ``WANDB_MODE=online``; a
resumed run logs into the same W&B run (its id is kept in the training checkpoint) and appends
to the same CSV files.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from torchrl.record.loggers import CSVLogger, Logger, WandbLogger

from hybridnet_rl.checkpoints import write_atomically

LOGGER_BACKENDS: tuple[str, ...] = ("csv", "wandb")


class TrainingLogger:
    """Fans scalars, hyper-parameters and images out to torchrl loggers.

    Args:
        backends: any of :data:`LOGGER_BACKENDS` (empty: log nothing).
        log_dir: the run folder (CSV files under ``<log_dir>/csv``, W&B under ``<log_dir>``).
        exp_name: experiment (run) name.
        project: W&B project.
        offline: W&B offline mode (default: offline unless ``WANDB_MODE=online``).
        wandb_id: id of an existing W&B run to continue.
    """

    def __init__(
        self,
        backends: Sequence[str],
        log_dir: str | Path,
        exp_name: str,
        project: str = "hybridnet-rl",
        offline: bool | None = None,
        wandb_id: str | None = None,
    ) -> None:
        bad = sorted(set(backends) - set(LOGGER_BACKENDS))
        if bad:
            raise ValueError(f"unknown logger backends {bad}; choose from {LOGGER_BACKENDS}")
        self.loggers: dict[str, Logger] = {}
        log_dir = Path(log_dir)
        self.csv_dir = log_dir / "csv"
        if "csv" in backends:
            self.loggers["csv"] = CSVLogger(exp_name="csv", log_dir=str(log_dir))
        if "wandb" in backends:
            if offline is None:
                offline = os.environ.get("WANDB_MODE", "offline") != "online"
            self.loggers["wandb"] = WandbLogger(
                exp_name=exp_name,
                offline=offline,
                save_dir=str(log_dir),
                project=project,
                id=wandb_id,
            )

    @property
    def wandb_id(self) -> str | None:
        logger = self.loggers.get("wandb")
        return None if logger is None else getattr(logger.experiment, "id", None)

    def log_scalars(self, values: Mapping[str, float], step: int) -> None:
        for logger in self.loggers.values():
            for name, value in values.items():
                logger.log_scalar(name, float(value), step=step)

    def rewind(self, step: int) -> None:
        """Drop the CSV rows logged after ``step``: a run killed between checkpoints replays
        those steps on ``--resume``, and must not log them twice. (W&B keeps its rows; it
        ignores steps below its current one.)"""
        if "csv" not in self.loggers:
            return
        for path in sorted(self.csv_dir.glob("scalars/**/*.csv")):
            lines = path.read_text().splitlines(keepends=True)
            kept = [line for line in lines if int(line.split(",", 1)[0]) <= step]
            if len(kept) != len(lines):
                text = "".join(kept).encode()
                write_atomically(path, lambda handle, text=text: handle.write(text))

    def log_hparams(self, config: Mapping) -> None:
        logger = self.loggers.get("wandb")
        if logger is not None:
            logger.log_hparams(dict(config))

    def log_image(self, name: str, path: str | Path, step: int) -> None:
        """Send a saved image to W&B (CSV runs keep the file where it was written)."""
        logger = self.loggers.get("wandb")
        if logger is not None:
            import wandb

            logger.experiment.log({name: wandb.Image(str(path)), "trainer/step": step})

    def close(self) -> None:
        wandb_logger = self.loggers.get("wandb")
        if wandb_logger is not None:
            wandb_logger.experiment.finish()
