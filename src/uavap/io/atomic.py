"""Atomic writes: a temporary file in the target's folder, renamed into place on success.

The temporary file is ``.NAME.PID.XXXXXXXX.uavap-tmp.EXT`` next to ``NAME.EXT``: hidden,
marked ``uavap-tmp`` and carrying the writer's process id (it keeps the extension because
some writers pick the format by it). A write that fails
removes it and leaves the old ``NAME`` untouched. A writer killed with SIGKILL cannot clean
up, so in the short moment between the last byte and the rename a complete temporary file
may be left; every later write to the same ``NAME`` first removes the temporary files of
writers that no longer run (or that are older than a day), so they never accumulate.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from uavap.errors import FileAccessError

#: Mark of every temporary file (so stale ones are recognised and never taken for output).
TEMP_MARK = ".uavap-tmp"
#: A temporary file older than this (seconds) is stale even if its writer's pid is in use.
STALE_AFTER_S = 24 * 3600.0


def _pid_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0  # a process of another user (or not a pid at all: then stale)
    return True


def stale_temporaries(target: str | os.PathLike[str]) -> list[Path]:
    """Temporary files of earlier writes to ``target`` whose writers are gone (or old)."""
    path = Path(target)
    prefix = f".{path.name}."
    out = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return []
    now = time.time()
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(TEMP_MARK + path.suffix)):
            continue
        pid_text = name[len(prefix):].split(".", 1)[0]
        try:
            pid = int(pid_text)
            age = now - entry.stat(follow_symlinks=False).st_mtime
        except (ValueError, OSError):
            continue
        if not _pid_running(pid) or (pid != os.getpid() and age > STALE_AFTER_S):
            out.append(Path(entry.path))
    return out


def _reason(err: OSError) -> str:
    if isinstance(err, (FileExistsError, NotADirectoryError)):
        return "a part of the path is a file, not a folder"
    if isinstance(err, IsADirectoryError):
        return "it is a folder"
    return err.strerror or str(err) or type(err).__name__


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    On any exception the temporary file is removed and ``path`` is left untouched, so a
    reader never sees a half-written file. Stale temporary files of earlier writes to
    ``path`` (see the module docstring) are removed first.

    Raises
    ------
    FileAccessError
        When the folder cannot be created or written, the disk is full, ``path`` is a
        folder, ...: the message names ``path`` (never the temporary file).
    """
    target = Path(path)
    if target.name in ("", ".", ".."):
        raise FileAccessError(target, "write", "not a file name")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(target))
        for stale in stale_temporaries(target):
            with contextlib.suppress(OSError):
                stale.unlink()
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.",
                                        suffix=TEMP_MARK + target.suffix, dir=target.parent)
    except OSError as err:
        raise FileAccessError(target, "write", _reason(err), err.errno) from None
    tmp = Path(tmp_name)
    try:
        os.close(fd)
        # mkstemp makes the file 0600; give it the permissions an ordinary open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        yield tmp
        with open(tmp, "rb+") as handle:  # flush to disk before the rename makes it visible
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, FileAccessError):
            raise
        raise FileAccessError(target, "write", _reason(err), err.errno) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    with contextlib.suppress(OSError):  # make the rename itself durable
        directory = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
