"""The crops' canopy has height: the row crops stand up from the ground, and a camera off
their vertical sees them with parallax.

Without this effect the crop parcels are paint on the terrain: every texel of a field lies
on the ground, so a feature on a row of plants is a point of the ground in every view. A real
field of maize, potatoes or sugar beet in June is a canopy 0.3-1 m tall over bare soil between
its rows. Two views from different places see its tops shifted against the soil by the
parallax of that height, and each sees a little of the soil that the other's rows hide. A
feature that spans tops and soil then belongs to no single 3-D point. At paper A's 200 m, two
views ``B`` metres apart see a 0.7 m canopy shifted against its soil by ``B / 200 * 0.7`` m: 0.4
pixel at the 4.1 cm GSD for neighbouring images (5 m apart), 7 pixels across the 80 m that a
track of one strip spans.

The model (a 2.5-D height field over the terrain, drawn by relief mapping in the image):

- **The height.** :func:`scenegen.world.texture.crop_canopy` gives each crop texel the height of its
  parcel's canopy, times the plants' cover that the texture paints there: 0 on the soil between
  rows, the parcel's full height on a row's crest. Each parcel draws its height uniformly
  between ``CANOPY_MIN_M`` = 0.3 m and ``CANOPY_MAX_M`` = 1.0 m: row crops at the survey
  presets' date (mid-June, northern mid-latitudes). FAO Irrigation and Drainage Paper 56 (Allen
  et al. 1998), table 12, gives their full-grown heights: sugar beet 0.5 m, potato 0.6 m,
  maize 2 m. In mid-June sugar beet and potatoes are near theirs, and maize at 8-12 leaves is
  0.5-1 m. The texture's rows are 0.55-1.05 m apart: the row spacing of these crops.
  Hedges, roads and the markers' cleared ground (the tile's exclusions) stay flat.
- **What a pixel sees.** The ray of a pixel whose ground point is a crop texel is followed
  down from the tallest canopy's height to the ground in ``STEPS`` steps. The first point where it
  is below the canopy there is the plant it sees. This is found in the rendered view itself: the
  ground under the ray at height ``a`` is where the view shows it, and the view's depth gives
  that ground's elevation. Between the last step above the canopy and the first below, one
  secant step refines the crossing. The pixel takes the colour that the view shows at the ground
  under that point (the texel there, bilinearly), and its depth becomes the point's own, so the
  truth follows: a tie point on a plant is that plant's 3-D point.
- **What it leaves out.** A canopy is lit as its texel (sun, sky and cast shadows baked into the
  texture; the rows do not shade the soil between them). Rows do not sway: the wind moves the
  crowns only. A pixel on other ground beside a field keeps its ground, so the field's edge
  shows no side. Meadow grass (a few centimetres) stays flat.

A frame's relief is a function of the world and the camera's pose only: the same on every
worker and after any resume.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from . import terrain, texture
from .relief import surface_height

STEPS = 12  # steps of the ray from the tallest canopy's height down to the ground
SURFACE_TOLERANCE_M = 0.3  # a pixel is on the ground when its depth puts it this near the surface
_NOT_CROP = -1.0e6  # the ground elevation of pixels that are not crop ground: no ray stops there
_MEMO_TILES = 64  # tiles of heights a field keeps in memory
_MOSAIC_TILES = 36  # a view over more tiles than this looks its heights up tile by tile


class CanopyField:
    """The crops' canopy heights over the terrain ``spec``, one tile at a time
    (:func:`scenegen.world.texture.crop_canopy`), flat within ``exclusions``; kept in ``cache``
    (a :class:`scenegen.run.tile_cache.TileCache`, shared by the workers) when one is given."""

    def __init__(self, spec: terrain.TerrainSpec, exclusions=(), cache=None):
        self.spec = spec
        self.exclusions = [tuple(map(float, e)) for e in exclusions]
        self.cache = cache
        self._tiles: dict[tuple[int, int], np.ndarray] = {}

    def tile(self, i: int, j: int) -> np.ndarray:
        """The heights (m, float32 ``(N, N)``, row 0 at the north edge) of tile (i, j)."""
        key = (i, j)
        if key not in self._tiles:
            spec, S = self.spec, self.spec.tile_m
            near = [e for e in self.exclusions if i * S - e[2] <= e[0] <= (i + 1) * S + e[2]
                    and j * S - e[2] <= e[1] <= (j + 1) * S + e[2]]  # fmt: skip

            def make():
                return texture.crop_canopy(spec, i, j, near)

            if self.cache is None:
                heights = make()
            else:
                heights = self.cache.get(f"canopy_{i}_{j}_{spec.tile_texels}", make)
            if len(self._tiles) >= _MEMO_TILES:
                self._tiles.pop(next(iter(self._tiles)))
            self._tiles[key] = heights
        return self._tiles[key]

    def surface(self, x, y) -> np.ndarray:
        """The ground's height (m) at map points: the terrain's surface, the canopy's base."""
        return surface_height(self.spec, x, y)

    def heights(self, x, y) -> np.ndarray:
        """The canopy height (m, float32) at map points (x, y): the texel they fall in."""
        spec = self.spec
        S, t, N = spec.tile_m, spec.texel_m, spec.tile_texels
        x, y = np.asarray(x), np.asarray(y)
        if not x.size:
            return np.zeros(x.shape, dtype=np.float32)
        i0, i1 = int(np.floor(x.min() / S)), int(np.floor(x.max() / S))
        j0, j1 = int(np.floor(y.min() / S)), int(np.floor(y.max() / S))
        if (i1 - i0 + 1) * (j1 - j0 + 1) > _MOSAIC_TILES:  # a far-reaching view: tile by tile
            nj = j1 - j0 + 1
            xs, ys = x.ravel(), y.ravel()
            row, col, order, starts = _by_tile(xs, ys, x.dtype.type(S), y.dtype.type(S), S, t, N, i0, j0, nj,
                                               (i1 - i0 + 1) * nj)  # fmt: skip
            out = np.zeros(x.shape, dtype=np.float32)
            flat_out = out.reshape(-1)
            for cell in np.flatnonzero(np.diff(starts)):
                sel = order[starts[cell] : starts[cell + 1]]
                _gather_rc(self.tile(i0 + int(cell) // nj, j0 + int(cell) % nj), row, col, sel, flat_out)
            return out
        # the tiles the points fall in, side by side in one array (row 0 at the north edge)
        mosaic = np.zeros(((j1 - j0 + 1) * N, (i1 - i0 + 1) * N), dtype=np.float32)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                r, c = (j1 - j) * N, (i - i0) * N
                mosaic[r : r + N, c : c + N] = self.tile(i, j)
        out = np.empty(x.shape, dtype=np.float32)
        kind = np.result_type(x.dtype, y.dtype).type  # the dtype the arithmetic keeps (python floats are weak)
        _gather(x.ravel(), y.ravel(), kind(i0 * S), kind((j1 + 1) * S), kind(t), mosaic, out.reshape(-1))
        return out


@numba.njit(cache=True, nogil=True)
def _by_tile(x, y, Sx, Sy, S, t, N, i0, j0, nj, ncell):
    """The texel (row, col) of each point in its own tile, and the points grouped by tile: ``order``
    lists them tile by tile (cell ``(i - i0) nj + (j - j0)``, in their own order within a tile),
    cell c's from ``starts[c]`` to ``starts[c + 1]``. The arithmetic of the vectorised
    ``i = floor(x / S)``, ``col = int((x - i S) / t)``, ``row = int((j S + S - y) / t)`` (clipped
    to the tile) in that order: the tile in the points' precision, the texel in float64."""
    n = len(x)
    row = np.empty(n, dtype=np.int64)
    col = np.empty(n, dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    starts = np.zeros(ncell + 1, dtype=np.int64)
    for p in range(n):
        i = np.int64(np.floor(x[p] / Sx))
        j = np.int64(np.floor(y[p] / Sy))
        col[p] = min(max(np.int64((x[p] - i * S) / t), 0), N - 1)
        row[p] = min(max(np.int64((j * S + S - y[p]) / t), 0), N - 1)
        cell[p] = (i - i0) * nj + (j - j0)
        starts[cell[p] + 1] += 1
    for c in range(ncell):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for p in range(n):
        order[fill[cell[p]]] = p
        fill[cell[p]] += 1
    return row, col, order, starts


@numba.njit(cache=True, nogil=True)
def _gather_rc(tile, row, col, sel, out):
    """``out[sel] = tile[row[sel], col[sel]]`` (compiled: without the temporaries)."""
    for p in sel:
        out[p] = tile[row[p], col[p]]


@numba.njit(cache=True, nogil=True)
def _gather(x, y, x0, y1, t, mosaic, out):
    """``out[p] = mosaic[row, col]`` with ``col = clip(int((x - x0) / t))`` and ``row = clip(int((y1 -
    y) / t))`` in the points' own precision: :meth:`CanopyField.heights`' lookup without its
    temporaries (compiled: the same bits)."""
    nr, nc = mosaic.shape
    for p in range(len(x)):
        col = min(max(np.int64((x[p] - x0) / t), 0), nc - 1)
        row = min(max(np.int64((y1 - y[p]) / t), 0), nr - 1)
        out[p] = mosaic[row, col]


@numba.njit(cache=True, nogil=True)
def _back_project_xy(depth, f, cx, cy, Rf, c0, c1):
    """The pixels of finite ``depth`` (h, w) as flat indices, their normalised rays ``rx``, ``ry``
    and their ground points' x and y (m), in float32 with the operations of
    ``c + d (R[:, 0] rx + R[:, 1] ry + R[:, 2])`` in that order, x and y in the depth's precision
    (compiled: the same bits)."""
    h, w = depth.shape
    n = 0
    for v in range(h):
        for u in range(w):
            if np.isfinite(depth[v, u]):
                n += 1
    flat = np.empty(n, dtype=np.int64)
    rx = np.empty(n, dtype=np.float32)
    ry = np.empty(n, dtype=np.float32)
    x = np.empty(n, dtype=depth.dtype)
    y = np.empty(n, dtype=depth.dtype)
    k = 0
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            if np.isfinite(d):
                a = (np.float32(u) - cx) / f
                b = (np.float32(v) - cy) / f
                flat[k], rx[k], ry[k] = v * w + u, a, b
                x[k] = c0 + d * (Rf[0, 0] * a + Rf[0, 1] * b + Rf[0, 2])
                y[k] = c1 + d * (Rf[1, 0] * a + Rf[1, 1] * b + Rf[1, 2])
                k += 1
    return flat, rx, ry, x, y


@numba.njit(cache=True, nogil=True)
def _march(xc, above, up, ground_z, hc, H, G, f, cx, cy, w, h, step, steps, a_hit):
    """The relief march of :func:`relief` for every ray (``a_hit``: the height above its ground
    point where each ray meets the canopy), ray by ray in float32 with the operations of its
    vectorised form in the same order (compiled: the same bits)."""
    one, zero = np.float32(1.0), np.float32(0.0)
    for p in range(len(above)):
        f_prev = np.float32(-np.inf)
        found = False
        for k in range(steps, 0, -1):
            a = step * np.float32(k)
            s = one - a / above[p]
            q0 = s * xc[0, p] - up[0] * a
            q1 = s * xc[1, p] - up[1] * a
            q2 = s * xc[2, p] - up[2] * a
            ui = np.int64(np.rint(f * q0 / q2 + cx))
            vi = np.int64(np.rint(f * q1 / q2 + cy))
            if 0 <= ui < w and 0 <= vi < h:
                i = vi * w + ui
                fval = H[i] - a + (G[i] - ground_z[p])
            else:
                fval = np.float32(-np.inf)
            if fval >= zero:
                a_hit[p] = a + step * min(max(fval / (fval - f_prev), zero), one)
                found = True
                break
            f_prev = fval
        if not found:  # its own ground point's canopy (a = 0, where it stands hc above the ray)
            fh = hc[p]
            a_hit[p] = step * min(max(fh / (fh - f_prev), zero), one)


def _crop_ground(cam, R, c, depth, field):
    """The pixels of a view whose ground point is a crop texel with a canopy: flat indices,
    the points in w (n, 3), their canopy heights (n,) and the points in the camera frame (3, n)."""
    Rf = R.astype(np.float32)
    f32 = np.float32
    flat, rx, ry, x, y = _back_project_xy(
        np.ascontiguousarray(depth), f32(cam.f_px), f32(cam.cx_px), f32(cam.cy_px), Rf,
        f32(c[0]), f32(c[1]),
    )  # fmt: skip
    d = depth.ravel()[flat]
    hc = field.heights(x, y)
    keep = np.flatnonzero(hc > 0)
    p = np.column_stack(
        [x[keep], y[keep], np.float32(c[2]) + d[keep] * (Rf[2, 0] * rx[keep] + Rf[2, 1] * ry[keep] + Rf[2, 2])]
    )
    on = np.abs(p[:, 2] - field.surface(p[:, 0], p[:, 1])) < SURFACE_TOLERANCE_M
    sel = keep[on]
    xc = np.stack([rx[sel] * d[sel], ry[sel] * d[sel], d[sel]])
    return flat[sel], p[on], hc[sel], xc


def relief(cam, C_wc, pos_w, rgb: np.ndarray, depth: np.ndarray, field):
    """The pinhole view ``rgb`` (h, w, C) and its z-depth (h, w) with the crops' canopy raised
    (module docstring): new arrays, and the number of pixels that now see a plant above the
    ground. ``field`` gives ``heights(x, y)`` and ``surface(x, y)`` (a :class:`CanopyField`)."""
    R = np.asarray(C_wc, dtype=np.float64)
    c = np.asarray(pos_w, dtype=np.float64)
    h, w = depth.shape
    flat, X, hc, xc = _crop_ground(cam, R, c, depth, field)
    if not len(flat):
        return rgb, depth, 0
    H = np.zeros(h * w, dtype=np.float32)
    G = np.full(h * w, _NOT_CROP, dtype=np.float32)
    H[flat] = hc
    G[flat] = X[:, 2]
    d = xc[2]
    f, cx, cy = np.float32(cam.f_px), np.float32(cam.cx_px), np.float32(cam.cy_px)
    up = (R.T @ np.array([0.0, 0.0, 1.0])).astype(np.float32)  # the world's up in the camera frame
    ground_z = X[:, 2].astype(np.float32)
    above = np.float32(c[2]) - ground_z  # the camera's height above each ground point

    def at_height(a, sel):
        """The pixels (u, v) where the view shows the ground under the rays of ``sel`` at heights
        ``a`` above their ground points."""
        q = (1.0 - a / above[sel]) * xc[:, sel] - up[:, None] * a
        return f * q[0] / q[2] + cx, f * q[1] / q[2] + cy

    # march each ray down from the tallest canopy in view; a ray that stops stops being followed
    step = np.float32(float(hc.max()) / STEPS)
    a_hit = np.zeros(len(flat), dtype=np.float32)
    _march(np.ascontiguousarray(xc, dtype=np.float32), above.astype(np.float32), up, ground_z, hc.astype(np.float32),
           H, G, f, cx, cy, w, h, step, STEPS, a_hit)  # fmt: skip
    raised = np.flatnonzero(a_hit > 0)
    if not len(raised):
        return rgb, depth, 0
    u, v = at_height(a_hit[raised], raised)
    # the colour the view shows there, bilinearly (cv2.remap takes maps below 32767 a side)
    n, cols = len(raised), 4096
    rows = math.ceil(n / cols)
    mx = np.zeros(rows * cols, dtype=np.float32)
    my = np.zeros(rows * cols, dtype=np.float32)
    mx[:n], my[:n] = u, v
    src = np.ascontiguousarray(rgb)
    got = cv2.remap(
        src, mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    out = src.copy()
    out.reshape(h * w, -1)[flat[raised]] = got.reshape(rows * cols, -1)[:n]
    new_depth = depth.copy()
    new_depth.reshape(-1)[flat[raised]] = (1.0 - a_hit[raised] / above[raised]) * d[raised]
    return out, new_depth, n
