"""Moving shadows: the cars' shadows on the ground, cast again at every exposure.

The static world's cast shadows are baked into the tile textures (:mod:`scenegen.world.shadows`); a
car is somewhere else at every exposure, so its shadow cannot be. It is cast per frame on the
pinhole view, in linear light before the camera chain (so the smear, the optics and the sensor
treat it like any other radiance): a pixel is in a car's shadow when the straight line from its
point (the pixel's ray to its depth) towards the sun passes through the body or the cabin of a
car (:func:`scenegen.world.traffic.car_solids`, the boxes the renderer draws; the slab test of
:func:`scenegen.world.shadows.boxes_block`). Only what lies on the terrain receives such a shadow:
pixels whose cause code is ground or marker (the renderer's flat-colour pass); a car's shadow
on another car, a wall or a crown is not drawn (at a car's 1.7 m it reaches a wall or a crown
only where they stand at the roadside).

The light it takes away is the direct sun's (:mod:`scenegen.world.light`): a texel of normal ``n``
baked with ``E / E_ref = ratio(n, static shadow)`` now gets ``ratio(n, shadow = 1)``, the sky's
light alone, so the pixel's linear value is multiplied by ``ratio(n, 1) / ratio(n, static)``:
``d`` (the sky's share) on level, sunlit ground, 1 where a crown, a building or the relief
already shades the ground. ``n`` and the static shadow are the texture's own: the relief's
normal from central differences over one texel and the tile's shading function at the texel's
point (the same casters and horizon the textures bake). The sun's glint on water is zero in a
car's shadow (:mod:`scenegen.frame`).

The truth follows: such pixels get the cause code ``VEHICLE_SHADOW`` (moving with the traffic,
:mod:`scenegen.world.masks`); depth is unchanged (a shadow is not geometry).
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.camera import points_w, project_c, view_box_w
from . import masks, relief
from .light import irradiance_ratio
from .shadows import boxes_block
from .traffic import BODY, ROOF_M, car_solids, cars_in


class CarShadows:
    """The cars' shadows in the views of one scene (module docstring): the tiles' shading
    functions are built once per worker and kept."""

    def __init__(self, scene):
        self.scene = scene
        self.spec = scene.spec
        self.sun = scene.lighting.sun
        self.diffuse = scene.lighting.diffuse_fraction
        s = self.sun.direction_w
        self.reach_m = ROOF_M * math.hypot(s[0], s[1]) / max(s[2], 1e-3)  # a roof's shadow's length
        self._shading_of = scene.shading_by_tile()

    def in_view(self, cam, C_wc, pos_w, depth, labels, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The pixels of a pinhole view (``cam``, pose ``C_wc``/``pos_w``, its ``depth`` and cause
        ``labels``) in a car's shadow at ``t_s``, as flat indices into ``depth`` (h, w), and the
        factor on their linear values (n,), or None when no car's shadow falls in the view."""
        h, w = depth.shape
        R = np.asarray(C_wc, dtype=np.float64)
        c = np.asarray(pos_w, dtype=np.float64)
        box = view_box_w(cam, R, c, depth)
        if box is None:
            return None
        xy, head, _, ground = cars_in(self.spec, self.scene.traffic, t_s, box, self.reach_m)
        if not len(xy):
            return None
        centres, axes, half = car_solids(xy, head, ground)
        receives = np.isin(labels, (masks.GROUND, masks.MARKER))
        s = self.sun.direction_w
        away = -s[:2] / max(math.hypot(s[0], s[1]), 1e-12)
        r = math.hypot(BODY[0] / 2, BODY[1] / 2) + 0.5  # a car's reach from its centre, and a margin
        found = []
        for k in range(len(xy)):
            # the ground box the car's shadow can reach: its footprint stretched away from the sun
            ends = np.array([xy[k], xy[k] + away * self.reach_m])
            gx0, gy0 = ends.min(axis=0) - r
            gx1, gy1 = ends.max(axis=0) + r
            corners = np.array([(x, y, z) for x in (gx0, gx1) for y in (gy0, gy1)
                                for z in (ground[k] - 2.0, ground[k] + ROOF_M + 0.5)])  # fmt: skip
            uv = project_c(cam, (corners - c) @ R)  # NaN behind the camera
            if not np.isfinite(uv).all():
                continue  # behind or beside the camera: not a nadir-like view of it
            u, v = uv[:, 0], uv[:, 1]
            u0, u1 = max(int(math.floor(u.min())), 0), min(int(math.ceil(u.max())), w - 1)
            v0, v1 = max(int(math.floor(v.min())), 0), min(int(math.ceil(v.max())), h - 1)
            if u0 > u1 or v0 > v1:
                continue
            vv, uu = np.mgrid[v0 : v1 + 1, u0 : u1 + 1]
            flat = (vv * w + uu).ravel()
            flat = flat[receives.ravel()[flat] & np.isfinite(depth.ravel()[flat])]
            if not len(flat):
                continue
            pv, pu = np.divmod(flat, w)
            p = points_w(cam, R, c, np.column_stack([pu, pv]), depth.ravel()[flat])
            sel = slice(2 * k, 2 * k + 2)
            hit = boxes_block(p, self.sun, centres[sel], axes[sel], half[sel])
            found.append((flat[hit], p[hit]))
        if not found:
            return None
        flat = np.concatenate([a for a, _ in found])
        p = np.concatenate([b for _, b in found])
        flat, first = np.unique(flat, return_index=True)  # a pixel in two cars' shadows counts once
        p = p[first]
        if not len(flat):
            return None
        return flat, self.factor(p)

    def factor(self, points_w: np.ndarray) -> np.ndarray:
        """``ratio(n, 1) / ratio(n, static)`` (module docstring) at ground points (n, 3)."""
        x, y = points_w[:, 0], points_w[:, 1]
        t = self.spec.texel_m
        z = relief.height_points(self.spec, x, y)
        dzdx = (relief.height_points(self.spec, x + t, y) - relief.height_points(self.spec, x - t, y)) / (2 * t)
        dzdy = (relief.height_points(self.spec, x, y + t) - relief.height_points(self.spec, x, y - t)) / (2 * t)
        nrm = np.column_stack([-dzdx, -dzdy, np.ones_like(x)])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        pts = np.column_stack([x, y, z])
        S = self.spec.tile_m
        ti, tj = np.floor(x / S).astype(np.int64), np.floor(y / S).astype(np.int64)
        lit = np.empty(len(x), dtype=np.float64)
        for i, j in set(zip(ti.tolist(), tj.tolist(), strict=True)):
            m = (ti == i) & (tj == j)
            lit[m] = self._shading_of((i + 0.5) * S, (j + 0.5) * S)(pts[m], nrm[m])
        dark = irradiance_ratio(nrm, self.sun, self.diffuse, 1.0).astype(np.float64)
        return np.minimum(dark / np.maximum(lit, 1e-6), 1.0).astype(np.float32)
