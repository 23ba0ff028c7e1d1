"""Traffic: the Poisson flow of cars per lane, their lanes and headings, their motion, and a
rendered car where and when the model puts it."""

import numpy as np
import pytest

from scenegen.world import masks, parcels, relief, terrain, traffic
from scenegen.world.traffic import LANE_M

SPEC = terrain.TerrainSpec(3, 0.05)


def test_the_flow_is_a_poisson_stream_at_the_given_rate_per_lane():
    q, v = 1800.0, 13.9  # vehicles per hour per lane, m/s
    tr = traffic.traffic(SPEC, q, v, np.random.default_rng(4))
    assert len(tr.lanes) == 2 * SPEC.road_count
    n, want = 0, 0.0
    gaps = []
    for lane in tr.lanes:
        assert lane.speed_mps == pytest.approx(v, rel=0.1)
        n += len(lane.s0)
        want += 2 * tr.half_length_m * (q / 3600.0) / lane.speed_mps  # density = flow / speed
        gaps.append(np.diff(np.sort(lane.s0)) / (lane.speed_mps / (q / 3600.0)))  # in units of the mean gap
    assert abs(n - want) < 4 * np.sqrt(want)
    g = np.concatenate(gaps)
    assert np.mean(g) == pytest.approx(1.0, abs=0.1)
    assert np.std(g) / np.mean(g) == pytest.approx(1.0, abs=0.15)  # exponential gaps: CV 1


def test_cars_keep_right_in_their_lane_and_drive_at_their_speed():
    tr = traffic.traffic(SPEC, 400.0, 13.9, np.random.default_rng(5))
    rd = parcels.roads(SPEC)
    for t in (0.0, 7.3):
        xy, head, _ = tr.cars_at(t)
        k = 0
        for li, lane in enumerate(tr.lanes):
            px, py, a = rd[li // 2]
            d = np.array([np.cos(a), np.sin(a)])
            m = len(lane.s0)
            p = xy[k : k + m] - [px, py]
            off = d[0] * p[:, 1] - d[1] * p[:, 0]  # signed distance left of the road's direction
            np.testing.assert_allclose(np.abs(off), LANE_M, atol=1e-9)
            # the centre line is on the car's left: (heading x to-centre-line) points up
            to_line = -off[:, None] * np.array([-d[1], d[0]])
            h = head[k : k + m]
            assert np.all(h[:, 0] * to_line[:, 1] - h[:, 1] * to_line[:, 0] > 0)
            k += m
    a, _, _ = tr.cars_at(10.0)
    b, hb, _ = tr.cars_at(10.5)
    step = np.linalg.norm(b - a, axis=1)
    speeds = np.concatenate([np.full(len(lane.s0), lane.speed_mps) for lane in tr.lanes])
    ok = step < 100  # those that did not wrap round the stretch's end
    assert ok.mean() > 0.95
    np.testing.assert_allclose(step[ok], 0.5 * speeds[ok], rtol=1e-9)


def test_a_rendered_car_is_where_and_when_the_model_puts_it():
    from scenegen import scenario
    from scenegen.frame import FrameRenderer
    from scenegen.plan import make_plan

    s = scenario.with_overrides("ci-at-clean", {"traffic": {"enabled": True}})
    plan = make_plan(s)
    fr = FrameRenderer(plan)
    cam, r = fr.pinhole, fr.renderer
    xy, head, _ = plan.traffic.cars_at(0.0)
    speeds = [lane.speed_mps for lane in plan.traffic.lanes for _ in lane.s0]
    H = 100.0
    C_nadir = np.diag([1.0, -1.0, -1.0])  # camera x east, y south, z down
    u, v = int(round(cam.cx_px)), int(round(cam.cy_px))
    roof = traffic.CLEARANCE_M + traffic.BODY[2] + traffic.CABIN[2]
    checked = 0
    for k in np.argsort(np.linalg.norm(xy, axis=1))[:8]:  # cars near the block
        g = float(relief.surface_height(plan.terrain, xy[k : k + 1, 0], xy[k : k + 1, 1])[0])
        pos = np.array([xy[k, 0], xy[k, 1], g + H])
        _, dn = r.render(C_nadir, pos, None)
        du, dv = head[k] * speeds[k] * cam.f_px / H * np.array([1.0, -1.0])  # 1 s on; east: +u, north: -v
        later = int(round(v + dv)), int(round(u + du))
        if abs(dn[v, u] - H) > 0.3 or abs(dn[later] - H) > 0.3:
            continue  # a crown overhangs the road there: the car is hidden
        _, d0 = r.render(C_nadir, pos, 0.0)
        m0 = r.labels()
        _, d1 = r.render(C_nadir, pos, 1.0)
        m1 = r.labels()
        # the cause mask covers the car where it is, and only there
        assert m0[v, u] == masks.VEHICLE and m1[later] == masks.VEHICLE
        assert m1[v, u] == masks.GROUND and m0[later] == masks.GROUND
        car = m0 == masks.VEHICLE
        assert np.all(d0[car] < H - traffic.CLEARANCE_M + 0.3)  # every vehicle pixel is above the road
        assert d0[v, u] == pytest.approx(H - roof, abs=0.3)  # the cabin roof under the camera
        assert d1[v, u] == pytest.approx(H, abs=0.3)  # one second later: the road
        assert d1[later] == pytest.approx(H - roof, abs=0.3)  # and the car its speed further on
        assert d0[later] == pytest.approx(H, abs=0.3)
        checked += 1
        if checked == 3:
            break
    assert checked == 3
    fr.close()
