"""Whole-or-nothing output: write to a temporary file beside the target, then rename; a run folder
is built under a temporary sibling name and renamed (or atomically exchanged) into place.

A target that is not a regular file (a device such as /dev/stdout or /dev/null, a FIFO) is written
through, never renamed over; ``-`` is standard output."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import Callable, Iterator

from zgtool.errors import ZgtoolError


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto the target on success.

    On any exception the temporary file is removed and the target is left as it was.
    """
    target = Path(target)
    if is_stream_target(target):
        with _write_through(target) as tmp:
            yield tmp
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; published files get the usual 0666 less the umask
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def is_stream_target(target: str | Path) -> bool:
    """``-``, or an existing path that is not a regular file (a device, a FIFO) or that lives under
    /dev or /proc (``/dev/stdout`` is a symlink into /proc: replacing it would replace the node)."""
    if str(target) == "-":
        return True
    path = Path(target)
    if str(path.absolute()).startswith(("/dev/", "/proc/")):
        return True
    try:
        return not stat.S_ISREG(path.stat().st_mode)
    except (FileNotFoundError, NotADirectoryError):
        return False


@contextlib.contextmanager
def _write_through(target: Path) -> Iterator[Path]:
    """A stream target gets the finished bytes appended (append: a redirect of stdout to a file
    keeps what was printed before); the temporary file lives in the system's temp folder."""
    fd, tmp = tempfile.mkstemp(prefix=".zgtool.", suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        data = tmp_path.read_bytes()
        if str(target) == "-":
            sys.stdout.flush()
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
        else:
            with open(target, "ab") as fh:
                fh.write(data)
    finally:
        tmp_path.unlink(missing_ok=True)


def write_text(target: str | Path, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(target: str | Path, data: bytes) -> None:
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_json(target: str | Path, obj) -> None:
    """JSON with NaN refused (other tools read it), indented for people."""
    try:
        text = json.dumps(obj, indent=2, allow_nan=False, default=_json_default)
    except ValueError:
        raise ZgtoolError(f"{target}: the result holds a non-finite number (inf or NaN); nothing written") from None
    write_text(target, text + "\n")


def write_with(target: str | Path, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` (e.g. a matplotlib savefig) and publish the result atomically."""
    with atomic_path(target) as tmp:
        writer(tmp)


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# --- run folders -----------------------------------------------------------------------------

_RENAME_EXCHANGE = 2   # linux/fs.h: swap two paths atomically (renameat2, Linux >= 3.15)
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step; False where the system cannot (then two renames)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    if ctypes.get_errno() in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()), str(b))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(target: Path) -> None:
    """Remove ``.NAME.PID.XXXX.tmp`` siblings left by a killed run (kill -9 cannot clean up)
    whose process is gone."""
    parent = target.parent if target.parent.is_dir() else None
    if parent is None:
        return
    for sibling in parent.glob(f".{target.name}.*.tmp"):
        parts = sibling.name[len(target.name) + 2:].split(".")
        if len(parts) >= 3 and parts[0].isdigit() and not _pid_alive(int(parts[0])):
            _remove(sibling)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def folder_is_empty(path: Path) -> bool:
    return path.is_dir() and not any(path.iterdir())


def check_dir_target(target: str | Path, *, replace: bool = False) -> None:
    """Refuse, before any work, a run folder that is a file, or not empty without ``replace``."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ZgtoolError(f"{target}: exists and is not a folder")
    if not replace and target.exists() and not folder_is_empty(target):
        raise ZgtoolError(f"{target}: folder is not empty (pass --overwrite to replace it whole)")


@contextlib.contextmanager
def atomic_dir(target: str | Path, *, replace: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder ``.NAME.PID.XXXX.tmp``; on success it becomes ``target``
    in one rename (an empty or absent target), or by an atomic exchange with the old folder
    (``replace``), so a reader sees the old run or the new one, never a mix. The temporary
    folder is removed on every exit path a process can catch (errors, Ctrl-C, SIGTERM handled
    by the CLI); a kill -9 leaves it, and the next run into the same target removes it."""
    target = Path(target)
    check_dir_target(target, replace=replace)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        _publish_dir(tmp, target)
    except ZgtoolError as exc:   # name the folder the user asked for, not the temporary one
        raise ZgtoolError(str(exc).replace(str(tmp), str(target))) from None
    finally:
        _remove(tmp)


def _publish_dir(tmp: Path, target: Path) -> None:
    if not target.exists() or folder_is_empty(target):
        os.rename(tmp, target)   # POSIX: renaming onto an empty folder replaces it
        return
    if _exchange(tmp, target):
        return                   # tmp now holds the old run; the caller removes it
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent))
    os.rename(target, old / "old")
    os.rename(tmp, target)
    shutil.rmtree(old, ignore_errors=True)
