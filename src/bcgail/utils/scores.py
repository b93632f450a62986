"""The expert-normalised score, in a module of its own so that reports (no torch, no
envs) and evaluation share one definition."""

from __future__ import annotations

from typing import TypeVar

import numpy as np

T = TypeVar("T", float, np.ndarray)


def normalized_score(ret: T, expert: float, random: float) -> T:
    """``(R - R_random) / (R_expert - R_random)``: 0 is random, 1 is the expert.

    ``ret`` may be an array (a curve). Raises ValueError when the anchors are equal.
    """
    if expert == random:
        raise ValueError("expert and random returns are equal; the score is undefined")
    return (ret - random) / (expert - random)
