"""One window of the truth products, drawn by the orthographic pass (:class:`scenegen.render.OrthoRenderer`).

Per cell of the window (:mod:`.grid`):

- **DSM**: the first surface the camera meets looking down the ellipsoid's normal: the rendered
  static world (terrain, roofs, crowns at rest, markers; no cars; the ponds' still surface), plus
  the crops' canopy (:mod:`scenegen.world.canopy`, when the scenario raises it) where the surface
  is crop ground: the point found there, lifted by the canopy's height of its texel. Its height is
  the point's ellipsoidal height (exact, not through the window's similarity) minus ``[anchor]
  geoid_undulation_m``: the datum of the images' EXIF and of the pipelines' side files.
- **DTM**: the terrain's surface (:func:`scenegen.world.relief.surface_height`, the mesh the
  renderer draws) under the cell, found along the same normal: bare earth under roofs and crowns.
- **orthophoto**: the pass's colour: the world's textures and baked light (the survey's sun at
  the flight's middle in a lit scenario, the clean look's fixed shading otherwise), before the
  camera chain (no exposure, optics or sensor).
- **classes** (:mod:`.classes`) from the pass's cause codes and the terrain's texels (road,
  water, the canopy); **land cover**: the terrain's parcel class at the DTM point.
- **coverage**: the cells whose DSM point lies in the field of view of at least one image; the
  others are nodata in every product.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.camera import project_c
from ..scene import OBJECT_MARGIN_M
from ..world import masks, parcels, relief
from . import classes
from .grid import ProductGrid, projected_from_w, window_frame


@dataclass
class WindowProducts:
    """The products of one window (row 0 north); float heights are NaN outside the coverage."""

    row0: int
    col0: int
    dsm: np.ndarray  # (h, w) float32 m
    dtm: np.ndarray  # (h, w) float32 m
    rgb: np.ndarray  # (h, w, 3) uint8
    classes: np.ndarray  # (h, w) uint8 ASPRS codes (0 outside)
    land_cover: np.ndarray  # (h, w) uint8 terrain classes (255 outside)
    covered: np.ndarray  # (h, w) bool


@dataclass(frozen=True)
class Views:
    """The images' true cameras, for the coverage: model, attitudes, centres, and each view's
    footprint box in w ``(n, 4)`` (x0, x1, y0, y1)."""

    camera: object
    C_wc: np.ndarray
    pos_w: np.ndarray
    boxes: np.ndarray


def views(cam, C_wc, pos_w, z_lo: float, z_hi: float) -> Views:
    """:class:`Views` of the cameras, each box that of the image's border rays between the
    heights ``z_lo`` and ``z_hi`` of w."""
    from ..geometry.camera import rays_c

    w, h = cam.width_px, cam.height_px
    t = np.linspace(0, 1, 9)
    border = np.concatenate([np.column_stack([t * (w - 1), np.zeros_like(t)]),
                             np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                             np.column_stack([np.zeros_like(t), t * (h - 1)]),
                             np.column_stack([np.full_like(t, w - 1), t * (h - 1)])])  # fmt: skip
    rc = rays_c(cam, border)
    boxes = []
    for C, c in zip(C_wc, pos_w):
        d = rc @ C.T
        pts = [c[None, :2]]
        for z in (z_lo, z_hi):
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (z - c[2]) / d[:, 2]
            s = np.where((s > 0) & np.isfinite(s), s, 0.0)
            pts.append(c[None, :2] + s[:, None] * d[:, :2])
        p = np.concatenate(pts)
        boxes.append([p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()])
    return Views(cam, np.asarray(C_wc, float), np.asarray(pos_w, float), np.array(boxes).reshape(-1, 4))


def covered(v: Views, p_w: np.ndarray) -> np.ndarray:
    """Whether points ``(..., 3)`` of w lie in the field of view of at least one of the cameras."""
    shape = p_w.shape[:-1]
    p = p_w.reshape(-1, 3)
    out = np.zeros(len(p), dtype=bool)
    x0, x1, y0, y1 = p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()
    b = v.boxes
    near = np.flatnonzero((b[:, 0] <= x1) & (b[:, 1] >= x0) & (b[:, 2] <= y1) & (b[:, 3] >= y0))
    w, h = v.camera.width_px, v.camera.height_px
    for k in near:
        rest = np.flatnonzero(~out)
        if not len(rest):
            break
        xc = (p[rest] - v.pos_w[k]) @ v.C_wc[k]
        uv = project_c(v.camera, xc)
        with np.errstate(invalid="ignore"):
            inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)
        out[rest[inside & (xc[:, 2] > 0)]] = True
    return out.reshape(shape)


def scene_tiles(spec, corners_w: np.ndarray) -> list[tuple[int, int]]:
    """The scene's tiles (:class:`scenegen.scene.SceneModel`) whose objects may reach the box of
    ``corners_w`` ``(k, 3)``."""
    S, m = spec.tile_m, OBJECT_MARGIN_M
    i0, i1 = int(math.floor((corners_w[:, 0].min() - m) / S)), int(math.floor((corners_w[:, 0].max() + m) / S))
    j0, j1 = int(math.floor((corners_w[:, 1].min() - m) / S)), int(math.floor((corners_w[:, 1].max() + m) / S))
    return [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]


def terrain_below(spec, q: np.ndarray, up: np.ndarray, iterations: int = 4) -> np.ndarray:
    """The terrain surface's points ``(..., 3)`` below points ``q`` along ``-up``."""
    s = (q[..., 2] - relief.surface_height(spec, q[..., 0], q[..., 1])) / up[2]
    for _ in range(iterations):
        p = q - s[..., None] * up
        s = s + (p[..., 2] - relief.surface_height(spec, p[..., 0], p[..., 1])) / up[2]
    return q - s[..., None] * up


