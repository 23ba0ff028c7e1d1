"""Navigation: mechanisation against the truth and analytic cases, F against a finite-difference
linearisation of the mechanisation, resection and DOP Jacobians, DOP by hand, filter consistency."""

import io
import math
from dataclasses import replace

import numpy as np
import pytest

from estimators.nav import errormodel as em
from estimators.nav.filter import H23, Images, NavConfig, Setup, run
from estimators.nav.strapdown import NavState, step
from estimators.nav.vision import (
    VisionError,
    dop,
    marker_shape_residual,
    observation_matrix,
    resect,
    robust_resect,
    sigma_from_resections,
)
from scenegen import scenario
from scenegen.geometry import rolling
from scenegen.geometry.camera import rays_c
from scenegen.geometry.earth import RATE, normal_gravity, radii
from scenegen.geometry.planar import diagonal_intersection
from scenegen.geometry.rotations import C_nb_from_rpy, rot_x, rot_z, rpy_from_C_nb
from scenegen.metadata import metadata_files
from scenegen.plan import make_plan


@pytest.fixture(scope="module")
def flight():
    """Truth and error-free IMU of the paper-B figure-eight (no rendering needed)."""
    files = metadata_files(make_plan(scenario.load("paper-b-figure8-clean")))
    imu = np.loadtxt(io.BytesIO(files["imu/truth.csv"]), delimiter=",", comments="#")
    lines = files["truth/trajectory.csv"].decode().splitlines()
    col = {h: i for i, h in enumerate(lines[0].split(","))}
    tr = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    return imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], tr, col


def _state(tr, col, k):
    r = tr[k]
    rpy = np.radians(r[[col["roll_n_deg"], col["pitch_n_deg"], col["yaw_n_deg"]]])
    return NavState(
        math.radians(r[col["lat_deg"]]),
        math.radians(r[col["lon_deg"]]),
        r[col["h_m"]],
        r[[col["vN_mps"], col["vE_mps"], col["vD_mps"]]],
        C_nb_from_rpy(rpy),
    )


def test_error_free_imu_reproduces_the_truth(flight):
    t, f, w, tr, col = flight
    st = _state(tr, col, 0)
    n = 6000  # 60 s at 100 Hz
    for k in range(n):
        st = step(st, f[k], f[k + 1], w[k], w[k + 1], t[k + 1] - t[k])
    e = em.state_error(st, _state(tr, col, n))
    assert np.linalg.norm(e[:3]) < 0.01  # m
    assert np.linalg.norm(e[3:6]) < 1e-3  # m/s
    assert np.linalg.norm(e[6:9]) < 1e-6  # rad


def _stationary(lat, h, C_nb):
    """Error-free IMU samples of a vehicle at rest on the rotating Earth."""
    g = normal_gravity(lat, h)
    f_b = C_nb.T @ np.array([0.0, 0.0, -g])
    w_b = C_nb.T @ np.array([RATE * math.cos(lat), 0.0, -RATE * math.sin(lat)])
    return f_b, w_b


def test_stationary_imu_stays_and_a_bias_grows_as_schuler_predicts():
    lat, h = math.radians(37.0), 50.0
    C = C_nb_from_rpy(np.radians([2.0, -1.0, 30.0]))
    f_b, w_b = _stationary(lat, h, C)
    s0 = NavState(lat, 0.3, h, np.zeros(3), C)
    st = s0
    for _ in range(6000):
        st = step(st, f_b, f_b, w_b, w_b, 0.01)
    e = em.state_error(st, s0)
    assert np.abs(e[:3]).max() < 1e-3 and np.abs(e[6:]).max() < 1e-9
    # a north accelerometer bias b: dr_N = b / w_s^2 (1 - cos(w_s t)) (Schuler), 60 s
    b = 0.049  # 5 mg
    fb = f_b + C.T @ np.array([b, 0.0, 0.0])
    st = s0
    for _ in range(6000):
        st = step(st, fb, fb, w_b, w_b, 0.01)
    R_M, _ = radii(lat)
    ws2 = normal_gravity(lat, h) / (R_M + h)
    expect = b / ws2 * (1 - math.cos(math.sqrt(ws2) * 60.0))
    e = em.state_error(st, s0)
    assert e[0] == pytest.approx(expect, rel=0.01)
    assert abs(e[1]) < 0.01 * expect  # Coriolis only


