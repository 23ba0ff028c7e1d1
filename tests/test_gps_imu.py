"""Sensor noise statistics and the exactness of the IMU truth (independent strapdown)."""

import numpy as np

from scenegen.flight.flights import figure_eight
from scenegen.flight.gps_imu import DEG, G0, draw_imu_errors, gauss_markov, imu_measurements, sensor_rng, true_imu
from scenegen.flight.trajectory import Wobble
from scenegen.geometry import earth
from scenegen.geometry.rotations import skew


def test_child_generators_are_independent_and_reproducible():
    a = sensor_rng(7, "eo").normal(size=5)
    assert np.array_equal(a, sensor_rng(7, "eo").normal(size=5))
    assert not np.allclose(a, sensor_rng(7, "gps").normal(size=5))
    assert not np.allclose(a, sensor_rng(8, "eo").normal(size=5))


def test_imu_noise_matches_its_specification():
    rng = np.random.default_rng(11)
    dt = 0.01
    n = 200_000
    errs = [draw_imu_errors(rng, 5.0, 0.1, 100.0, 0.5) for _ in range(400)]
    ab = np.array([e.accel_bias_b for e in errs]).ravel()
    gb = np.array([e.gyro_bias_b for e in errs]).ravel()
    assert abs(ab.std() / (5e-3 * G0) - 1) < 0.06
    assert abs(gb.std() / (100 * DEG / 3600) - 1) < 0.06
    e = errs[0]
    fa, wg = imu_measurements(rng, np.zeros((n, 3)), np.zeros((n, 3)), dt, e)
    # white noise: sigma = density / sqrt(dt); VRW 0.1 m/s/sqrt(h), ARW 0.5 deg/sqrt(h)
    assert abs((fa - e.accel_bias_b).std(0).mean() / (0.1 / 60 / np.sqrt(dt)) - 1) < 0.02
    assert abs((wg - e.gyro_bias_b).std(0).mean() / (0.5 * DEG / 60 / np.sqrt(dt)) - 1) < 0.02
    # the integrated noise is a random walk: std of the summed velocity after 1 h ~ 0.1 m/s
    v = (fa[:, 0] - e.accel_bias_b[0])[: 360_000 // 2].reshape(-1, 100).sum(1) * dt
    assert abs(v.std() / (0.1 / 60 * np.sqrt(1.0)) - 1) < 0.05


def test_gauss_markov_is_stationary_with_the_right_correlation():
    rng = np.random.default_rng(3)
    t = np.arange(100_000) * 0.5
    x = gauss_markov(rng, t, 2.0, 10.0, 1)[:, 0]
    assert abs(x.std() / 2.0 - 1) < 0.03
    rho = np.corrcoef(x[:-20], x[20:])[0, 1]  # lag 10 s
    assert abs(rho - np.exp(-1)) < 0.03
    y = gauss_markov(rng, t[:50_000], 2.25, 0.0, 3)
    assert abs(y.std() / 2.25 - 1) < 0.02 and abs(np.corrcoef(y[:-1, 0], y[1:, 0])[0, 1]) < 0.02


def _strapdown_ecef(anchor, t, f_b, w_b, r0, v0, C0):
    """Independent strapdown in ECEF, RK4 with steps of two samples (midpoint = sample)."""
    W = np.array([0, 0, earth.RATE])

    def g_e(r):
        lat, lon, h = earth.lla_from_ecef(r)
        return earth.C_en(lat, lon) @ np.array([0, 0, earth.normal_gravity(lat, h)])

    def deriv(r, v, C, f, w):
        return v, C @ f - 2 * np.cross(W, v) + g_e(r), C @ skew(w) - skew(W) @ C

    r, v, C = r0, v0, C0
    out = [r]
    for k in range(0, len(t) - 2, 2):
        h = t[k + 2] - t[k]
        s = [(f_b[k], w_b[k]), (f_b[k + 1], w_b[k + 1]), (f_b[k + 1], w_b[k + 1]), (f_b[k + 2], w_b[k + 2])]
        k1 = deriv(r, v, C, *s[0])
        k2 = deriv(r + h / 2 * k1[0], v + h / 2 * k1[1], C + h / 2 * k1[2], *s[1])
        k3 = deriv(r + h / 2 * k2[0], v + h / 2 * k2[1], C + h / 2 * k2[2], *s[2])
        k4 = deriv(r + h * k3[0], v + h * k3[1], C + h * k3[2], *s[3])
        r = r + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        C = C + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        u, _, vt = np.linalg.svd(C)
        C = u @ vt
        out.append(r)
    return np.array(out)


def test_error_free_imu_reproduces_the_trajectory():
    anchor = earth.Anchor(np.radians(37.5), np.radians(127.0), 40.0)
    tr = figure_eight(
        altitude_m=150.0,
        radius_m=60.0,
        laps=2,
        speed_mps=12.0,
        frame_rate_hz=10.0,
        azimuth_rad=0.4,
        ramp_m=12.0,
        wobble=Wobble((0.02, 0.015, 0.01)),
    ).trajectory
    t = np.arange(0, 6001) * 0.01  # 60 s at 100 Hz
    st = tr.at(t)
    f_b, w_b = true_imu(anchor, st)
    r0 = anchor.ecef_from_w(st.pos_w[0])
    v0 = anchor.C_ew @ st.vel_w[0]
    C0 = anchor.C_ew @ st.C_wb[0]
    r = _strapdown_ecef(anchor, t, f_b, w_b, r0, v0, C0)
    truth = anchor.ecef_from_w(st.pos_w[::2])
    err = np.linalg.norm(r - truth, axis=1)
    assert err[-1] < 0.01, f"position error after 60 s: {err[-1]:.4f} m"
    # the check can fail: drop the Coriolis term from the truth and the error is far larger
    omega_ie_w = anchor.C_ew.T @ np.array([0, 0, earth.RATE])
    cor_b = np.einsum("nji,nj->ni", st.C_wb, 2 * np.cross(omega_ie_w, st.vel_w))
    r_bad = _strapdown_ecef(anchor, t, f_b - cor_b, w_b, r0, v0, C0)
    assert np.linalg.norm(r_bad[-1] - truth[-1]) > 0.02  # 3 cm: the figure-eight averages Coriolis out