def window_products(ctx, row0: int, col0: int, rows: int, cols: int) -> WindowProducts:
    """The products of a window of ``ctx.grid`` (``ctx``: a :class:`scenegen.products.truth.Context`)."""
    spec, anchor, crs = ctx.scene.spec, ctx.anchor, ctx.crs
    wf = window_frame(anchor, crs, ctx.grid, row0, col0, rows, cols, anchor.h)
    lo, hi = ctx.scene.z_range
    lift = hi + 10.0 - float(wf.centre_w[2])
    plane = wf.plane_points()
    corners = plane[[0, 0, -1, -1], [0, -1, 0, -1]]
    tiles = scene_tiles(spec, corners)
    depth_range = lift + float(wf.centre_w[2]) - lo + 10.0  # to below the lowest surface, the earth's curve included
    rgb, dist, labels = ctx.renderer(rows, cols).view(wf.pose_gl(lift), wf.pixel_m, depth_range, tiles)
    drawn = np.isfinite(dist)
    p = wf.points_at(lift, np.where(drawn, dist, lift))
    ground = terrain_below(spec, plane + lift * wf.up, wf.up)
    p[~drawn] = ground[~drawn]  # nothing drawn (never inside the world): the terrain
    cls = np.zeros((rows, cols), np.uint8)
    on_ground = labels == masks.GROUND
    gx, gy = p[..., 0][on_ground], p[..., 1][on_ground]
    g = np.full(len(gx), classes.GROUND, np.uint8)
    if parcels.water_near(spec, float(gx.min(initial=0)), float(gx.max(initial=0)), float(gy.min(initial=0)),
                          float(gy.max(initial=0))):  # fmt: skip
        g[parcels.water_points(spec, gx, gy)] = classes.WATER
    g[parcels.on_road(spec, gx, gy)] = classes.ROAD
    lift_canopy = np.zeros((rows, cols))
    if ctx.canopy is not None and len(gx):
        hc = ctx.canopy.heights(gx, gy).astype(np.float64)
        g[hc > 0] = classes.LOW_VEGETATION
        lift_canopy[on_ground] = hc
    cls[on_ground] = g
    cls[labels == masks.BUILDING] = classes.BUILDING
    cls[labels == masks.TREE] = classes.HIGH_VEGETATION
    cls[labels == masks.MARKER] = classes.MARKER
    p = p + lift_canopy[..., None] * wf.up
    _, _, h = projected_from_w(anchor, crs, p)
    _, _, h_dtm = projected_from_w(anchor, crs, ground)
    cov = covered(ctx.views, p)
    und = ctx.undulation_m
    dsm = np.where(cov, h - und, np.nan).astype(np.float32)
    dtm = np.where(cov, h_dtm - und, np.nan).astype(np.float32)
    lc = parcels.landcover_points(spec, ground[..., 0], ground[..., 1]).astype(np.uint8)
    lc[~cov] = classes.LAND_COVER_NODATA
    cls[~cov] = classes.NEVER_CLASSIFIED
    rgb = np.where(cov[..., None], rgb, 0).astype(np.uint8)
    return WindowProducts(row0, col0, dsm, dtm, rgb, cls, lc, cov)


def grid_over_views(crs, anchor, v: Views, gsd_m: float, z_ref: float) -> ProductGrid:
    """The grid covering every view's footprint box (its corners at ``z_ref`` of w, projected)."""
    from .grid import snapped_grid

    b = v.boxes
    xs = np.concatenate([b[:, 0], b[:, 1], b[:, 0], b[:, 1]])
    ys = np.concatenate([b[:, 2], b[:, 2], b[:, 3], b[:, 3]])
    e, n, _ = projected_from_w(anchor, crs, np.column_stack([xs, ys, np.full(len(xs), z_ref)]))
    return snapped_grid(crs, float(e.min()), float(n.min()), float(e.max()), float(n.max()), gsd_m)
