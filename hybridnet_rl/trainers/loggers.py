"""Training loggers: torchrl's ``CSVLogger`` and ``WandbLogger`` behind one small fan-out.

W&B runs offline unless ``offline=False`` or the environment says ``WANDB_MODE=online``; a
resumed run logs into the same W&B run (its id is kept in the training checkpoint) and appends
to the same CSV files.

Beside torchrl's CSV files (one headerless file per metric under ``csv/scalars``), the ``csv``
backend writes the run's one table ``metrics.csv``: a header ``step,metric,value`` and one row
per logged value, in the order logged (``hybridnet-rl plot`` reads it; in pandas,
``read_csv(path).pivot(index="step", columns="metric", values="value")`` makes it wide).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from torchrl.record.loggers import CSVLogger, Logger, WandbLogger

from hybridnet_rl.curves import METRICS_FILE, METRICS_HEADER
from hybridnet_rl.fileio import write_atomically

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
        self.table: Path | None = None
        if "csv" in backends:
            self.loggers["csv"] = CSVLogger(exp_name="csv", log_dir=str(log_dir))
            self.table = log_dir / METRICS_FILE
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
        if self.table is not None and values:
            new = not self.table.exists()
            self.table.parent.mkdir(parents=True, exist_ok=True)
            with self.table.open("a", newline="") as handle:
                writer = csv.writer(handle)
                if new:
                    writer.writerow(METRICS_HEADER)
                writer.writerows((step, name, repr(float(v))) for name, v in values.items())

    def rewind(self, step: int) -> None:
        """Drop the CSV rows logged after ``step``: a run killed between checkpoints replays
        those steps on ``--resume``, and must not log them twice. (W&B keeps its rows; it
        ignores steps below its current one.)"""
        if "csv" not in self.loggers:
            return
        tables = sorted(self.csv_dir.glob("scalars/**/*.csv"))
        if self.table is not None and self.table.exists():
            tables.append(self.table)
        for path in tables:
            lines = path.read_text().splitlines(keepends=True)
            kept = [line for line in lines if not _logged_after(line, step)]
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


def _logged_after(line: str, step: int) -> bool:
    """Whether a CSV row was logged after ``step`` (a header row never is)."""
    first = line.split(",", 1)[0]
    return first.isdigit() and int(first) > step