def test_F_matches_a_finite_difference_linearisation_of_the_mechanisation(flight):
    t, f, w, tr, col = flight
    k0, N = 3000, 100  # 1 s in a turn
    s0 = _state(tr, col, k0)

    def propagate(st, ba, bg):
        for k in range(k0, k0 + N):
            st = step(st, f[k] + ba, f[k + 1] + ba, w[k] + bg, w[k + 1] + bg, t[k + 1] - t[k])
        return st

    ref = propagate(s0, 0.0, 0.0)

    def transition(drop=None):
        Phi, st = np.eye(15), s0
        for k in range(k0, k0 + N):
            dt = t[k + 1] - t[k]
            F = em.F_matrix(st, 0.5 * (f[k] + f[k + 1]))
            if drop is not None:
                F[drop] = 0.0
            P_, _ = em.discretise(F, np.zeros((15, 6)), np.zeros((6, 6)), dt)
            Phi = P_ @ Phi
            st = step(st, f[k], f[k + 1], w[k], w[k + 1], dt)
        return Phi

    Phi = transition()
    rng = np.random.default_rng(3)
    dx = np.concatenate(
        [
            rng.normal(0, 1, 3),
            rng.normal(0, 0.1, 3),
            rng.normal(0, 1e-3, 3),
            rng.normal(0, 0.05, 3),
            rng.normal(0, 5e-4, 3),
        ]
    )
    eps = 1e-3
    plus = em.state_error(propagate(em.perturb(s0, eps * dx), eps * dx[9:12], eps * dx[12:15]), ref)
    minus = em.state_error(propagate(em.perturb(s0, -eps * dx), -eps * dx[9:12], -eps * dx[12:15]), ref)
    fd = (plus - minus) / (2 * eps)
    lin = (Phi @ dx)[:9]
    assert np.linalg.norm(fd - lin) / np.linalg.norm(lin) < 1e-4
    # without the f^n x term the same check fails (Earth-rate-sized terms, ~1e-4 /s, are below
    # what a 1 s propagation resolves: dropping the Coriolis block changes it by 2e-5 only)
    bad = (transition((em.DV, em.PSI)) @ dx)[:9]
    assert np.linalg.norm(fd - bad) / np.linalg.norm(bad) > 1e-3


def _scene(rng, n=6):
    C_wc = rot_z(0.3) @ rot_x(np.pi + 0.05)  # looking down
    p = np.array([10.0, -5.0, 300.0])
    X = np.column_stack([rng.uniform(-120, 120, (n, 2)) + p[:2], rng.uniform(-5, 5, n)])
    Xc = (X - p) @ C_wc
    return C_wc, p, X, Xc[:, :2] / Xc[:, 2:3]


def test_resection_recovers_the_pose_with_and_without_a_start(rng):
    C_wc, p, X, xy = _scene(rng)
    for start in ((None, None), (rot_z(0.01) @ C_wc, p + [3.0, -2.0, 1.0])):
        sol = resect(xy, X, *start)
        np.testing.assert_allclose(sol.pos_w, p, atol=1e-6)
        np.testing.assert_allclose(sol.C_wc, C_wc, atol=1e-9)


@pytest.mark.parametrize("n", [5, 8])
def test_robust_resection_drops_a_wrong_landmark(rng, n):
    """A wrong marker id (another surveyed position) or a corner-shifted centre (20 px at
    f = 3000 px) among ``n`` landmarks: flagged, and the pose is the clean one."""
    C_wc, p, X, xy = _scene(rng, n)
    thr = 3.0 / 3000
    noisy = xy + rng.normal(0, 0.1 / 3000, xy.shape)
    for bad in ("id", "shift"):
        Xb, xyb = X.copy(), noisy.copy()
        if bad == "id":
            Xb[1] = X[1] + [60.0, -40.0, 0.0]
        else:
            xyb[1] += [20.0 / 3000, 0.0]
        sol, inl = robust_resect(xyb, Xb, rot_z(0.01) @ C_wc, p + [3.0, -2.0, 1.0], thr)
        assert inl.tolist() == [k != 1 for k in range(n)]
        assert np.linalg.norm(sol.pos_w - p) < 1.0
        try:  # plain least squares takes the wrong landmark in: far off, or no pose at all
            plain = resect(xyb, Xb, rot_z(0.01) @ C_wc, p + [3.0, -2.0, 1.0])
            assert np.linalg.norm(plain.pos_w - p) > 2 * np.linalg.norm(sol.pos_w - p)
        except VisionError:
            pass


