"""``uavbench peer gtsam-nav DIR``: GTSAM's IMU preintegration on our IMU with our vision
fixes, solved causally (iSAM2) and as a full smoother, scored by our Table-3 metrics beside
our filter.

Inputs, the same as our filter's draw 0: the dataset's IMU (``imu/data.csv``, body frame FRD),
the aligned initial state with its sigmas, the IMU's bias and noise figures of the dataset's
spec, and the vision fixes **our** with-DOP run took (the resection's body position and roll,
pitch, yaw with the covariance it used, after its gates). The graph: one node (pose, velocity,
bias) per image epoch; ``PreintegratedCombinedMeasurements`` and a ``CombinedImuFactor``
between consecutive epochs; priors on the first node from the alignment; each fix a
``PriorFactorPose3`` with its covariance carried into the pose's tangent space (body-frame
rotation and translation; the Euler-angle part through the numerical derivative of the body
rotation vector by roll, pitch and yaw).

GTSAM's navigation frame is flat: here the map frame w (ENU at the anchor) with constant
gravity (WGS-84 normal gravity at the anchor, straight down w's z) and the earth rate in w as
``omegaCoriolis``. What that leaves out against our mechanisation (NED at the vehicle on the
ellipsoid): the transport rate (speed / earth radius: 1.6e-6 rad/s at 10 m/s), the turn of
the vertical across the flight (distance / earth radius: 4.7e-5 rad, a horizontal gravity
error of 0.46 mm/s^2, 300 m from the anchor) and the change of gravity with height (3.1e-6
m/s^2 per m). The report prints them for the flight. Our biases are random constants;
GTSAM's combined factor needs a bias walk: it gets one of 1e-5 (accelerometer, m/s^2 per
sqrt(s)) and 1e-7 (gyro, rad/s per sqrt(s)), far below what the flight could tell apart.

Rows: ours (with DOP), GTSAM causal (iSAM2: each epoch's estimate from the data up to it: a
filter's answer), GTSAM smoother (the batch optimum of the whole graph: every epoch from all
the data: **not** a filter; it is labelled so).
"""

from __future__ import annotations

import time

import numpy as np

from scenegen.errors import UavBenchError
from scenegen.geometry.earth import RATE, ecef_from_lla, normal_gravity
from scenegen.geometry.rotations import C_nb_from_rpy, rotvec_log, rpy_from_C_nb
from scenegen.io import dataset as ds

from .at_peers import dist_version
from .nav_peers import (
    common_summary,
    difference_to_ours_ins,
    nav_case,
    rows_table,
    scored,
    scored_log,
    taken_fixes,
    write_peer,
)

OUT = "peers/gtsam-nav"
# the combined factor's bias walk, for our random-constant biases: over a 67 s flight 8e-5 m/s^2
# and 8e-7 rad/s (0.17 deg/h), against bias sigmas of 5 mg and 100 deg/h; 100 times less left
# GTSAM's linear systems indeterminate (iSAM2: "Indeterminate linear system ... b0")
BIAS_WALK_ACC = 1e-5  # m/s^2 per sqrt(s)
BIAS_WALK_GYRO = 1e-7  # rad/s per sqrt(s)
# GTSAM integrates each step at the attitude of its start (first order): with one step per
# 100 Hz sample, a 30 deg/s turn tilts the specific force by 2.6 mrad over a step; the rates
# (linear between samples, as our trapezoid and pyins's coning/sculling assume) are fed in
# this many sub-steps
SUBSTEPS = 16


def _gtsam():
    try:
        import gtsam
    except ImportError:
        raise UavBenchError(
            "uavbench peer gtsam-nav: needs GTSAM (pip install 'uavbench[gtsam]', or pip install gtsam)"
        ) from None
    return gtsam


