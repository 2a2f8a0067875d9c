"""What every benchmark script does with its markdown table once the rows are measured.

The scripts import it as a sibling module (``python benchmarks/<script>.py`` puts this folder
first on ``sys.path``); the package itself comes from the installed ``hybridnet_rl``.
"""

from __future__ import annotations

from pathlib import Path


def add_row(lines: list[str], row: str) -> None:
    """Append a measured row to the table and print it at once (long runs show progress)."""
    lines.append(row)
    print(row, flush=True)


def emit(lines: list[str], out: Path | None) -> str:
    """Print the whole table (its rows were printed while measuring) and write it to ``out``."""
    text = "\n".join(lines)
    print("\n" + text)
    if out:
        out.write_text(text + "\n")
    return text