def test_sigma_from_resections_recovers_the_detection_noise_and_ignores_a_wrong_landmark(rng):
    """Images of 3-8 landmarks with centre noise of a known sigma (px) and one wrong landmark
    in every fifth image: the pooled sigma0 of the resections is that sigma (no truth used),
    images of 3 landmarks add nothing, misshapen markers are left out."""
    f = 3000.0
    for sigma in (0.06, 0.4):
        xy_n, X_w, shape = [], [], []
        for j in range(150):
            n = 3 + j % 6
            C_wc, p, X, xy = _scene(rng, n)
            xy = xy + rng.normal(0, sigma / f, xy.shape)
            if j % 5 == 0 and n >= 5:
                xy[0] += [25.0 / f, 0.0]  # a wrong detection, far outside 3 px
            sh = np.zeros(n)
            if j % 7 == 0:
                xy[-1] += [0.0, 8.0 * sigma / f]  # misshapen: the shape check drops it
                sh[-1] = 5.0 / f
            xy_n.append(xy), X_w.append(X), shape.append(sh)
        est = sigma_from_resections(Images(np.arange(150.0), xy_n, X_w, f, shape), 1.0, 3.0)
        # images with >= 4 landmarks after the shape check and >= 4 right ones: 3 give no redundancy
        kept = [(3 + j % 6 - (j % 7 == 0), j % 5 == 0 and 3 + j % 6 >= 5) for j in range(150)]
        usable = sum(k >= 4 and k - w >= 4 for k, w in kept)
        assert usable - 3 <= est.images <= usable  # a few more may fail to agree at 4.3 sigma
        assert est.dropped <= sum(w for k, w in kept if k >= 4 and k - w >= 4)
        assert est.sigma_px == pytest.approx(sigma, rel=0.06)  # ~1,000 degrees of freedom


def test_robust_resection_refuses_three_landmarks_that_disagree(rng):
    C_wc, p, X, xy = _scene(rng, 4)
    X = X.copy()
    X[0] += [80.0, 50.0, 0.0]
    X[1] += [-70.0, 40.0, 0.0]
    with pytest.raises(VisionError, match="agree"):
        robust_resect(xy, X, C_wc, p, 3.0 / 3000)


def _marker_views(rng, n, half_m=2.5, h_m=300.0, tilt=0.2):
    """``n`` views of a square marker of side ``2 half_m`` on tilted ground from ``h_m`` (the
    defaults: ~50 px across at f = 3000 px), each from its own pose: normalised corners
    ``(n, 4, 2)`` and the square in map coordinates ``(n, 4, 3)``."""
    sq = np.array([[-1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, -1.0, 0.0]]) * half_m
    xy, X = [], []
    for _ in range(n):
        C_wc = rot_z(rng.uniform(0, 2 * np.pi)) @ rot_x(np.pi + rng.uniform(-tilt, tilt))
        p = np.r_[rng.uniform(-50, 50, 2), h_m]
        ground = rot_x(rng.uniform(-tilt, tilt)) @ rot_z(rng.uniform(0, 2 * np.pi))
        Xw = sq @ ground.T + [*rng.uniform(-80, 80, 2), 5.0]
        Xc = (Xw - p) @ C_wc
        xy.append(Xc[:, :2] / Xc[:, 2:3])
        X.append(Xw)
    return np.array(xy), np.array(X)


