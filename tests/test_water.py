"""Water: where the ponds are, their waves, and the sun's glint on them, against independent
constructions (the texture's own colours, published Fresnel values, the slope-space integral of
the glitter, the mirror geometry of a flat surface, Cox and Munk's statistics)."""

import math

import cv2
import numpy as np

from scenegen import scenario
from scenegen.world import masks, parcels, relief, terrain, texture, water

WET = (0.5, 0.1, 0.1, 0.1, 0.1, 0.1)


def test_water_points_are_the_texels_the_texture_paints_as_water():
    spec = terrain.TerrainSpec(seed=3, texel_m=0.05, tile_texels=256, class_weights=WET, road_count=3,
                               road_extent_m=20.0)  # fmt: skip
    seen = 0
    for i, j in [(0, 0), (1, 0), (-1, 1), (2, -1), (0, -2), (3, 3)]:
        tex = texture.tile_texture(spec, i, j).astype(int)
        N, t, S = spec.tile_texels, spec.texel_m, spec.tile_m
        X, Y = np.meshgrid(i * S + (np.arange(N) + 0.5) * t, j * S + S - (np.arange(N) + 0.5) * t)
        blue = (tex[..., 2] - tex[..., 0]) > 20  # only water is bluer than red (every other colour is not)
        got = parcels.water_points(spec, X, Y)
        assert np.array_equal(got, blue), (i, j, int((got != blue).sum()))
        seen += blue.sum()
    assert seen > 1000  # some water, some not: the test saw both
    # the per-tile map the renderer looks pixels up in says the same at any point
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-40, 60, 50_000), rng.uniform(-40, 60, 50_000)
    ponds = water.PondMap(spec)
    assert np.array_equal(ponds.water_parcel(x, y), parcels.water_parcel_points(spec, x, y))
    # the quick test never misses a parcel
    assert parcels.water_near(spec, 0.0, spec.tile_m, 0.0, spec.tile_m)


def test_fresnel_reflectance_of_water_matches_published_values():
    # Mobley, Light and Water (1994), table 4.1 (n = 1.34): 0, 45, 60, 70, 80 degrees
    for deg, r in [(0, 0.021), (45, 0.028), (60, 0.060), (70, 0.134), (80, 0.349)]:
        assert abs(water.fresnel_reflectance(math.cos(math.radians(deg))) - r) < 0.003, deg
    # at Brewster's angle the p-polarised part vanishes
    b = math.atan(water.REFRACTIVE_INDEX)
    c = math.cos(b)
    ct = math.sqrt(1 - math.sin(b) ** 2 / water.REFRACTIVE_INDEX**2)
    rs = ((c - water.REFRACTIVE_INDEX * ct) / (c + water.REFRACTIVE_INDEX * ct)) ** 2
    assert abs(water.fresnel_reflectance(c) - rs / 2) < 1e-12


def test_waves_keep_cox_and_munk_totals_and_the_capillary_minimum_phase_speed():
    rng = np.random.default_rng(5)
    wv = water.waves(3.0, math.radians(90.0), 70.0, 0.005, rng)
    up, cross = wv.shares()
    cu, cc = water.cox_munk(3.0)
    assert abs(cu - 3.16e-3 * 3) < 1e-15 and abs(cc - (0.003 + 1.92e-3 * 3)) < 1e-15
    assert abs(wv.var_up + up.sum() - cu) < 1e-12 and abs(wv.var_cross + cross.sum() - cc) < 1e-12
    lam = wv.wavelength_m
    assert lam.min() >= 4 * 0.005 * (1 - 1e-9) and lam.max() <= water.peak_wavelength_m(3.0, 70.0) * (1 + 1e-9)
    assert 0.3 < wv.resolved_fraction < 0.8
    # gravity-capillary waves are slowest at 1.7 cm, 0.23 m/s
    k = np.linspace(100, 1000, 9001)
    c = water.phase_speed_omega(k) / k
    assert abs(2 * math.pi / k[np.argmin(c)] - 0.0171) < 0.0003 and abs(c.min() - 0.231) < 0.002
    # the waves travel: the slope field changes with time, and is a function of it
    x = rng.uniform(0, 5, 1000)
    y = rng.uniform(0, 5, 1000)
    a, b = wv.slopes(x, y, 0.0), wv.slopes(x, y, 0.5)
    assert np.corrcoef(a[0], b[0])[0, 1] < 0.9
    assert np.array_equal(wv.slopes(x, y, 0.5)[0], b[0])


