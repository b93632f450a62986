"""Exclusive locks on run and suite directories, so that two processes never write one run.

The lock is ``fcntl.flock`` on ``DIR/.lock``. The kernel drops it when its holder closes
the file or dies, SIGKILL included, so a killed run never leaves a stale lock to clean up.
The holder writes its pid into the file, only so that a refused process can name it.

Locks are per open file, so this process keeps one descriptor per locked directory and
taking a lock it already holds is a no-op (a test or a library caller may prepare the
same directory twice). Descriptors are opened non-inheritable, so child processes, such
as the runs a suite runner starts, do not hold their parent's lock.

The lock file stays in place when released: deleting it would let a process that opened
the old file and one that creates a new one both believe they hold the lock.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from bcgail.errors import UserError

LOCK_FILE = ".lock"

# Resolved directory -> the open descriptor that holds its lock in this process.
_held: dict[Path, int] = {}


def _holder(fd: int) -> str:
    """`` (pid N)`` from a held lock file, or "" when it names no pid yet."""
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        return ""
    return f" (pid {text})" if text.isdigit() else ""


def lock_dir(directory: str | Path, flag: str = "--out") -> None:
    """Take the exclusive lock on ``directory`` (created if missing) for this process.

    Raises :class:`UserError` naming the holder if another process has it; ``flag`` is
    the option that named the directory, for the message. Held until :func:`release_dir`
    or the end of the process.
    """
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        key = directory.resolve()
        if key in _held:
            return
        fd = os.open(directory / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise UserError(f"cannot create the lock file {directory / LOCK_FILE} "
                        f"({exc.strerror}); pass a {flag} under a writable directory") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _holder(fd)
        os.close(fd)
        raise UserError(f"{flag} {directory} is in use by another bcgail process{holder}; "
                        f"wait for it to finish or stop it, or pass another {flag}") from None
    except OSError as exc:
        os.close(fd)
        raise UserError(f"cannot lock {directory / LOCK_FILE} ({exc.strerror}: the filesystem "
                        f"may not support locks); pass a {flag} on a local disk") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held[key] = fd


def release_dir(directory: str | Path) -> None:
    """Release this process's lock on ``directory``; a no-op if it holds none."""
    try:
        key = Path(directory).resolve()
    except OSError:
        return
    fd = _held.pop(key, None)
    if fd is not None:
        os.close(fd)  # closing the only descriptor drops the flock


def is_locked(directory: str | Path) -> bool:
    """Whether another process holds the lock on ``directory``; creates nothing."""
    directory = Path(directory)
    try:
        if directory.resolve() in _held:
            return False
        fd = os.open(directory / LOCK_FILE, os.O_RDWR)
    except OSError:
        return False  # no directory or no lock file: nobody has ever locked it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # also drops the lock this probe may just have taken
    return False