def test_marker_shape_residual_has_two_degrees_of_freedom_and_sees_a_moved_corner(rng):
    """Exact corners fit; independent corner noise of sigma s gives residual^2 / s^2 ~ chi-square(2)
    on a marker large in the image (mean 2: a homography fit would leave 0, a fit of the centre
    alone 6), less on a small nearly fronto-parallel one (the check is conservative there); a
    corner moved 5 px is far outside the 1 px the filter allows."""
    f, s = 3000.0, 0.25
    xy, X = _marker_views(rng, 1500)
    assert np.max(marker_shape_residual(xy, X)) * f < 1e-6
    small = np.mean((marker_shape_residual(xy + rng.normal(0, s / f, xy.shape), X) * f) ** 2) / s**2
    xyl, Xl = _marker_views(rng, 1500, half_m=10.0, h_m=100.0, tilt=0.6)  # ~600 px across
    large = np.mean((marker_shape_residual(xyl + rng.normal(0, s / f, xyl.shape), Xl) * f) ** 2) / s**2
    assert 1.85 < large < 2.15 and 1.0 < small < large, (small, large)
    moved = xy[:64].copy()
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    moved[np.arange(64), np.arange(64) % 4] += 5.0 / f * np.column_stack([np.cos(ang), np.sin(ang)])
    r5 = marker_shape_residual(moved, X[:64]) * f
    assert np.all(r5 > 2.0) and np.all(r5 < 5.0), (r5.min(), r5.max())


def test_the_filter_drops_a_misshapen_marker_and_counts_it():
    """One of four landmarks with a shape residual over ``marker_shape_px`` leaves three, and the
    record says why; with the check off all four enter."""
    from estimators.nav.filter import FixContext, _camera_pose_w, _vision_update
    from scenegen.geometry.earth import Anchor

    anchor = Anchor(math.radians(30.0), math.radians(114.0), 0.0)
    st = NavState(anchor.lat, anchor.lon, 200.0, np.zeros(3), np.eye(3))
    setup = Setup(anchor, rot_z(np.pi / 2) @ rot_x(0.0), np.zeros(3), st, np.radians([0.1, 0.1, 0.5]))
    C_wc, p_w, _ = _camera_pose_w(st, setup)
    X = p_w + np.array([[30.0, 20.0, -200.0], [-25.0, 30.0, -200.0], [-30.0, -20.0, -200.0], [20.0, -35.0, -200.0]])
    Xc = (X - p_w) @ C_wc
    assert np.all(Xc[:, 2] > 0)
    f = 2000.0
    shape = np.array([0.1, 3.0, 0.2, 0.1]) / f
    imgs = Images(np.array([0.0]), [Xc[:, :2] / Xc[:, 2:3]], [X], f, [shape])
    P = np.diag([0.5**2] * 3 + [0.1**2] * 3 + [1e-6] * 3 + [1e-4] * 3 + [1e-10] * 3)
    for limit, want in ((1.0, 3), (1e9, 4)):
        cfg = NavConfig(marker_shape_px=limit)
        rec = {}
        sig_n = cfg.sigma_landmark_px / f
        z3 = np.zeros(3)
        _vision_update(st, P, z3, z3, 0.0, 0.0, z3, 0, FixContext(imgs, setup, "dop", cfg, sig_n, None), rec)
        assert rec["landmarks"] == want and rec["landmarks_misshapen"] == 4 - want
        assert rec["updated"]


def test_observation_matrix_matches_central_differences(rng):
    C_nb = C_nb_from_rpy(np.radians([3.0, -2.0, 40.0]))
    C_bc = np.eye(3)
    D = np.column_stack([rng.uniform(-150, 150, (5, 2)), rng.uniform(250, 320, 5)])  # landmarks below
    from scenegen.geometry.axes import C_cv

    def uv(C_nb_, delta):
        d_v = delta @ ((C_bc @ C_cv).T @ C_nb_.T).T
        return (d_v[:, 1:] / d_v[:, :1]).ravel()

    H = observation_matrix(C_nb, C_bc, D, 1.0)
    h = 1e-6
    for j in range(3):  # camera position (NED): delta = landmark - camera
        e = np.zeros(3)
        e[j] = h
        fd = (uv(C_nb, D - e) - uv(C_nb, D + e)) / (2 * h)
        np.testing.assert_allclose(H[:, j], fd, rtol=1e-6, atol=1e-9)
    from estimators.nav.strapdown import exp_so3

    for j in range(3):  # psi: C_nb_ins = (I - [psi x]) C_nb
        e = np.zeros(3)
        e[j] = h
        fd = (uv(exp_so3(-e) @ C_nb, D) - uv(exp_so3(e) @ C_nb, D)) / (2 * h)
        np.testing.assert_allclose(H[:, 3 + j], fd, rtol=1e-6, atol=1e-9)


