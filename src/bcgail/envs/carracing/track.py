"""CarRacing's random closed track, generated as gymnasium's CarRacing-v3 generates it.

The generator is gymnasium's algorithm restated (its constants and its sequence of draws
from the env's generator), so the same seed gives the same track, tile for tile:

1. 12 checkpoints around a circle: checkpoint ``c`` at angle ``2 pi c / 12`` plus a
   uniform jitter of up to one twelfth of a turn, at a uniform radius in
   ``[TRACK_RAD / 3, TRACK_RAD]``; the first is pinned at angle 0 and the last at its
   nominal angle, both at ``1.5 TRACK_RAD``.
2. A point starts at ``(1.5 TRACK_RAD, 0)`` heading along +y and steps
   ``TRACK_DETAIL_STEP`` at a time, turning at most ``TRACK_TURN_RATE`` per step towards
   the next checkpoint, for up to five laps (2,500 steps at most).
3. The second full lap (between two passes of the start angle) is the track; it is
   rejected (and a new one drawn) when it fails to close within one step.
4. Each consecutive pair of centre points gives one road tile, a quad ``2 TRACK_WIDTH``
   wide; tiles on stretches of at least four same-direction sharp turn steps get a
   red-white kerb of width ``BORDER`` on one side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bcgail.envs import portable_math as pm

SCALE = 6.0  # world units per "track unit" of gymnasium's constants
TRACK_RAD = 900 / SCALE
PLAYFIELD = 2000 / SCALE  # the car leaves the field (and the episode ends) beyond this
TRACK_DETAIL_STEP = 21 / SCALE
TRACK_TURN_RATE = 0.31
TRACK_WIDTH = 40 / SCALE  # half the road's width
BORDER = 8 / SCALE
BORDER_MIN_COUNT = 4
GRASS_DIM = PLAYFIELD / 20.0  # side of one grass patch (a checkerboard on the field)
CHECKPOINTS = 12
MAX_TRACK_STEPS = 2500


@dataclass(frozen=True)
class Track:
    """One closed track of ``N`` tiles.

    ``points[i]`` is ``(alpha, beta, x, y)``: the polar angle of centre point ``i``, the
    road's heading there (the road runs along ``(-sin beta, cos beta)``) and its position.
    Tile ``i`` joins centre points ``i`` and ``i - 1`` (tile 0 joins the last point):
    ``tiles[i]`` holds its corners ``left_i, right_i, right_{i-1}, left_{i-1}``.
    ``shade[i]`` is ``i % 3``: unvisited tiles are drawn ``shade`` percent lighter.
    ``kerbs`` holds the kerb quads (``(B, 4, 2)``), ``kerb_red`` whether each is red
    (else white) and ``kerb_tile`` the tile each belongs to.
    """

    points: np.ndarray
    tiles: np.ndarray
    shade: np.ndarray
    kerbs: np.ndarray
    kerb_red: np.ndarray
    kerb_tile: np.ndarray

    @property
    def n_tiles(self) -> int:
        """Number of tiles (the reward per tile is ``1000 / n_tiles``)."""
        return int(len(self.points))


def _centre_line(rng: np.random.Generator) -> tuple[list[tuple[float, ...]], float]:
    """The raw path of step 2 (five laps) and the start angle."""
    checkpoints = []
    start_alpha = 0.0
    for c in range(CHECKPOINTS):
        # Both draws happen for every checkpoint, pinned or not: the stream must match.
        noise = rng.uniform(0, 2 * math.pi / CHECKPOINTS)
        alpha = 2 * math.pi * c / CHECKPOINTS + noise
        rad = rng.uniform(TRACK_RAD / 3, TRACK_RAD)
        if c == 0:
            alpha, rad = 0.0, 1.5 * TRACK_RAD
        if c == CHECKPOINTS - 1:
            alpha, rad = 2 * math.pi * c / CHECKPOINTS, 1.5 * TRACK_RAD
            start_alpha = -math.pi / CHECKPOINTS
        checkpoints.append((alpha, rad * math.cos(alpha), rad * math.sin(alpha)))

    x, y, beta = 1.5 * TRACK_RAD, 0.0, 0.0
    target = 0
    laps = 0
    other_side = False
    path: list[tuple[float, ...]] = []
    for _ in range(MAX_TRACK_STEPS):
        alpha = math.atan2(y, x)
        if other_side and alpha > 0:
            laps += 1
            other_side = False
        if alpha < 0:
            other_side = True
            alpha += 2 * math.pi
        # The next checkpoint ahead of the current angle; past the last one, look for
        # it one turn earlier (alpha - 2 pi) from the first checkpoint on.
        while True:
            found = False
            while True:
                c_alpha, c_x, c_y = checkpoints[target % CHECKPOINTS]
                if alpha <= c_alpha:
                    found = True
                    break
                target += 1
                if target % CHECKPOINTS == 0:
                    break
            if found:
                break
            alpha -= 2 * math.pi
        fwd_x, fwd_y = math.cos(beta), math.sin(beta)
        # The checkpoint's offset along (cos beta, sin beta), the road's right-hand side:
        # positive means it lies to the right, so turn right (beta down).
        side = (fwd_x * (c_x - x) + fwd_y * (c_y - y)) * SCALE
        while beta - alpha > 1.5 * math.pi:
            beta -= 2 * math.pi
        while beta - alpha < -1.5 * math.pi:
            beta += 2 * math.pi
        prev_beta = beta
        if side > 0.3:
            beta -= min(TRACK_TURN_RATE, abs(0.001 * side))
        if side < -0.3:
            beta += min(TRACK_TURN_RATE, abs(0.001 * side))
        x += -fwd_y * TRACK_DETAIL_STEP
        y += fwd_x * TRACK_DETAIL_STEP
        path.append((alpha, 0.5 * (prev_beta + beta), x, y))
        if laps > 4:
            break
    return path, start_alpha


def _one_lap(path: list[tuple[float, ...]], start_alpha: float) -> np.ndarray | None:
    """Step 3: the last complete lap before the end of the path, or None."""
    last, first = -1, -1
    i = len(path)
    while True:
        i -= 1
        if i == 0:
            return None
        crosses = path[i][0] > start_alpha and path[i - 1][0] <= start_alpha
        if crosses and last == -1:
            last = i
        elif crosses:
            first = i
            break
    lap = np.array(path[first:last - 1], dtype=np.float64)
    # The gap between the lap's two ends, measured across the road at the start.
    b0 = lap[0, 1]
    gap = math.sqrt((math.cos(b0) * (lap[0, 2] - lap[-1, 2])) ** 2
                    + (math.sin(b0) * (lap[0, 3] - lap[-1, 3])) ** 2)
    return None if gap > TRACK_DETAIL_STEP else lap


def _kerb_flags(beta: np.ndarray) -> np.ndarray:
    """Step 4's kerb rule: tile ``i`` gets a kerb when the four heading changes ending at
    it are all sharp and all the same way, and so do the three tiles before it."""
    n = len(beta)
    turn = beta - np.roll(beta, 1)  # turn[i] = beta[i] - beta[i - 1], wrapping at 0
    sharp = np.abs(turn) > TRACK_TURN_RATE * 0.2
    flags = np.zeros(n, dtype=bool)
    for i in range(n):
        back = [(i - k) % n for k in range(BORDER_MIN_COUNT)]
        flags[i] = bool(sharp[back].all()) and abs(np.sign(turn[back]).sum()) == BORDER_MIN_COUNT
    # Spread each kerb to the three tiles before it, in place and in index order as
    # gymnasium does: a kerb spread backwards past tile 0 onto the last tiles spreads on
    # from there when the loop reaches them.
    spread = [bool(f) for f in flags]
    for i in range(n):
        for k in range(BORDER_MIN_COUNT):
            spread[(i - k) % n] = spread[(i - k) % n] or spread[i]
    return np.array(spread, dtype=bool)


def _build(lap: np.ndarray) -> Track:
    """Tiles and kerbs of a closed lap of centre points."""
    beta, x, y = lap[:, 1], lap[:, 2], lap[:, 3]
    across = np.stack([pm.cos(beta), pm.sin(beta)], axis=1)  # towards the road's right
    centre = np.stack([x, y], axis=1)
    left, right = centre - TRACK_WIDTH * across, centre + TRACK_WIDTH * across
    prev = np.roll(np.arange(len(lap)), 1)  # point i - 1, and the last one for tile 0
    tiles = np.stack([left, right, right[prev], left[prev]], axis=1)
    kerb = _kerb_flags(beta)
    idx = np.flatnonzero(kerb)
    # The kerb sits on the outside of the turn: the side the heading turns away from.
    side = np.sign(beta[prev[idx]] - beta[idx])[:, None]
    a, b = across[idx], across[prev[idx]]
    c, d = centre[idx], centre[prev[idx]]
    kerbs = np.stack([c + side * TRACK_WIDTH * a, c + side * (TRACK_WIDTH + BORDER) * a,
                      d + side * (TRACK_WIDTH + BORDER) * b, d + side * TRACK_WIDTH * b],
                     axis=1)
    return Track(points=lap, tiles=tiles, shade=np.arange(len(lap)) % 3, kerbs=kerbs,
                 kerb_red=(idx % 2 == 1), kerb_tile=idx)


def sample_track(rng: np.random.Generator) -> Track:
    """A new random track from ``rng``, drawing again after each rejected one exactly as
    gymnasium's ``CarRacing.reset`` does."""
    while True:
        path, start_alpha = _centre_line(rng)
        lap = _one_lap(path, start_alpha)
        if lap is not None:
            return _build(lap)
