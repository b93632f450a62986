"""Experts and demonstrations that ship with the repository, under ``data/<env id>/``."""

from __future__ import annotations

import os
from pathlib import Path

# data/ sits at the repository root, two levels above this package (src layout);
# BCGAIL_DATA points elsewhere, e.g. for an installed (non-editable) copy.
DATA_DIR = Path(os.environ.get("BCGAIL_DATA", Path(__file__).resolve().parents[2] / "data"))


def shipped_demos(env_id: str) -> Path | None:
    """The shipped demonstrations file for ``env_id``, or None if there is none."""
    path = DATA_DIR / env_id / "demos.npz"
    return path if path.is_file() else None


def shipped_expert(env_id: str) -> Path | None:
    """The shipped expert directory for ``env_id``, or None if there is none."""
    path = DATA_DIR / env_id / "expert"
    return path if (path / "policy.pt").is_file() else None