def body_rotation_by_rpy(rpy: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """d(theta_b) / d(roll, pitch, yaw) at ``rpy`` (rad), ``(3, 3)``: ``theta_b`` the body-frame
    rotation vector of GTSAM's Pose3 tangent, ``C(rpy + d) = C(rpy) Exp(theta_b)``."""
    C = C_nb_from_rpy(rpy)
    J = np.zeros((3, 3))
    for c in range(3):
        d = np.zeros(3)
        d[c] = h
        J[:, c] = (rotvec_log(C.T @ C_nb_from_rpy(rpy + d)) - rotvec_log(C.T @ C_nb_from_rpy(rpy - d))) / (2 * h)
    return J


def pose_covariance(R_fix: np.ndarray, rpy: np.ndarray, C_wb: np.ndarray, C_wn: np.ndarray) -> np.ndarray:
    """A fix's covariance (NED position m^2, roll pitch yaw rad^2) in GTSAM's Pose3 tangent
    (body-frame rotation, then body-frame translation)."""
    J = np.zeros((6, 6))
    J[:3, 3:] = body_rotation_by_rpy(rpy)
    J[3:, :3] = C_wb.T @ C_wn
    return J @ R_fix @ J.T


def _state_w(anchor, lla, rpy, vel_n=None):
    """Position in w, C_wb and velocity in w of a navigation state (lla rad/m, rpy rad)."""
    p = anchor.w_from_ecef(ecef_from_lla(np.asarray(lla, float)))
    C_wn = anchor.C_wn(np.asarray(lla, float))
    C_wb = C_wn @ C_nb_from_rpy(np.asarray(rpy, float))
    v = None if vel_n is None else C_wn @ np.asarray(vel_n, float)
    return p, C_wb, C_wn, v


def _lla_rpy(anchor, pose):
    p = np.asarray(pose.translation())
    lla = anchor.lla_from_w(p)
    C_nb = anchor.C_wn(lla).T @ pose.rotation().matrix()
    return lla, rpy_from_C_nb(C_nb)


def gtsam_nav(t, f_b, w_b, img_t, setup, cfg, fixes: dict) -> dict:
    """The causal (iSAM2) and smoothed estimates at the image times ``img_t``. ``fixes``: image
    index -> ``(lla, rpy, R)`` (rad, m; rad; the 6 x 6 covariance). Returns lat, lon, h, rpy
    per epoch for both, for GTSAM's INS only (the initial state predicted through the
    preintegrated IMU) and the solve times."""
    gtsam = _gtsam()
    X, V, B = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.V, gtsam.symbol_shorthand.B
    anchor = setup.anchor
    g = float(normal_gravity(anchor.lat, anchor.h))
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(g)
    params.setAccelerometerCovariance(np.eye(3) * cfg.accel_vrw**2)
    params.setGyroscopeCovariance(np.eye(3) * cfg.gyro_arw**2)
    params.setIntegrationCovariance(np.eye(3) * 1e-10)
    params.setBiasAccCovariance(np.eye(3) * BIAS_WALK_ACC**2)
    params.setBiasOmegaCovariance(np.eye(3) * BIAS_WALK_GYRO**2)
    params.setOmegaCoriolis(anchor.C_ew.T @ np.array([0.0, 0.0, RATE]))
    st = setup.init
    rpy0 = rpy_from_C_nb(st.C_nb)
    p0, C0, Cwn0, v0 = _state_w(anchor, [st.lat, st.lon, st.h], rpy0, st.vel_n)
    pose0 = gtsam.Pose3(gtsam.Rot3(C0), p0)
    bias0 = gtsam.imuBias.ConstantBias()
    P0 = np.diag([cfg.init_sigma_pos_m**2] * 3 + list(np.asarray(setup.init_sigma_att_rad) ** 2))
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(X(0), pose0, gtsam.noiseModel.Gaussian.Covariance(
        pose_covariance(P0, rpy0, C0, Cwn0))))  # fmt: skip
    graph.add(gtsam.PriorFactorVector(V(0), v0, gtsam.noiseModel.Isotropic.Sigma(3, cfg.init_sigma_vel_mps)))
    graph.add(gtsam.PriorFactorConstantBias(B(0), bias0, gtsam.noiseModel.Diagonal.Sigmas(
        np.r_[[cfg.accel_bias_sigma_mps2] * 3, [cfg.gyro_bias_sigma_radps] * 3])))  # fmt: skip
    values = gtsam.Values()
    values.insert(X(0), pose0)
    values.insert(V(0), v0)
    values.insert(B(0), bias0)

    def add_fix(graph, k):
        if k not in fixes:
            return
        lla, rpy, R = fixes[k]
        p, C, Cwn, _ = _state_w(anchor, lla, rpy)
        noise = gtsam.noiseModel.Gaussian.Covariance(pose_covariance(R, rpy, C, Cwn))
        graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(gtsam.Rot3(C), p), noise))

    add_fix(graph, 0)
    ip = gtsam.ISAM2Params()
    ip.setFactorization("QR")  # Cholesky found the bias block indeterminate (strong IMU factors, weak bias priors)
    ip.relinearizeSkip = 1  # relinearise at every update (default: every 10th): each epoch's estimate is
    ip.setRelinearizeThreshold(1e-3)  # the optimum of the graph so far, not a stale linearisation
    isam = gtsam.ISAM2(ip)
    m = len(img_t)
    causal = np.zeros((m, 6))
    full = gtsam.NonlinearFactorGraph()
    full.push_back(graph)
    t0 = time.perf_counter()
    isam.update(graph, values)
    est = isam.calculateEstimate()
    lla, rpy = _lla_rpy(anchor, est.atPose3(X(0)))
    causal[0] = np.r_[lla, rpy]
    idx = np.searchsorted(t, img_t - 1e-9)

    def integrate(pim, i):
        h = float(t[i + 1] - t[i]) / SUBSTEPS
        for j in range(SUBSTEPS):  # the rates linear over the sample interval, at sub-step midpoints
            a = (j + 0.5) / SUBSTEPS
            pim.integrateMeasurement((1 - a) * f_b[i] + a * f_b[i + 1], (1 - a) * w_b[i] + a * w_b[i + 1], h)

    nav = gtsam.NavState(est.atPose3(X(0)), est.atVector(V(0)))
    bias = est.atConstantBias(B(0))
    for k in range(1, m):
        pim = gtsam.PreintegratedCombinedMeasurements(params, bias)
        for i in range(idx[k - 1], idx[k]):
            integrate(pim, i)
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.CombinedImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(k - 1), B(k), pim))
        add_fix(graph, k)
        pred = pim.predict(nav, bias)
        values = gtsam.Values()
        values.insert(X(k), pred.pose())
        values.insert(V(k), pred.velocity())
        values.insert(B(k), bias)
        isam.update(graph, values)
        full.push_back(graph)
        est = isam.calculateEstimate()
        nav = gtsam.NavState(est.atPose3(X(k)), est.atVector(V(k)))
        bias = est.atConstantBias(B(k))
        lla, rpy = _lla_rpy(anchor, est.atPose3(X(k)))
        causal[k] = np.r_[lla, rpy]
    causal_s = time.perf_counter() - t0
    # INS only: the initial state predicted through the IMU alone (GTSAM's mechanisation)
    t2 = time.perf_counter()
    pim = gtsam.PreintegratedCombinedMeasurements(params, bias0)
    nav0 = gtsam.NavState(pose0, v0)
    ins = np.zeros((m, 6))
    for k in range(m):
        if k:
            for i in range(idx[k - 1], idx[k]):
                integrate(pim, i)
        lla, rpy = _lla_rpy(anchor, pim.predict(nav0, bias0).pose())
        ins[k] = np.r_[lla, rpy]
    ins_s = time.perf_counter() - t2
    t1 = time.perf_counter()
    lm = gtsam.LevenbergMarquardtOptimizer(full, est, gtsam.LevenbergMarquardtParams())
    sm = lm.optimize()
    smoother_s = time.perf_counter() - t1
    smooth = np.zeros((m, 6))
    for k in range(m):
        lla, rpy = _lla_rpy(anchor, sm.atPose3(X(k)))
        smooth[k] = np.r_[lla, rpy]
    return {"causal": causal, "smoother": smooth, "ins_only": ins, "causal_s": causal_s, "smoother_s": smoother_s,
            "ins_only_s": ins_s}  # fmt: skip


