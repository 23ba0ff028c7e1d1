"""Cast shadows: a pole, a box and a wall against the geometry of the sun's rays."""

import math

import numpy as np
import pytest

from scenegen.world.light import Sun
from scenegen.world.objects import Building
from scenegen.world.shadows import Horizon, buildings_block, crowns_block

TEXEL = 0.05


def ground(half: float = 20.0) -> np.ndarray:
    g = np.arange(-half, half + TEXEL / 2, TEXEL)
    X, Y = np.meshgrid(g, g)
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


@pytest.mark.parametrize("az_deg,el_deg", [(135.0, 45.0), (250.0, 30.0), (20.0, 60.0)])
def test_pole_shadow_has_length_h_over_tan_e_and_the_anti_sun_azimuth(az_deg, el_deg):
    h = 6.0
    sun = Sun(math.radians(az_deg), math.radians(el_deg))
    pts = ground()
    # a pole: a thin crown from the ground to h
    hit = crowns_block(pts, sun, np.array([0.0]), np.array([0.0]), np.array([h / 2]), np.array([0.06]),
                       np.array([h / 2]))  # fmt: skip
    sh = pts[hit]
    anti = np.array([-math.sin(sun.azimuth_rad), -math.cos(sun.azimuth_rad)])
    along = sh[:, :2] @ anti
    # the tip of the pole's shadow: h cot(e) (+ a hair for the rounded top), sampled on the
    # texel grid where the tip tapers to nothing: within two texels
    assert along.max() == pytest.approx(h / math.tan(sun.elevation_rad), abs=2 * TEXEL)
    assert along.min() > -0.1  # the shadow starts at the pole's foot, nothing on the sun's side
    c = sh[:, :2].mean(axis=0)
    az = math.degrees(math.atan2(c[0], c[1])) % 360
    assert az == pytest.approx((az_deg + 180) % 360, abs=1.0)


def test_box_shadow_edge_and_roof_sees_the_sun():
    sun = Sun(math.radians(180.0), math.radians(40.0))  # from the south: shadows to the north
    xy = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    bd = Building(xy, 0.0, 5.0, 0.0, np.array([[-2.0, 0.0], [2.0, 0.0]]))
    pts = ground(15.0)
    hit = buildings_block(pts, sun, [bd])
    north = pts[hit & (np.abs(pts[:, 0]) < 1.0)]
    assert north[:, 1].max() == pytest.approx(2.0 + 5.0 / math.tan(sun.elevation_rad), abs=TEXEL)
    assert not hit[(pts[:, 1] < -2.1)].any()  # the sunny side
    roof = np.array([[0.0, 0.0, 5.0], [1.5, -1.5, 5.0]])
    assert not buildings_block(roof, sun, [bd]).any()  # the flat roof is lit
    wall_n = np.array([[0.0, 2.0, 1.0]])  # on the north wall, facing away
    assert buildings_block(wall_n, sun, [bd]).all()


def test_gable_roof_shadows_its_lee_side_only():
    sun = Sun(math.radians(90.0), math.radians(20.0))  # from the east, low
    xy = np.array([[-4.0, -3.0], [4.0, -3.0], [4.0, 3.0], [-4.0, 3.0]])
    bd = Building(xy, 0.0, 4.0, 2.0, np.array([[0.0, -3.0], [0.0, 3.0]]))  # ridge along y at x = 0
    z_e = 4.0 + 2.0 * (1 - 2.0 / 4.0)
    assert not buildings_block(np.array([[2.0, 0.0, z_e + 0.01]]), sun, [bd]).any()
    west = np.array([[-3.5, 0.0, 4.0 + 2.0 * (1 - 3.5 / 4.0) + 0.01]])  # low on the west slope
    assert buildings_block(west, sun, [bd]).all()


def test_relief_wall_shadow_by_the_horizon_field():
    """A 10 m step in the terrain towards the sun shades the ground within 10 / tan(e)."""
    sun = Sun(math.radians(90.0), math.radians(30.0))  # from the east

    def height(xs, ys):
        return np.where(xs[None, :] > 0.0, 10.0, 0.0) + 0.0 * ys[:, None]

    hz = Horizon(height, -40.0, -1.0, -5.0, 5.0, sun, 0.25, 60.0)
    d = 10.0 / math.tan(sun.elevation_rad)
    xs = np.array([-d + 0.6, -d - 0.6, -1.0])
    pts = np.column_stack([xs, np.zeros(3), np.zeros(3)])
    assert hz.blocks(pts).tolist() == [True, False, True]


def _crowns_block_brute_force(pts, sun, x, y, z, r, rz):
    """Every point against every ellipsoid, no bins, in arrays (the independent construction)."""
    s = sun.direction_w
    c = np.column_stack([x, y, z])
    ax = np.column_stack([r, r, rz])
    q = (pts[:, None, :] - c[None]) / ax[None]  # (n, m, 3)
    d = s[None, :] / ax  # (m, 3)
    a = (d * d).sum(-1)
    b = (q * d[None]).sum(-1)
    disc = b * b - a * ((q * q).sum(-1) - 1.0)
    t_far = (-b + np.sqrt(np.clip(disc, 0.0, None))) / a
    return ((disc >= 0) & (t_far > 0.05)).any(axis=1)


@pytest.mark.parametrize("el_deg", [12.0, 50.0, 85.0])
def test_crown_shadows_through_the_bins_are_every_ellipsoid_tested_against_every_point(el_deg):
    """The binned, compiled search (boxes of ray origins, points already shaded skipped) finds
    exactly the points a test of every point against every crown finds: a wrong box, cell or
    skip loses or adds shadow."""
    rng = np.random.default_rng(7)
    m, n = 300, 20000  # clumps of a forest patch over a bumpy patch of ground
    x, y = rng.uniform(-15, 15, m), rng.uniform(-15, 15, m)
    r, rz = rng.uniform(0.3, 2.5, m), rng.uniform(0.3, 2.0, m)
    z = rng.uniform(1.0, 14.0, m)
    pts = np.column_stack([rng.uniform(-40, 40, n), rng.uniform(-40, 40, n), rng.uniform(-1.0, 3.0, n)])
    # and points on the crowns' own surfaces and inside them (a crown's vertices, its neighbours')
    k = rng.integers(0, m, 4000)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u *= rng.uniform(0.5, 1.0, (4000, 1))
    pts = np.vstack([pts, np.column_stack([x[k], y[k], z[k]]) + u * np.column_stack([r[k], r[k], rz[k]])])
    sun = Sun(math.radians(rng.uniform(0, 360)), math.radians(el_deg))
    got = crowns_block(pts, sun, x, y, z, r, rz)
    want = _crowns_block_brute_force(pts, sun, x, y, z, r, rz)
    assert 0.02 < want.mean() < 0.9  # shadow and light both present
    np.testing.assert_array_equal(got, want)
