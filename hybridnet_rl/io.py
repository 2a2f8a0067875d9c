"""Read and write the reference file format (``problem_NNNN{.txt,_dur,_ddl,_wait,_human}.txt``).

Tasks are 1-based in the files and 0-based in memory; agents are 0-based columns, robots first.
Two duration sets are kept: the ``_dur.txt`` matrix (``file_durations``: STN bounds and horizon)
and the executed durations (robots from the file, humans ``int(c + k)`` from ``_human.txt``).

:func:`load_data` resolves a data spec, the one way every command, config and script names
problems: ``paper:small`` / ``paper:medium`` (the sets bundled in :mod:`hybridnet_rl.data`),
``paper:small/problem_0001`` (one bundled problem), a set folder or a ``problem_NNNN.txt`` file.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path, PurePath

import numpy as np
import torch

from hybridnet_rl.data import paper_set_files
from hybridnet_rl.humans import learning_curve
from hybridnet_rl.problem import ProblemError, ProblemSpec

HEADER_DEFAULTS = (5, 15, 100, 0.25, 0.25)  # map_width min_dur max_dur prob_deadline prob_wait
_STEM = re.compile(r"^problem_(\d+)\.txt$")
PAPER_PREFIX = "paper:"
#: Reads the file at a path (a label for bundled files): its text, or ``None`` when missing.
TextReader = Callable[[str], str | None]


class ReferenceFormatError(ValueError):
    """A reference file is malformed; the message names the file and line."""


def _read_rows(path: str, text: str | None, width: int | None) -> np.ndarray:
    if text is None:
        raise ReferenceFormatError(f"{path}: file is missing")
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(tok) for tok in line.split()]
        except ValueError:
            raise ReferenceFormatError(f"{path}:{lineno}: non-numeric value in {line!r}") from None
        if width is not None and len(values) != width:
            raise ReferenceFormatError(
                f"{path}:{lineno}: expected {width} values, got {len(values)}"
            )
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(-1, width if width is not None else 0)


def _task_id(path: str, lineno: int, value: float, n: int) -> int:
    if not value.is_integer() or not 1 <= value <= n:
        raise ReferenceFormatError(f"{path}:{lineno}: task id {value:g} is not in 1..{n}")
    return int(value) - 1


def _read_file(path: str) -> str | None:
    return Path(path).read_text() if Path(path).is_file() else None


def read_problem(path: str | Path) -> ProblemSpec:
    """Read one problem given the path of its ``problem_NNNN.txt`` header file."""
    return parse_problem(str(Path(path).with_suffix("")), _read_file)


def parse_problem(stem: str, read: TextReader) -> ProblemSpec:
    """One problem from its files' texts: ``read(path)`` of ``{stem}.txt``, ``{stem}_dur.txt``, …"""

    def rows(path: str, width: int | None) -> np.ndarray:
        return _read_rows(path, read(path), width)

    header_path = f"{stem}.txt"
    header = rows(header_path, 8)
    if len(header) != 1:
        raise ReferenceFormatError(f"{header_path}:1: expected one header line")
    n, r, h = (int(v) for v in header[0, :3])
    if n < 1 or r < 0 or h < 0 or r + h < 1:
        raise ReferenceFormatError(f"{header_path}:1: bad counts N={n} R={r} H={h}")
    dur_path = f"{stem}_dur.txt"
    file_dur = rows(dur_path, r + h)
    if len(file_dur) != n:
        raise ReferenceFormatError(f"{dur_path}: expected {n} rows, got {len(file_dur)}")

    deadline = np.full(n, np.inf)
    ddl_path = f"{stem}_ddl.txt"
    for lineno, (task, dd) in enumerate(rows(ddl_path, 2), start=1):
        deadline[_task_id(ddl_path, lineno, task, n)] = dd
    wait_path = f"{stem}_wait.txt"
    waits = [
        (_task_id(wait_path, ln, i, n), _task_id(wait_path, ln, j, n), w)
        for ln, (i, j, w) in enumerate(rows(wait_path, 3), start=1)
    ]

    human_path = f"{stem}_human.txt"
    lc = {key: np.zeros((n, r + h)) for key in ("lc_c", "lc_c_std", "lc_k", "lc_k_std")}
    lc |= {key: np.zeros((n, r + h)) for key in ("lc_beta", "lc_beta_std")}
    if h:
        params = rows(human_path, 6 * h)
        if len(params) != n:
            raise ReferenceFormatError(f"{human_path}: expected {n} rows, got {len(params)}")
        params = params.reshape(n, h, 6)
        for col, key in enumerate(("lc_c", "lc_c_std", "lc_k", "lc_k_std", "lc_beta")):
            lc[key][:, r:] = params[:, :, col]
        lc["lc_beta_std"][:, r:] = params[:, :, 5]
    durations = file_dur.copy()
    human_dur = learning_curve(
        *(torch.from_numpy(lc[key][:, r:]) for key in ("lc_c", "lc_k", "lc_beta")),
        torch.zeros(n, h, dtype=torch.int64),
    )
    durations[:, r:] = human_dur.numpy()
    try:
        return ProblemSpec(
            durations=durations,
            deadline=deadline,
            waits=np.array(waits, dtype=np.float64).reshape(-1, 3),
            is_human=np.array([False] * r + [True] * h),
            file_durations=file_dur,
            lc=lc,
            name=PurePath(stem).name,
        )
    except ProblemError as err:
        raise ReferenceFormatError(f"{header_path}: {err}") from None


