"""Light: the NOAA sun against published positions, Lambert shading with sky light."""

import math
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from scenegen.world import light, terrain, texture
from scenegen.world.light import Sun


def test_sun_matches_nrel_spa_example():
    """NREL's SPA report (Reda and Andreas 2004), its worked example: 2003-10-17 12:30:30
    local (UTC-7), 39.742476 N 105.1786 W: topocentric zenith 50.11162 deg, azimuth 194.34024 deg."""
    t = datetime(2003, 10, 17, 12, 30, 30, tzinfo=timezone(timedelta(hours=-7)))
    s = light.solar_position(t, 39.742476, -105.1786)
    assert 90 - math.degrees(s.elevation_rad) == pytest.approx(50.11162, abs=0.02)
    assert math.degrees(s.azimuth_rad) == pytest.approx(194.34024, abs=0.02)


def test_solstice_noon_elevation_and_morning_azimuth():
    # June solstice 2026 (21 June), solar noon at 127.0587 E, 37.5838 N: 90 - 37.58 + 23.44
    lon, lat = 127.0587, 37.5838
    best = max(
        (
            light.solar_position(datetime(2026, 6, 21, 3, 0, tzinfo=timezone.utc) + timedelta(minutes=m), lat, lon)
            for m in range(0, 60)
        ),  # fmt: skip
        key=lambda s: s.elevation_rad,
    )
    assert math.degrees(best.elevation_rad) == pytest.approx(90 - lat + 23.44, abs=0.1)
    assert math.degrees(best.azimuth_rad) == pytest.approx(180.0, abs=1.0)
    morning = light.solar_position(datetime(2026, 6, 15, 10, 0, tzinfo=timezone(timedelta(hours=9))), lat, lon)
    assert 90 < math.degrees(morning.azimuth_rad) < 135 and 45 < math.degrees(morning.elevation_rad) < 65


def test_sun_direction_is_enu():
    s = Sun(math.radians(90.0), math.radians(30.0))
    assert np.allclose(s.direction_w, [math.cos(math.radians(30)), 0.0, 0.5])


def test_lambert_ratio_of_slopes_facing_towards_and_away():
    sun = Sun(math.radians(180.0), math.radians(40.0))  # from the south
    k = 0.2
    slope = math.radians(20.0)
    towards = np.array([0.0, -math.sin(slope), math.cos(slope)])  # facing south
    away = np.array([0.0, math.sin(slope), math.cos(slope)])
    r = light.irradiance_ratio(np.stack([towards, away, [0, 0, 1.0]]), sun, k)
    s = sun.direction_w
    direct = (1 - k) / s[2]
    sky = k * (1 + math.cos(slope)) / 2
    assert r[2] == pytest.approx(1.0, abs=1e-6)  # level ground is the reference
    assert r[0] == pytest.approx(direct * towards @ s + sky, rel=1e-6)
    assert r[1] == pytest.approx(direct * away @ s + sky, rel=1e-6)
    assert r[0] / r[1] > 1.5
    shadowed = light.irradiance_ratio(np.array([[0, 0, 1.0]]), sun, k, np.array([1.0]))
    assert shadowed[0] == pytest.approx(k)  # only the sky


def test_texture_shading_multiplies_linear_light():
    spec = terrain.TerrainSpec(3, 0.1, tile_texels=64)
    base = texture.tile_texture(spec, 0, 0, shading=lambda p, n: np.ones(len(p), np.float32))
    half = texture.tile_texture(spec, 0, 0, shading=lambda p, n: np.full(len(p), 0.25, np.float32))
    lin = lambda a: (a.astype(float) / 255) ** 2.2  # noqa: E731
    bright = base > 60
    assert np.median(lin(half)[bright] / lin(base)[bright]) == pytest.approx(0.25, rel=0.05)


def _ci_nav_scene(preset: str):
    from scenegen import scenario
    from scenegen.plan import make_plan

    return make_plan(scenario.with_overrides("ci-nav-clean", {"realism": {"preset": preset}})).scene()


def test_marker_texels_map_to_where_the_renderer_draws_them():
    """A marker shaded dark in its north-west quadrant only (a synthetic light) shows dark
    there in an orthophoto rendered by OpenGL: the texel-to-ground mapping is not flipped."""
    from scenegen.render import render_orthophoto
    from scenegen.world.markers import MARKER_ALBEDO, marker_parts

    sc = _ci_nav_scene("clean")
    cx, cy = sc.survey.centres_w[0, :2]

    def shading_of(x, y):
        return lambda p, n: np.where((p[:, 0] < cx) & (p[:, 1] > cy), 0.02, 1.0).astype(np.float32)

    parts, tex = marker_parts(sc.spec, sc.survey, shading_of)
    assert np.unique(tex["marker_0"]).size > 2 and MARKER_ALBEDO[1] > MARKER_ALBEDO[0]
    sc.textures.update(tex)
    side = sc.survey.side_m
    h = 0.6 * side
    gsd = side / 200
    img = render_orthophoto(sc, cx - h, cx + h, cy - h, cy + h, gsd)[..., 0].astype(int)
    n = img.shape[0]
    dx = cx - h + (np.arange(n) + 0.5) * gsd - cx  # columns run east, rows south from the north edge
    dy = (cy + h - (np.arange(n) + 0.5) * gsd - cy)[:, None]
    inside = np.hypot(dx, dy) < 0.6 * side  # within the quiet zone's inscribed circle, whatever the yaw
    away = (np.abs(dx) > 0.05 * side) & (np.abs(dy) > 0.05 * side)
    quadrant = {(ex, no): inside & away & ((dx > 0) == ex) & ((dy > 0) == no) for ex in (0, 1) for no in (0, 1)}
    assert img[quadrant[(0, 1)]].max() < 100  # north-west: its white quiet zone and modules took the dark light
    for q in ((1, 1), (0, 0), (1, 0)):
        assert img[quadrant[q]].max() > 200


def test_lit_markers_are_their_albedo_under_the_sun_and_clean_ones_keep_0_and_255():
    from scenegen.colour import srgb_from_linear
    from scenegen.world.markers import MARKER_ALBEDO, texel_points

    clean, lit = _ci_nav_scene("clean"), _ci_nav_scene("survey")
    s, sun, k = lit.survey, lit.lighting.sun, lit.lighting.diffuse_fraction
    assert set(np.unique(clean.textures["marker_0"])) == {0, 255}
    for m in range(len(s.ids)):
        grey = clean.textures[f"marker_{m}"][..., 0]
        got = lit.textures[f"marker_{m}"][..., 0].astype(int)
        _, nrm = texel_points(s.corners_w[m], 2)  # the quad's normal (the black-border corners share its plane)
        ratio = float(light.irradiance_ratio(nrm[None], sun, k)[0])  # unshadowed
        for code, albedo in ((255, MARKER_ALBEDO[1]), (0, MARKER_ALBEDO[0])):
            want = int(srgb_from_linear(np.array([albedo * ratio]))[0])
            # most of each colour is unshadowed; a shadowed part is darker, never brighter
            assert np.median(got[grey == code]) == pytest.approx(want, abs=1)
            assert got[grey == code].max() <= want + 1
