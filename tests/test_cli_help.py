"""The command line's help: no heavy imports, true defaults, choices, aliases, --version."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hybridnet_rl.cli import COMMANDS, build_parser, main
from hybridnet_rl.methods import method_names
from hybridnet_rl.names import GENERATED, METHODS, PRESETS, registered_names

HEAVY = ("torch", "torchrl", "tensordict", "hydra", "ortools", "matplotlib", "gymnasium")


def test_the_light_name_lists_are_the_registries():
    from hybridnet_rl.problem.generator import GENERATORS

    assert list(METHODS) == method_names()
    assert list(GENERATED) == list(GENERATORS)


@pytest.mark.parametrize(
    ("register", "line", "names"),
    [
        ("register_solver", '@register_solver("mine")', ["mine"]),
        ("register_solver", "@register_solver( 'mine' )  # a comment", ["mine"]),
        ("register_generator", 'register_generator("mine", Mine, {"num_tasks": 5})', ["mine"]),
        ("register_generator", 'register_generator(\n    "mine", Mine, {}\n)', ["mine"]),
        ("register_solver", '@register_solver(\n    "mine",\n)', ["mine"]),
        ("register_generator", "    register_generator(name, Mine, {})", []),  # in a loop
        ("register_solver", "@register_solver(NAME)", None),
        ("register_solver", '@register_solver(name="mine")', None),
        ("register_generator", "register_generator(NAME, Mine, {})", None),
    ],
)
def test_registered_names_reads_registrations_or_refuses(tmp_path, register, line, names):
    (tmp_path / "mine.py").write_text(f"{line}\nclass Mine:\n    pass\n")
    if names is None:
        with pytest.raises(ValueError, match=rf"mine\.py:1: give {register} the name as one"):
            registered_names(str(tmp_path), register)
    else:
        assert registered_names(str(tmp_path), register) == names


def test_no_subcommand_help_imports_a_heavy_module():
    """Every ``SUBCOMMAND --help`` in a fresh process, which imports none of :data:`HEAVY`."""
    code = (
        "import sys, contextlib, io\n"
        "from hybridnet_rl.cli import main\n"
        f"for name in {list(COMMANDS)!r}:\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        try:\n"
        "            main([name, '--help'])\n"
        "        except SystemExit:\n"
        "            pass\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    ("command", "expected"),
    [
        ("demo", ["rounds per problem (default 1)", "hybridnet-search (default 10)"]),
        ("show", ["rounds per problem (default 1)", "(default cpsat)", "1..--rounds"]),
        ("solve", ["(default 4; 1 where every round is the same", "(default 20 and 1)"]),
        ("solve", ["{" + ",".join(METHODS) + "}"]),
        ("benchmark", ["--paper", "of {" + ",".join(METHODS) + "}"]),
        ("label", ["--scale {" + ",".join(PRESETS) + "}, --preset", "--count COUNT, --num COUNT"]),
        ("generate", ["--scale {" + ",".join(GENERATED) + "}, --preset", "--count COUNT, --num"]),
        ("plot", ["RUN_DIR [RUN_DIR ...]"]),
    ],
)
def test_help_states_the_defaults_choices_and_aliases(command, expected, capsys):
    text = _help(command, capsys)
    squeezed = "".join(text.split())  # argparse wraps lines at spaces and hyphens
    for part in expected:
        assert part in text or "".join(part.split()) in squeezed, (part, text)


@pytest.mark.parametrize(
    ("command", "new", "old", "dest"),
    [
        ("label", ["--scale", "xl", "--count", "3"], ["--preset", "xl", "--num", "3"], "preset"),
        ("generate", ["--scale", "xl", "--count", "3"], ["--preset", "xl", "--num", "3"], "scale"),
        ("benchmark", ["--paper"], ["--preset", "paper"], "paper"),
    ],
)
def test_old_flag_names_still_work(command, new, old, dest):
    parser = build_parser([command])
    given = parser.parse_args([command, *new, "--out", "x"])
    older = parser.parse_args([command, *old, "--out", "x"])
    if command == "benchmark":  # --preset paper is read as --paper
        assert given.paper and older.preset == "paper"
    else:
        assert vars(given) == vars(older)
        assert getattr(given, dest) == "xl"


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.startswith("hybridnet-rl ")
