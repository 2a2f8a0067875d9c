"""Ray as the distributed engine (``--ray``): the same labels and results as the local run.

The default run checks, without Ray, what decides which methods are spread (a method sent to
the workers must not depend on the chunks it solved before) and the one-line refusals. The
slow tests run on a local Ray instance of 2 CPUs (skipped where the ``ray`` extra is missing).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
import torch

from hybridnet_rl.cli import main
from hybridnet_rl.distributed_ray import carries_random_state
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method, method_names
from hybridnet_rl.problem.generator import ProblemGenerator

ROOT = Path(__file__).resolve().parents[1]
#: Tiny problems: CP-SAT proves each optimal in milliseconds, so its runs repeat exactly.
TEAM = ["--tasks", "4:7", "--robots", "2", "--humans", "1"]
#: Cheap options per method (the rest build with their defaults).
OPTIONS = {"cpsat": {"time_limit": 5.0}, "cpsat-edf": {"time_limit": 5.0}}


def _problems(count: int, seed: int):
    generator = ProblemGenerator(num_tasks=(4, 7), num_robots=2, num_humans=1, seed=seed)
    return generator.batch(generator.sample(count))


def _action(method, td):
    return method(td.clone())["action"]


@pytest.mark.filterwarnings("ignore:hetgat. no --checkpoint given")
@pytest.mark.parametrize("name", [n for n in method_names() if n != "hybridnet-search"])
def test_spread_methods_do_not_depend_on_earlier_chunks(name):
    """What a method gives chunk B after it solved chunk A must equal what a fresh one gives
    B, unless it is flagged as carrying a random stream (then it runs locally)."""
    first, fresh = (build_method(name, samples=4, **OPTIONS.get(name, {})) for _ in range(2))
    a, b = _problems(3, seed=1), _problems(3, seed=2)
    _action(first, a)
    after_a, alone = _action(first, b), _action(fresh, b)
    if not carries_random_state(fresh):
        assert torch.equal(after_a, alone)
    elif name in ("random", "hetgat"):  # the detection is needed: their draws move on
        assert not torch.equal(after_a, alone)


def test_hybridnet_search_is_flagged():
    method = build_method("hybridnet-search", samples=2, time_limit=0.1)
    assert carries_random_state(method)


def test_run_method_refuses_to_spread_a_random_stream():
    with pytest.raises(ValueError, match="random: draws from one random stream"):
        run_method(build_method("random"), _problems(2, 0), progress=False, ray="local")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["label", *TEAM, "--num", "2", "--ray", "local"], "--ray needs Ray, the optional extra"),
        (["solve", "--method", "edf", "--generate", "small:2", "--ray", "local"], "needs Ray"),
    ],
)
def test_without_ray_installed_one_line(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "pip install 'hybridnet-rl[ray]'" in err[0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["label", *TEAM, "--num", "2", "--workers", "2", "--ray", "local"], "--workers 2: not"),
        (
            [
                "solve",
                "--method",
                "edf",
                "--generate",
                "small:2",
                "--ray",
                "local",
                "--device",
                "meta",
            ],
            "--ray: the workers run on their CPUs; not with --device meta",
        ),
        (["benchmark", "--anytime", "--generate", "small:2", "--ray", "local"], "--ray: not with"),
        (["solve", "--method", "edf", "--generate", "small:2", "--chunk-size", "0"], "at least 1"),
    ],
)
def test_refusals_are_one_line(argv, message, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize(
    "address, message",
    [("nowhere", "--ray nowhere: not auto, local"), ("127.0.0.1:1", "no Ray head answers there")],
)
def test_bad_addresses_fail_at_once(address, message, tmp_path, capsys):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():  # then that instance is used, whatever the address
        pytest.skip("Ray already initialized in this process")
    argv = ["solve", "--method", "edf", "--generate", "small:2", "--ray", address]
    assert main([*argv, "--out", str(tmp_path / "out.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


# -- on a local Ray instance ------------------------------------------------------------------


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    ray.init(
        address="local",  # an instance of its own, even where a cluster runs on this machine
        num_cpus=2,
        include_dashboard=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},  # the workers import this checkout
    )
    yield ray
    ray.shutdown()


def _labels(folder: Path) -> dict[str, torch.Tensor]:
    from hybridnet_rl.labels import LabelSet

    td = LabelSet(folder).to_tensordict()
    return {key: td[key] for key in td.keys() if key != "solve_time"}  # wall clock: differs


@pytest.mark.slow
def test_label_on_ray_equals_two_workers_and_resumes(local_ray, tmp_path, capsys):
    from hybridnet_rl.commands.label import label_config
    from hybridnet_rl.labels import LabelSet, write_label_set

    argv = ["label", *TEAM, "--num", "8", "--chunk-size", "3", "--no-progress", "--out"]
    assert main([*argv, str(tmp_path / "workers"), "--workers", "2"]) == 0
    assert main([*argv, str(tmp_path / "ray"), "--ray", "local"]) == 0
    assert "labelled 8" in capsys.readouterr().out
    # a run that stopped after one chunk (a killed driver), continued by the same command
    from hybridnet_rl.cli import build_parser

    args = build_parser(["label"]).parse_args([*argv, str(tmp_path / "resumed")])
    assert write_label_set(tmp_path / "resumed", label_config(args), max_chunks=1, ray="local") == 1
    assert len(LabelSet(tmp_path / "resumed", complete=False).chunks) == 1
    assert main([*argv, str(tmp_path / "resumed"), "--ray", "local"]) == 0
    expected = _labels(tmp_path / "workers")
    assert len(expected["status"]) == 8
    for folder in ("ray", "resumed"):
        got = _labels(tmp_path / folder)
        assert got.keys() == expected.keys()
        for key in expected:
            torch.testing.assert_close(got[key], expected[key], rtol=0, atol=0, equal_nan=True)


def _without_run_times(value):
    if isinstance(value, dict):
        return {k: _without_run_times(v) for k, v in value.items() if "runtime" not in k}
    if isinstance(value, list):
        return [_without_run_times(v) for v in value]
    return value


@pytest.mark.slow
@pytest.mark.parametrize("method", ["edf", "genetic", "cpsat"])
def test_solve_on_ray_writes_the_local_results(local_ray, method, tmp_path):
    # 3 chunks of 4 problems (their own env seeds), 2 rounds of learning humans
    argv = ["solve", "--method", method, "--generate", "small:10:3", *TEAM, "--rounds", "2"]
    argv += ["--chunk-size", "4", "--no-progress", "--stochastic"]
    argv += ["--time-limit", "5"] if method == "cpsat" else []
    results = {}
    for where, extra in (("local", []), ("ray", ["--ray", "local"])):
        out = tmp_path / f"{where}.json"
        assert main([*argv, *extra, "--out", str(out)]) == 0
        payload = json.loads(out.read_text())
        del payload["settings"]["out"]
        results[where] = _without_run_times(payload)
    assert len(results["local"]["problems"]) == 20
    assert results["ray"] == results["local"]


@pytest.mark.slow
def test_benchmark_on_ray_runs_a_random_stream_here(local_ray, tmp_path, capsys):
    argv = ["benchmark", "--methods", "edf,random", "--generate", "small:6:1", *TEAM]
    argv += ["--chunk-size", "4", "--time-limit", "5", "--no-progress"]
    results = {}
    for where, extra in (("local", []), ("ray", ["--ray", "local"])):
        assert main([*argv, *extra, "--out", str(tmp_path / where)]) == 0
        payload = json.loads((tmp_path / where / "results.json").read_text())
        results[where] = _without_run_times(payload)
    assert "note: --ray: random draws from one random stream" in capsys.readouterr().out
    assert set(results["ray"]["summaries"]) == {"edf", "random", "cpsat"}
    assert results["ray"] == results["local"]
