"""Checkpoints at iteration boundaries: written atomically, read with ``weights_only``.

A checkpoint holds plain containers of tensors, numbers and strings only, so loading one
(``torch.load(weights_only=True)``) can never run code from the file.

The one before the latest is kept as ``checkpoint.prev.pt``: a latest checkpoint damaged
after its write (a disk or filesystem fault, a copy cut short) resumes from that one.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bcgail.utils.atomic import DISK_FULL, DiskFullError, write_atomic
from bcgail.errors import UserError

CHECKPOINT = "checkpoint.pt"
PREVIOUS = "checkpoint.prev.pt"


def to_tensors(state: Any) -> Any:
    """Replace NumPy arrays (and NumPy scalars) in a nested state by tensors / numbers."""
    if isinstance(state, dict):
        return {k: to_tensors(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(to_tensors(v) for v in state)
    if isinstance(state, np.ndarray):
        return torch.from_numpy(state.copy())
    if isinstance(state, np.generic):
        return state.item()
    return state


def to_arrays(state: Any) -> Any:
    """The inverse of :func:`to_tensors` for the states that want NumPy back."""
    if isinstance(state, dict):
        return {k: to_arrays(v) for k, v in state.items()}
    if isinstance(state, torch.Tensor):
        return state.numpy().copy()
    return state


def _write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (the seam the full-disk tests replace)."""
    with open(path, "wb") as f:
        f.write(data)


def save_torch_atomic(path: str | Path, obj: Any) -> None:
    """``torch.save(obj)`` to ``path`` atomically; a full disk raises :class:`DiskFullError`.

    The object is serialised in memory first: torch's own file writer reports a full disk
    as a RuntimeError about zip positions, a plain write as ENOSPC.
    """
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    write_atomic(path, lambda tmp: _write_bytes(tmp, buffer.getvalue()))


def _link_or_copy(src: Path, dst: Path) -> None:
    """Make ``dst`` a copy of ``src`` atomically (a hard link where the filesystem has them)."""
    tmp = dst.with_name(f".{dst.name}.link.tmp")
    tmp.unlink(missing_ok=True)
    try:
        os.link(src, tmp)
    except OSError as exc:
        if exc.errno in DISK_FULL:
            raise DiskFullError(dst) from None
        write_atomic(dst, lambda t: shutil.copyfile(src, t))  # no hard links here
        return
    os.replace(tmp, dst)


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Write ``state`` atomically, keeping the checkpoint it replaces as ``checkpoint.prev.pt``.

    A reader sees the old checkpoint or the new one; a full disk raises
    :class:`DiskFullError` (a :class:`UserError`) and leaves the old one in place.
    """
    path = Path(path)
    state = to_tensors(state)
    try:
        if path.exists():
            # Linked before the new write: the latest stays valid at every instant, and a
            # failed write leaves both files holding the last good checkpoint.
            _link_or_copy(path, path.with_name(PREVIOUS))
        save_torch_atomic(path, state)
    except DiskFullError:
        kept = (f"the last good checkpoint (iteration {int(state['iteration']) - 1}) is kept"
                if path.exists() else "no checkpoint was written yet")
        raise DiskFullError(path, f"no space left on device writing {path}; {kept}: free "
                            "some space and rerun the same command to resume") from None


def _read(path: Path) -> dict[str, Any]:
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or "iteration" not in state:
        raise ValueError("not a bcgail checkpoint")
    return state


def _describe(exc: BaseException) -> str:
    """``Type: first line of the message`` of a failed load."""
    first = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {first}"


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; :class:`UserError` if it is unreadable or holds anything but data."""
    try:
        return _read(Path(path))
    except Exception as exc:  # noqa: BLE001 - corrupt or hostile files all end here
        raise UserError(f"cannot load checkpoint {path} ({_describe(exc)}); delete the run "
                        "directory to start afresh") from None


def _pick(out: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The checkpoint to resume from and the note when it is the spare; see below."""
    latest, spare = out / CHECKPOINT, out / PREVIOUS
    if not latest.exists() and not spare.exists():
        return None, None
    try:
        return _read(latest), None
    except Exception as exc:  # noqa: BLE001 - any unreadable file falls back to the spare
        problem = "is missing" if not latest.exists() else f"is unreadable ({_describe(exc)})"
    try:
        state = _read(spare)
    except Exception as exc:  # noqa: BLE001
        why = "missing" if not spare.exists() else f"unreadable ({_describe(exc)})"
        raise UserError(f"{latest} {problem} and {spare.name} is {why}; delete the run "
                        "directory to start afresh") from None
    return state, (f"{CHECKPOINT} {problem}; resuming from {PREVIOUS} at iteration "
                   f"{int(state['iteration'])}")


def check_resumable(out: str | Path) -> None:
    """:class:`UserError` unless ``out`` has no checkpoint or one that loads; reads only."""
    _pick(Path(out))


def load_resume_checkpoint(out: str | Path) -> tuple[dict[str, Any] | None, str | None]:
    """The checkpoint a run in ``out`` resumes from, and a note when it is the spare one.

    ``checkpoint.pt`` if it loads; otherwise ``checkpoint.prev.pt``, with a one-line note
    saying so (the caller shows it). ``(None, None)`` when there is no checkpoint at all;
    :class:`UserError` when neither file loads.
    """
    out = Path(out)
    state, note = _pick(out)
    if note is not None:
        # Put the good one back as the latest, so the next save keeps it as the spare
        # instead of the damaged file.
        _link_or_copy(out / PREVIOUS, out / CHECKPOINT)
    return state, note