def test_H23_maps_attitude_errors_to_euler_errors():
    rpy = np.radians([5.0, -12.0, 130.0])
    C = C_nb_from_rpy(rpy)
    h = 1e-7
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        d = (rpy_from_C_nb((np.eye(3) - _sk(e)) @ C) - rpy_from_C_nb((np.eye(3) + _sk(e)) @ C)) / (2 * h)
        np.testing.assert_allclose(H23(rpy)[:, j], d, atol=1e-6)


def _sk(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _hand_H(x, y, H):
    """Level nadir camera heading north at height H, landmark at (x, y) north/east: derived on paper."""
    k = 1.0 / H
    return np.array(
        [
            [-k, 0.0, k * x / H, -k * x * y / H, k * (x * x / H + H), -k * y],
            [0.0, -k, k * y / H, -k * (y * y / H + H), k * x * y / H, k * x],
        ]
    )


def test_dop_of_a_symmetric_layout_matches_the_hand_derivation_and_grows_as_the_paper_says():
    a, H = 100.0, 300.0
    pts = [(a, 0.0), (-a, 0.0), (0.0, a), (0.0, -a)]
    D = np.array([[x, y, H] for x, y in pts])
    Hm = observation_matrix(np.eye(3), np.eye(3), D, 1.0)
    np.testing.assert_allclose(Hm, np.vstack([_hand_H(x, y, H) for x, y in pts]), rtol=1e-12, atol=1e-15)
    d0 = dop(Hm)
    Hh = np.vstack([_hand_H(x, y, H) for x, y in pts])
    assert d0[0] == pytest.approx(math.sqrt(np.trace(np.linalg.inv(Hh.T @ Hh))), rel=1e-9)
    # farther away (higher) and closer together: larger DOP
    d_far = dop(observation_matrix(np.eye(3), np.eye(3), D * [1, 1, 2], 1.0))
    d_close = dop(observation_matrix(np.eye(3), np.eye(3), D * [0.5, 0.5, 1], 1.0))
    assert d_far[0] > d0[0] and d_far[1] > d0[1]
    assert d_close[0] > d0[0] and d_close[2] > d0[2]


def test_diagonal_intersection_is_projective():
    sq = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float)
    Hm = np.array([[1.1, 0.2, 3.0], [-0.1, 0.9, 1.0], [0.05, 0.02, 1.0]])
    p = np.c_[sq[0], np.ones(4)] @ Hm.T
    quad = (p[:, :2] / p[:, 2:])[None]
    c = np.array([1.0, 1.0, 1.0]) @ Hm.T
    np.testing.assert_allclose(diagonal_intersection(quad)[0], c[:2] / c[2], atol=1e-12)


