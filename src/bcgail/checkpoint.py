"""Checkpoints at iteration boundaries: written atomically, read with ``weights_only``.

A checkpoint holds plain containers of tensors, numbers and strings only, so loading one
(``torch.load(weights_only=True)``) can never run code from the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from bcgail.atomic import write_atomic
from bcgail.errors import UserError

CHECKPOINT = "checkpoint.pt"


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


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Write ``state`` atomically: a reader sees the old checkpoint or the new one."""
    state = to_tensors(state)
    write_atomic(path, lambda tmp: torch.save(state, tmp))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; :class:`UserError` if it is unreadable or holds anything but data."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - corrupt or hostile files all end here
        raise UserError(f"cannot load checkpoint {path} ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else ''}); delete the run "
                        "directory to start afresh") from None
