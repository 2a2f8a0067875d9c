"""Writes that lose nothing: atomic files and folders, strict JSON, and folder locks.

* :func:`write_atomically` (and :func:`write_text`, :func:`write_json`, :func:`save_figure`)
  write a temporary file in the target's folder, flush it to disk and rename it over the target:
  a kill or a full disk leaves the previous file as it was, never a truncated one.
* :func:`replace_folder` builds a whole new folder beside the target and swaps it in.
* :func:`strict_json` writes ``null`` for NaN and infinities, which strict parsers (JavaScript's
  ``JSON.parse``) demand.
* :func:`lock_folder` takes an OS lock (``flock``) on a lock file inside a run or label folder.
  The kernel drops it when the process dies, so a killed run never leaves a stale lock; a second
  process is refused with a one-line :class:`FolderBusyError`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from hybridnet_rl.errors import UserError

LOCK_FILE = ".lock"


class FolderBusyError(UserError):
    """Another process holds the folder's lock."""


def write_atomically(path: str | Path, write: Callable[[IO], object], binary: bool = True) -> Path:
    """Create ``path`` through ``write(handle)`` on a temporary file in the same folder, flushed
    to disk and renamed over ``path``: a kill or a failed write leaves the previous file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a file")
    for stale in path.parent.glob(f".{path.name}.*.tmp"):  # left by a write that was killed
        stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp's file is private; keep the old file's mode, or what open() would give
        os.chmod(tmp, path.stat().st_mode & 0o7777 if path.exists() else _default_mode() & 0o666)
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as out:
            write(out)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)  # make the rename itself durable
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return write_atomically(path, lambda out: out.write(text), binary=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def strict_json(value: Any, **kwargs) -> str:
    """``json.dumps`` with NaN and infinities written as ``null`` (strict JSON)."""
    return json.dumps(_finite(value), allow_nan=False, **kwargs)


def write_json(path: str | Path, value: Any, indent: int | None = 1) -> Path:
    """Write ``value`` as strict JSON to ``path`` atomically."""
    return write_text(path, strict_json(value, indent=indent) + "\n")


def save_figure(fig, path: str | Path, **kwargs) -> Path:
    """``fig.savefig`` through :func:`write_atomically` (format from ``path``'s suffix)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    return write_atomically(path, lambda out: fig.savefig(out, format=fmt, **kwargs))


def fsync_dir(folder: Path) -> None:
    """Flush ``folder``'s entries (a rename into it) to disk where the platform allows."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # platforms without directory handles (Windows)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` in one step (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    done = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if done == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


@contextlib.contextmanager
def replace_folder(folder: str | Path, keep: Callable[[Path], bool] = lambda p: False):
    """Yield a new empty folder beside ``folder``; on a clean exit it replaces ``folder``.

    Entries of the old folder for which ``keep(entry)`` is true move into the new one first. On
    any error the new folder is removed and ``folder`` is left as it was. The swap is a single
    ``renameat2(RENAME_EXCHANGE)`` where Linux offers it, else two renames.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    new = Path(tempfile.mkdtemp(prefix=f".{folder.name}.new-", dir=folder.parent))
    try:
        os.chmod(new, folder.stat().st_mode & 0o7777 if folder.is_dir() else _default_mode())
        yield new
        _fsync_files(new)  # the content is on disk before the swap makes it visible
        if folder.is_dir():
            for entry in list(folder.iterdir()):
                if keep(entry):
                    os.replace(entry, new / entry.name)
            if _exchange(new, folder):
                old = new
            else:
                old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=folder.parent))
                os.replace(folder, old / folder.name)
                os.replace(new, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(new, folder)
        fsync_dir(folder.parent)
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        raise


def _default_mode() -> int:
    """The mode ``mkdir`` would give a new folder (mkdtemp's is private)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o777 & ~umask


def _fsync_files(folder: Path) -> None:
    for path in folder.rglob("*"):
        if path.is_file():
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        elif path.is_dir():
            fsync_dir(path)
    fsync_dir(folder)


@contextlib.contextmanager
def lock_folder(folder: str | Path, what: str = "folder") -> Iterator[Path]:
    """Hold an exclusive OS lock on ``folder`` (created if missing) while the block runs.

    Raises:
        FolderBusyError: another process holds it.
    """
    handle = acquire_lock(folder, what)
    try:
        yield Path(folder)
    finally:
        handle.close()


def acquire_lock(folder: str | Path, what: str = "folder") -> IO:
    """Lock ``folder`` until the returned handle is closed or the process ends.

    Raises:
        FolderBusyError: another process holds it.
    """
    import fcntl

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(folder / LOCK_FILE, "a+")  # noqa: SIM115 (held past this function)
    except NotADirectoryError:
        raise UserError(f"{folder}: is a file, not a {what}") from None
    except OSError as err:
        raise UserError(f"{folder}: cannot use as a {what} ({err.strerror})") from None
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise FolderBusyError(
            f"{folder}: another process is using this {what}; wait for it or choose another"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle
