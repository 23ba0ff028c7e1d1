"""The renderer-agnostic scene: terrain tiles, their objects, markers and textures.

The renderer adapter (:mod:`scenegen.render`) asks for the tiles a view needs and
turns :class:`~scenegen.world.objects.MeshPart` records into its own objects; nothing here
knows about OpenGL.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .geometry.camera import Camera, rays_c
from .world import objects, relief, terrain, texture
from .world.fbm import fbm_grid
from .world.light import Sun, display_multiplier, irradiance_ratio
from .world.markers import Survey, marker_parts
from .world.objects import MeshPart
from .world.shadows import Bins, Horizon, buildings_block, crowns_block
from .world.traffic import car_parts

OBJECT_MARGIN_M = 12.0  # objects may overhang their tile by this much (m)
MAX_OBJECT_HEIGHT_M = 30.0  # tallest object above the terrain (m)
MAX_SHADOW_M = 400.0  # longest shadow searched for (m): 30 m casters at 4.3 degrees of sun


def _material_texture(kind: str, seed: int, n: int = 256) -> np.ndarray:
    """Small seamless (periodic) textures for repeated materials, uint8 (n, n, 3)."""
    xs = np.arange(n, dtype=float)

    # periodic noise: F(x) = f(x) (1 - x/n) + f(x - n) x/n, so F(0) = F(n)
    def periodic(cell, salt):
        a = fbm_grid(xs, xs, cell, 3, 0.55, salt)
        b = fbm_grid(xs - n, xs, cell, 3, 0.55, salt)
        c = fbm_grid(xs, xs - n, cell, 3, 0.55, salt)
        d = fbm_grid(xs - n, xs - n, cell, 3, 0.55, salt)
        wx = (xs / n)[None, :]
        wy = (xs / n)[:, None]
        return a * (1 - wx) * (1 - wy) + b * wx * (1 - wy) + c * (1 - wx) * wy + d * wx * wy

    s = seed * 7919
    if kind == "roof":
        tiles = ((np.arange(n) // 8) % 2)[:, None] * 0.06
        v = 1 + 0.25 * periodic(32, s + 1) + 0.15 * periodic(4, s + 2) + tiles
        rgb = np.array([150.0, 82, 62])
    elif kind == "wall":
        win = ((np.arange(n) % 64) > 20) & ((np.arange(n) % 64) < 44)
        windows = (win[:, None] & win[None, :]) * -0.55
        v = 1 + 0.1 * periodic(16, s + 3) + 0.08 * periodic(2, s + 4) + windows
        rgb = np.array([200.0, 192, 178])
    elif kind == "foliage":
        # leaf clusters (about 10 cm) with dark gaps between them, on a coarser mottling
        leaves = np.clip((periodic(5, s + 6) + 0.05) * 4, -1, 1)
        gaps = np.clip((periodic(9, s + 7) - 0.25) * 4, 0, 1)
        v = 1 + 0.25 * periodic(32, s + 5) + 0.35 * leaves - 0.45 * gaps
        rgb = np.array([48.0, 82, 38])
    else:
        raise KeyError(kind)
    return np.clip(rgb * v[..., None], 0, 255).astype(np.uint8)


@dataclasses.dataclass(frozen=True)
class Lighting:
    """The sun and sky a scene is lit by (:mod:`scenegen.world.light`), and whether objects and
    relief cast shadows (:mod:`scenegen.world.shadows`)."""

    sun: Sun
    diffuse_fraction: float = 0.15  # sky's share of the irradiance on level ground
    shadows: bool = True


class SceneModel:
    """Terrain, objects and markers of one scenario; tiles are built on demand.

    Without ``lighting`` the tiles carry the fixed hillshade and object shading of the
    clean look; with it, every texel and vertex is shaded from its normal under the sun
    and the sky, with cast shadows from crowns, buildings and relief."""

    def __init__(
        self, spec: terrain.TerrainSpec, markers: Survey | None, lighting: Lighting | None = None, wind=None,
        traffic=None, clumps: bool = False,
    ):  # fmt: skip
        self.spec = spec
        self.lighting = lighting
        self.wind = wind  # a scenegen.world.wind.Wind: the crowns sway between exposures; None: still
        self.traffic = traffic  # a scenegen.world.traffic.Traffic: cars drive along the roads; None: no cars
        self.clumps = clumps  # crowns drawn and casting shadows as leaf clumps (world.foliage), else ellipsoids
        self.tile_cache = None  # a scenegen.run.tile_cache.TileCache shared by the render workers, or None
        self._ready: dict = {}  # textures fetched ahead by prefetch_textures
        self._casters: dict = {}
        self.survey = markers
        self.exclusions = []
        self.marker_parts: list[MeshPart] = []
        self.textures: dict[str, np.ndarray] = {k: _material_texture(k, spec.seed) for k in ("roof", "wall", "foliage")}
        self.textures["paint"] = np.full((4, 4, 3), 255, np.uint8)  # plain: vehicles carry vertex colours
        if markers is not None and len(markers.ids):
            r = markers.side_m * 0.75 + 1.0
            self.exclusions = [(x, y, r) for x, y in markers.centres_w[:, :2]]
            parts, tex = marker_parts(spec, markers, self.shading_by_tile() if lighting is not None else None)
            self.marker_parts = parts
            self.textures.update(tex)

    @property
    def z_range(self) -> tuple[float, float]:
        """Bounds of every surface's height in w (m)."""
        r = self.spec.relief_m + 1.0
        return -r, r + MAX_OBJECT_HEIGHT_M

    def tile_parts(self, i: int, j: int, texels: int | None = None) -> tuple[list[MeshPart], np.ndarray]:
        """The terrain part of tile (i, j), its objects, and the tile's texture; ``texels``
        (< ``spec.tile_texels``) gives a coarser texture of the same ground (overviews)."""
        v, f, uv = relief.tile_mesh(self.spec, i, j)
        parts = [MeshPart(f"terrain_{i}_{j}", v, f, uv, f"tile_{i}_{j}")]
        shading = self.shading(i, j) if self.lighting is not None else None
        parts += objects.buildings(self.spec, i, j, self.exclusions, shading=shading and self._vertex_shading(shading))
        parts += objects.trees(
            self.spec, i, j, self.exclusions, shading=shading and self._vertex_shading(shading), wind=self.wind,
            clumps=self.clumps,
        )  # fmt: skip
        spec = self.spec
        if texels is not None and texels < spec.tile_texels:
            spec = dataclasses.replace(spec, tile_texels=int(texels), texel_m=spec.tile_m / int(texels))
        if self.tile_cache is None:
            return parts, texture.tile_texture(spec, i, j, shading=shading)
        tex = self._ready.pop((i, j, spec.tile_texels), None)
        if tex is None:
            tex = self.tile_cache.get(f"{i}_{j}_{spec.tile_texels}", self._texture_maker(spec, i, j, shading))
        return parts, tex

    @staticmethod
    def _texture_maker(spec, i, j, shading):
        return lambda: texture.tile_texture(spec, i, j, shading=shading)

    def prefetch_textures(self, tiles) -> None:
        """With a shared tile cache, fetch (read or make) the full-resolution textures of
        ``tiles`` that no other worker is making now, before waiting for those that one is:
        two workers starting on neighbouring frames split the tiles instead of one idling."""
        if self.tile_cache is None:
            return
        n = self.spec.tile_texels
        for i, j in tiles:
            if (i, j, n) not in self._ready:
                shading = self.shading(i, j) if self.lighting is not None else None
                tex = self.tile_cache.get(f"{i}_{j}_{n}", self._texture_maker(self.spec, i, j, shading), wait=False)
                if tex is not None:
                    self._ready[(i, j, n)] = tex

    # ------------------------------------------------------------------ light and shadows

    def _tile_casters(self, i: int, j: int):
        if (i, j) not in self._casters:
            crowns = objects.crown_clumps if self.clumps else objects.tree_crowns  # the ellipsoids as drawn
            self._casters[(i, j)] = (
                crowns(self.spec, i, j, self.exclusions),
                objects.building_solids(self.spec, i, j, self.exclusions),
            )
        return self._casters[(i, j)]

    def shading(self, i: int, j: int):
        """``shading(points (n, 3), normals (n, 3)) -> (n,)``: the irradiance ratio (level,
        unshadowed ground = 1) of points of tile (i, j) and its objects."""
        lit = self.lighting
        sun = lit.sun
        S = self.spec.tile_m
        m = OBJECT_MARGIN_M  # the tile's objects may overhang it
        x0, x1, y0, y1 = i * S - m, (i + 1) * S + m, j * S - m, (j + 1) * S + m
        if not lit.shadows:
            return lambda pts, nrm: irradiance_ratio(nrm, sun, lit.diffuse_fraction)
        s = sun.direction_w
        cot = math.hypot(s[0], s[1]) / max(s[2], 1e-3)
        reach = min(MAX_SHADOW_M, (MAX_OBJECT_HEIGHT_M + 2.0) * cot)
        hx, hy = s[0] / max(math.hypot(s[0], s[1]), 1e-12), s[1] / max(math.hypot(s[0], s[1]), 1e-12)
        bx0, bx1 = x0 + min(0.0, hx * reach), x1 + max(0.0, hx * reach)
        by0, by1 = y0 + min(0.0, hy * reach), y1 + max(0.0, hy * reach)
        crowns, blds = [], []
        for a in range(int(math.floor((bx0 - OBJECT_MARGIN_M) / S)), int(math.floor((bx1 + OBJECT_MARGIN_M) / S)) + 1):
            for b in range(
                int(math.floor((by0 - OBJECT_MARGIN_M) / S)), int(math.floor((by1 + OBJECT_MARGIN_M) / S)) + 1
            ):
                c, bl = self._tile_casters(a, b)
                crowns.append(c)
                blds += bl
        cx = np.concatenate([c.x for c in crowns])
        cy = np.concatenate([c.y for c in crowns])
        cz = np.concatenate([c.z for c in crowns])
        cr = np.concatenate([c.radius for c in crowns])
        crz = np.concatenate([c.rz for c in crowns])
        relief_reach = min(MAX_SHADOW_M, (2 * self.spec.relief_m + 2.0) * cot)
        cell = self.spec.tile_m / self.spec.dem_cells
        horizon = Horizon(lambda xs, ys: relief.height_grid(self.spec, xs, ys), x0, x1, y0, y1, sun, cell, relief_reach)

        def fn(pts, nrm):
            blocked = horizon.blocks(pts)
            rest = np.nonzero(~blocked)[0]
            if len(rest):
                p = pts[rest]
                bins = Bins(p)
                b = crowns_block(p, sun, cx, cy, cz, cr, crz, bins) | buildings_block(p, sun, blds, bins)
                blocked[rest[b]] = True
            return irradiance_ratio(nrm, sun, lit.diffuse_fraction, blocked.astype(np.float32))

        return fn

    def shading_by_tile(self):
        """``shading_of(x, y)``: the shading function (:meth:`shading`) of the tile under the
        point (x, y) (m), each made once and kept (the markers' and the cars' shadows' lookups)."""
        fns: dict = {}
        S = self.spec.tile_m

        def shading_of(x, y):
            ij = (int(math.floor(x / S)), int(math.floor(y / S)))
            if ij not in fns:
                fns[ij] = self.shading(*ij)
            return fns[ij]

        return shading_of

    @staticmethod
    def _vertex_shading(fn):
        """Per-vertex colour multipliers ``(k, 3)`` of a ratio function."""

        def colors(vertices, normals):
            m = display_multiplier(fn(np.asarray(vertices, float), np.asarray(normals, float)))
            return np.repeat(m[:, None], 3, axis=1)

        return colors

    def moving_parts(self, t_s: float, tiles) -> list[MeshPart]:
        """What is somewhere else at every exposure (the cars, :mod:`scenegen.world.traffic`) over
        ``tiles`` at time ``t_s``: Lambert under the sun and sky when lit (no cast shadows on
        them: they move), else the clean look's fixed shading."""
        if self.traffic is None or not tiles:
            return []
        S = self.spec.tile_m
        ii, jj = [t[0] for t in tiles], [t[1] for t in tiles]
        box = (min(ii) * S, (max(ii) + 1) * S, min(jj) * S, (max(jj) + 1) * S)
        lit = self.lighting
        if lit is None:
            shading = objects.shade
        else:

            def shading(n):
                m = display_multiplier(irradiance_ratio(n, lit.sun, lit.diffuse_fraction))
                return np.repeat(m[:, None], 3, axis=1)

        return car_parts(self.spec, self.traffic, t_s, box, shading)

    def tiles_in_view(self, cam: Camera, C_wc, pos_w, max_range_m: float) -> list[tuple[int, int]]:
        """Tiles whose (margin-grown) extent meets the view frustum, sorted.

        The frustum's image-border rays are cut by the planes bounding the scene's
        heights (or at ``max_range_m``); the tiles under the bounding box of those
        points are returned.
        """
        w, h = cam.width_px, cam.height_px
        t = np.linspace(0, 1, 9)
        border = np.concatenate(
            [
                np.column_stack([t * (w - 1), np.zeros_like(t)]),
                np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                np.column_stack([np.zeros_like(t), t * (h - 1)]),
                np.column_stack([np.full_like(t, w - 1), t * (h - 1)]),
            ]
        )
        d_w = rays_c(cam, border) @ np.asarray(C_wc).T
        d_w /= np.linalg.norm(d_w, axis=1, keepdims=True)
        pos_w = np.asarray(pos_w, dtype=float)
        pts = [pos_w[None, :]]
        z_lo, z_hi = self.z_range
        with np.errstate(divide="ignore", invalid="ignore"):
            s_lo = (z_lo - pos_w[2]) / d_w[:, 2]
            s_hi = (z_hi - pos_w[2]) / d_w[:, 2]
        # every ray ends on the lowest surface height, or at max_range if it never gets there
        s_lo = np.where((s_lo > 0) & np.isfinite(s_lo), np.minimum(s_lo, max_range_m), max_range_m)
        pts.append(pos_w + s_lo[:, None] * d_w)
        # and enters the height band at the highest one (if it starts above it)
        hit = (s_hi > 0) & np.isfinite(s_hi) & (s_hi < s_lo)
        pts.append(pos_w + s_hi[hit, None] * d_w[hit])
        P = np.concatenate(pts)
        m = OBJECT_MARGIN_M
        S = self.spec.tile_m
        i0, i1 = int(np.floor((P[:, 0].min() - m) / S)), int(np.floor((P[:, 0].max() + m) / S))
        j0, j1 = int(np.floor((P[:, 1].min() - m) / S)), int(np.floor((P[:, 1].max() + m) / S))
        return [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]