def _statistical(var_up, var_cross, down_deg=90.0):
    wv = water.waves(0.0, 0.0, 70.0, 100.0, np.random.default_rng(0))  # nothing resolvable
    d = math.radians(down_deg)
    return water.Waves(wv.k_w, wv.slope_amp, wv.omega, wv.phase, np.array([math.sin(d), math.cos(d)]),
                       var_up, var_cross, 0.0)  # fmt: skip


def test_the_glitter_integrated_over_the_sky_equals_the_facets_reflected_sun():
    """The radiance formula, integrated over view directions, against the same reflection summed
    over the facets' slopes (the change of variables the 1 / (4 cos θv cos⁴ β) factor encodes)."""
    wv = _statistical(0.03, 0.02)  # a fresh breeze's slopes (Cox and Munk at 9 m/s)
    sun = np.array([0.5, 0.3, 0.0])  # 36 degrees up: the mirroring facets tilt by some 20 degrees
    sun[2] = math.sqrt(1 - sun[0] ** 2 - sun[1] ** 2)
    ratio = 1.7  # E_sun / E_ref
    # view hemisphere, midpoint rule in (θ, φ)
    nt, nphi = 400, 720
    th = (np.arange(nt) + 0.5) * (math.pi / 2) / nt
    ph = (np.arange(nphi) + 0.5) * 2 * math.pi / nphi
    T, P = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(T) * np.sin(P), np.sin(T) * np.cos(P), np.cos(T)], axis=-1).reshape(-1, 3)
    g = water.glint(wv, np.zeros((len(v), 3)), v * 1e6, 0.0, sun, ratio).astype(float)
    d_omega = np.sin(T).ravel() * (math.pi / 2 / nt) * (2 * math.pi / nphi)
    view_side = np.sum(g * v[:, 2] * d_omega) / math.pi  # reflected flux / E_ref
    # slope space: E[ρ(θi) (n·s) / n_z] over Gaussian slopes, times E_sun / E_ref
    q = np.linspace(-1.2, 1.2, 1601)
    A, B = np.meshgrid(q, q, indexing="ij")  # along, across the wind (down-wind is +x here)
    zx, zy = A, B
    pdf = np.exp(-0.5 * (A**2 / 0.03 + B**2 / 0.02)) / (2 * math.pi * math.sqrt(0.03 * 0.02))
    n = np.stack([-zx, -zy, np.ones_like(zx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    cos_i = np.clip(n @ sun, 0, None)
    slope_side = ratio * np.sum(pdf * water.fresnel_reflectance(cos_i) * cos_i / n[..., 2]) * (q[1] - q[0]) ** 2
    assert abs(view_side / slope_side - 1) < 0.01, (view_side, slope_side)


def test_a_calm_pond_mirrors_the_sun_where_the_geometry_says_and_the_glint_moves_with_the_camera():
    wv = _statistical(1e-4, 1e-4)  # nearly a mirror
    el, az = math.radians(60.0), math.radians(120.0)
    sun = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    H = 200.0
    xs = np.linspace(-200, 200, 801)
    X, Y = np.meshgrid(xs, xs)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    want = H * math.tan(math.pi / 2 - el) * np.array([math.sin(az), math.cos(az)])  # towards the sun
    for dx in (0.0, 37.0):
        g = water.glint(wv, pts, np.array([dx, 0.0, H]), 0.0, sun, 1.0)
        at = pts[np.argmax(g), :2]
        assert np.all(np.abs(at - (want + [dx, 0.0])) <= 0.5 + 1e-9), (dx, at, want)


def test_resolved_waves_average_to_cox_and_munks_glitter():
    rng = np.random.default_rng(11)
    wv = water.waves(5.0, math.radians(30.0), 200.0, 0.005, rng)
    assert wv.resolved_fraction > 0.4
    sun = np.array([0.0, -0.5, math.sqrt(0.75)])
    v = np.array([0.15, 0.25, 0.0])
    v[2] = math.sqrt(1 - v[0] ** 2 - v[1] ** 2)
    pts = np.column_stack([rng.uniform(0, 30, 200_000), rng.uniform(0, 30, 200_000), np.zeros(200_000)])
    g = water.glint(wv, pts, v * 1e7, 3.0, sun, 1.0)
    ref = water.glint_statistical(wv, np.zeros((1, 3)), v * 1e7, sun, 1.0)[0]
    assert abs(g.mean() / ref - 1) < 0.05, (g.mean(), ref)
    assert g.std() / g.mean() > 0.5  # and the waves show: the glint sparkles
    # a pixel too coarse for every wave sees the statistical glitter itself
    coarse = water.glint(wv, pts[:1000], v * 1e7, 3.0, sun, 1.0, footprint_m=np.full(1000, 10.0))
    assert np.allclose(coarse, ref, rtol=5e-5)  # the points differ: their view directions by 3e-6 rad


def test_a_rendered_pond_glints_only_on_its_water_pixels_and_the_mask_says_water(tmp_path):
    from scenegen.frame import FrameRenderer
    from scenegen.plan import make_plan

    base = {"seed": 4, "terrain": {"class_weights": list(WET)}, "markers": {"placement": "none"},
            "light": {"enabled": True, "sun": "direct", "azimuth_deg": 135.0, "elevation_deg": 75.0},
            "flight": {"strip_count": 1, "strip_length_m": 40.0}}  # fmt: skip
    wet = make_plan(scenario.with_overrides("ci-at-clean", base, {"water": {"enabled": True}}))
    dry = make_plan(scenario.with_overrides("ci-at-clean", base))
    a = FrameRenderer(wet, tile_cache_dir=tmp_path / "tiles")
    b = FrameRenderer(dry, tile_cache_dir=tmp_path / "tiles")
    try:
        img, _ = a.render(1)
        m = a.mask(1)
        ref, _ = b.render(1)
        again, _ = a.render(1)
        img2, _ = a.render(2)
        m_later = a.mask(1)  # asked for after another frame: frame 1 drawn again for it
    finally:
        a.close()
        b.close()
    on = m == masks.WATER
    assert 0.05 < on.mean() < 0.95
    diff = np.any(img != ref, axis=2)
    near = cv2.dilate(on.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0  # the blur spreads 0.5 px
    assert not diff[~near].any()  # nothing but water changes
    assert diff[on].mean() > 0.5 and np.all(img[on].astype(int).sum(1) >= ref[on].astype(int).sum(1))  # glint adds
    assert np.array_equal(img, again)  # a frame depends on its time only
    assert not np.array_equal(img, img2)
    assert np.array_equal(m_later, m)
    assert masks.moving_codes(False, False, True) == (masks.WATER,)


def test_the_glint_is_shaded_where_the_scene_casts_shadows_on_the_water():
    from scenegen.scene import Lighting, SceneModel
    from scenegen.world.light import Sun

    spec = terrain.TerrainSpec(seed=3, texel_m=0.05, tile_texels=256, class_weights=(0.5, 0.0, 0.0, 0.0, 0.5, 0.0),
                               road_count=0)  # fmt: skip
    scene = SceneModel(spec, None, Lighting(Sun(math.radians(200.0), math.radians(25.0)), 0.2, True))
    ponds = water.PondMap(spec, scene)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-30, 60, 40_000), rng.uniform(-30, 60, 40_000)
    wet = ponds.water_parcel(x, y)
    got = ponds.sunlit(x[wet], y[wet])
    assert 0.01 < np.mean(got < 0.5) < 0.9  # forest beside the ponds shades some of them, not all
    wet = np.flatnonzero(wet)[::40]
    got = got[::40]
    # the same, point by point: the scene's irradiance at the centre of each point's parcel block
    q, t = parcels.parcel_grid(spec), spec.texel_m
    xb = (q * np.floor(x[wet] / (q * t)) + q // 2 + 0.5) * t
    yb = (q * np.ceil(y[wet] / (q * t)) - q // 2 - 0.5) * t
    pts = np.column_stack([xb, yb, relief.surface_height(spec, xb, yb)])
    S = spec.tile_m
    want = np.empty(len(xb))
    ti, tj = np.floor(xb / S).astype(int), np.floor(yb / S).astype(int)
    for i, j in set(zip(ti.tolist(), tj.tolist(), strict=True)):
        sel = (ti == i) & (tj == j)
        r = scene.shading(i, j)(pts[sel], np.tile([0.0, 0.0, 1.0], (int(sel.sum()), 1)))
        want[sel] = np.clip((r - 0.2) / 0.8, 0, 1)
    assert np.allclose(got, want, atol=1e-6)
    none = water.PondMap(spec)  # no scene: the glint is never shaded
    assert np.all(none.sunlit(x[wet], y[wet]) == 1.0)


def in_view_vectorised(ponds, cam, C_wc, pos_w, depth, exclusions=()):
    """:func:`scenegen.world.water.in_view` written with numpy over every pixel, as it was before its
    per-pixel part was compiled: the reference it must match bit for bit."""
    from scenegen.geometry import camera

    spec = ponds.spec
    w = depth.shape[1]
    R, c = np.asarray(C_wc, dtype=np.float64), np.asarray(pos_w, dtype=np.float64)
    flat = np.flatnonzero(np.isfinite(depth))
    vv, uu = np.divmod(flat, w)
    d = depth.ravel()[flat].astype(np.float64)
    rx, ry = (uu - cam.cx_px) / cam.f_px, (vv - cam.cy_px) / cam.f_px
    x = c[0] + d * (R[0, 0] * rx + R[0, 1] * ry + R[0, 2])
    y = c[1] + d * (R[1, 0] * rx + R[1, 1] * ry + R[1, 2])
    idx = np.flatnonzero(ponds.water_parcel(x, y))
    road = parcels.on_road(spec, x[idx], y[idx])
    in_view_vectorised.roads = int(road.sum())  # water parcels' pixels on a road's asphalt
    idx = idx[~road]
    p = camera.points_w(cam, R, c, np.column_stack([uu[idx], vv[idx]]), d[idx])
    keep = np.abs(p[:, 2] - relief.surface_height(spec, p[:, 0], p[:, 1])) < 0.3
    for mx, my, r in exclusions:
        keep &= (p[:, 0] - mx) ** 2 + (p[:, 1] - my) ** 2 > r * r
    return flat[idx[keep]], p[keep]


def test_the_compiled_water_pixels_are_the_vectorised_ones(tmp_path):
    """The water pixels of rendered views (a wet world, markers on it, some pixels seeing nothing)
    and their points, bit for bit those of the numpy form."""
    from scenegen.frame import FrameRenderer
    from scenegen.plan import make_plan

    tables = {"seed": 4, "terrain": {"class_weights": list(WET)}, "water": {"enabled": True},
              "light": {"enabled": True, "sun": "direct", "azimuth_deg": 135.0, "elevation_deg": 75.0},
              "flight": {"strip_count": 1, "strip_length_m": 60.0}}  # fmt: skip
    plan = make_plan(scenario.with_overrides("ci-at-clean", tables))
    fr = FrameRenderer(plan, tile_cache_dir=tmp_path / "tiles")
    try:
        roads = 0
        # nadir; tilted 3 degrees (every rotation term non-zero); over a road beside a pond (132, 216)
        for k, tilt, xy in ((0, 0.0, None), (3, 0.05, None), (0, 0.05, (132.0, 216.0))):
            C = plan.C_wc[k] @ cv2.Rodrigues(np.array([tilt, 0.6 * tilt, 0.0]))[0]
            pos = plan.pos_w[k] if xy is None else np.array([*xy, plan.pos_w[k][2]])
            _, depth = fr.renderer.render(C, pos, float(plan.flight.exposure_t[k]))
            depth = depth.copy()
            depth[:40, :60] = np.nan
            args = (fr.ponds, fr.pinhole, C, pos, depth, fr.scene.exclusions)
            got, want = water.in_view(*args), in_view_vectorised(*args)
            roads += in_view_vectorised.roads
            assert 0.02 < len(want[0]) / depth.size < 0.95
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        assert roads > 100 and len(fr.scene.exclusions) > 0
        assert water.in_view(fr.ponds, fr.pinhole, plan.C_wc[0], plan.pos_w[0], np.full((8, 8), np.nan)) is None
    finally:
        fr.close()
