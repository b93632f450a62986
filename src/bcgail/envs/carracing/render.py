"""CarRacing's 96x96 observation, drawn straight at that size with NumPy, for many envs at once.

gymnasium's CarRacing-v3 draws the scene with pygame into a 1000x800 window and shrinks
it to 96x96 with ``smoothscale`` (an area average), which is about 98 % of its step time.
This module draws the same scene, in the same order and colours and through the same
camera, directly at 96x96, with each pixel's value the area-weighted mix of what covers
it (what the area average of a finely drawn window gives):

- the field (``bg`` colour; black beyond the playfield), its checkerboard of grass patches,
- the road tiles (lighter by ``i % 3`` percent until first touched) and the red-white
  kerbs,
- the car: four black wheels with their grey stripe, under the red hull,
- the bottom bar: black, with the speed, the four wheel speeds (ABS), the steering angle
  and the yaw rate as bars, and the reward as four digits (seven-segment digits here,
  where gymnasium writes them in its default font).

The camera follows the car with the car's heading up, the car at 1/2 of the width and 3/4
of the height, and zooms in over the first second. The window's 1000x800 squeeze into a
square frame gives it 1.25 times as many pixels per metre down the frame as across.

Coverage comes from :mod:`bcgail.envs.carracing.raster` (signed edge accumulation). The
ground is one sum of polygons that do not overlap, built once per track
(:func:`road_scene`): the field, plus each grass patch (grass minus field), plus each tile
and kerb (its colour minus the field's), minus (grass minus field) for the parts of tiles
and kerbs that lie on a patch, cut out with Sutherland-Hodgman at reset. Only tiles and
patches near the frame are drawn, each whole. The car, which overlaps the road, is
composited over it with its coverage as alpha.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium.envs.box2d.car_dynamics import (HULL_POLY1, HULL_POLY2, HULL_POLY3, HULL_POLY4,
                                               SIZE, WHEEL_R, WHEEL_W, WHEEL_WHITE)

from bcgail.envs import portable_math as pm
from bcgail.envs.carracing.raster import polygon_edges, rasterize_edges
from bcgail.envs.carracing.track import GRASS_DIM, PLAYFIELD, SCALE, Track

STATE = 96  # the frame is STATE x STATE
WINDOW_W, WINDOW_H = 1000, 800  # gymnasium's window, squeezed into the frame
SX, SY = STATE / WINDOW_W, STATE / WINDOW_H  # frame pixels per window pixel
ZOOM = 2.7

# gymnasium's colours (RGB 0-255).
ROAD = (102, 102, 102)
BG = (102, 204, 102)
GRASS = (102, 230, 102)
KERB_WHITE, KERB_RED = (255, 255, 255), (255, 0, 0)
HULL = (204, 0, 0)  # the hull's (0.8, 0, 0)
WHEEL = (0, 0, 0)
# Indicator bars: speed, ABS front, ABS rear, steering, gyro; the reward digits.
SPEED_BAR, ABS_FRONT, ABS_REAR = (255, 255, 255), (0, 0, 255), (51, 0, 255)
STEER_BAR, GYRO_BAR, DIGITS = (0, 255, 0), (255, 0, 0), (255, 255, 255)
# pygame's smoothscale shrinks in two passes (across, then down), and each pass truncates
# its fixed-point average: a flat colour comes out 2 lower per channel (0 stays 0).
SMOOTHSCALE_LOSS = 2
GRAY_WEIGHTS = (0.299, 0.587, 0.114)  # ITU-R BT.601 luma, as OpenCV's RGB2GRAY

# The bottom bar covers window rows 700..800, i.e. frame rows 84..96.
BAR_TOP = 84
# The car always sits at the same place of the frame (the camera follows it), so it is
# drawn into this patch only.
PATCH_ROW, PATCH_COL, PATCH_H, PATCH_W = 56, 36, 28, 24


def colour(rgb: tuple[int, int, int], gray: bool) -> np.ndarray:
    """A gymnasium colour as it comes out of its shrunk frame, gray (``(1,)``) or RGB."""
    c = np.maximum(np.asarray(rgb, np.float64) - SMOOTHSCALE_LOSS, 0.0)
    if not gray:
        return c
    # Summed in this order by hand, not by a BLAS dot whose kernel (and so its rounding)
    # depends on the CPU: the shipped demos are checked bit for bit (portable_math).
    (r, g, b), (wr, wg, wb) = c.tolist(), GRAY_WEIGHTS
    return np.array([r * wr + g * wg + b * wb])


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """``(..., 3)`` uint8 RGB frames to ``(...)`` uint8 gray, as this env's gray frames."""
    return np.rint(rgb.astype(np.float64) @ np.asarray(GRAY_WEIGHTS)).astype(np.uint8)


