"""Cast shadows from the sun: is the straight line from a point towards the sun blocked?

The static world's shadows are baked into the tile textures and the objects' vertex
colours at texture resolution, by casting a ray from every texel (and vertex) towards the
sun against the casters; the moving things' shadows are cast at every exposure, from the
pixels' points. Exactly, per caster:

- tree crowns: ellipsoids with a vertical axis, or their leaf clumps as drawn
  (:mod:`scenegen.world.foliage`; ray-quadric intersection);
- buildings: convex solids, four walls, the floor and one (flat) or two (gable) roof
  planes (Cyrus-Beck clipping of the ray against the half-spaces);
- moving things (the cars, per frame: :mod:`scenegen.world.moving_shadows`): oriented boxes (the
  slab test);
- the relief: a horizon field ``G(p) = max_d (H(p + d u) - d tan e)`` over the distances
  ``d`` towards the sun (``u`` the sun's horizontal direction, ``e`` its elevation), built
  by doubling on a grid of the DEM's resolution (``G_2d(p) = max(G_d(p), G_d(p + d u) - d
  tan e)``); a point at height ``z`` is in the relief's shadow where ``z < G(p)``.

A shadow sits on its caster: the tests measure a pole's shadow against ``h / tan e`` and
the sun's azimuth.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from .light import Sun

EPS_M = 0.05  # a ray must travel this far before a hit counts (no self-shadowing of lit faces)


class Bins:
    """Points binned on a horizontal grid, for the points near a box (ray candidates)."""

    def __init__(self, p: np.ndarray, cell_m: float = 2.0):
        self.cell = cell_m
        self.ix0 = int(np.floor(p[:, 0].min() / cell_m)) if len(p) else 0
        self.iy0 = int(np.floor(p[:, 1].min() / cell_m)) if len(p) else 0
        ix = np.floor(p[:, 0] / cell_m).astype(np.int64) - self.ix0
        iy = np.floor(p[:, 1] / cell_m).astype(np.int64) - self.iy0
        self.nx = int(ix.max()) + 1 if len(p) else 1
        self.ny = int(iy.max()) + 1 if len(p) else 1
        key = iy * self.nx + ix
        self.order = np.argsort(key, kind="stable")
        self.keys = key[self.order]
        self._starts = None

    @property
    def starts(self) -> np.ndarray:
        """(nx * ny + 1,) where each cell's points begin in :attr:`order` (cells row by row)."""
        if self._starts is None:
            self._starts = np.searchsorted(self.keys, np.arange(self.nx * self.ny + 1), side="left")
        return self._starts

    def near(self, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        """Indices of the points whose cell meets the box."""
        a = max(int(np.floor(x0 / self.cell)) - self.ix0, 0)
        b = min(int(np.floor(x1 / self.cell)) - self.ix0, self.nx - 1)
        c = max(int(np.floor(y0 / self.cell)) - self.iy0, 0)
        d = min(int(np.floor(y1 / self.cell)) - self.iy0, self.ny - 1)
        if a > b or c > d:
            return np.zeros(0, dtype=np.int64)
        rows = np.arange(c, d + 1) * self.nx
        lo = np.searchsorted(self.keys, rows + a, side="left")
        hi = np.searchsorted(self.keys, rows + b, side="right")
        return np.concatenate([self.order[u:v] for u, v in zip(lo, hi)]) if len(rows) else np.zeros(0, np.int64)


def _ray_box(p_z_lo: float, p_z_hi: float, cot, cx, cy, z_lo, z_hi, reach):
    """The horizontal box (x0, x1, y0, y1) of the ray origins whose rays towards the sun can
    pass a caster at (cx, cy) between heights z_lo and z_hi, for origins between heights
    p_z_lo, p_z_hi; the caster's values are scalars or (m,) arrays (a box per caster)."""
    cx, cy, z_lo, z_hi, reach = (np.asarray(v, dtype=float) for v in (cx, cy, z_lo, z_hi, reach))
    rises = np.stack([z_lo - p_z_hi, z_hi - p_z_lo, np.zeros_like(z_lo)], axis=-1)
    rises = np.clip(rises, 0.0, None)
    xs = cx[..., None] - rises * cot[0]
    ys = cy[..., None] - rises * cot[1]
    return xs.min(-1) - reach, xs.max(-1) + reach, ys.min(-1) - reach, ys.max(-1) + reach


def crowns_block(points_w: np.ndarray, sun: Sun, x, y, z, radius, rz, bins: Bins | None = None) -> np.ndarray:
    """True where the ray from ``points_w (n, 3)`` towards the sun meets one of the crowns
    (ellipsoids centred at ``x, y, z`` with semi-axes ``radius, radius, rz``, (m,) arrays).

    Per crown, the points of the bins its ray box (:func:`_ray_box`) meets are tested
    exactly (the ray-quadric test of :func:`_crowns_hits`, compiled; a point already in a
    shadow is not tested again): a tile's leaf clumps are thousands of ellipsoids over a
    million texels."""
    p = np.ascontiguousarray(points_w, dtype=np.float64)
    s = np.asarray(sun.direction_w, dtype=np.float64)
    hit = np.zeros(len(p), dtype=np.bool_)
    if len(x) == 0 or len(p) == 0:
        return hit
    bins = bins or Bins(p)
    e = np.column_stack([np.asarray(v, dtype=np.float64) for v in (x, y, z, radius, rz)])
    zlo, zhi = float(p[:, 2].min()), float(p[:, 2].max())
    cot = s[:2] / max(s[2], 1e-6)  # horizontal travel per metre of rise
    x0, x1, y0, y1 = _ray_box(zlo, zhi, cot, e[:, 0], e[:, 1], e[:, 2] - e[:, 4], e[:, 2] + e[:, 4], e[:, 3])
    boxes = np.column_stack([x0, x1, y0, y1])  # every crown's, at once
    _crowns_hits(p, bins.order, bins.starts, bins.cell, bins.ix0, bins.iy0, bins.nx, bins.ny, e, boxes, s, EPS_M, hit)
    return hit


@numba.njit(cache=True, nogil=True)
def _crowns_hits(p, order, starts, cell, ix0, iy0, nx, ny, e, boxes, s, eps, hit):
    """``hit[i] = True`` where the ray ``p[i] + t s`` (t > eps) meets ellipsoid k (centre
    ``e[k, :3]``, semi-axes ``e[k, 3], e[k, 3], e[k, 4]``), for the points of the bins
    (``cell, ix0, iy0, nx, ny`` of :class:`Bins`) that meet ``boxes[k]`` (x0, x1, y0, y1)."""
    for k in range(e.shape[0]):
        a0 = max(int(np.floor(boxes[k, 0] / cell)) - ix0, 0)
        b0 = min(int(np.floor(boxes[k, 1] / cell)) - ix0, nx - 1)
        c0 = max(int(np.floor(boxes[k, 2] / cell)) - iy0, 0)
        d0 = min(int(np.floor(boxes[k, 3] / cell)) - iy0, ny - 1)
        if a0 > b0 or c0 > d0:
            continue
        cx, cy, cz, r, h = e[k, 0], e[k, 1], e[k, 2], e[k, 3], e[k, 4]
        dx, dy, dz = s[0] / r, s[1] / r, s[2] / h
        a = dx * dx + dy * dy + dz * dz
        for row in range(c0, d0 + 1):
            for t in range(starts[row * nx + a0], starts[row * nx + b0 + 1]):
                i = order[t]
                if hit[i]:
                    continue
                qx, qy, qz = (p[i, 0] - cx) / r, (p[i, 1] - cy) / r, (p[i, 2] - cz) / h
                b = qx * dx + qy * dy + qz * dz
                disc = b * b - a * (qx * qx + qy * qy + qz * qz - 1.0)
                if disc >= 0.0 and (-b + math.sqrt(disc)) / a > eps:
                    hit[i] = True


def building_planes(xy: np.ndarray, z0: float, z1: float, ridge: float, axis: np.ndarray):
    """Half-spaces ``n . x <= h`` of a building solid: ``(k, 3)`` normals and ``(k,)`` offsets."""
    c = xy.mean(axis=0)
    ns, hs = [], []
    for k in range(4):
        p, q = xy[k], xy[(k + 1) % 4]
        n = np.array([q[1] - p[1], -(q[0] - p[0]), 0.0])
        n /= np.linalg.norm(n)
        if n[:2] @ (c - p) > 0:  # outward
            n = -n
        ns.append(n)
        hs.append(n[:2] @ p)
    ns.append(np.array([0.0, 0.0, -1.0]))
    hs.append(-z0)
    if ridge <= 0:
        ns.append(np.array([0.0, 0.0, 1.0]))
        hs.append(z1)
    else:
        a, b = np.append(axis[0], z1 + ridge), np.append(axis[1], z1 + ridge)
        along = (b - a) / np.linalg.norm(b - a)
        for side in (0, 2):  # the two long walls' eaves
            p, q = xy[side], xy[side + 1]
            e = np.append(p, z1)
            n = np.cross(along, e - a)
            n /= np.linalg.norm(n)
            if n[2] < 0:
                n = -n
            ns.append(n)
            hs.append(n @ a)
    return np.array(ns), np.array(hs)


def buildings_block(points_w: np.ndarray, sun: Sun, buildings, bins: Bins | None = None) -> np.ndarray:
    """True where the ray towards the sun from ``points_w (n, 3)`` passes through a building."""
    p = np.asarray(points_w, dtype=float)
    s = sun.direction_w
    hit = np.zeros(len(p), dtype=bool)
    if not buildings or len(p) == 0:
        return hit
    bins = bins or Bins(p)
    zlo, zhi = float(p[:, 2].min()), float(p[:, 2].max())
    cot = s[:2] / max(s[2], 1e-6)
    for bd in buildings:
        c = bd.xy.mean(axis=0)
        rad = float(np.max(np.linalg.norm(bd.xy - c, axis=1)))
        cand = bins.near(*_ray_box(zlo, zhi, cot, c[0], c[1], bd.z0, bd.z1 + bd.ridge, rad))
        if len(cand) == 0:
            continue
        N, H = building_planes(bd.xy, bd.z0, bd.z1, bd.ridge, bd.axis)
        pc = p[cand]
        npd = N @ s  # (k,)
        num = H[None, :] - pc @ N.T  # (m, k): h - n . p
        with np.errstate(divide="ignore", invalid="ignore"):
            tk = num / npd[None, :]
        enter = np.where(npd[None, :] < 0, tk, -np.inf).max(axis=1)
        leave = np.where(npd[None, :] > 0, tk, np.inf).min(axis=1)
        parallel_out = np.any((np.abs(npd)[None, :] < 1e-12) & (num < 0), axis=1)
        hit[cand[(np.maximum(enter, EPS_M) <= leave) & ~parallel_out]] = True
    return hit


def boxes_block(points_w: np.ndarray, sun: Sun, centres, axes, half) -> np.ndarray:
    """True where the ray towards the sun from ``points_w (n, 3)`` passes through one of the
    oriented boxes (centres (k, 3), axes (k, 3, 3) with the box's unit axes as rows,
    half-extents (k, 3)): the slab test, the ray inside all three slabs of a box at once,
    beyond ``EPS_M``. For a handful of boxes (the cars near a shadow); no binning."""
    p = np.asarray(points_w, dtype=float)
    s = sun.direction_w
    hit = np.zeros(len(p), dtype=bool)
    for c, A, h in zip(np.asarray(centres, float), np.asarray(axes, float), np.asarray(half, float)):
        q = (p - c) @ A.T  # the points in the box's axes
        d = A @ s  # the ray's direction there
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (-h - q) / d
            t1 = (h - q) / d
        lo = np.where(np.abs(d) < 1e-12, np.where(np.abs(q) <= h, -np.inf, np.inf), np.minimum(t0, t1))
        hi = np.where(np.abs(d) < 1e-12, np.where(np.abs(q) <= h, np.inf, -np.inf), np.maximum(t0, t1))
        hit |= np.maximum(lo.max(axis=1), EPS_M) <= hi.min(axis=1)
    return hit


class Horizon:
    """The relief's horizon field on a grid (see the module docstring)."""

    def __init__(self, height_fn, x0: float, x1: float, y0: float, y1: float, sun: Sun, cell_m: float,
                 reach_m: float):  # fmt: skip
        s = sun.direction_w
        hdir = s[:2] / max(np.linalg.norm(s[:2]), 1e-12)
        # grow the box towards the sun by the reach, so every ray's samples are inside
        gx0, gx1 = x0 - cell_m + min(0.0, hdir[0] * reach_m), x1 + cell_m + max(0.0, hdir[0] * reach_m)
        gy0, gy1 = y0 - cell_m + min(0.0, hdir[1] * reach_m), y1 + cell_m + max(0.0, hdir[1] * reach_m)
        self.xs = np.arange(gx0, gx1 + cell_m, cell_m)
        self.ys = np.arange(gy0, gy1 + cell_m, cell_m)
        H = height_fn(self.xs, self.ys).astype(np.float32)  # rows: y ascending
        tan_e = math.tan(sun.elevation_rad)
        step = np.array([hdir[0], hdir[1]]) / cell_m  # grid cells per metre along the sun
        d = cell_m
        G = self._shift(H, step * d) - np.float32(d * tan_e)
        while d < reach_m:
            G = np.maximum(G, self._shift(G, step * d) - np.float32(d * tan_e))
            d *= 2
        self.G = G
        self.cell_m = cell_m

    @staticmethod
    def _shift(a: np.ndarray, cells) -> np.ndarray:
        """``a`` sampled at (col + cells[0], row + cells[1]); outside the grid: -inf."""
        M = np.float32([[1, 0, cells[0]], [0, 1, cells[1]]])
        return cv2.warpAffine(a, M, (a.shape[1], a.shape[0]), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=-1e9)  # fmt: skip

    def horizon(self, x, y) -> np.ndarray:
        """G at points (bilinear; -inf outside the grid)."""
        fx = (np.asarray(x, dtype=float) - self.xs[0]) / self.cell_m
        fy = (np.asarray(y, dtype=float) - self.ys[0]) / self.cell_m
        h, w = self.G.shape
        inside = (fx >= 0) & (fy >= 0) & (fx <= w - 1) & (fy <= h - 1)
        x0 = np.clip(np.floor(fx).astype(int), 0, w - 2)
        y0 = np.clip(np.floor(fy).astype(int), 0, h - 2)
        ax, ay = fx - x0, fy - y0
        G = self.G
        v = (G[y0, x0] * (1 - ax) + G[y0, x0 + 1] * ax) * (1 - ay) + (
            G[y0 + 1, x0] * (1 - ax) + G[y0 + 1, x0 + 1] * ax
        ) * ay
        return np.where(inside, v, -np.inf)

    def blocks(self, points_w: np.ndarray) -> np.ndarray:
        p = np.asarray(points_w)
        return p[:, 2] < self.horizon(p[:, 0], p[:, 1]) - EPS_M
