"""Anti-aliased polygon filling by signed edge accumulation, batched over many images.

A pixel's value is the sum, over the polygons, of each polygon's weight times the fraction
of the pixel it covers (what an area average of a much finer drawing gives). It is built
from the polygons' edges alone: each edge adds, in every band of rows it crosses, a step
of (its weight x the band's height) at its sub-pixel x, signed by its direction, into a
difference buffer, and a prefix sum along each row turns the steps into coverage. An edge
shared by two polygons is passed once with the difference of their weights, which is zero
where they look the same.

An edge is cut into bands of ``1 / k`` row, ``k`` up to :data:`MAX_BANDS`, so that each
piece spans about one column: the step at the piece's middle then gives the exact area of
the pixel it crosses (a steep edge needs one band per row, a shallow one more).
"""

from __future__ import annotations

import numpy as np

MAX_BANDS = 4


def polygon_edges(polys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edges ``(P * V, 4)`` (x0, y0, x1, y1) of polygons ``(P, V, 2)`` and the sign
    ``(P * V,)`` that makes each polygon's inside count positive in :func:`rasterize_edges`
    (pixel coordinates, y down). A polygon with fewer corners repeats its last one."""
    x0, y0 = polys[..., 0], polys[..., 1]
    x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
    orient = np.sign((x0 * y1 - x1 * y0).sum(axis=1))
    edges = np.stack([x0, y0, x1, y1], axis=-1).reshape(-1, 4)
    return edges, np.repeat(orient, polys.shape[1])


def rasterize_edges(edges: np.ndarray, weights: np.ndarray, image: np.ndarray, n_images: int,
                    height: int, width: int) -> np.ndarray:
    """Sum the polygons that ``edges`` outline into ``(n_images, height, width, K)``.

    ``edges`` is ``(E, 4)`` (x0, y0, x1, y1) in pixel coordinates of the image (x right,
    y down, pixel ``(r, c)`` covering ``[c, c + 1) x [r, r + 1)``); ``weights`` ``(E, K)``
    each edge's signed weight (the polygon's weight times the sign from
    :func:`polygon_edges`); ``image`` ``(E,)`` the image each edge draws into. Edges
    beyond the image's left side still count (what lies right of them is covered); those
    above, below or right of it add nothing.
    """
    k_dim = weights.shape[1]
    x0, y0, x1, y1 = edges.T
    # Flat edges change nothing along a row, nor do edges wholly right of the image.
    keep = (y0 != y1) & (weights != 0).any(axis=1) & ((x0 < width) | (x1 < width))
    x0, y0, x1, y1 = x0[keep], y0[keep], x1[keep], y1[keep]
    weights, image = weights[keep], image[keep]
    dy_full = y1 - y0
    slope = (x1 - x0) / dy_full
    bands = np.clip(np.ceil(np.abs(slope)), 1, MAX_BANDS)
    ylo, yhi = np.minimum(y0, y1), np.maximum(y0, y1)
    jlo = np.clip(np.floor(ylo * bands), 0, height * bands).astype(np.int64)
    jhi = np.clip(np.ceil(yhi * bands), 0, height * bands).astype(np.int64)
    count = jhi - jlo
    total = int(count.sum())
    if total == 0:
        return np.zeros((n_images, height, width, k_dim))
    e = np.repeat(np.arange(len(count)), count)
    first = np.cumsum(count) - count
    # Everything a piece needs from its edge, gathered in one go.
    per_edge = np.stack([ylo, yhi, x0 - y0 * slope, slope, 1 / bands,
                         (jlo - first).astype(np.float64)])
    ylo_e, yhi_e, x_at_0, slope_e, band_h, j_off = np.take(per_edge, e, axis=1)
    j = np.arange(total) + j_off  # the band index, as a float
    # The piece of the edge inside band j: its height and the x at its middle.
    ya = np.maximum(ylo_e, j * band_h)
    yb = np.minimum(yhi_e, (j + 1) * band_h)
    x = np.clip(x_at_0 + 0.5 * (ya + yb) * slope_e, 0, width)
    col = x.astype(np.int64)  # x >= 0: truncation is floor
    frac = x - col
    # Upward edges add, downward ones subtract: inside is where the sum is positive for
    # the signs polygon_edges gives. A step at x puts (1 - frac) of itself into column
    # col and all of itself into every column after: in the difference buffer (shifted
    # by one) that is (1 - frac) at col + 1 and frac at col + 2.
    row = (j * band_h + 0.5 * band_h).astype(np.int64)  # the band's middle: no rounding
    at = (image[e] * height + row) * (width + 3) + col + 1
    idx = np.concatenate([at, at + 1])
    h = (yb - ya) * np.repeat(-np.sign(dy_full), count)
    size = n_images * height * (width + 3)
    planes = []
    for k in range(k_dim):
        v = np.repeat(weights[:, k], count) * h
        diff = np.bincount(idx, np.concatenate([v - v * frac, v * frac]), minlength=size)
        acc = np.cumsum(diff.reshape(n_images, height, width + 3), axis=2)
        planes.append(acc[:, :, 1:width + 1])
    # One channel (gray): a view of the prefix sums, no copy.
    return planes[0][..., None] if k_dim == 1 else np.stack(planes, axis=-1)