def _simulated_flight(stamp_lag_s: float = 0.0, readout_s: float = 0.0):
    """ci-nav-clean at 2 Hz: its IMU data, landmark images from the true camera (noise of the
    filter's sigma, 0.25 px) stamped ``stamp_lag_s`` before their exposure, the setup, the
    filter's settings and the truth. With ``readout_s`` the camera is a top-down rolling
    shutter: each landmark where its own row's pose projects it (scenegen.geometry.rolling, the
    true motion), its row time in the images' ``dt_s``."""
    s = scenario.with_overrides("ci-nav-clean", {"flight": {"frame_rate_hz": 2.0}})
    plan = make_plan(s)
    files = metadata_files(plan)
    imu = np.loadtxt(io.BytesIO(files["imu/data.csv"]), delimiter=",", comments="#")
    errs = __import__("json").loads(files["imu/errors.json"])
    it = errs["initial_truth"]
    init = NavState(
        math.radians(it["lat_deg"]), math.radians(it["lon_deg"]), it["h_m"], np.array(it["vel_n_mps"]),
        C_nb_from_rpy(np.radians(errs["initial_ins_rpy_n_deg"])),
    )  # fmt: skip
    rng = np.random.default_rng(7)
    # landmarks on the ground around the path, seen by the true camera, noise of the filter's sigma
    cam = plan.camera
    X_all = np.column_stack([rng.uniform(-80, 80, (60, 2)), np.zeros(60)])
    xy_n, X_w, dts = [], [], []
    rs = replace(cam, readout_s=readout_s, readout="top-down") if readout_s else None
    for k in range(len(plan.C_wc)):
        Xc = (X_all - plan.pos_w[k]) @ plan.C_wc[k]
        xy = Xc[:, :2] / Xc[:, 2:3]
        if rs is not None:  # the pixel of each landmark's own row, back to an undistorted ray
            _, _, vel, om = plan.camera_at(float(plan.flight.exposure_t[k]))
            uv_rs = rolling.project_w(rs, plan.C_wc[k], plan.pos_w[k], vel, om, X_all)
            xy = rays_c(rs, np.nan_to_num(uv_rs))[:, :2]
        uv = xy * cam.f_px + [cam.cx_px, cam.cy_px]
        vis = (Xc[:, 2] > 0) & (uv[:, 0] > 0) & (uv[:, 0] < cam.width_px) & (uv[:, 1] > 0) & (uv[:, 1] < cam.height_px)
        xy_n.append(xy[vis] + rng.normal(0, 0.25 / cam.f_px, (vis.sum(), 2)))
        X_w.append(X_all[vis])
        if rs is not None:
            dts.append(rolling.timing_of(rs).dt_s(uv_rs[vis]))
    images = Images(plan.flight.exposure_t - stamp_lag_s, xy_n, X_w, cam.f_px, dt_s=dts if rs is not None else None)
    setup = Setup(plan.anchor, plan.C_bc, np.zeros(3), init, np.radians(errs["spec"]["align_sigma_deg"]))
    sp = errs["spec"]
    cfg = NavConfig(
        sigma_landmark_px=0.25, r_model="dop", accel_bias_sigma_mps2=sp["accel_bias_mg"] * 9.80665e-3,
        gyro_bias_sigma_radps=math.radians(sp["gyro_bias_dph"]) / 3600, accel_vrw=sp["accel_vrw_mps_rthr"] / 60,
        gyro_arw=math.radians(sp["gyro_arw_deg_rthr"]) / 60,
    )  # fmt: skip
    lines = files["truth/trajectory.csv"].decode().splitlines()
    col = {h: i for i, h in enumerate(lines[0].split(","))}
    tr = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    return imu, images, setup, cfg, files, tr, col


def _nav_errors(log, images, tr, col):
    """The filter's 9 state errors at the images' stamps against the truth."""
    idx = np.searchsorted(tr[:, 0], images.t_s - 1e-9)
    return np.array(
        [
            em.state_error(
                NavState(log.lat[j], log.lon[j], log.h[j], log.vel_n[j], C_nb_from_rpy(log.rpy[j])), _state(tr, col, i)
            )
            for j, i in enumerate(idx)
        ]
    )


def test_filter_is_consistent_on_a_seeded_simulation():
    """Simulated IMU errors and landmark images from the truth: normalised errors near 1."""
    imu, images, setup, cfg, files, tr, col = _simulated_flight()
    log = run(imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], images, setup, "dop", cfg)
    e = _nav_errors(log, images, tr, col)
    upd = np.array([r["updated"] for r in log.epochs])
    assert upd.mean() > 0.8
    z = e[10:] / log.sigma[10:, :9]
    rms = np.sqrt(np.mean(z**2, axis=0))
    # N, E, vN, vE and the attitude within [0.7, 1.5]; the down axis is conservative by design of the
    # paper's R = (sigma PDOP)^2 / 3 per axis: a nadir fix is better in height than that split says
    assert np.all((rms[[0, 1, 3, 4, 6, 7, 8]] > 0.7) & (rms[[0, 1, 3, 4, 6, 7, 8]] < 1.5)), rms
    assert 0.2 < rms[2] < 1.5 and 0.2 < rms[5] < 1.5, rms
    nis = np.array([r["nis"] for r in log.epochs if r["updated"]])
    assert 1.0 < nis.mean() < 12.0 and np.percentile(nis, 99) < 60
    # with the fix's full covariance as R (the default) every state is consistent, the down axis too

    assert NavConfig().r_model == "covariance"

    log2 = run(imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], images, setup, "dop", replace(cfg, r_model="covariance"))
    e2 = _nav_errors(log2, images, tr, col)
    rms2 = np.sqrt(np.mean((e2[10:] / log2.sigma[10:, :9]) ** 2, axis=0))
    assert np.all((rms2 > 0.6) & (rms2 < 1.5)), rms2
    # the time-offset state off is the 15-state filter; on, with no offset, it finds none
    assert log2.time_offset_s is None
    log3 = run(imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], images, setup, "dop", replace(cfg, time_offset=True))
    assert abs(log3.time_offset_s[-1]) < 3 * log3.time_offset_sigma_s[-1] < 3e-3


