"""Read and write the reference file format (``problem_NNNN{.txt,_dur,_ddl,_wait,_human}.txt``).

Tasks are 1-based in the files and 0-based in memory; agents are 0-based columns, robots first.
Two duration sets are kept: the ``_dur.txt`` matrix (``file_durations``: STN bounds and horizon)
and the executed durations (robots from the file, humans ``int(c + k)`` from ``_human.txt``).

:func:`load_data` resolves a data spec, the one way every command, config and script names
problems: ``paper:small`` / ``paper:medium`` (the sets bundled in :mod:`hybridnet_rl.data`),
``paper:small/problem_0001`` (one bundled problem), a set folder or a ``problem_NNNN.txt`` file.

Loading refuses, with ``file:line: cause``, anything that would not give exact results: times
(durations, deadlines, waits, counts) must be integers, within
:data:`~hybridnet_rl.constants.EXACT_TIME_LIMIT` together (see :class:`ProblemSpec`), and every
human learning curve must give a duration of at least 1 in every round.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path, PurePath

import numpy as np
import torch
from tqdm.auto import tqdm

from hybridnet_rl.constants import EXACT_TIME_LIMIT
from hybridnet_rl.data import paper_set_files
from hybridnet_rl.problem.humans import curve_fault, learning_curve
from hybridnet_rl.problem.spec import LC_KEYS, ProblemError, ProblemSpec

HEADER_DEFAULTS = (5, 15, 100, 0.25, 0.25)  # map_width min_dur max_dur prob_deadline prob_wait
_STEM = re.compile(r"^problem_(\d+)\.txt$")
_SET_FILE = re.compile(r"^problem_\d+(?:_(?:dur|ddl|wait|human|loc))?\.txt$")
PAPER_PREFIX = "paper:"
#: Reads the file at a path (a label for bundled files): its bytes, or ``None`` when missing.
DataReader = Callable[[str], bytes | None]


class ReferenceFormatError(ValueError):
    """A reference file is malformed; the message names the file and line."""


# An ASCII decimal number as the reference writes them; Python's float() would also take "nan",
# "inf", "1_000", non-ASCII digits and other spellings no reference file holds.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
Rows = list[tuple[int, list[float]]]  # (1-based line number, values) of the non-blank lines


def _read_file(path: str) -> bytes | None:
    file = Path(path)
    if not file.exists():
        return None
    if not file.is_file():
        raise ReferenceFormatError(f"{path}: not a regular file")
    try:
        return file.read_bytes()
    except OSError as err:
        raise ReferenceFormatError(f"{path}: cannot read: {err.strerror or err}") from None


def _decode(path: str, data: bytes | None) -> str:
    if data is None:
        raise ReferenceFormatError(f"{path}: file is missing")
    try:
        return data.decode("utf-8-sig")  # a byte-order mark some editors write is no error
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise ReferenceFormatError(
            f"{path}:{line}: not UTF-8 text (byte 0x{data[err.start]:02x}); a binary file?"
        ) from None


def _number(path: str, lineno: int, token: str) -> float:
    shown = token if len(token) <= 40 else token[:37] + "..."
    if _NUMBER.fullmatch(token):
        value = float(token)
        if np.isfinite(value):
            return value
        raise ReferenceFormatError(f"{path}:{lineno}: {shown} is too large for a number")
    if _NON_FINITE.fullmatch(token):
        raise ReferenceFormatError(f"{path}:{lineno}: {shown!r} is not a finite number")
    raise ReferenceFormatError(f"{path}:{lineno}: non-numeric value {shown!r}")


def _read_rows(path: str, data: bytes | None, width: int) -> Rows:
    rows = []
    # split("\n"), not splitlines(): line numbers must match what an editor shows.
    for lineno, line in enumerate(_decode(path, data).split("\n"), start=1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != width:
            raise ReferenceFormatError(
                f"{path}:{lineno}: expected {width} values, got {len(tokens)}"
            )
        rows.append((lineno, [_number(path, lineno, tok) for tok in tokens]))
    return rows


def _show(value: float) -> str:
    return str(int(value)) if value.is_integer() else repr(value)


def _integer(path: str, lineno: int, what: str, value: float, low: int, high: int) -> int:
    if not value.is_integer():
        raise ReferenceFormatError(f"{path}:{lineno}: {what} {_show(value)} is not an integer")
    if not low <= value <= high:
        raise ReferenceFormatError(f"{path}:{lineno}: {what} {_show(value)} not in {low}..{high}")
    return int(value)


def _task_id(path: str, lineno: int, value: float, n: int) -> int:
    return _integer(path, lineno, "task id", value, 1, n) - 1


#: Bytes a file may spend per value it can hold (digits, sign, point, spaces, comments aside).
BYTES_PER_VALUE = 64


def _bounded(path: str, data: bytes | None, values: int) -> bytes | None:
    """``data``, refused before parsing when it is far longer than ``values`` numbers need."""
    most = BYTES_PER_VALUE * values + 4096
    if data is not None and len(data) > most:
        raise ReferenceFormatError(
            f"{path}: {len(data)} bytes, more than the {values} values its header allows can "
            f"take ({most} bytes at most)"
        )
    return data


def _read_header(path: str, data: bytes | None) -> tuple[int, int, int]:
    header = _read_rows(path, data, 8)
    if len(header) != 1:
        raise ReferenceFormatError(f"{path}:1: expected one header line, got {len(header)}")
    lineno, values = header[0]
    n = _integer(path, lineno, "task count N", values[0], 1, EXACT_TIME_LIMIT)
    r = _integer(path, lineno, "robot count R", values[1], 0, EXACT_TIME_LIMIT)
    h = _integer(path, lineno, "human count H", values[2], 0, EXACT_TIME_LIMIT)
    if r + h < 1:
        raise ReferenceFormatError(f"{path}:{lineno}: no agents (R = {r}, H = {h})")
    width, low, high, p_deadline, p_wait = values[3:]
    if width < 0:
        raise ReferenceFormatError(f"{path}:{lineno}: map width {_show(width)} is negative")
    if not 0 < low <= high:
        raise ReferenceFormatError(
            f"{path}:{lineno}: duration range {_show(low)}..{_show(high)} is not 0 < min <= max"
        )
    for what, p in (("deadline", p_deadline), ("wait", p_wait)):
        if not 0 <= p <= 1:
            raise ReferenceFormatError(
                f"{path}:{lineno}: {what} probability {_show(p)} is not in [0, 1]"
            )
    return n, r, h


def _read_durations(path: str, data: bytes | None, n: int, m: int) -> np.ndarray:
    rows = _read_rows(path, data, m)
    if len(rows) != n:
        raise ReferenceFormatError(f"{path}: expected {n} rows, got {len(rows)}")
    for lineno, values in rows:
        for value in values:
            _integer(path, lineno, "duration", value, 1, EXACT_TIME_LIMIT)
    return np.array([values for _, values in rows], dtype=np.float64).reshape(n, m)


def _read_deadlines(path: str, data: bytes | None, n: int) -> np.ndarray:
    deadline = np.full(n, np.inf)
    seen: dict[int, int] = {}
    for lineno, (task, value) in _read_rows(path, data, 2):
        i = _task_id(path, lineno, task, n)
        if i in seen:
            raise ReferenceFormatError(
                f"{path}:{lineno}: a second deadline for task {i + 1} (first on line {seen[i]})"
            )
        seen[i] = lineno
        deadline[i] = _integer(path, lineno, "deadline", value, 1, EXACT_TIME_LIMIT)
    return deadline


def _read_waits(path: str, data: bytes | None, n: int) -> np.ndarray:
    waits = []
    seen: dict[tuple[int, int], int] = {}
    for lineno, (ti, tj, value) in _read_rows(path, data, 3):
        i, j = _task_id(path, lineno, ti, n), _task_id(path, lineno, tj, n)
        if i == j:
            raise ReferenceFormatError(f"{path}:{lineno}: a wait relates task {i + 1} to itself")
        if (i, j) in seen:
            raise ReferenceFormatError(
                f"{path}:{lineno}: a second wait for tasks ({i + 1}, {j + 1}) (first on line "
                f"{seen[i, j]})"
            )
        seen[i, j] = lineno
        waits.append((i, j, _integer(path, lineno, "wait", value, 0, EXACT_TIME_LIMIT)))
    return np.array(waits, dtype=np.float64).reshape(-1, 3)


def _read_humans(path: str, data: bytes | None, n: int, h: int) -> np.ndarray:
    """``[n, h, 6]`` learning-curve parameters ``c, c_std, k, k_std, beta, beta_std``."""
    rows = _read_rows(path, data, 6 * h)
    if len(rows) != n:
        raise ReferenceFormatError(f"{path}: expected {n} rows, got {len(rows)}")
    params = np.array([values for _, values in rows], dtype=np.float64).reshape(n, h, 6)
    for (lineno, _), row in zip(rows, params, strict=True):
        if (row[:, [1, 3, 4, 5]] < 0).any():
            raise ReferenceFormatError(
                f"{path}:{lineno}: beta and the standard deviations must be non-negative"
            )
        fault = curve_fault(row[:, 0], row[:, 2], row[:, 4])
        if fault is not None:
            (human,), cause = fault
            raise ReferenceFormatError(f"{path}:{lineno}: human {human + 1}'s {cause}")
    return params


def read_problem(path: str | Path) -> ProblemSpec:
    """Read one problem given the path of its ``problem_NNNN.txt`` header file.

    Raises:
        ReferenceFormatError: naming the file and line of the first fault found.
    """
    return parse_problem(str(Path(path).with_suffix("")), _read_file)


def parse_problem(stem: str, read: DataReader) -> ProblemSpec:
    """One problem from its files: ``read(path)`` of ``{stem}.txt``, ``{stem}_dur.txt``, …

    Raises:
        ReferenceFormatError: naming the file and line of the first fault found.
    """
    header_path = f"{stem}.txt"
    n, r, h = _read_header(header_path, read(header_path))

    def sized(path: str, values: int) -> bytes | None:
        return _bounded(path, read(path), values)

    path = f"{stem}_dur.txt"
    file_dur = _read_durations(path, sized(path, n * (r + h)), n, r + h)
    path = f"{stem}_ddl.txt"
    deadline = _read_deadlines(path, sized(path, 2 * n), n)
    path = f"{stem}_wait.txt"
    waits = _read_waits(path, sized(path, 3 * n * (n - 1)), n)

    lc = {key: np.zeros((n, r + h)) for key in LC_KEYS}
    if h:
        path = f"{stem}_human.txt"
        params = _read_humans(path, sized(path, 6 * n * h), n, h)
        for col, key in enumerate(LC_KEYS):
            lc[key][:, r:] = params[:, :, col]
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
            waits=waits,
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
    deadlines = spec.deadline[np.isfinite(spec.deadline)]
    times = np.concatenate([spec.durations.ravel(), spec.file_durations.ravel(), deadlines])
    if not (np.all(times % 1 == 0) and np.all(spec.waits[:, 2] % 1 == 0)):
        raise ProblemError(f"{spec.name}: the reference format stores integer times only")
    if (deadlines < 1).any():
        raise ProblemError(f"{spec.name}: the reference format stores deadlines of at least 1")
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
    human = np.stack([spec.lc[key][:, r:] for key in LC_KEYS], axis=-1).reshape(spec.num_tasks, -1)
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


def problem_set_files(folder: str | Path) -> list[Path]:
    """Every file of the reference format directly in ``folder`` (headers and their companions)."""
    return sorted(p for p in Path(folder).iterdir() if _SET_FILE.match(p.name) and p.is_file())


def load_folder(folder: str | Path, limit: int | None = None) -> list[ProblemSpec]:
    """Read every problem of a set folder, in id order (the first ``limit`` if given)."""
    return [read_problem(p) for p in problem_files(folder)[:limit]]


def save_folder(specs: list[ProblemSpec], folder: str | Path, progress: bool = False) -> list[Path]:
    """Write problems as ``problem_0001…`` into ``folder`` (``progress``: a bar)."""
    rows = tqdm(specs, desc="writing", unit="problem", leave=False, disable=not progress)
    return [write_problem(spec, folder, idx) for idx, spec in enumerate(rows, start=1)]


def _header_number(name: str) -> int | None:
    match = _STEM.match(name)
    return int(match.group(1)) if match else None


def _load_paper(name: str, limit: int | None) -> list[ProblemSpec]:
    set_name, _, problem = name.partition("/")
    files = paper_set_files(set_name)  # FileNotFoundError for an unknown set
    headers = sorted((n for n in files if _header_number(n) is not None), key=_header_number)

    def read(path: str) -> bytes | None:
        return files.get(path.rpartition("/")[2])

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
    if not text.strip():  # Path("") is the current folder, which nobody means
        raise FileNotFoundError("an empty data spec names no folder or problem file")
    if text.startswith(PAPER_PREFIX):
        return _load_paper(text.removeprefix(PAPER_PREFIX), limit)
    path = Path(spec)
    if path.is_file():
        return [read_problem(path)][:limit]
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder or problem file")
    return load_folder(path, limit)
