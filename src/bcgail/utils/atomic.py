"""Atomic file writes: write to a temporary file beside the target, then rename.

A killed process therefore never leaves a half-written checkpoint, demos file or result.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bcgail.errors import UserError

# What a write returns when the disk (or the user's quota) is full.
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


class DiskFullError(UserError):
    """A write ran out of space; the file it was replacing, if any, is left unchanged."""

    def __init__(self, path: Path, message: str | None = None) -> None:
        super().__init__(message or f"no space left on device writing {path} (the file there, "
                         "if any, is unchanged); free some space and rerun the command")
        self.path = path


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path``.

    A full disk raises :class:`DiskFullError` and leaves ``path`` as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        if exc.errno in DISK_FULL:
            raise DiskFullError(path) from None
        raise
    os.close(fd)
    try:
        write(Path(tmp))
        # mkstemp makes the file private (0600); give it the usual mode for new files.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            # One `error:` line instead of a traceback; the old file was never touched.
            raise DiskFullError(path) from None
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    write_atomic(path, lambda p: p.write_text(text))


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def nearest_existing_dir(path: Path) -> Path:
    """``path`` itself if it is a directory, else its closest existing ancestor."""
    parent = path if path.is_dir() else path.parent
    while not parent.exists():
        parent = parent.parent
    return parent


def can_create(path: str | Path) -> bool:
    """Whether ``path`` (a file or directory, existing or not) could be written here."""
    parent = nearest_existing_dir(Path(path).absolute())
    return parent.is_dir() and os.access(parent, os.W_OK | os.X_OK)
