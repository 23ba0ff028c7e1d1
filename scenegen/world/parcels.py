"""The terrain's land cover: Voronoi parcels of the six classes (warped edges, hedges along them),
the straight roads through the block and the ponds (the water class), as functions of map
coordinates (m)."""

from __future__ import annotations

import cv2
import numpy as np

from .fbm import fbm_grid, fbm_points, hash_unit
from .terrain import WATER, TerrainSpec, salt

_SALT_SITE, _SALT_CLASS, _SALT_WARP = 23, 37, 41
ROAD_HALF_WIDTH_M = 3.2  # asphalt either side of a road's centre line
EDGE_LINE_M = (2.8, 2.95)  # a road's white edge lines lie this far from its centre line (m)
CENTRE_LINE_HALF_WIDTH_M = 0.07  # the dashed centre line's half width (m)
CENTRE_DASH_M = (3.0, 9.0)  # its dashes: this long, one every this many metres along the road


def _sites(spec: TerrainSpec, gx, gy):
    s = salt(spec, _SALT_SITE)
    C = spec.field_cell_m
    sx = (gx + 0.1 + 0.8 * hash_unit(gx, gy, s)) * C
    sy = (gy + 0.1 + 0.8 * hash_unit(gx, gy, s + 1)) * C
    return sx, sy


def _cell_class(spec: TerrainSpec, gx, gy):
    w = np.asarray(spec.class_weights, dtype=float)
    cum = np.cumsum(w / w.sum())
    r = hash_unit(gx, gy, salt(spec, _SALT_CLASS))
    return np.minimum(np.searchsorted(cum, r, side="right"), len(w) - 1)


def _warp(spec: TerrainSpec, x, y, grid: bool):
    s = salt(spec, _SALT_WARP)
    if grid:
        wx = fbm_grid(x, y, 45.0, 3, 0.5, s)
        wy = fbm_grid(x, y, 45.0, 3, 0.5, s + 1)
        X, Y = np.meshgrid(x, y)
        return X + 5.0 * wx, Y + 5.0 * wy
    return x + 5.0 * fbm_points(x, y, 45.0, 3, 0.5, s), y + 5.0 * fbm_points(x, y, 45.0, 3, 0.5, s + 1)


def _voronoi(spec: TerrainSpec, X, Y):
    """Nearest parcel (gx, gy), its class, and the distance to the parcel's edge (m)."""
    C = spec.field_cell_m
    gx0, gx1 = int(np.floor(X.min() / C)) - 1, int(np.floor(X.max() / C)) + 1
    gy0, gy1 = int(np.floor(Y.min() / C)) - 1, int(np.floor(Y.max() / C)) + 1
    GX, GY = np.meshgrid(np.arange(gx0, gx1 + 1), np.arange(gy0, gy1 + 1))
    GX, GY = GX.ravel(), GY.ravel()
    SX, SY = _sites(spec, GX, GY)
    best = np.full(X.shape, np.inf)
    second = np.full(X.shape, np.inf)
    ib = np.zeros(X.shape, dtype=np.int64)
    i2 = np.zeros(X.shape, dtype=np.int64)
    for k in range(len(GX)):
        d2 = (X - SX[k]) ** 2 + (Y - SY[k]) ** 2
        closer = d2 < best
        sec = ~closer & (d2 < second)
        second = np.where(closer, best, np.where(sec, d2, second))
        i2 = np.where(closer, ib, np.where(sec, k, i2))
        best = np.where(closer, d2, best)
        ib = np.where(closer, k, ib)
    sep = np.hypot(SX[i2] - SX[ib], SY[i2] - SY[ib])
    edge = (second - best) / (2 * np.maximum(sep, 1e-9))
    gx, gy = GX[ib], GY[ib]
    return gx, gy, _cell_class(spec, gx, gy), edge


def landcover_points(spec: TerrainSpec, x, y) -> np.ndarray:
    """Land-cover class (see CLASS_NAMES) at points, roads not included."""
    X, Y = _warp(spec, np.asarray(x, dtype=float), np.asarray(y, dtype=float), grid=False)
    return _voronoi(spec, X, Y)[2]


def parcel_grid(spec: TerrainSpec) -> int:
    """The texture evaluates the parcels on a grid this many texels coarser (:func:`tile_texture`)."""
    return 4 if spec.tile_texels % 4 == 0 else 1


