"""Trigonometry that does not depend on the CPU's vector instructions.

NumPy picks its ``sin``, ``cos`` and ``arctan2`` loops by CPU when it is imported: on a
CPU with AVX-512 they can be vector code (Intel's SVML), elsewhere the C library's
functions (bit for bit, on the AVX2 boxes we checked), and the two differ in the last bit
now and then. That is harmless for learning, but CarRacingFast-v0's
shipped demonstrations are rebuilt on the user's machine and checked bit for bit against
their recipe (:mod:`bcgail.experts.recipes`): a frame drawn with SVML's cosine is one grey
level off here and there, and the rebuild is refused. So the renderer, the track's tiles
and the pursuit expert take their trigonometry from the C library, one element at a time,
as Box2D's physics and gymnasium's car model (through :mod:`math`) already do. The arrays
are small (a few values per car and step, a few hundred per track), so the loop costs
microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def _elementwise(f: Callable[[float], float], x: np.ndarray | float) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    return np.fromiter(map(f, a.ravel().tolist()), np.float64, count=a.size).reshape(a.shape)


def cos(x: np.ndarray | float) -> np.ndarray:
    """``np.cos(x)`` in float64, computed by the C library's ``cos``."""
    return _elementwise(math.cos, x)


def sin(x: np.ndarray | float) -> np.ndarray:
    """``np.sin(x)`` in float64, computed by the C library's ``sin``."""
    return _elementwise(math.sin, x)


def wrapped_angle(x: np.ndarray | float) -> np.ndarray:
    """Angles ``x`` (radians) wrapped into ``[-pi, pi]``, as ``np.angle(np.exp(1j * x))``
    gives them: ``atan2(sin x, cos x)`` by the C library."""
    return _elementwise(lambda v: math.atan2(math.sin(v), math.cos(v)), x)