def _fmt(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _write_rows(path: Path, rows) -> None:
    path.write_text("".join(" ".join(_fmt(v) for v in row) + "\n" for row in rows))


def write_problem(spec: ProblemSpec, folder: str | Path, index: int) -> Path:
    """Write ``spec`` as ``problem_{index:04d}*`` files into ``folder``; returns the header path.

    The human columns of ``spec.durations`` are not stored: the reference format derives them
    from the learning-curve parameters, so a spec whose human durations differ from
    ``int(c + k)`` is rejected.
    """
    is_human = spec.is_human
    r = int((~is_human).sum())
    if is_human[:r].any() or not is_human[r:].all():
        raise ProblemError(f"{spec.name}: the reference format needs robots before humans")
    expected = learning_curve(
        *(torch.from_numpy(spec.lc[key][:, r:]) for key in ("lc_c", "lc_k", "lc_beta")),
        torch.zeros(spec.num_tasks, spec.num_agents - r, dtype=torch.int64),
    ).numpy()
    if not np.array_equal(expected, spec.durations[:, r:]):
        raise ProblemError(f"{spec.name}: human durations are not int(c + k) of the curve")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = folder / f"problem_{index:04d}"
    h = spec.num_agents - r
    header = [spec.num_tasks, r, h, *HEADER_DEFAULTS]
    Path(f"{stem}.txt").write_text(" ".join(_fmt(v) for v in header) + "\n")
    _write_rows(Path(f"{stem}_dur.txt"), spec.file_durations)
    finite = np.flatnonzero(np.isfinite(spec.deadline))
    _write_rows(Path(f"{stem}_ddl.txt"), [(i + 1, spec.deadline[i]) for i in finite])
    _write_rows(Path(f"{stem}_wait.txt"), [(i + 1, j + 1, w) for i, j, w in spec.waits])
    keys = ("lc_c", "lc_c_std", "lc_k", "lc_k_std", "lc_beta", "lc_beta_std")
    human = np.stack([spec.lc[key][:, r:] for key in keys], axis=-1).reshape(spec.num_tasks, -1)
    _write_rows(Path(f"{stem}_human.txt"), human)
    return Path(f"{stem}.txt")


def problem_files(folder: str | Path) -> list[Path]:
    """Header files of a set folder, sorted by id (a ``problems/`` subfolder is accepted)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    for candidate in (folder, folder / "problems"):
        found = sorted(
            (p for p in candidate.glob("problem_*.txt") if _STEM.match(p.name)),
            key=lambda p: int(_STEM.match(p.name).group(1)),
        )
        if found:
            return found
    raise FileNotFoundError(f"{folder}: no problem_NNNN.txt files found")


def load_folder(folder: str | Path, limit: int | None = None) -> list[ProblemSpec]:
    """Read every problem of a set folder, in id order (the first ``limit`` if given)."""
    return [read_problem(p) for p in problem_files(folder)[:limit]]


def save_folder(specs: list[ProblemSpec], folder: str | Path) -> list[Path]:
    """Write problems as ``problem_0001…`` into ``folder``."""
    return [write_problem(spec, folder, idx) for idx, spec in enumerate(specs, start=1)]


def _header_number(name: str) -> int | None:
    match = _STEM.match(name)
    return int(match.group(1)) if match else None


def _load_paper(name: str, limit: int | None) -> list[ProblemSpec]:
    set_name, _, problem = name.partition("/")
    files = paper_set_files(set_name)  # FileNotFoundError for an unknown set
    headers = sorted((n for n in files if _header_number(n) is not None), key=_header_number)

    def read(path: str) -> str | None:
        data = files.get(path.rpartition("/")[2])
        return None if data is None else data.decode("ascii")

    if problem:
        header = problem if problem.endswith(".txt") else f"{problem}.txt"
        if header not in files or _header_number(header) is None:
            raise FileNotFoundError(
                f"{PAPER_PREFIX}{name}: no such problem in {PAPER_PREFIX}{set_name} "
                f"({headers[0][:-4]} to {headers[-1][:-4]})"
            )
        headers = [header]
    stem = f"{PAPER_PREFIX}{set_name}/"
    return [parse_problem(stem + header[:-4], read) for header in headers[:limit]]


def load_data(spec: str | Path, limit: int | None = None) -> list[ProblemSpec]:
    """The problems a data spec names, in id order (the first ``limit`` if given).

    Args:
        spec: ``paper:small`` or ``paper:medium`` (see :data:`hybridnet_rl.data.PAPER_SETS`),
            ``paper:SET/problem_NNNN`` (one bundled problem), a set folder, or the
            ``problem_NNNN.txt`` header file of one problem.
        limit: keep only the first ``limit`` problems.

    Raises:
        FileNotFoundError: unknown bundled set or problem, missing folder or file; one line.
        ReferenceFormatError: a malformed file (``file:line: cause``).
    """
    text = str(spec)
    if text.startswith(PAPER_PREFIX):
        return _load_paper(text.removeprefix(PAPER_PREFIX), limit)
    path = Path(spec)
    if path.is_file():
        return [read_problem(path)][:limit]
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder or problem file")
    return load_folder(path, limit)