def zoom_at(t: float | np.ndarray) -> float | np.ndarray:
    """Window pixels per world unit at time ``t`` (seconds): zooming in over the first
    second from 0.6 to 16.2."""
    return 0.1 * SCALE * np.maximum(1 - t, 0) + ZOOM * SCALE * np.minimum(t, 1)


def camera_matrices(pos: np.ndarray, angle: np.ndarray, zoom: np.ndarray) -> np.ndarray:
    """``(n, 2, 3)`` affine maps from world points to frame pixels for cars at ``pos``
    (``(n, 2)``) heading ``angle`` (``(n,)``, the hull's angle)."""
    c, s = pm.cos(-angle), pm.sin(-angle)
    px, py = pos[:, 0], pos[:, 1]
    m = np.empty((len(pos), 2, 3))
    # window x = W/2 + zoom * (rotated offset x); window y = 3H/4 - zoom * (rotated y),
    # the rotation undoing the car's heading, y flipped as the window is.
    m[:, 0, 0], m[:, 0, 1] = SX * zoom * c, -SX * zoom * s
    m[:, 0, 2] = SX * (WINDOW_W / 2 - zoom * (c * px - s * py))
    m[:, 1, 0], m[:, 1, 1] = -SY * zoom * s, -SY * zoom * c
    m[:, 1, 2] = SY * (WINDOW_H * 3 / 4 + zoom * (s * px + c * py))
    return m


def _padded(polys: list[list[tuple[float, float]]], size: float) -> np.ndarray:
    """Polygons as one ``(P, Vmax, 2)`` array scaled by ``size``, short ones padded with
    their last corner."""
    v = max(len(p) for p in polys)
    return np.array([list(p) + [p[-1]] * (v - len(p)) for p in polys], np.float64) * size


HULL_POLYS = _padded([HULL_POLY1, HULL_POLY2, HULL_POLY3, HULL_POLY4], SIZE)
WHEEL_POLY = _padded([[(-WHEEL_W, WHEEL_R), (WHEEL_W, WHEEL_R), (WHEEL_W, -WHEEL_R),
                       (-WHEEL_W, -WHEEL_R)]], SIZE)[0]
FIELD = np.array([(PLAYFIELD, PLAYFIELD), (PLAYFIELD, -PLAYFIELD), (-PLAYFIELD, -PLAYFIELD),
                  (-PLAYFIELD, PLAYFIELD)])
_cells = np.array([(x, y) for x in range(-20, 20, 2) for y in range(-20, 20, 2)], np.float64)
# The grass patches: the squares of side GRASS_DIM at even cell indices.
GRASS_PATCHES = GRASS_DIM * (_cells[:, None, :] + np.array([(1, 0), (0, 0), (0, 1), (1, 1)]))
GRASS_CENTRES = GRASS_PATCHES.mean(axis=1)

# The seven segments of a digit in a 21 x 32 window-pixel box (x0, x1, y0, y1), stroke 5.5:
# top, top-left, top-right, middle, bottom-left, bottom-right, bottom. The vertical ones
# stop at the horizontal ones so that no two overlap.
_S = 5.5
SEGMENTS = np.array([(0, 21, 0, _S), (0, _S, _S, 13.25), (21 - _S, 21, _S, 13.25),
                     (0, 21, 13.25, 18.75), (0, _S, 18.75, 32 - _S),
                     (21 - _S, 21, 18.75, 32 - _S), (0, 21, 32 - _S, 32)])
