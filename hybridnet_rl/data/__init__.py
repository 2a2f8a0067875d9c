"""Data shipped inside the package: the paper's small and medium test sets.

Each set is one ``hybridnet_rl/data/paper/<name>.tar.xz`` archive holding the folder
``<name>_test_set/`` of the reference file format, every member byte for byte as published
(``problem_NNNN{,_dur,_ddl,_wait,_human,_loc}.txt``; the ``_loc.txt`` task locations are kept for
completeness, the loader does not need them). The archives are read in memory; nothing is
extracted into the user's tree unless :func:`extract_paper_set` is asked to.
"""

from __future__ import annotations

import tarfile
from collections.abc import Mapping
from functools import cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType

#: Names of the bundled sets, as in ``paper:small``.
PAPER_SETS: tuple[str, ...] = ("small", "medium")


def _archive(name: str):
    if name not in PAPER_SETS:
        known = ", ".join(f"paper:{s}" for s in PAPER_SETS)
        raise FileNotFoundError(f"paper:{name}: no bundled set of that name (bundled: {known})")
    return resources.files(__package__) / "paper" / f"{name}.tar.xz"


@cache
def paper_set_files(name: str) -> Mapping[str, bytes]:
    """The files of bundled set ``name``: file name (``problem_0001_dur.txt``) -> bytes."""
    with _archive(name).open("rb") as raw, tarfile.open(fileobj=raw, mode="r:xz") as tar:
        files = {Path(m.name).name: tar.extractfile(m).read() for m in tar if m.isfile()}
    return MappingProxyType(files)


def extract_paper_set(name: str, folder: str | Path) -> Path:
    """Write bundled set ``name`` as plain files into ``folder``; returns ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for file_name, data in paper_set_files(name).items():
        (folder / file_name).write_bytes(data)
    return folder
