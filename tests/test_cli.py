"""The command line end to end, on a few problems."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hybridnet_rl.cli import build_parser, main
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_folder


def test_solve_writes_checkable_json(tmp_path):
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "solve",
                "--method",
                "edf",
                "--generate",
                "small:4:1",
                "--rounds",
                "2",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    payload = json.loads(out.read_text())
    assert payload["method"] == "edf"
    assert {"feasibility_pct", "adjusted_makespan", "feasible_makespan"} <= set(payload["summary"])
    assert len(payload["problems"]) == 8
    row = payload["problems"][0]
    assert set(row) == {
        "id",
        "round",
        "status",
        "optimal",
        "makespan",
        "bound",
        "adjusted_makespan",
        "runtime_s",
        "schedule",
    }
    tasks = sorted(t for t, _ in row["schedule"])
    assert tasks == list(range(1, len(tasks) + 1))  # 1-based, every task once


def test_solve_reference_data_reports_stalls(tmp_path):
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "solve",
                "--method",
                "edf-reference",
                "--data",
                "paper:small",
                "--limit",
                "5",
                "--semantics",
                "reference",
                "--rounds",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    payload = json.loads(out.read_text())
    statuses = {p["id"]: p["status"] for p in payload["problems"]}
    assert statuses["problem_0004"] == "stalled"  # an EDF stall (docs/reference-semantics.md §7.1)
    assert "adjusted_makespan_excluding_stalls" in payload["summary"]


def test_benchmark_table_and_plot(tmp_path):
    assert (
        main(
            [
                "benchmark",
                "--methods",
                "random,edf",
                "--generate",
                "small:3",
                "--rounds",
                "1",
                "--time-limit",
                "5",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    table = (tmp_path / "table.md").read_text()
    for method in ("random", "edf", "cpsat"):
        assert f"| {method} |" in table
    assert (tmp_path / "plot.png").stat().st_size > 1000


@pytest.mark.parametrize("source", ["paper", "file"])
def test_show_draws_png(tmp_path, reference_folders, source):
    header = reference_folders["small"] / "problem_0001.txt"
    problem = "paper:small/problem_0001" if source == "paper" else str(header)
    out = tmp_path / "g.png"
    assert main(["show", problem, "--method", "edf", "--out", str(out)]) == 0
    assert out.stat().st_size > 1000


def test_generate_any_team(tmp_path, capsys):
    out = tmp_path / "p"
    argv = ["generate", "--count", "3", "--tasks", "5:6", "--robots", "3", "--humans", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "3 n5-6-r3-h1 problems (5-6 tasks, 3 robots + 1 human)" in capsys.readouterr().out
    specs = load_folder(out)
    assert len(specs) == 3 and all(5 <= s.num_tasks <= 6 for s in specs)
    assert all(s.is_human.tolist() == [False, False, False, True] for s in specs)


def test_solve_generates_any_team_and_names_it(tmp_path):
    out = tmp_path / "r.json"
    argv = ["solve", "--method", "edf", "--generate", "xl:2:3", "--tasks", "6", "--humans", "0"]
    assert main([*argv, "--rounds", "1", "--out", str(out), "--no-progress"]) == 0
    payload = json.loads(out.read_text())
    assert [p["id"] for p in payload["problems"]] == ["n6-r4-h0_3_0001", "n6-r4-h0_3_0002"]
    assert all(
        len(p["schedule"]) == 6 and {a for _, a in p["schedule"]} <= set(range(4))
        for p in payload["problems"]
    )


def test_generate_and_solve_the_mixture(tmp_path, capsys):
    team = ["--tasks", "5:12", "--humans", "1"]
    assert main(["generate", "--scale", "mix", "--count", "6", *team, "--out", str(tmp_path)]) == 0
    assert "6 mix-n5-12-r1-8-h1 problems (mixture mix-n5-12-r1-8-h1: 5-12 tasks" in (
        capsys.readouterr().out
    )
    written = load_folder(tmp_path)
    drawn = get_generator("mix", num_tasks=(5, 12), num_humans=1, seed=0).draw(6)
    assert [s.num_tasks for s in written] == [s.num_tasks for s in drawn]
    assert len({(s.num_tasks, len(s.is_human)) for s in written}) > 1  # a component per problem
    assert all(int(s.is_human.sum()) == 1 and 2 <= len(s.is_human) <= 9 for s in written)
    out = tmp_path / "r.json"
    argv = ["solve", "--method", "edf", "--generate", "mix:6", *team, "--rounds", "1"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    problems = json.loads(out.read_text())["problems"]
    assert [p["id"] for p in problems] == [f"mix-n5-12-r1-8-h1_0_{i:04d}" for i in range(1, 7)]
    assert [len(p["schedule"]) for p in problems] == [s.num_tasks for s in drawn]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["generate", "--tasks", "0:5"], "--tasks 0:5: the smallest task count must be at least 1"),
        (["generate", "--tasks", "9:3"], "--tasks 9:3: the low end 9 is above the high end 3"),
        (["generate", "--tasks", "a:b"], "--tasks 'a:b': wants LO:HI or N"),
        (["solve", "--method", "edf", "--generate", "small:2", "--robots", "-1"], "--robots -1"),
        (["solve", "--method", "edf", "--generate", "small:2", "--humans", "x"], "an integer"),
        (["benchmark", "--methods", "edf", "--generate", "small:2", "--tasks", "9:3"], "9:3"),
        (["demo", "--robots", "0", "--humans", "0"], "0 robots + 0 humans: a team needs"),
        (["generate", "--scale", "mix", "--robots", "0", "--humans", "0"], "allow no agent"),
        (["solve", "--method", "edf", "--generate", "mix:2", "--tasks", "9:3"], "--tasks 9:3"),
        (["solve", "--method", "edf", "--data", ".", "--robots", "3"], "only for --generate"),
    ],
)
def test_bad_teams_are_one_line(tmp_path, capsys, argv, message):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_demo_runs_every_method(tmp_path):
    assert main(["demo", "--count", "2", "--out", str(tmp_path), "--no-progress"]) == 0
    table = (tmp_path / "table.md").read_text()
    for method in ("hybridnet", "edf", "genetic", "cpsat"):  # hybridnet: the shipped checkpoint
        assert f"| {method} |" in table
    assert (tmp_path / "gantt.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("extra", "rounds"),
    [(["--semantics", "reference"], 1), (["--semantics", "reference", "--stochastic"], 4), ([], 4)],
)
def test_solve_default_rounds(tmp_path, capsys, extra, rounds):
    """Reference semantics with deterministic humans repeats one problem: one round by default."""
    out = tmp_path / "r.json"
    argv = ["solve", "--method", "edf", "--generate", "small:3", "--out", str(out)]
    assert main([*argv, *extra, "--no-progress"]) == 0
    payload = json.loads(out.read_text())
    assert payload["settings"]["rounds"] == rounds
    assert len(payload["problems"]) == 3 * rounds
    assert ("every round is the same problem" in capsys.readouterr().out) == (rounds == 1)


def test_results_json_one_line_per_record(tmp_path):
    out = tmp_path / "r.json"
    argv = [
        "solve",
        "--method",
        "edf",
        "--generate",
        "small:20",
        "--rounds",
        "2",
        "--out",
        str(out),
    ]
    assert main([*argv, "--no-progress"]) == 0
    text = out.read_text()
    payload = json.loads(text)
    lines = text.splitlines()
    # one line per record, plus the settings and summary keys and the brackets
    assert len(lines) < len(payload["problems"]) + len(payload["settings"]) + 40
    assert sum('"schedule": [[' in line for line in lines) == len(payload["problems"]) == 40


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--count", "2", "--no-progress"],
        [
            "benchmark",
            "--methods",
            "edf",
            "--generate",
            "small:2",
            "--rounds",
            "1",
            "--no-progress",
        ],
    ],
)
def test_commands_leave_their_arguments_alone(tmp_path, argv):
    parser = build_parser()
    args, _ = parser.parse_known_args([*argv, "--out", str(tmp_path)])
    args.overrides = []
    before = dict(vars(args))
    assert args._run(args) == 0
    assert vars(args) == before


def test_help_does_not_import_torch():
    """``hybridnet-rl --help`` lists every command without loading torch (it answers fast)."""
    code = (
        "import sys\n"
        "from hybridnet_rl.cli import COMMANDS, main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "assert 'torch' not in sys.modules, 'hybridnet-rl --help imported torch'\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    for command in ("generate", "solve", "benchmark", "train", "show", "demo"):
        assert command in out.stdout
