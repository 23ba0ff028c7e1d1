"""The terrain's relief: the DEM's continuous heights, the triangulated surface the renderer
draws, and each tile's mesh (:mod:`.terrain`: the tiles)."""

from __future__ import annotations

import numpy as np

from .fbm import fbm_grid, fbm_points
from .terrain import TerrainSpec, salt

_SALT_DEM = 11


def height_points(spec: TerrainSpec, x, y) -> np.ndarray:
    """The continuous relief (m, above the anchor's datum) at points (m)."""
    s = salt(spec, _SALT_DEM)
    big = fbm_points(x, y, spec.relief_cell_m, 5, 0.45, s)
    small = fbm_points(x, y, 12.0, 2, 0.5, s + 7)
    return spec.relief_m * big + 0.3 * small


def height_grid(spec: TerrainSpec, xs, ys) -> np.ndarray:
    s = salt(spec, _SALT_DEM)
    big = fbm_grid(xs, ys, spec.relief_cell_m, 5, 0.45, s)
    small = fbm_grid(xs, ys, 12.0, 2, 0.5, s + 7)
    return spec.relief_m * big + 0.3 * small


def surface_height(spec: TerrainSpec, x, y) -> np.ndarray:
    """Height of the rendered (triangulated) terrain surface at points (m).

    Matches :func:`tile_mesh` exactly: each DEM cell is split along its
    (x0, y0)-(x1, y1) diagonal.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    d = spec.tile_m / spec.dem_cells
    ix, iy = np.floor(x / d), np.floor(y / d)
    fx, fy = x / d - ix, y / d - iy
    # the relief at the corners of each DEM cell the points fall in, once per cell
    jx, jy = ix.astype(np.int64).ravel(), iy.astype(np.int64).ravel()
    if not len(jx):
        return np.zeros(ix.shape)
    span = int(jy.max() - jy.min()) + 1
    _, first, inv = np.unique((jx - jx.min()) * span + (jy - jy.min()), return_index=True, return_inverse=True)
    inv = inv.reshape(ix.shape)
    x0, y0 = jx[first] * d, jy[first] * d
    h00 = height_points(spec, x0, y0)[inv]
    h11 = height_points(spec, x0 + d, y0 + d)[inv]
    h10 = height_points(spec, x0 + d, y0)[inv]
    h01 = height_points(spec, x0, y0 + d)[inv]
    lower = fx >= fy  # triangle (00, 10, 11)
    return np.where(lower, h00 + fx * (h10 - h00) + fy * (h11 - h10), h00 + fy * (h01 - h00) + fx * (h11 - h01))


def tile_mesh(spec: TerrainSpec, i: int, j: int):
    """Vertices (k, 3) in w, triangles (t, 3) counter-clockwise seen from above, uv (k, 2)."""
    n = spec.dem_cells + 1
    S = spec.tile_m
    u = np.linspace(0.0, 1.0, n)
    xs, ys = i * S + u * S, j * S + u * S
    h = height_grid(spec, xs, ys)  # rows: y, cols: x
    X, Y = np.meshgrid(xs, ys)
    verts = np.column_stack([X.ravel(), Y.ravel(), h.ravel()])
    U, V = np.meshgrid(u, u)
    uv = np.column_stack([U.ravel(), V.ravel()])
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()  # (x0,y0), (x1,y0)
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()  # (x1,y1), (x0,y1)
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return verts, faces, uv
