"""The terrain's texture: each tile's texels painted from its parcels (:mod:`.parcels`), with
detail at the GSD from the fractal noise, hedges, road markings and the crops' rows; and the
crops' canopy height that :mod:`.canopy` raises from the same rows."""

from __future__ import annotations

import numpy as np

from .fbm import fbm_grid, hash_unit
from .land_cover import ASPHALT_CONTRAST, MEADOW_CONTRAST, SOIL_CONTRAST, modulate, scale_free
from .palette import PAINTS
from .parcels import (
    CENTRE_DASH_M,
    CENTRE_LINE_HALF_WIDTH_M,
    EDGE_LINE_M,
    ROAD_HALF_WIDTH_M,
    parcel_texels,
    road_distance,
)
from .relief import height_grid
from .terrain import CROP, FOREST, MEADOW, SOIL, URBAN, WATER, TerrainSpec, salt


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


HEDGE_HALF_WIDTH_M = 0.9  # hedges and tracks cover the parcels' edges (not water's, not urban's) to this distance


def _crop_plants(x, y, cell_r, cell_a, n_mid, clumps, pits) -> np.ndarray:
    """The plants' cover (0 bare soil .. 1 full canopy) of row-crop texels at (x, y) from their
    parcel's draws and the texture's noise layers: rows 0.55-1.05 m apart at the parcel's angle,
    broken up by the clumps and pits (:func:`tile_texture` paints it, :func:`crop_canopy` raises it)."""
    period = 0.55 + 0.5 * cell_r
    phase = (x * np.cos(cell_a) + y * np.sin(cell_a)) / period
    row = 0.5 + 0.5 * np.cos(2 * np.pi * phase)
    return _smoothstep(0.35, 0.75, row + 0.45 * n_mid + 0.45 * clumps - 0.45 * pits)


# The crops' canopy height above the ground (scenegen.world.canopy): one height per parcel, drawn
# between these (m), times the plants' cover of each texel.
CANOPY_MIN_M, CANOPY_MAX_M = 0.3, 1.0


def crop_canopy(spec: TerrainSpec, i: int, j: int, exclusions=()) -> np.ndarray:
    """The row crops' canopy height (m, float32 ``(N, N)`` like :func:`tile_texture`, row 0 at the
    north edge) of tile (i, j): the parcel's height times the plants' cover that the texture
    paints, on the crop texels the texture shows as crops (not under a hedge, a road or its lines);
    0 elsewhere and within ``exclusions`` ((x, y, r): the markers' cleared ground)."""
    t = spec.texel_m
    xs, ys = texel_centres(spec, i, j)
    gx, gy, cls, edge = parcel_texels(spec, xs, ys)
    out = np.zeros(cls.shape, dtype=np.float32)
    X, Y = np.meshgrid(xs, ys)
    sel = (cls == CROP) & (edge >= HEDGE_HALF_WIDTH_M)
    if sel.any():
        rd, _ = road_distance(spec, X, Y)
        sel &= rd >= ROAD_HALF_WIDTH_M
    for mx, my, r in exclusions:
        sel &= (X - mx) ** 2 + (Y - my) ** 2 > r * r
    if not sel.any():
        return out
    base = salt(spec, 97)
    n_mid = fbm_grid(xs, ys, 1.2, 3, 0.55, base + 2)
    clumps = _smoothstep(0.05, 0.45, fbm_grid(xs, ys, 5 * t, 2, 0.5, base + 8))
    pits = _smoothstep(0.15, 0.5, -fbm_grid(xs, ys, 3 * t, 2, 0.5, base + 9))
    g, h = gx[sel], gy[sel]
    plants = _crop_plants(X[sel], Y[sel], hash_unit(g, h, base + 5), hash_unit(g, h, base + 6) * np.pi,
                          n_mid[sel], clumps[sel], pits[sel])  # fmt: skip
    height = CANOPY_MIN_M + (CANOPY_MAX_M - CANOPY_MIN_M) * hash_unit(g, h, base + 14)
    out[sel] = height * plants
    return out