def _nearest_parcel(spec: TerrainSpec, X, Y):
    """The parcel (gx, gy) whose site is nearest to (warped) points: among the 5 x 5 cells around
    the point's own, which always holds it (sites lie in the inner 80 % of their cell, so one in
    its own cell is within 1.27 cells and any three cells away at least 2.1 cells off)."""
    C = spec.field_cell_m
    cx, cy = np.floor(X / C).astype(np.int64), np.floor(Y / C).astype(np.int64)
    best = np.full(X.shape, np.inf)
    gx, gy = cx.copy(), cy.copy()
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            sx, sy = _sites(spec, cx + dx, cy + dy)
            d2 = (X - sx) ** 2 + (Y - sy) ** 2
            closer = d2 < best
            best = np.where(closer, d2, best)
            gx = np.where(closer, cx + dx, gx)
            gy = np.where(closer, cy + dy, gy)
    return gx, gy


def water_parcel_points(spec: TerrainSpec, x, y) -> np.ndarray:
    """True where the land cover is water at map points (m), as :func:`tile_texture` evaluates it:
    on its parcel grid (the class of the texel at the centre of the point's 4 x 4 texel block)."""
    t, q = spec.texel_m, parcel_grid(spec)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    # the parcel grid's texel centres: columns from the west edge, rows from the north edge
    xb = (q * np.floor(x / (q * t)) + q // 2 + 0.5) * t
    yb = (q * np.ceil(y / (q * t)) - q // 2 - 0.5) * t
    WX, WY = _warp(spec, xb, yb, grid=False)
    return _cell_class(spec, *_nearest_parcel(spec, WX, WY)) == WATER


def on_road(spec: TerrainSpec, x, y) -> np.ndarray:
    """True where the texel at map points (m) is a road's asphalt."""
    t = spec.texel_m
    rd, _ = road_distance(spec, (np.floor(np.asarray(x) / t) + 0.5) * t, (np.ceil(np.asarray(y) / t) - 0.5) * t)
    return rd < ROAD_HALF_WIDTH_M


def water_points(spec: TerrainSpec, x, y) -> np.ndarray:
    """True where the tile textures show water at map points (m): water land cover and no road."""
    return water_parcel_points(spec, x, y) & ~on_road(spec, x, y)


def water_near(spec: TerrainSpec, x0: float, x1: float, y0: float, y1: float) -> bool:
    """Whether any water parcel may reach into the rectangle (a quick test before
    :func:`water_points`): a water site within three cells of it."""
    C = spec.field_cell_m
    gx, gy = np.meshgrid(np.arange(int(np.floor(x0 / C)) - 3, int(np.floor(x1 / C)) + 4),
                         np.arange(int(np.floor(y0 / C)) - 3, int(np.floor(y1 / C)) + 4))  # fmt: skip
    return bool(np.any(_cell_class(spec, gx, gy) == WATER))


def roads(spec: TerrainSpec) -> np.ndarray:
    """Road centre lines as (point x, point y, direction angle) rows, (road_count, 3)."""
    k = np.arange(spec.road_count)
    s = salt(spec, 53)
    px = (hash_unit(k, 0, s) * 2 - 1) * spec.road_extent_m
    py = (hash_unit(k, 1, s) * 2 - 1) * spec.road_extent_m
    ang = hash_unit(k, 2, s) * np.pi
    return np.column_stack([px, py, ang])


def road_distance(spec: TerrainSpec, X, Y) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) to the nearest road centre line and the position along that road (m)."""
    dist = np.full(np.shape(X), np.inf)
    along = np.zeros(np.shape(X))
    for px, py, a in roads(spec):
        c, s = np.cos(a), np.sin(a)
        dx, dy = X - px, Y - py
        d = np.abs(-s * dx + c * dy)
        closer = d < dist
        dist = np.where(closer, d, dist)
        along = np.where(closer, c * dx + s * dy, along)
    return dist, along


def parcel_texels(spec: TerrainSpec, xs, ys):
    """The parcels at the texel centres ``xs`` (west to east), ``ys`` (north to south) of a tile:
    nearest parcel ``(gx, gy)``, its class and the distance to its edge (m), each ``(len(ys),
    len(xs))``. Found on a :func:`parcel_grid` times coarser grid and upsampled (the edge distance
    bilinearly), as :func:`tile_texture` paints them; the edges lie under the hedges."""
    q = parcel_grid(spec)
    WX, WY = _warp(spec, xs[q // 2 :: q], ys[q // 2 :: q], grid=True)
    gx, gy, cls, edge = _voronoi(spec, WX, WY)
    if q > 1:
        up = lambda a: np.repeat(np.repeat(a, q, axis=0), q, axis=1)  # noqa: E731
        gx, gy, cls = up(gx), up(gy), up(cls)
        edge = cv2.resize(edge.astype(np.float32), (len(xs), len(ys)), interpolation=cv2.INTER_LINEAR)
    return gx, gy, cls, edge