DIGIT_SEGMENTS = {"0": (0, 1, 2, 4, 5, 6), "1": (2, 5), "2": (0, 2, 3, 4, 6),
                  "3": (0, 2, 3, 5, 6), "4": (1, 2, 3, 5), "5": (0, 1, 3, 5, 6),
                  "6": (0, 1, 3, 4, 5, 6), "7": (0, 2, 5), "8": (0, 1, 2, 3, 4, 5, 6),
                  "9": (0, 1, 2, 3, 5, 6), "-": (3,)}
# gymnasium's default font (FreeSansBold) at size 42, as measured: digits advance 25.3
# window pixels ('1' 21, '-' 14) with their ink 21 wide ('1' 13, '-' 12) from one pixel
# past the pen; the text is centred at window x 60, 2 pixels narrower than its advances,
# and the ink spans rows 731..763.
ADVANCE = {"1": 21.0, "-": 14.0}
INK_WIDTH = {"1": 13.0, "-": 12.0}
TEXT_CENTRE_X, TEXT_TOP = 60.0, 731.0
_text_cache: dict[str, np.ndarray] = {}


def text_rects(text: str) -> np.ndarray:
    """The reward text's segments as window-pixel rectangles ``(R, 4)`` (x0, x1, y0, y1)."""
    rects = _text_cache.get(text)
    if rects is None:
        advances = [ADVANCE.get(ch, 25.3) for ch in text]
        x = TEXT_CENTRE_X - (sum(advances) - 2) / 2
        out = []
        for ch, adv in zip(text, advances):
            scale = INK_WIDTH.get(ch, 21.0) / 21.0
            for seg in DIGIT_SEGMENTS.get(ch, ()):
                x0, x1, y0, y1 = SEGMENTS[seg]
                out.append((x + 1 + scale * x0, x + 1 + scale * x1,
                            TEXT_TOP + y0, TEXT_TOP + y1))
            x += adv
        rects = np.array(out, np.float64).reshape(-1, 4)
        _text_cache[text] = rects
    return rects



