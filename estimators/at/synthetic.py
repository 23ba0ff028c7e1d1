"""Paper A's injected-noise block (mode b): a regular ground grid seen in a 5 x 5 pattern.

The paper generated its image points from a regular ground grid, about 5 x 5 per
image, and added Gaussian noise of 3.45 um (1 px). Here the grid is laid along the
flight direction with spacings of one fifth of the footprint (along and across), its
points on the scenario's terrain surface; every grid point inside an image's frame
gives one observation, with noise drawn from ``rng``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .collinearity import depth, project
from .problem import Block


def ground_grid(eo_true, c_m: float, sensor_m: tuple[float, float], ground_z: float, per_footprint: int = 5):
    """Grid points ``(k, 2)`` (X, Y in w, m) covering the block's footprints.

    ``sensor_m = (width, height)`` of the sensor (m); ``ground_z`` a mean terrain height
    (m) for the footprint size. The grid is aligned with the direction from the first
    to the last projection centre.
    """
    eo = np.asarray(eo_true, dtype=float)
    H = float(np.mean(eo[:, 2]) - ground_z)
    along = sensor_m[0] * H / c_m
    across = sensor_m[1] * H / c_m
    d = eo[-1, :2] - eo[0, :2]
    if np.linalg.norm(d) < 1e-9:
        d = np.array([1.0, 0.0])
    ex = d / np.linalg.norm(d)
    ey = np.array([-ex[1], ex[0]])
    rel = eo[:, :2] - eo[0, :2]
    s, q = rel @ ex, rel @ ey
    ds, dq = along / per_footprint, across / per_footprint
    gs = np.arange(np.floor((s.min() - along / 2) / ds), np.ceil((s.max() + along / 2) / ds) + 1) * ds
    gq = np.arange(np.floor((q.min() - across / 2) / dq), np.ceil((q.max() + across / 2) / dq) + 1) * dq
    S, Q = np.meshgrid(gs + ds / 2, gq + dq / 2, indexing="ij")
    return eo[0, :2] + S.reshape(-1, 1) * ex + Q.reshape(-1, 1) * ey


def injected_block(
    names,
    strip,
    eo_true,
    eo_prior,
    eo_sigma,
    c_m: float,
    pixel_m: float,
    size_px: tuple[int, int],
    height: Callable[[np.ndarray, np.ndarray], np.ndarray],
    rng: np.random.Generator,
    sigma_image_px: float = 1.0,
    per_footprint: int = 5,
) -> tuple[Block, np.ndarray]:
    """The mode-(b) block and its true ground points ``(n_points, 3)``.

    ``height(X, Y)`` gives the terrain height (m) in frame w. Observations are
    the exact projections plus ``N(0, sigma_image_px)`` noise on each photo coordinate.
    """
    eo_true = np.asarray(eo_true, dtype=float)
    w_m, h_m = size_px[0] * pixel_m, size_px[1] * pixel_m
    z0 = float(np.median(height(eo_true[:, 0], eo_true[:, 1])))
    XY = ground_grid(eo_true, c_m, (w_m, h_m), z0, per_footprint)
    X = np.column_stack([XY, height(XY[:, 0], XY[:, 1])])
    m, k = len(eo_true), len(X)
    parts = []
    for a in range(0, m, max(1, 2_000_000 // max(k, 1))):  # bounded memory for large blocks
        i = np.repeat(np.arange(a, min(m, a + max(1, 2_000_000 // max(k, 1)))), k)
        j = np.tile(np.arange(k), len(i) // k)
        xy = project(eo_true[i], X[j], c_m)
        inside = (np.abs(xy[:, 0]) < w_m / 2) & (np.abs(xy[:, 1]) < h_m / 2) & (depth(eo_true[i], X[j]) > 0)
        parts.append((i[inside], j[inside], xy[inside]))
    img = np.concatenate([p[0] for p in parts])
    pt = np.concatenate([p[1] for p in parts])
    xy = np.concatenate([p[2] for p in parts])
    seen = np.bincount(pt, minlength=k) >= 2
    keep = seen[pt]
    img, pt, xy = img[keep], pt[keep], xy[keep]
    ids, pt = np.unique(pt, return_inverse=True)
    xy = xy + rng.standard_normal(xy.shape) * sigma_image_px * pixel_m
    block = Block(
        tuple(names),
        np.asarray(strip, dtype=int),
        c_m,
        pixel_m,
        np.asarray(eo_prior, dtype=float),
        np.asarray(eo_sigma, dtype=float),
        img,
        pt,
        xy,
        len(ids),
        ids,
    )
    return block, X[ids]
