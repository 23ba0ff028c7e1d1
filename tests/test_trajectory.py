"""The flight truth: derivatives by finite differences, closure, attitude behaviour."""

import numpy as np
import pytest

from scenegen.errors import ScenarioError
from scenegen.flight.flights import figure_eight
from scenegen.flight.trajectory import Path2D, Trajectory, Wobble, straight, turn
from scenegen.geometry.rotations import rotvec_log

WOB = Wobble((0.01, 0.012, 0.008), (0.13, 0.11, 0.07), (0.0, 1.0, 2.0))


def traj():
    return figure_eight(
        altitude_m=120.0,
        radius_m=40.0,
        laps=1,
        speed_mps=8.0,
        frame_rate_hz=5.0,
        azimuth_rad=0.3,
        ramp_m=8.0,
        wobble=WOB,
    ).trajectory


def test_velocity_and_acceleration_are_derivatives():
    tr = traj()
    t = np.linspace(1, tr.duration_s - 1, 400)
    h = 1e-3
    a, b, c = tr.at(t - h), tr.at(t), tr.at(t + h)
    assert np.allclose((c.pos_w - a.pos_w) / (2 * h), b.vel_w, atol=1e-5)
    assert np.allclose((c.vel_w - a.vel_w) / (2 * h), b.acc_w, atol=1e-4)
    assert np.allclose(np.linalg.norm(b.vel_w, axis=1), 8.0)


def test_angular_rate_is_the_attitude_derivative():
    tr = traj()
    t = np.linspace(1, tr.duration_s - 1, 300)
    h = 1e-4
    a, b, c = tr.at(t - h), tr.at(t), tr.at(t + h)
    # C_wb(t + h) = C_wb(t - h) exp(2 h [omega_wb_b]x) to second order
    w_fd = rotvec_log(np.swapaxes(a.C_wb, 1, 2) @ c.C_wb) / (2 * h)
    assert np.allclose(w_fd, b.omega_wb_b, atol=1e-6)


def test_coordinated_turn_and_closure():
    tr = traj()
    st = tr.at([0.0, tr.duration_s])
    assert np.allclose(st.pos_w[0], st.pos_w[1], atol=1e-9)
    # in the steady part of the left loop, the bank angle is atan(v^2 / (g R)), left wing down
    s_mid = tr.path.s_start[2] + tr.path.lengths[2] / 2
    m = tr.at([s_mid / 8.0])
    expect = -np.arctan(8.0**2 / (9.80665 * 40.0))
    assert abs(m.rpy_a[0, 0] - expect) < 0.011 + 1e-6  # plus the roll wobble


def test_straight_and_turn_geometry():
    p = Path2D((0, 0), 0.0, straight(10) + turn(np.pi / 2, 20, 0.0))
    xy, th, k, _ = p.evaluate([10.0, p.length])
    assert np.allclose(xy[0], [10, 0]) and np.allclose(xy[1], [30, 20], atol=1e-9)
    assert np.isclose(th[1], np.pi / 2)
    # a smooth ramp turns by half its length times the curvature
    q = Path2D((0, 0), 0.0, turn(np.pi / 2, 20, 10.0))
    assert np.isclose(q.evaluate([q.length])[1][0], np.pi / 2)
    with pytest.raises(ScenarioError, match="turn_radius_m"):
        turn(0.1, 100.0, 50.0)
    with pytest.raises(ValueError, match="arc lengths"):
        p.evaluate([p.length + 1])


def test_level_straight_flight():
    tr = Trajectory(Path2D((0, 0), 0.0, straight(100)), 50.0, 10.0)
    st = tr.at([0.0, 5.0])
    assert np.allclose(st.pos_w[1], [50, 0, 50])
    assert np.allclose(st.acc_w, 0) and np.allclose(st.omega_wb_b, 0)
    assert np.allclose(np.degrees(st.rpy_a[0]), [0, 0, 90])  # heading east