def test_the_filter_recovers_a_planted_camera_imu_time_offset_within_its_sigma():
    """Images stamped 32.5 ms before their exposure (a trigger latency): the 15-state filter loses
    fixes to its gates and is off by the along-track lag (0.24 m at 8 m/s); with the time offset in the
    state (nav.time_offset) the estimate converges to 32.5 ms within 3 sigma and the position error
    of the converged half equals the one of a run without the lag."""

    lag = 0.0325  # off the IMU's 10 ms grid: the state is carried on to the stamp first
    imu, images, setup, cfg, _, tr, col = _simulated_flight(lag)
    args = (imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], images, setup, "dop")
    off = run(*args, cfg)
    on = run(*args, replace(cfg, time_offset=True))
    half = len(images.t_s) // 2

    def pos_rmse(log, imgs):
        e = _nav_errors(log, imgs, tr, col)[half:, :3]
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))

    td, sd = on.time_offset_s[-1], on.time_offset_sigma_s[-1]
    assert abs(td - lag) < 3 * sd and sd < 1e-3, (td, sd)
    fixes = [np.mean([r["updated"] for r in log.epochs]) for log in (off, on)]
    assert fixes[1] > fixes[0] + 0.2, fixes
    imu0, images0, *_ = _simulated_flight(0.0)
    base = run(imu0[:, 0] * 1e-9, imu0[:, 4:7], imu0[:, 1:4], images0, setup, "dop", cfg)
    r_off, r_on, r_base = pos_rmse(off, images), pos_rmse(on, images), pos_rmse(base, images0)
    assert r_on < 1.5 * r_base + 0.01 and r_off > 2 * r_on, (r_off, r_on, r_base)


def test_uavbench_nav_on_a_rendered_flight(tiny_nav_dataset):
    from benchmarks.nav import run_nav

    d, lm = tiny_nav_dataset
    assert lm["landmark_detections"] > 0 and lm["landmark_corner_error_px"]["median"] < 0.5
    s = run_nav(d.root, seeds=2)
    m = s["modes"]
    assert s["epochs"]["with_fix"] >= 0.5 * s["epochs"]["images"]
    assert m["with_dop"]["seed0"]["position_rmse_m"] < 0.1 * m["ins_only"]["seed0"]["position_rmse_m"]
    assert m["with_dop"]["seed0"]["position_rmse_m"] < 2.0
    assert len(m["with_dop"]["position_rmse_m_over_seeds"]) == 2
    sig = s["landmark_sigma"]  # the rendered detections' own sigma0, near the truth-measured 0.06 px
    assert sig["source"] == "estimated" and sig["dof"] >= 20 and 0.02 < sig["sigma_px"] < 0.2
    for f in ("summary.json", "report.md", "with_dop_tum.txt", "ins_only_tum.txt", "with_dop_epochs.csv"):
        assert (d.root / "nav" / f).is_file()
    from scenegen.io.interchange import read_tum

    t, p, _ = read_tum(d.root / "nav" / "with_dop_tum.txt")
    assert len(t) == s["epochs"]["images"] and np.all(np.isfinite(p))


