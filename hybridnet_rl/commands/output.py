"""What commands write: output paths checked before any work, and the results JSON.

:func:`check_out_file` (:func:`check_image_path` for an image) and :func:`check_out_folder`
refuse an ``--out`` that cannot be written in one line; :func:`write_json` writes results as
strict, readable JSON (one line per record).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import write_text


def _check_parents(path: Path, flag: str) -> None:
    """Refuse ``path`` when its nearest existing ancestor is a file or not writable."""
    parent = next(p for p in path.absolute().parents if p.exists())
    if not parent.is_dir():
        raise UserError(f"{flag} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in {parent} (permission denied)")


def check_out_file(path: Path, flag: str = "--out") -> None:
    """Refuse an output file path that cannot be written, before any work starts."""
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise UserError(f"{flag} {path}: cannot write it (permission denied)")
    _check_parents(path, flag)


def check_image_path(path: Path) -> None:
    """Refuse an ``--out`` matplotlib cannot write (it would append ``.png`` or fail at the end)."""
    from matplotlib.backend_bases import FigureCanvasBase

    check_out_file(path)
    formats = FigureCanvasBase.get_supported_filetypes()
    if path.suffix[1:].lower() not in formats:
        raise UserError(
            f"--out {path}: give an image file name ending in one of "
            f"{', '.join('.' + f for f in sorted(formats))}"
        )


def check_out_folder(path: Path, flag: str = "--out") -> None:
    """Refuse an output folder path that cannot be made or written, before any work starts."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: is a file, not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in it (permission denied)")
    _check_parents(path, flag)


def write_json(path: Path, payload: dict) -> None:
    """Write ``payload`` as JSON that stays readable at hundreds of problems: one key per line
    down to the lists, and one line per list item (a per-problem record, a schedule). Strict
    JSON (NaN and infinities as ``null``), written atomically: a failed write keeps the old file."""
    write_text(path, _json(payload, 0) + "\n")


def _json(value, depth: int, in_list: bool = False) -> str:
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(value, dict) and value and not _one_line(value, in_list):
        items = [f"{inner}{json.dumps(str(k))}: {_json(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and value and any(isinstance(v, dict) for v in value):
        items = [f"{inner}{_json(v, depth + 1, in_list=True)}" for v in value]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(_rounded(value), allow_nan=False)


def _one_line(value: dict, in_list: bool) -> bool:
    """A dict without nested dicts goes on one line when it is a list item (a record) or short."""
    if any(_has_dict(v) for v in value.values()):
        return False
    return in_list or len(json.dumps(_rounded(value))) <= 100


def _has_dict(value) -> bool:
    if isinstance(value, dict):
        return True
    return isinstance(value, list) and any(_has_dict(v) for v in value)


def _rounded(value):
    """Floats to 7 significant digits (float32 results print as 224.88, not 224.8800048...);
    NaN and infinities become ``None`` (strict JSON has no such numbers)."""
    if isinstance(value, float):
        return float(f"{value:.7g}") if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    return value
