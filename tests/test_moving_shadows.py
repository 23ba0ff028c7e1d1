"""The cars' shadows: the oriented-box caster against the buildings' half-space clipping and
against the shadow's extent worked out by hand, the boxes against the rendered car, and a
rendered frame whose shadows are where the sun puts them, as dark as the sky alone, and in the
cause mask."""

import math

import numpy as np
import pytest

from scenegen import colour
from scenegen.world import masks, relief, shadows, terrain, traffic
from scenegen.world.light import Sun
from scenegen.world.objects import Building


def test_an_oriented_box_blocks_the_sun_exactly_where_the_buildings_clipping_does():
    """Independent construction: a flat-roofed building is a box; its half-spaces come from the
    footprint polygon (:func:`shadows.building_planes`), the box's slabs from its axes."""
    rng = np.random.default_rng(11)
    for _ in range(12):
        c = rng.uniform(-5, 5, 2)
        ang = rng.uniform(0, np.pi)
        L, W, z0, z1 = rng.uniform(2, 9), rng.uniform(1, 5), rng.uniform(-1, 1), rng.uniform(2, 8)
        f, r = np.array([np.cos(ang), np.sin(ang)]), np.array([np.sin(ang), -np.cos(ang)])
        xy = np.array([c + a * L / 2 * f + b * W / 2 * r for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        bd = Building(xy, z0, z1, 0.0, np.array([c - L / 2 * f, c + L / 2 * f]))
        centre = np.array([c[0], c[1], (z0 + z1) / 2])
        axes = np.array([[f[0], f[1], 0.0], [r[0], r[1], 0.0], [0.0, 0.0, 1.0]])
        half = np.array([L / 2, W / 2, (z1 - z0) / 2])
        sun = Sun(rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(10, 80)))
        # points about the box's shadow volume (back from the box, away from the sun), and inside it
        back = centre - rng.uniform(-1, 12, (4000, 1)) * sun.direction_w
        p = back + rng.uniform(-1, 1, (4000, 3)) * (half.max() + 2.0)
        a = shadows.boxes_block(p, sun, centre[None], axes[None], half[None])
        b = shadows.buildings_block(p, sun, [bd])
        assert 400 < a.sum() < 3600
        assert np.array_equal(a, b)


def test_a_cars_shadow_on_level_ground_spans_what_its_boxes_cast_by_hand():
    """Car heading east, sun in the east at 30 degrees: a ground point (x, y, 0) is shaded when its
    ray, at x + z cot e at height z, is inside a box for some z of the box's heights."""
    cot = 1 / math.tan(math.radians(30.0))
    sun = Sun(math.radians(90.0), math.radians(30.0))
    C, B, H, K = traffic.CLEARANCE_M, traffic.BODY, traffic.CABIN, traffic.CABIN_BACK_M
    centres, axes, half = traffic.car_solids(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.zeros(1))
    x = np.linspace(-8, 4, 12001)  # 1 mm steps

    def span(y):
        hit = shadows.boxes_block(np.column_stack([x, np.full_like(x, y), np.zeros_like(x)]), sun, centres, axes, half)
        return x[hit].min(), x[hit].max()

    body = (-B[0] / 2 - (C + B[2]) * cot, B[0] / 2 - C * cot)
    cabin = (-K - H[0] / 2 - (C + B[2] + H[2]) * cot, -K + H[0] / 2 - (C + B[2]) * cot)
    lo, hi = span(0.0)  # body and cabin
    assert lo == pytest.approx(min(body[0], cabin[0]), abs=2e-3) and hi == pytest.approx(body[1], abs=2e-3)
    lo, hi = span((B[1] + H[1]) / 4)  # beside the cabin: the body alone
    assert lo == pytest.approx(body[0], abs=2e-3) and hi == pytest.approx(body[1], abs=2e-3)
    assert not shadows.boxes_block(np.array([[0.0, B[1] / 2 + 0.01, 0.0]]), sun, centres, axes, half).any()


def test_the_shadow_casters_are_the_boxes_the_renderer_draws():
    spec = terrain.TerrainSpec(3, 0.05)
    tr = traffic.traffic(spec, 800.0, 13.9, np.random.default_rng(2))
    box = (-200.0, 200.0, -200.0, 200.0)
    xy, head, _, ground = traffic.cars_in(spec, tr, 3.0, box)
    (part,) = traffic.car_parts(spec, tr, 3.0, box, lambda n: np.ones_like(n))
    centres, axes, half = traffic.car_solids(xy, head, ground)
    V = part.vertices.reshape(len(centres), 36, 3)  # car by car: body, cabin; 36 vertices each
    q = np.einsum("kvx,kax->kva", V - centres[:, None, :], axes) / half[:, None, :]
    np.testing.assert_allclose(np.abs(q), 1.0, atol=1e-9)  # every vertex is a corner of its box


@pytest.fixture(scope="module")
def lit_street():
    """Frame 0 of ci-at with dense traffic, the sun in the east at 30 degrees, its pose moved to a
    nadir view from 60 m over the car nearest the block at that exposure."""
    from scenegen import scenario
    from scenegen.frame import FrameRenderer
    from scenegen.plan import make_plan

    s = scenario.with_overrides("ci-at-clean", {"traffic": {"enabled": True, "flow_veh_h": 1500.0},
                                          "light": {"enabled": True, "sun": "direct", "azimuth_deg": 90.0,
                                                    "elevation_deg": 30.0}})  # fmt: skip
    plan = make_plan(s)
    t0 = float(plan.flight.exposure_t[0])
    xy, _, _ = plan.traffic.cars_at(t0)
    k = int(np.argsort(np.linalg.norm(xy, axis=1))[0])
    g = float(relief.surface_height(plan.terrain, xy[k : k + 1, 0], xy[k : k + 1, 1])[0])
    plan.C_wc[0] = np.diag([1.0, -1.0, -1.0])  # camera x east, y south, z down
    plan.pos_w[0] = [xy[k, 0], xy[k, 1], g + 60.0]
    fr = FrameRenderer(plan)
    assert not plan.camera.has_distortion  # the pinhole's pixels are the image's
    rgb, depth = fr.render(0)
    yield plan, fr, rgb, depth, fr._labels, fr._shadow, fr.mask(0)
    fr.close()


def test_rendered_shadows_lie_away_from_the_sun_on_the_ground_as_dark_as_the_sky_alone(lit_street):
    plan, fr, rgb, depth, lab, (idx, fac), _ = lit_street
    cam, C, pos = fr.pinhole, plan.C_wc[0], plan.pos_w[0]
    h, w = depth.shape
    assert np.all(np.isin(lab.reshape(-1)[idx], (masks.GROUND, masks.MARKER)))
    v, u = np.divmod(idx, w)
    d = depth.reshape(-1)[idx]
    ray = np.column_stack([(u - cam.cx_px) / cam.f_px, (v - cam.cy_px) / cam.f_px, np.ones(len(u))])
    p = pos + (ray * d[:, None]) @ C.T
    # every shaded point lies west of a car (away from the sun), within a roof's shadow length
    t0 = float(plan.flight.exposure_t[0])
    xy, _, _, _ = traffic.cars_in(plan.terrain, plan.traffic, t0, (p[:, 0].min(), p[:, 0].max(),
                                                                  p[:, 1].min(), p[:, 1].max()))  # fmt: skip
    reach = traffic.ROOF_M / math.tan(math.radians(30.0))
    near = np.zeros(len(p), dtype=bool)
    for c in xy:
        rel = p[:, :2] - c
        near |= (np.abs(rel[:, 1]) < 2.5) & (rel[:, 0] < 2.5) & (rel[:, 0] > -2.5 - reach)
    assert near.all()
    # on level, sunlit ground the sky alone is the diffuse fraction of the light (scenegen.world.light)
    assert len(idx) > 2000
    assert np.median(fac) == pytest.approx(0.15, abs=0.02)
    assert np.all((fac > 0) & (fac <= 1))


def test_a_rendered_frame_darkens_its_car_shadows_and_marks_them_moving(lit_street):
    import cv2

    plan, fr, rgb, _, _, (idx, _), mask = lit_street
    shaded = mask == masks.VEHICLE_SHADOW
    assert np.array_equal(np.flatnonzero(shaded), idx)  # the mask marks exactly the shadow's pixels
    assert masks.VEHICLE_SHADOW in masks.moving_codes(False, True)
    cars, fr.car_shadows = fr.car_shadows, None
    try:
        plain, _ = fr.render(0)
    finally:
        fr.car_shadows = cars
    ratio = colour.linear_from_srgb(rgb)[..., 1] / np.maximum(colour.linear_from_srgb(plain)[..., 1], 1e-4)
    inner = cv2.erode(shaded.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    outer = ~cv2.dilate(shaded.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert inner.sum() > 1000
    assert np.median(ratio[inner]) == pytest.approx(0.15, abs=0.03)  # the clean look's blur and 1 DN noise
    np.testing.assert_array_equal(rgb[outer], plain[outer])  # nothing else changed
