"""examples/quickstart.py, the README's Python quickstart, runs (small K)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from hybridnet_rl import load_policy
from hybridnet_rl.checkpoints import resolve_checkpoint
from hybridnet_rl.problem.io import problem_set_files

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "quickstart.py"


def test_quickstart_rolls_out_the_shipped_policy_and_solves_a_folder(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("quickstart_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    summary = module.main(samples=2, out=tmp_path / "problems")
    captured = capsys.readouterr()
    out = captured.out
    assert "makespan per round:" in out and "feasible per round:" in out
    headers = [p for p in problem_set_files(tmp_path / "problems") if p.stem[-4:].isdigit()]
    assert len(headers) == 5
    assert summary["executions"] == 5 * 2  # 5 problems x 2 rounds
    assert 0.0 <= summary["feasibility_pct"] <= 100.0 and summary["adjusted_makespan"] > 0
    assert "run/s" not in captured.err and "%|" not in captured.err  # quiet: no progress bars


def test_load_policy_takes_shipped_names_and_files(tmp_path):
    by_name = load_policy("hybridnet")
    by_file = load_policy(resolve_checkpoint("hybridnet"))
    assert by_name.name == "hybridnet" and by_name.config == by_file.config
    first = next(iter(by_name.state_dict().values()))
    assert first.equal(next(iter(by_file.state_dict().values())))
    with pytest.raises(FileNotFoundError, match="no shipped one; shipped:"):
        load_policy("no-such-checkpoint")


def test_the_readme_rollout_snippet_runs_as_written(capsys):
    """The README's first Python block (load by name, roll out in the env), copied verbatim."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    first = re.findall(r"```python\n(.*?)```", readme, re.S)[0]
    exec(compile(first, "README.md", "exec"), {})
    assert "tensor(" in capsys.readouterr().out