def _signed_areas(polys: np.ndarray) -> np.ndarray:
    """Twice the signed areas of polygons ``(P, V, 2)`` (positive: counter-clockwise)."""
    x, y = polys[..., 0], polys[..., 1]
    return (x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(axis=-1)


def _clip_to_box(poly: list[tuple[float, float]], box: tuple[float, float, float, float]
                 ) -> list[tuple[float, float]]:
    """The part of a convex polygon inside the box ``(x0, x1, y0, y1)`` (Sutherland-
    Hodgman: cut by each of the box's four sides in turn)."""
    x0, x1, y0, y1 = box
    for axis, bound, above in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        out: list[tuple[float, float]] = []
        for k, p in enumerate(poly):
            q = poly[(k + 1) % len(poly)]
            p_in = p[axis] >= bound if above else p[axis] <= bound
            q_in = q[axis] >= bound if above else q[axis] <= bound
            if p_in:
                out.append(p)
            if p_in != q_in:
                t = (bound - p[axis]) / (q[axis] - p[axis])
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
        poly = out
        if not poly:
            break
    return poly


def _grass_overlaps(quads: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The parts of quads ``(Q, 4, 2)`` lying on grass patches: ``(quad index, polygon of
    up to 8 corners)`` pairs."""
    lo = np.floor(quads.min(axis=1) / GRASS_DIM).astype(int)
    hi = np.floor(quads.max(axis=1) / GRASS_DIM).astype(int)
    parts = []
    for q in range(len(quads)):
        corners = None
        for ix in range(lo[q, 0], hi[q, 0] + 1):
            for iy in range(lo[q, 1], hi[q, 1] + 1):
                if ix % 2 or iy % 2 or not (-20 <= ix < 20 and -20 <= iy < 20):
                    continue  # patches sit at even cell indices inside the field only
                if corners is None:
                    corners = [(float(x), float(y)) for x, y in quads[q]]
                box = (ix * GRASS_DIM, (ix + 1) * GRASS_DIM, iy * GRASS_DIM,
                       (iy + 1) * GRASS_DIM)
                part = _clip_to_box(corners, box)
                if len(part) >= 3:
                    parts.append((q, np.array(part)))
    return parts


# Rows of the per-step weight table (what an edge adds, in gray or RGB): constants first,
# then one row per tile of the scene.
W_ZERO, W_FIELD, W_GRASS, W_UNGRASS, W_KERB_WHITE, W_KERB_RED, W_TILES = range(7)
# A tile whose centre lies further than this (world units) outside the frame has nothing
# in view, nor has its kerb: half a tile's diagonal (7 m) plus the kerb (1.3 m), rounded
# up; the same for a grass patch (half its diagonal, 11.8 m).
TILE_MARGIN = 10.0
GRASS_MARGIN = 12.5


@dataclass
class RoadScene:
    """The static edges of ``n`` envs' roads, in world coordinates, concatenated.

    The frame's ground is one sum of polygons that do not overlap: the field (its colour)
    plus each grass patch (grass minus field) plus each tile and kerb (its colour minus
    the field's), minus (grass minus field) for each part of a tile or kerb lying on a
    grass patch. Edge ``e`` adds ``(table[wa[e]] - table[wb[e]]) * sign[e]`` (rows of the
    weight table: see ``W_*``); the edge between two consecutive tiles is shared.
    Each edge belongs to the polygons of tile ``own_a[e]`` (tile, kerb or a grass part of
    one) and ``own_b[e]``, the tile across a shared edge; only tiles near enough to be
    seen are drawn, each whole. ``tile_shade``, ``tile_env`` and ``tile_centre``
    describe the tiles (table row ``W_TILES + t``).
    """

    edges: np.ndarray
    env: np.ndarray
    wa: np.ndarray
    wb: np.ndarray
    own_a: np.ndarray
    own_b: np.ndarray
    sign: np.ndarray
    tile_shade: np.ndarray
    tile_env: np.ndarray
    tile_centre: np.ndarray
    tile_start: np.ndarray


def track_scene(track: Track) -> RoadScene:
    """The edges of one track (env 0), built once per track; :func:`road_scene` joins
    several."""
    keys = ("edges", "env", "wa", "wb", "own_a", "own_b", "sign")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}

    def add(edges: np.ndarray, wa: np.ndarray | int, wb: np.ndarray | int,
            own_a: np.ndarray | int, own_b: np.ndarray | int, sign: np.ndarray | float
            ) -> None:
        edges = edges.reshape(-1, 4)
        n = len(edges)
        parts["edges"].append(edges)
        parts["env"].append(np.zeros(n, np.int64))
        for key, val in (("wa", wa), ("wb", wb), ("own_a", own_a), ("own_b", own_b)):
            parts[key].append(np.broadcast_to(np.asarray(val, np.int64), (n,)))
        parts["sign"].append(np.broadcast_to(np.asarray(sign, np.float64), (n,)))

    tiles, n = track.tiles, track.n_tiles
    # World y is up, pixel y down: a polygon counter-clockwise in the world is clockwise
    # in the frame, hence the minus.
    sign = -np.sign(_signed_areas(tiles[:1])[0])
    left, right = tiles[:, 0], tiles[:, 1]  # the road's corners at centre point i
    own = np.arange(n)
    ids = W_TILES + own
    prev = np.roll(own, 1)
    # Across the road at point i: tile i's first edge, and tile i + 1's third reversed.
    add(np.concatenate([left, right], 1), ids, np.roll(ids, -1), own, np.roll(own, -1), sign)
    add(np.concatenate([right, right[prev]], 1), ids, W_ZERO, own, own, sign)
    add(np.concatenate([left[prev], left], 1), ids, W_ZERO, own, own, sign)
    kerbs = track.kerbs
    if len(kerbs):
        k_sign = -np.sign(_signed_areas(kerbs))
        add(np.concatenate([kerbs, np.roll(kerbs, -1, axis=1)], 2),
            np.repeat(np.where(track.kerb_red, W_KERB_RED, W_KERB_WHITE), 4), W_ZERO,
            np.repeat(track.kerb_tile, 4), np.repeat(track.kerb_tile, 4), np.repeat(k_sign, 4))
    quads = np.concatenate([tiles, kerbs]) if len(kerbs) else tiles
    owner = np.concatenate([own, track.kerb_tile])
    q_sign = -np.sign(_signed_areas(quads))
    for q, part in _grass_overlaps(quads):
        add(np.concatenate([part, np.roll(part, -1, axis=0)], 1), W_UNGRASS, W_ZERO,
            owner[q], owner[q], q_sign[q])
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return RoadScene(**cat, tile_shade=track.shade, tile_env=np.zeros(n, np.int64),
                     tile_centre=tiles.mean(axis=1), tile_start=np.zeros(1, np.int64))


def road_scene(scenes: list[RoadScene]) -> RoadScene:
    """Several envs' :func:`track_scene`, env ``i`` the ``i``-th (rebuilt at each reset
    by concatenation only)."""
    counts = np.array([len(s.tile_shade) for s in scenes])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)

    def shifted(key: str) -> np.ndarray:
        # Tile ids (table rows W_TILES + t and owners t) move by the tiles before them.
        out = []
        for s, start in zip(scenes, starts):
            v = getattr(s, key)
            out.append(v + start * (v >= W_TILES) if key in ("wa", "wb") else v + start)
        return np.concatenate(out)

    return RoadScene(
        edges=np.concatenate([s.edges for s in scenes]),
        env=np.repeat(np.arange(len(scenes)), [len(s.edges) for s in scenes]),
        wa=shifted("wa"), wb=shifted("wb"), own_a=shifted("own_a"), own_b=shifted("own_b"),
        sign=np.concatenate([s.sign for s in scenes]),
        tile_shade=np.concatenate([s.tile_shade for s in scenes]),
        tile_env=np.repeat(np.arange(len(scenes)), counts),
        tile_centre=np.concatenate([s.tile_centre for s in scenes]), tile_start=starts)


def _square_edges(squares: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World edges ``(P, 4, 4)`` of polygons ``(P, 4, 2)`` and their frame signs ``(P,)``."""
    edges = np.concatenate([squares, np.roll(squares, -1, axis=1)], axis=2)
    return edges, -np.sign(_signed_areas(squares))


GRASS_EDGES, GRASS_SIGN = _square_edges(GRASS_PATCHES)
FIELD_EDGES, FIELD_SIGN = _square_edges(FIELD[None])


def transform_edges(m: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """World edges ``(E, 4)`` to frame pixels through per-edge camera maps ``(E, 2, 3)``."""
    out = np.empty_like(edges)
    for a in (0, 2):
        x, y = edges[:, a], edges[:, a + 1]
        out[:, a] = m[:, 0, 0] * x + m[:, 0, 1] * y + m[:, 0, 2]
        out[:, a + 1] = m[:, 1, 0] * x + m[:, 1, 1] * y + m[:, 1, 2]
    return out


@dataclass
class CarPose:
    """What the frame shows of ``n`` cars (all arrays ``(n, ...)``).

    ``hull`` is ``(x, y, angle)``; ``wheels`` ``(n, 4, 3)`` the same for each wheel, in
    gymnasium's order (front left, front right, rear left, rear right); ``phase`` the
    wheels' rotation angle (for the stripe); ``speed`` the hull's speed, ``omega`` the
    wheels' spin, ``steer`` the front-left wheel's joint angle, ``yaw_rate`` the hull's
    angular velocity; ``t`` the time since the episode began and ``reward`` the
    episode's reward so far (both drawn).
    """

    hull: np.ndarray
    wheels: np.ndarray
    phase: np.ndarray
    speed: np.ndarray
    omega: np.ndarray
    steer: np.ndarray
    yaw_rate: np.ndarray
    t: np.ndarray
    reward: np.ndarray


class FrameRenderer:
    """Draws the frames of ``n`` envs: gray ``(n, 96, 96)`` or RGB ``(n, 96, 96, 3)``."""

    def __init__(self, gray: bool = True) -> None:
        self.gray = gray
        c = (lambda rgb: colour(rgb, gray))  # noqa: E731 - a local shorthand
        bg = c(BG)
        self.bg = bg
        # int() of gymnasium's road + 0.01 * shade * 255 per channel, less the field
        self.tile_cols = np.stack([c(tuple(int(v + 0.01 * s * 255) for v in ROAD)) - bg
                                   for s in range(3)])
        self.const = np.stack([np.zeros_like(bg), bg, c(GRASS) - bg, bg - c(GRASS),
                               c(KERB_WHITE) - bg, c(KERB_RED) - bg])
        self.hull = c(HULL)
        self.wheel, self.stripe = c(WHEEL), c(WHEEL_WHITE)
        self.bars = np.stack([c(SPEED_BAR), c(ABS_FRONT), c(ABS_FRONT), c(ABS_REAR),
                              c(ABS_REAR), c(STEER_BAR), c(GYRO_BAR)])
        self.digit = c(DIGITS)
        self._hull_alpha: dict[float, np.ndarray] = {}
        self._text: dict[str, np.ndarray] = {}

    def render(self, scene: RoadScene, car: CarPose, touched: np.ndarray) -> np.ndarray:
        """The frames, uint8; ``touched`` ``(T,)`` marks the tiles anything has touched,
        drawn in the plain road colour from then on (as gymnasium recolours them)."""
        zoom = zoom_at(car.t)
        frame = self._ground(scene, car, zoom, touched)
        self._car(frame, car, zoom)
        self._bottom_bar(frame, car)
        out = np.rint(frame, out=frame).astype(np.uint8)  # every value lies in [0, 255]
        return out[..., 0] if self.gray else out

    def _ground(self, scene: RoadScene, car: CarPose, zoom: np.ndarray, touched: np.ndarray
                ) -> np.ndarray:
        """Field, grass and road of every frame: ``(n, 96, 96, K)`` floats."""
        n = len(car.hull)
        pos = car.hull[:, :2]
        m = camera_matrices(pos, car.hull[:, 2], zoom)
        table = np.concatenate([self.const,
                                self.tile_cols[np.where(touched, 0, scene.tile_shade)]])
        env_t = scene.tile_env
        seen = _in_frame(m[env_t], scene.tile_centre, TILE_MARGIN * zoom[env_t])
        # Each seen tile is drawn whole: a shared edge next to an unseen tile carries
        # the seen one's weight only.
        seen_a, seen_b = seen[scene.own_a], seen[scene.own_b]
        near = np.flatnonzero(seen_a | seen_b)
        env_r = scene.env[near]
        w_r = (table[scene.wa[near]] * seen_a[near, None]
               - table[scene.wb[near]] * seen_b[near, None]) * scene.sign[near, None]
        env_g, cell = np.nonzero(_in_frame(m[:, None], GRASS_CENTRES[None],
                                           GRASS_MARGIN * zoom[:, None]))
        env_g4 = np.repeat(env_g, 4)
        w_g = self.const[W_GRASS][None] * np.repeat(GRASS_SIGN[cell], 4)[:, None]
        env_f = np.repeat(np.arange(n), 4)
        w_f = self.const[W_FIELD][None] * np.tile(np.repeat(FIELD_SIGN, 4), n)[:, None]
        env_all = np.concatenate([env_r, env_g4, env_f])
        world = np.concatenate([scene.edges[near], GRASS_EDGES[cell].reshape(-1, 4),
                                np.tile(FIELD_EDGES[0], (n, 1))])
        pix = transform_edges(m[env_all], world)
        return rasterize_edges(pix, np.concatenate([w_r, w_g, w_f]), env_all, n, STATE, STATE)

    def _hull(self, zoom: float) -> np.ndarray:
        """The hull's coverage of the car patch at this zoom (cached: the camera turns
        with the car, so the hull always looks the same at a given zoom)."""
        a = self._hull_alpha.get(zoom)
        if a is None:
            pts = np.stack([WINDOW_W / 2 * SX - PATCH_COL + SX * zoom * HULL_POLYS[..., 0],
                            WINDOW_H * 3 / 4 * SY - PATCH_ROW - SY * zoom * HULL_POLYS[..., 1]],
                           axis=-1)
            edges, sign = polygon_edges(pts)
            acc = rasterize_edges(edges, sign[:, None], np.zeros(len(edges), np.int64), 1,
                                  PATCH_H, PATCH_W)
            a = np.clip(acc[0], 0, 1)  # its four pieces overlap: coverage capped at 1
            self._hull_alpha[zoom] = a
        return a

    def _car(self, frame: np.ndarray, car: CarPose, zoom: np.ndarray) -> None:
        """Draw the cars into their patch of ``frame``: wheels and stripes, then the hull."""
        n = len(car.hull)
        ch = frame.shape[-1]
        h_ang = car.hull[:, 2]
        rel = car.wheels[:, :, :2] - car.hull[:, None, :2]
        c, s = pm.cos(-h_ang)[:, None], pm.sin(-h_ang)[:, None]
        # Wheel centres and headings in the car's frame (the camera's, up to scale).
        cx = c * rel[..., 0] - s * rel[..., 1]
        cy = s * rel[..., 0] + c * rel[..., 1]
        phi = car.wheels[:, :, 2] - h_ang[:, None]
        cp, sp = pm.cos(phi)[..., None], pm.sin(phi)[..., None]
        # The stripe: the part of the wheel between the rotation angles phase and
        # phase + 1.2 seen from the side, hidden when both lie on the far half.
        a1, a2 = car.phase, car.phase + 1.2
        s1, s2 = pm.sin(a1), pm.sin(a2)
        cos1, cos2 = pm.cos(a1), pm.cos(a2)
        c1 = np.where(s1 > 0, np.sign(cos1), cos1)
        c2 = np.where(s2 > 0, np.sign(cos2), cos2)
        shown = ~((s1 > 0) & (s2 > 0))
        hw, hr = WHEEL_W * SIZE, WHEEL_R * SIZE
        lx = np.broadcast_to(np.array([-hw, hw, hw, -hw]), (n, 4, 4))
        ly_wheel = np.broadcast_to(WHEEL_POLY[:, 1], (n, 4, 4))
        ly_stripe = hr * np.stack([c1, c1, c2, c2], axis=-1)
        zx, zy = (SX * zoom)[:, None, None], (SY * zoom)[:, None, None]
        ox, oy = WINDOW_W / 2 * SX - PATCH_COL, WINDOW_H * 3 / 4 * SY - PATCH_ROW

        def to_patch(ly: np.ndarray) -> np.ndarray:  # (n, 4 wheels, 4 corners, 2)
            x = cp * lx - sp * ly + cx[..., None]
            y = sp * lx + cp * ly + cy[..., None]
            return np.stack([ox + zx * x, oy - zy * y], axis=-1)

        polys = np.concatenate([to_patch(ly_wheel), to_patch(ly_stripe)], axis=1)
        edges, sign = polygon_edges(polys.reshape(-1, 4, 2))
        # Per polygon: the wheel adds its colour and its coverage (alpha), the stripe its
        # colour where it is shown and no alpha (it lies on the wheel).
        wheel_w = np.concatenate([self.wheel, [1.0]])
        stripe_w = np.concatenate([self.stripe, [0.0]])
        per_poly = np.concatenate([np.broadcast_to(wheel_w, (n, 4, ch + 1)),
                                   stripe_w * shown[..., None]], axis=1).reshape(-1, ch + 1)
        weights = np.repeat(per_poly, 4, axis=0) * sign[:, None]
        image = np.repeat(np.arange(n), 8 * 4)
        acc = rasterize_edges(edges, weights, image, n, PATCH_H, PATCH_W)
        patch = frame[:, PATCH_ROW:PATCH_ROW + PATCH_H, PATCH_COL:PATCH_COL + PATCH_W]
        patch *= 1 - np.clip(acc[..., ch:], 0, 1)
        patch += acc[..., :ch]
        if (zoom == zoom[0]).all():  # the usual case: every camera zoomed in
            a = self._hull(float(zoom[0]))
            patch *= 1 - a
            patch += a * self.hull
            return
        for z in np.unique(zoom):
            rows = zoom == z
            a = self._hull(float(z))
            patch[rows] = patch[rows] * (1 - a) + a * self.hull

    def _digits(self, text: str) -> np.ndarray:
        """The reward text drawn into the bottom rows, ``(12, 96, K)`` (cached)."""
        img = self._text.get(text)
        if img is None:
            r = text_rects(text)
            cx, cy = _rect_cover(r)
            img = np.einsum("ry,rx->yx", cy, cx)[..., None] * self.digit
            if len(self._text) > 4096:  # rewards are rounded: few distinct texts
                self._text.clear()
            self._text[text] = img
        return img

    def _bottom_bar(self, frame: np.ndarray, car: CarPose) -> None:
        """The black bar with the indicator bars and the reward, over the bottom rows."""
        s, h = WINDOW_W / 40.0, WINDOW_H / 40.0
        bot = WINDOW_H - h

        def vertical(place: float, val: np.ndarray) -> np.ndarray:
            return np.stack([np.full_like(val, place * s), np.full_like(val, (place + 1) * s),
                             bot - h * val, np.full_like(val, bot)], axis=-1)

        def horizontal(place: float, val: np.ndarray) -> np.ndarray:
            return np.stack([np.full_like(val, place * s), (place + val) * s,
                             np.full_like(val, WINDOW_H - 4 * h),
                             np.full_like(val, WINDOW_H - 2 * h)], axis=-1)

        bars = np.stack([vertical(5, 0.02 * car.speed)]
                        + [vertical(7 + k, 0.01 * car.omega[:, k]) for k in range(4)]
                        + [horizontal(20, -10.0 * car.steer), horizontal(30, -0.8 * car.yaw_rate)],
                        axis=1)  # (n, 7, 4) window rectangles
        # gymnasium skips a bar whose value is within 1e-4 of zero.
        drawn = np.abs(np.stack([car.speed, *car.omega.T, car.steer, car.yaw_rate], 1)) > 1e-4
        cx, cy = _rect_cover(bars)
        # (n, 12, 7) @ (n, 7, 96) per channel: rectangles are disjoint, so they add.
        rows_by_bar = cy.transpose(0, 2, 1)  # (n, 12, 7)
        bottom = np.stack([np.matmul(rows_by_bar * (drawn * self.bars[:, k])[:, None, :], cx)
                           for k in range(self.bars.shape[1])], axis=-1)
        for i, r in enumerate(car.reward):
            bottom[i] += self._digits(f"{r:04.0f}")
        frame[:, BAR_TOP:] = bottom


def _in_frame(m: np.ndarray, centre: np.ndarray, margin: np.ndarray) -> np.ndarray:
    """Whether points ``(..., 2)`` through camera maps ``(..., 2, 3)`` land within the
    frame widened by ``margin`` window pixels (``margin`` broadcasts with the points)."""
    x, y = centre[..., 0], centre[..., 1]
    u = m[..., 0, 0] * x + m[..., 0, 1] * y + m[..., 0, 2]
    v = m[..., 1, 0] * x + m[..., 1, 1] * y + m[..., 1, 2]
    mu, mv = margin * SX, margin * SY
    return (u > -mu) & (u < STATE + mu) & (v > -mv) & (v < STATE + mv)


def _rect_cover(rects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How much of each bottom-bar pixel column and row window rectangles ``(..., 4)``
    (x0, x1, y0, y1, either order) cover: ``(..., 96)`` and ``(..., 12)``."""
    x0 = np.minimum(rects[..., 0], rects[..., 1]) * SX
    x1 = np.maximum(rects[..., 0], rects[..., 1]) * SX
    y0 = np.clip(np.minimum(rects[..., 2], rects[..., 3]), 0, WINDOW_H) * SY
    y1 = np.clip(np.maximum(rects[..., 2], rects[..., 3]), 0, WINDOW_H) * SY
    px, py = np.arange(STATE), np.arange(BAR_TOP, STATE)
    cx = np.clip(np.minimum(x1[..., None], px + 1) - np.maximum(x0[..., None], px), 0, 1)
    cy = np.clip(np.minimum(y1[..., None], py + 1) - np.maximum(y0[..., None], py), 0, 1)
    return cx, cy