def flat_earth_terms(d: ds.Dataset, setup) -> dict:
    """What GTSAM's flat frame leaves out on this flight: the largest transport rate, turn of
    the vertical and gravity change with height (from the true trajectory)."""
    from benchmarks.nav import truth_of

    _, lla, vel, _ = truth_of(d)
    R = 6.371e6
    p = setup.anchor.w_from_ecef(ecef_from_lla(lla))
    dist = np.hypot(p[:, 0], p[:, 1])
    return {
        "transport_rate_radps_max": float(np.max(np.hypot(vel[:, 0], vel[:, 1])) / R),
        "vertical_turn_rad_max": float(dist.max() / R),
        "horizontal_gravity_error_mps2_max": float(dist.max() / R * normal_gravity(setup.anchor.lat, setup.anchor.h)),
        "gravity_change_mps2_max": float(3.086e-6 * np.max(np.abs(lla[:, 2] - setup.anchor.h))),
    }


def run_gtsam_nav(root, cfg_over: dict | None = None, progress=None) -> dict:
    """Ours and GTSAM (module docstring) on a dataset with landmark detections; writes and
    returns the summary."""
    say = progress or (lambda m: None)
    say(f"gtsam-nav: {root}: our filter (with DOP, INS only)")
    c = nav_case(root, cfg_over)
    fixes = taken_fixes(c.ours)
    say(f"gtsam-nav: {len(c.t)} IMU samples, {len(fixes)} fixes; iSAM2 epoch by epoch, then the full smoother")
    g = gtsam_nav(c.t, c.f_b, c.w_b, c.images.t_s, c.setup, c.cfg, fixes)
    rows = {"ours_with_dop": scored_log(c, c.ours)}
    for key in ("causal", "smoother", "ins_only"):
        a = g[key]
        rows[f"gtsam_{key}"] = scored(c, a[:, 0], a[:, 1], a[:, 2], a[:, 3:], g[f"{key}_s"])
    rows["ours_ins_only"] = scored_log(c, c.ours_ins)
    a = g["ins_only"]
    gap = difference_to_ours_ins(c, a[:, 0], a[:, 1], a[:, 2], a[:, 3:])
    summary = {
        **common_summary(c, "uavbench-peer-gtsam-nav", {"gtsam": dist_version("gtsam")}, len(fixes)),
        "rows": rows,
        "flat_earth_left_out": flat_earth_terms(c.d, c.setup),
        # INS only, GTSAM's flat mechanisation minus ours (on the ellipsoid) at the image times
        "ins_only_difference_max": {
            "north_m": float(np.max(np.abs(gap[:, 0]))),
            "east_m": float(np.max(np.abs(gap[:, 1]))),
            "down_m": float(np.max(np.abs(gap[:, 2]))),
            "attitude_deg": float(np.max(np.abs(gap[:, 3:]))),
        },
        "substeps_per_imu_sample": SUBSTEPS,
    }
    return write_peer(c, OUT, summary, report)


