"""Atomic file writes: write to a temporary file beside the target, then rename.

A killed process therefore never leaves a half-written checkpoint, demos file or result.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        # mkstemp makes the file private (0600); give it the usual mode for new files.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
