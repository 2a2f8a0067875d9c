"""What the package imports at run time is what it declares in setup.cfg."""

from __future__ import annotations

import ast
import configparser
import re
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hybridnet_rl"
#: Optional extras and the only modules allowed to import them (inside a function).
OPTIONAL = {"torch_geometric": "pyg", "ray": "ray"}


def _requirements(text: str) -> set[str]:
    names = (re.split(r"[<>=!~;\[ ]", line.strip(), maxsplit=1)[0] for line in text.splitlines())
    return {name.lower().replace("_", "-") for name in names if name}


def _declared() -> tuple[set[str], dict[str, set[str]]]:
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    extras = {k: _requirements(v) for k, v in cfg["options.extras_require"].items()}
    return _requirements(cfg["options"]["install_requires"]), extras


def _imports(path: Path) -> list[tuple[str, bool]]:
    """Top-level module names imported by ``path``, and whether at module level."""
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        out += [(name.split(".")[0], id(node) in top_level) for name in names]
    return out


def test_every_third_party_import_is_a_declared_requirement():
    required, extras = _declared()
    dists = packages_distributions()
    missing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for module, at_top in _imports(path):
            if module in sys.stdlib_module_names or module in ("hybridnet_rl", "__future__"):
                continue
            names = {d.lower().replace("_", "-") for d in dists.get(module, [module])}
            where = path.relative_to(ROOT)
            if module in OPTIONAL:
                assert names & extras[OPTIONAL[module]], f"{module} is not in its extra"
                assert not at_top, f"{where} imports optional {module} at module level"
            elif not names & required:
                missing.append(f"{where}: {module}")
    assert not missing, f"imported but not in install_requires: {missing}"
