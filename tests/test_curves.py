"""``hybridnet-rl plot`` and :mod:`hybridnet_rl.curves`: a run's metrics.csv drawn as curves."""

from __future__ import annotations

from pathlib import Path

import pytest

from hybridnet_rl.cli import main
from hybridnet_rl.curves import METRICS_FILE, read_curves

ROWS = {
    "train/reward": [(1, -300.0), (2, -250.0), (3, -200.0)],
    "val/best_of_k/adjusted_makespan": [(0, 300.0), (3, 200.0)],
    "val/greedy/gap_to_optimum_pct": [(0, 80.0), (3, float("nan"))],
}


def _run(folder: Path, scale: float = 1.0) -> Path:
    folder.mkdir(parents=True)
    lines = ["step,metric,value"]
    lines += [f"{s},{name},{v * scale!r}" for name, rows in ROWS.items() for s, v in rows]
    (folder / METRICS_FILE).write_text("\n".join(lines) + "\n")
    return folder


def test_read_curves_keeps_every_metric_in_order(tmp_path):
    curves = read_curves(_run(tmp_path / "a"))
    assert curves["train/reward"] == ([1, 2, 3], [-300.0, -250.0, -200.0])
    assert curves["val/best_of_k/adjusted_makespan"][0] == [0, 3]


def test_plot_one_and_several_runs(tmp_path, capsys):
    a, b = _run(tmp_path / "a"), _run(tmp_path / "b", scale=0.5)
    assert main(["plot", str(a)]) == 0
    assert (a / "curves.png").stat().st_size > 10_000
    out = tmp_path / "both.png"
    assert main(["plot", str(a), str(b), "--out", str(out), "--labels", "x,y"]) == 0
    assert out.stat().st_size > 10_000 and "wrote" in capsys.readouterr().out


def test_plot_reads_torchrl_csv_files_of_older_runs(tmp_path):
    scalars = tmp_path / "old" / "csv" / "scalars" / "train"
    scalars.mkdir(parents=True)
    (scalars / "reward.csv").write_text("1,-5.0\n2,-4.0\n")
    assert read_curves(tmp_path / "old") == {"train/reward": ([1, 2], [-5.0, -4.0])}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["{a}", "{b}"], "--out is required with several run folders"),
        (["{empty}"], "no metrics.csv and no csv/scalars"),
        (["{a}", "--labels", "x,y"], "--labels names 2 runs, but 1 are given"),
        (["{missing}"], "no such run folder"),
    ],
)
def test_plot_refuses_bad_input_in_one_line(tmp_path, capsys, argv, message):
    folders = {"a": _run(tmp_path / "a"), "b": _run(tmp_path / "b")}
    (tmp_path / "empty").mkdir()
    folders |= {"empty": tmp_path / "empty", "missing": tmp_path / "missing"}
    args = [part.format(**folders) for part in argv]
    assert main(["plot", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_training_writes_metrics_csv_with_a_header(tmp_path):
    from hybridnet_rl.trainers.loggers import TrainingLogger

    logger = TrainingLogger(["csv"], tmp_path, "t")
    logger.log_scalars({"train/reward": -3.0, "train/loss": 1.5}, step=1)
    logger.log_scalars({"train/reward": -2.0}, step=2)
    logger.rewind(1)
    lines = (tmp_path / METRICS_FILE).read_text().splitlines()
    assert lines == ["step,metric,value", "1,train/reward,-3.0", "1,train/loss,1.5"]
