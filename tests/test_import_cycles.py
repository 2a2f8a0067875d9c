"""No import cycle among the package's modules: every import counts, also one inside a function
(a lazy import that runs back up the layers), but not one under ``TYPE_CHECKING``.

A cycle means two modules each need the other to load: one of them owns something that belongs
to the other, or the arrow runs up the layers (problem -> envs -> policies/solvers -> methods ->
trainers -> commands).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "hybridnet_rl"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(node: ast.AST):
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child
        elif not (isinstance(child, ast.If) and _type_checking(child)):
            yield from _imports(child)


def import_graph(modules: set[str], sources: dict[str, str]) -> dict[str, set[str]]:
    """Module -> the package modules it imports at load time."""
    graph: dict[str, set[str]] = {}
    for name, text in sources.items():
        edges = set()
        package = name if _is_package(name) else name.rpartition(".")[0]
        for node in _imports(ast.parse(text)):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")
                    anchor = anchor[: len(anchor) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                # ``from pkg import sub`` loads the submodule; ``from pkg import Name`` needs pkg
                subs = [f"{base}.{alias.name}" for alias in node.names]
                targets = subs + ([] if all(t in modules for t in subs) else [base])
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.add(target)
        graph[name] = edges
    return graph


_PACKAGES: set[str] = set()


def _is_package(name: str) -> bool:
    return name in _PACKAGES


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a list of modules, first == last), or ``None``."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)):
            return found
    return None


def package_graph() -> dict[str, set[str]]:
    files = sorted(ROOT.rglob("*.py"))
    _PACKAGES.update(module_name(f) for f in files if f.name == "__init__.py")
    sources = {module_name(f): f.read_text() for f in files}
    return import_graph(set(sources), sources)


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(package_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize(
    "sources, cycle",
    [
        ({"p.a": "import p.b\n", "p.b": "from p.a import x\n"}, ["p.a", "p.b", "p.a"]),
        ({"p.a": "from p import b\n", "p.b": "import os\n"}, None),
        ({"p": "from p.a import x\n", "p.a": "from p import y\n"}, ["p", "p.a", "p"]),
        ({"p.a": "if TYPE_CHECKING:\n    import p.b\n", "p.b": "import p.a\n"}, None),
        ({"p.a": "def f():\n    import p.b\n", "p.b": "import p.a\n"}, ["p.a", "p.b", "p.a"]),
    ],
)
def test_the_check_finds_a_planted_cycle(sources, cycle):
    assert find_cycle(import_graph(set(sources), sources)) == cycle