def test_the_landmark_gate_matches_a_monte_carlo_of_the_predicted_pose(rng):
    """The gate's innovation covariance (central differences through the projection) against an
    independent construction: true poses drawn from the covariance, their exact projections plus
    detection noise; at the 99 % gate about 99 % of them pass, and a wrong landmark does not."""
    from scipy.stats import chi2

    from estimators.nav.filter import _camera_pose_w, prediction_gate

    plan = make_plan(scenario.load("ci-nav-clean"))
    files = metadata_files(plan)
    it = __import__("json").loads(files["imu/errors.json"])["initial_truth"]
    C_nb = C_nb_from_rpy([0.02, -0.01, 0.7])
    st = NavState(math.radians(it["lat_deg"]), math.radians(it["lon_deg"]), it["h_m"], np.zeros(3), C_nb)
    setup = Setup(plan.anchor, plan.C_bc, np.array([0.1, 0.0, 0.2]), st, np.radians([1.0, 1.0, 2.0]))
    C_wc, p_w, _ = _camera_pose_w(st, setup)
    # landmarks on the ground inside the view
    xy_c = rng.uniform(-0.3, 0.3, (8, 2))
    d_w = np.c_[xy_c, np.ones(8)] @ C_wc.T
    X = p_w + d_w * ((0.0 - p_w[2]) / d_w[:, 2:3])
    A = rng.normal(size=(15, 30))
    C = A @ A.T / 30  # a random correlation structure (full rank)
    sd = np.array([0.5] * 3 + [0.1] * 3 + [0.003] * 3 + [0.01] * 6)  # m, m/s, rad, biases
    P = C / np.sqrt(np.outer(np.diag(C), np.diag(C))) * np.outer(sd, sd)
    sig_n = 0.2 / 3000
    limit = chi2.ppf(0.99, 2)
    L = np.linalg.cholesky(P[:9, :9])
    passed = []
    for _ in range(400):
        true = em.perturb(st, L @ rng.normal(size=9))
        Ct, pt, _ = _camera_pose_w(true, setup)
        Xc = (X - pt) @ Ct
        xy = Xc[:, :2] / Xc[:, 2:3] + rng.normal(0, sig_n, (len(X), 2))
        passed.append(prediction_gate(st, P, setup, X, xy, sig_n, limit))
    frac = np.mean(passed)
    assert 0.975 <= frac <= 0.998, frac
    # a landmark detected at another marker's place is gated, the others pass
    Xc = (X - p_w) @ C_wc
    xy = Xc[:, :2] / Xc[:, 2:3]
    xy[3] = xy[5]
    ok = prediction_gate(st, P, setup, X, xy, sig_n, chi2.ppf(0.9999, 2))
    assert not ok[3] and ok[[0, 1, 2, 4, 6, 7]].all()


def test_a_rolling_shutter_camera_is_navigated_with_each_landmark_at_its_row_time():
    """Landmark images of a 33 ms top-down rolling shutter (each landmark where its own row's
    pose, the true motion, projects it; +-16.5 ms at 8 m/s is +-13 cm): taken at the image's time
    the filter's gates drop most fixes and its position is off by metres; with each landmark moved
    back from its row's time by the INS's own motion (nav.rolling_shutter) the converged half's
    position RMSE is the global-shutter flight's."""
    imu, images, setup, cfg, _, tr, col = _simulated_flight(readout_s=0.033)
    args = (imu[:, 0] * 1e-9, imu[:, 4:7], imu[:, 1:4], images, setup, "dop")
    off = run(*args, cfg)
    on = run(*args, replace(cfg, rolling_shutter=True))
    imu0, images0, *_ = _simulated_flight()
    base = run(imu0[:, 0] * 1e-9, imu0[:, 4:7], imu0[:, 1:4], images0, setup, "dop", cfg)
    half = len(images.t_s) // 2

    def pos_rmse(log, imgs):
        e = _nav_errors(log, imgs, tr, col)[half:, :3]
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))

    r_off, r_on, r_base = pos_rmse(off, images), pos_rmse(on, images), pos_rmse(base, images0)
    assert r_on < 1.5 * r_base + 0.01 and r_off > 3 * r_on, (r_off, r_on, r_base)
    fixes = [np.mean([r["updated"] for r in log.epochs]) for log in (off, on)]
    assert fixes[1] > fixes[0] + 0.3, fixes
    assert max(np.abs(d).max() for d in images.dt_s if len(d)) > 0.015  # the rows span the readout


def test_the_landmark_sigma_of_a_rolling_shutter_flight_takes_the_rows_times():
    """The resections' sigma0 of the 33 ms rolling-shutter flight (detection noise 0.25 px): the
    rows' motion pooled as noise without their times (2.3x), the detection noise within 15 % with
    them (each image's motion from its neighbours' resections, no INS; 2 Hz puts them 0.5 s
    apart, in the figure-eight's turns; the rendered 5 Hz ci-nav-rs: 6 % over ci-nav-clean's)."""
    _, images, *_ = _simulated_flight(readout_s=0.033)
    plain = sigma_from_resections(images, 1.0, 3.0)
    rows = sigma_from_resections(images, 1.0, 3.0, rolling=True)
    assert abs(rows.sigma_px / 0.25 - 1) < 0.15 and plain.sigma_px > 1.5 * rows.sigma_px, (plain, rows)