def texel_centres(spec: TerrainSpec, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    """Map coordinates (m) of tile (i, j)'s texel centres: ``xs`` by column from the west edge,
    ``ys`` by row from the north edge (``x0 + (c + 0.5) t``, ``y0 + S - (r + 0.5) t``)."""
    N, t, S = spec.tile_texels, spec.texel_m, spec.tile_m
    return i * S + (np.arange(N) + 0.5) * t, j * S + S - (np.arange(N) + 0.5) * t


def tile_texture(spec: TerrainSpec, i: int, j: int, shading=None) -> np.ndarray:
    """RGB texture of tile (i, j), uint8 ``(N, N, 3)``, row 0 at the north edge.

    Texel (r, c) is evaluated at its centre ``x = x0 + (c + 0.5) t``,
    ``y = y0 + S - (r + 0.5) t``. ``shading(points (N*N, 3), normals (N*N, 3)) -> (N*N,)``
    gives the irradiance ratio of each texel (:mod:`scenegen.world.light`, shadows included); by
    default a fixed hillshade (the clean look). ``spec.land_cover``: the meadow, soil and roads
    painted to aerial photographs' statistics (:mod:`scenegen.world.land_cover`).
    """
    t = spec.texel_m
    xs, ys = texel_centres(spec, i, j)
    X, Y = np.meshgrid(xs, ys)
    base = salt(spec, 97)
    gx, gy, cls, edge = parcel_texels(spec, xs, ys)
    # noise layers, coarse to fine
    n_big = fbm_grid(xs, ys, 9.0, 3, 0.5, base + 1)
    n_mid = fbm_grid(xs, ys, 1.2, 3, 0.55, base + 2)
    n_fine = fbm_grid(xs, ys, 4 * t, 2, 0.6, base + 3)
    grain = hash_unit(np.round(X / t).astype(np.int64), np.round(Y / t).astype(np.int64), base + 4) * 2 - 1
    cell_r = hash_unit(gx, gy, base + 5)  # per-parcel variation in [0, 1)
    cell_a = hash_unit(gx, gy, base + 6) * np.pi
    out = np.zeros(X.shape + (3,))
    # each land cover's colours are computed on its own texels only (flat indices; the same
    # arithmetic per texel as on the whole tile), then put in order, later ones on top
    rows = out.reshape(-1, 3)

    def put(sel, rgb):
        rows[sel] = rgb

    def at(a, sel):
        return a.reshape(-1)[sel]

    # micro-structure at 2-10 texels: clumps (light) and pits/shadows (dark)
    clumps = _smoothstep(0.05, 0.45, fbm_grid(xs, ys, 5 * t, 2, 0.5, base + 8))
    pits = _smoothstep(0.15, 0.5, -fbm_grid(xs, ys, 3 * t, 2, 0.5, base + 9))
    detail = 0.25 * clumps - 0.32 * pits + 0.12 * n_fine + 0.06 * grain
    of = {k: np.flatnonzero(cls.reshape(-1) == k) for k in np.unique(cls).tolist()}

    def jitter(sel):
        return (0.85 + 0.3 * at(cell_r, sel))[:, None]

    def tex(sel, paint):
        return (
            np.asarray(paint.rgb, dtype=float)
            * (1 + paint.big * at(n_big, sel) + paint.mid * at(n_mid, sel) + paint.det * at(detail, sel))[:, None]
        )

    def rgb(name):
        return np.array(PAINTS[name].rgb)

    if WATER in of:
        sel = of[WATER]
        put(sel, tex(sel, PAINTS["water"]))
    if CROP in of:
        sel = of[CROP]
        plants = _crop_plants(
            at(X, sel), at(Y, sel), at(cell_r, sel), at(cell_a, sel), *(at(a, sel) for a in (n_mid, clumps, pits))
        )
        soil = tex(sel, PAINTS["crop_soil"])
        green = tex(sel, PAINTS["crop_plants"])
        put(sel, (soil * (1 - plants[:, None]) + green * plants[:, None]) * jitter(sel))
    rd, ra = road_distance(spec, X, Y)
    on_road = np.flatnonzero(rd < ROAD_HALF_WIDTH_M)
    repainted = MEADOW in of or SOIL in of or on_road.size > 0  # the classes the land cover paints
    photo = scale_free(xs, ys, t, base + 13).reshape(-1) if spec.land_cover and repainted else None
    if MEADOW in of and photo is not None:
        sel = of[MEADOW]
        put(sel, modulate(rgb("meadow") * jitter(sel), photo[sel], MEADOW_CONTRAST))
    elif MEADOW in of:
        sel = of[MEADOW]
        flowers = at(_smoothstep(0.55, 0.7, fbm_grid(xs, ys, 3 * t, 1, 0.5, base + 10)), sel)[:, None]
        c = tex(sel, PAINTS["meadow"]) * jitter(sel)
        put(sel, c * (1 - flowers) + rgb("meadow_flowers") * flowers)
    if SOIL in of and photo is not None:
        sel = of[SOIL]
        put(sel, modulate(rgb("soil") * jitter(sel), photo[sel], SOIL_CONTRAST))
    elif SOIL in of:
        sel = of[SOIL]
        stones = at(_smoothstep(0.5, 0.7, fbm_grid(xs, ys, 6 * t, 2, 0.5, base + 7)), sel)[:, None]
        c = tex(sel, PAINTS["soil"]) * jitter(sel)
        put(sel, c * (1 - stones) + rgb("soil_stones") * stones)
    if FOREST in of:
        sel = of[FOREST]
        put(sel, tex(sel, PAINTS["forest_floor"]))
    if URBAN in of:
        # concrete slabs with dark joints, stains and the usual micro-structure
        sel = of[URBAN]
        a = at(cell_a, sel)
        Xs, Ys = at(X, sel), at(Y, sel)
        u = (Xs * np.cos(a) + Ys * np.sin(a)) / 3.0
        v = (-Xs * np.sin(a) + Ys * np.cos(a)) / 3.0
        joints = ((u - np.floor(u)) < 0.035) | ((v - np.floor(v)) < 0.035)
        stains = at(_smoothstep(0.25, 0.6, fbm_grid(xs, ys, 0.9, 3, 0.5, base + 11)), sel)
        slab = 1 + 0.06 * hash_unit(np.floor(u).astype(np.int64), np.floor(v).astype(np.int64), base + 12)
        con = PAINTS["concrete"]
        c = (
            np.asarray(con.rgb)
            * (slab * (1 - 0.3 * joints) * (1 - 0.3 * stains) + con.mid * at(n_mid, sel) + con.det * at(detail, sel))[
                :, None
            ]
        )
        put(sel, c * jitter(sel))
    # hedges and tracks along parcel edges
    sel = np.flatnonzero((edge < HEDGE_HALF_WIDTH_M) & (cls != WATER) & (cls != URBAN))
    hedge = PAINTS["hedge"]
    put(sel, rgb("hedge") * (1 + hedge.mid * at(n_mid, sel) + hedge.det * at(detail, sel))[:, None])
    # roads: asphalt, white edge lines and a dashed centre line
    sel = on_road
    if photo is not None:
        put(sel, modulate(rgb("asphalt"), photo[sel], ASPHALT_CONTRAST))
    else:
        asphalt = PAINTS["asphalt"]
        put(sel, rgb("asphalt") * (1 + asphalt.mid * at(n_mid, sel) + asphalt.det * at(detail, sel))[:, None])
    edge_line = (rd > EDGE_LINE_M[0]) & (rd < EDGE_LINE_M[1])
    sel = np.flatnonzero(edge_line | ((rd < CENTRE_LINE_HALF_WIDTH_M) & ((ra % CENTRE_DASH_M[1]) < CENTRE_DASH_M[0])))
    put(sel, rgb("road_paint") * (1 + PAINTS["road_paint"].grain * at(grain, sel))[:, None])
    H = height_grid(spec, xs, ys)
    dzdy, dzdx = np.gradient(H, -t, t)
    nrm = np.stack([-dzdx, -dzdy, np.ones_like(H)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    if shading is None:
        # hillshade from the relief, sun from the south-west, 45 degrees up
        sun = np.array([-0.5, -0.5, np.sqrt(0.5)])
        shade = 0.55 + 0.45 * np.clip(nrm @ sun / sun[2], 0.0, 1.3)
    else:
        from .light import display_multiplier

        pts = np.column_stack([X.ravel(), Y.ravel(), H.ravel()])
        shade = display_multiplier(shading(pts, nrm.reshape(-1, 3))).reshape(H.shape)
    out *= shade[..., None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)