LABELS = {
    "ours_with_dop": "ours, with DOP (filter)",
    "gtsam_causal": "GTSAM iSAM2, causal (filter)",
    "gtsam_smoother": "GTSAM, full smoother (not a filter)",
    "ours_ins_only": "ours, INS only",
    "gtsam_ins_only": "GTSAM, INS only (flat frame)",
}


def report(s: dict) -> str:
    fe = s["flat_earth_left_out"]
    lines = [
        f"# GTSAM {s['gtsam']} on our IMU and our vision fixes (draw 0)",
        "",
        f"{s['imu_samples']} IMU samples, {s['images']} images, {s['fixes']} vision fixes (those our with-DOP run "
        f"took, with the covariance it used; landmark sigma {s['landmark_sigma']['sigma_px']:.4f} px). Errors at "
        "the image times against the truth (paper B, Table 3). The smoother estimates every epoch from all the "
        "data: it is not a filter.",
        "",
    ]
    lines += rows_table(s, LABELS)
    lines += [
        "",
        "N E D in m, angles in deg. GTSAM's flat navigation frame (w, constant gravity, the earth rate as "
        f"omegaCoriolis) leaves out on this flight: transport rate up to {fe['transport_rate_radps_max']:.2e} rad/s, "
        f"turn of the vertical up to {fe['vertical_turn_rad_max']:.2e} rad (horizontal gravity error "
        f"{fe['horizontal_gravity_error_mps2_max']:.2e} m/s^2), gravity change with height up to "
        f"{fe['gravity_change_mps2_max']:.2e} m/s^2. What it costs, INS only: GTSAM's flat mechanisation differs "
        f"from ours at most by {s['ins_only_difference_max']['north_m']:.3f} m N, "
        f"{s['ins_only_difference_max']['east_m']:.3f} m E, {s['ins_only_difference_max']['down_m']:.3f} m D and "
        f"{s['ins_only_difference_max']['attitude_deg']:.4f} deg over the flight. Each IMU sample interval is "
        f"integrated in {s['substeps_per_imu_sample']} sub-steps (GTSAM integrates a step at its start attitude).",
        f"Wall time {s['wall_s']:.1f} s.",
    ]
    return "\n".join(lines) + "\n"
