"""INS-only and INS/vision navigation (paper B, section III).

:func:`run` mechanises the IMU (:mod:`.strapdown`) and, unless ``mode == "ins"``, runs
the 15-state error-state Kalman filter with feedback: the covariance is propagated with
F of :mod:`.errormodel` every ``cov_every`` IMU samples and at every image; at an image
with >= 3 landmarks within the visible range the landmark resection gives position and
attitude; ``z = INS - vision`` (NED position in m, Euler angles in rad, eq. 20) updates
the filter with ``H = [[I 0 0 0 0], [0 0 H23 0 0]]`` (eqs. 21-22); ``R`` comes from the
landmarks' PDOP and ADOP at the corrected INS state (``mode == "dop"``) or is constant
(``mode == "const"``); the estimated errors are fed back and the error state reset.
Images with fewer landmarks only propagate. Each fix is compared with the state carried from
the IMU sample to the image's stamp; the rig's timing (:mod:`.timing`) optionally adds the
camera-IMU time offset as a 16th state (``nav.time_offset``), the trigger's jitter to ``R``
(``nav.time_jitter_ms``) and a rolling shutter's row times (``nav.rolling_shutter``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from scenegen.geometry.earth import ecef_from_lla
from scenegen.geometry.rotations import rpy_from_C_nb

from . import errormodel as em
from . import kalman, timing
from .strapdown import NavState, _radii, step
from .vision import VisionError, dop, observation_matrix, robust_resect


@dataclass(frozen=True)
class NavConfig:
    """Filter settings (TOML section ``[nav]``; unknown keys are rejected)."""

    # landmark-centre detection sigma (px, per axis): the RMS of the centre errors (where the
    # diagonals of the detected corners meet) of the detections that pass the shape check below,
    # pooled over ci-nav (0.069 px, 1,528 detections) and paper-b-figure8-2hz (0.055 px, 1,728):
    # 0.062 px (benchmarks/perf/landmark_shape.py). Over all detections: 0.16 and 0.11 px, a
    # heavy tail of markers cut by the image border that the shape check removes
    sigma_landmark_px: float = 0.06
    # "estimated": benchmarks.nav sets sigma_landmark_px, once per dataset, to the sigma0 of the
    # flight's own resections (vision.sigma_from_resections: the redundancy of images with >= 4
    # landmarks, no truth, no INS), unless they have fewer than min_sigma_dof degrees of freedom
    # (then sigma_landmark_px as given); "fixed": sigma_landmark_px as given. The filter itself
    # always uses sigma_landmark_px.
    sigma_landmark: str = "estimated"
    min_sigma_dof: int = 20
    # a detection whose four corners are farther than this from the image of the surveyed square
    # (root sum of squares over the corners, px, at the best pose of that marker alone) is
    # dropped: 1.07 px is the 99.99 % quantile of chi-square(2) for independent corner errors of
    # 0.25 px (the corners' RMS error); a corner moved by d px gives d / 2 to d
    marker_shape_px: float = 1.0
    visible_range_m: float = 500.0  # landmarks farther from the camera are ignored (m)
    min_landmarks: int = 3  # fewer: time update only
    cov_every: int = 10  # propagate the covariance every this many IMU samples
    outlier_px: float = 3.0  # a landmark farther than this from the robust pose is a wrong detection (px)
    # reject a vision update whose NIS exceeds this chi-square(6) quantile (1: off). Measured on
    # ci-nav over 10 draws (benchmarks/perf/nav_outliers.py): with 10 % of the marker detections
    # corrupted the with-DOP RMSE is 0.68 m gated, 1.16 m ungated (0.59 m clean, ungated); on
    # clean detections the gate costs 10 % (0.65 m): paper B's DOP R leaves the NIS of good
    # updates a heavy tail, and the gate drops 4 % of them.
    nis_gate: float = 0.999
    # after this many consecutive fixes taken by a gate (NIS, or the landmark gate leaving fewer
    # than min_landmarks) the next one passes both gates, its R inflated so that its NIS sits at
    # the gate: the filter, not the fix, is then the likely outlier (without it a filter whose
    # covariance became too small rejects every later fix and drifts away: seen at sigma
    # 0.05 px, 3 of 10 draws > 40 m; and with paper B's constant R, the landmark gate starving
    # the filter: 317 m); taken at full weight instead, such fixes cost paper B's constant-R
    # run 0.11 -> 2.2 m)
    nis_max_rejections: int = 3
    # a landmark whose detection lies outside this chi-square(2) quantile of where the INS predicts
    # it (the predicted pose's covariance through the projection, plus the detection sigma) is
    # dropped before the resection (1: off): the only check a fix of 3-4 landmarks can have
    landmark_gate: float = 0.9999
    # "covariance": the fix's own covariance sigma^2 (H^T H)^-1 (consistent: NEES near its 9);
    # "dop": paper B's diag((sigma PDOP)^2/3, (sigma ADOP)^2/3), its Table 3 form (NEES 4-6)
    r_model: str = "covariance"
    const_sigma_pos_m: float = 0.0  # "const" mode R (m); 0: the median of the DOP-based R over the flight
    const_sigma_att_deg: float = 0.0  # "const" mode R (deg); 0: likewise
    init_sigma_pos_m: float = 0.5  # initial position uncertainty (m, per axis)
    init_sigma_vel_mps: float = 0.1  # initial velocity uncertainty (m/s, per axis)
    accel_bias_sigma_mps2: float = 0.049  # 5 mg
    gyro_bias_sigma_radps: float = 100.0 * math.pi / 180 / 3600  # 100 deg/h
    accel_vrw: float = 0.1 / 60  # m/s/sqrt(s)
    gyro_arw: float = 0.5 * math.pi / 180 / 60  # rad/sqrt(s)
    # the camera-IMU time offset as a 16th state (.timing; off: the 15-state filter, its
    # numbers bit for bit): the image stamped t was exposed at t + td, td a random constant
    time_offset: bool = False
    # its initial sigma (ms): a trigger latency of a few to some tens of ms (docs/clocks.md)
    init_sigma_time_offset_ms: float = 50.0
    # the images' timing noise (ms, per image: a trigger's jitter), in each fix's R as
    # c c^T sigma^2 (c: the fix's rate, .timing.rates); 0: none
    time_jitter_ms: float = 0.0
    # a rolling-shutter camera (Images.dt_s): each landmark moved from its row's time to the
    # image's by the INS's own motion before the resection (.timing.row_shift); off:
    # every landmark taken at the image's time
    rolling_shutter: bool = False

    def __post_init__(self):
        for k in (
            "sigma_landmark_px", "marker_shape_px", "visible_range_m", "init_sigma_pos_m", "init_sigma_vel_mps",
            "init_sigma_time_offset_ms",
        ):  # fmt: skip
            if not getattr(self, k) > 0:
                raise ValueError(f"nav.{k}: expected a positive number, got {getattr(self, k)!r}")
        if self.min_landmarks < 3:
            raise ValueError(f"nav.min_landmarks: expected >= 3 (6 unknowns), got {self.min_landmarks}")
        if self.sigma_landmark not in ("estimated", "fixed"):
            raise ValueError(f"nav.sigma_landmark: expected 'estimated' or 'fixed', got {self.sigma_landmark!r}")
        if self.min_sigma_dof < 1:
            raise ValueError(f"nav.min_sigma_dof: expected >= 1, got {self.min_sigma_dof}")
        if self.r_model not in ("dop", "covariance"):
            raise ValueError(f"nav.r_model: expected 'dop' or 'covariance', got {self.r_model!r}")
        if not 0 < self.landmark_gate <= 1:
            raise ValueError(f"nav.landmark_gate: expected a probability in (0, 1], got {self.landmark_gate!r}")
        if not 0 < self.nis_gate <= 1:
            raise ValueError(f"nav.nis_gate: expected a probability in (0, 1], got {self.nis_gate!r}")
        if not self.outlier_px > 0:
            raise ValueError(f"nav.outlier_px: expected a positive number, got {self.outlier_px!r}")
        if self.nis_max_rejections < 1:
            raise ValueError(f"nav.nis_max_rejections: expected >= 1, got {self.nis_max_rejections}")
        if not 0 <= self.time_jitter_ms <= 100:
            raise ValueError(f"nav.time_jitter_ms: expected 0 to 100 ms, got {self.time_jitter_ms!r}")
        if self.cov_every < 1:
            raise ValueError(f"nav.cov_every: expected >= 1, got {self.cov_every}")


@dataclass(frozen=True)
class Images:
    """Landmark detections per image, time-ordered."""

    t_s: np.ndarray  # (m,) exposure times (s)
    xy_n: list  # per image: (k, 2) undistorted normalised image points (OpenCV axes)
    X_w: list  # per image: (k, 3) surveyed landmark positions in w (m)
    f_px: float  # focal length (px), to express the sigma in rad
    # per image: (k,) the marker's shape residual (rad, vision.marker_shape_residual); None: unchecked
    shape_rad: list | None = None
    # per image: (k,) each detection's row time after the image's (s, a rolling shutter's line
    # timing at the detected centre); None: a global shutter
    dt_s: list | None = None


@dataclass(frozen=True)
class Setup:
    """What the filter knows about the vehicle and the site."""

    anchor: object  # scenegen.geometry.earth.Anchor
    C_bc: np.ndarray  # (3, 3) OpenCV camera in body
    lever_b_m: np.ndarray  # (3,) camera position in body (m)
    init: NavState  # initial INS state (aligned)
    init_sigma_att_rad: np.ndarray  # (3,) alignment sigma (roll, pitch, yaw)


@dataclass
class NavLog:
    """Per-sample and per-image records of one run (arrays filled by :func:`run`)."""

    t_s: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    vel_n: np.ndarray
    rpy: np.ndarray
    sigma: np.ndarray  # (n, 15) filter standard deviations at the logged samples
    bias: np.ndarray  # (n, 6) estimated accelerometer and gyro biases
    P_nav: np.ndarray  # (n, 9, 9) covariance of (dr, dv, psi)
    epochs: list = field(default_factory=list)  # one dict per image
    wall_s: float = 0.0
    time_offset_s: np.ndarray | None = None  # (n,) the camera-IMU time offset's estimate (s); None: not estimated
    time_offset_sigma_s: np.ndarray | None = None  # (n,) its standard deviation (s)


def H23(rpy) -> np.ndarray:
    """Eq. (22): Euler-angle errors (roll, pitch, yaw) per attitude error psi (rad/rad)."""
    _, b, g = rpy
    cb, sb, cg, sg = math.cos(b), math.sin(b), math.cos(g), math.sin(g)
    return np.array([[-cg / cb, -sg / cb, 0.0], [sg, -cg, 0.0], [-sb / cb * cg, -sb / cb * sg, -1.0]])


def measurement_matrix(rpy) -> np.ndarray:
    """Eq. (21) with the block the printed version drops: ``(6, 15)``."""
    H = np.zeros((6, 15))
    H[0:3, em.DR] = np.eye(3)
    H[3:6, em.PSI] = H23(rpy)
    return H


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _camera_pose_w(st: NavState, setup: Setup):
    """The camera's attitude ``C_wc``, position in w and ``C_wn`` predicted by the INS state."""
    lla = np.array([st.lat, st.lon, st.h])
    C_wn = setup.anchor.C_wn(lla)
    C_wb = C_wn @ st.C_nb
    p_w = setup.anchor.w_from_ecef(ecef_from_lla(lla)) + C_wb @ setup.lever_b_m
    return C_wb @ setup.C_bc, p_w, C_wn


def prediction_gate(
    st: NavState, P, setup: Setup, X_w, xy_n, sig_n: float, limit: float, w_b=None, shift_s: float = 0.0
) -> np.ndarray:
    """Landmarks ``X_w (k, 3)`` whose detections ``xy_n (k, 2)`` (normalised, OpenCV axes) lie
    within ``limit`` (a chi-square(2) value) of their projection from the INS state: the
    innovation covariance is ``J P J^T + sig_n^2 I`` with ``P`` over (dr, psi) and ``J`` the
    projection's derivative by central differences of :func:`errormodel.perturb` (m: 1 cm,
    rad: 1e-5). The state is carried ``shift_s`` on at body rate ``w_b`` first
    (:func:`.timing.shifted`: to the image's time); with a 16-state ``P`` ``J`` has the
    time offset's column too (1 ms).
    Returns the mask ``(k,)``."""
    with_td = P.shape[0] > em.N_STATES
    idx = np.array([*range(15)[em.DR], *range(15)[em.PSI]] + [15] * with_td)  # (dr, psi[, td])

    def proj(dx, dt=0.0):
        s_ = em.perturb(st, dx)
        if shift_s or dt:
            s_ = timing.shifted(s_, w_b, shift_s + dt)
        C_wc, p_w, _ = _camera_pose_w(s_, setup)
        Xc = (X_w - p_w) @ C_wc
        return Xc[:, :2] / Xc[:, 2:3]

    pred = proj(np.zeros(9))
    J = np.zeros((len(X_w), 2, len(idx)))
    for c, i in enumerate(idx):
        if i == 15:
            J[:, :, c] = (proj(np.zeros(9), 1e-3) - proj(np.zeros(9), -1e-3)) / 2e-3
            continue
        h = 1e-2 if c < 3 else 1e-5
        dx = np.zeros(9)
        dx[i] = h
        J[:, :, c] = (proj(dx) - proj(-dx)) / (2 * h)
    S = J @ P[np.ix_(idx, idx)] @ np.swapaxes(J, 1, 2) + sig_n**2 * np.eye(2)
    e = np.asarray(xy_n) - pred
    d2 = np.einsum("ki,kij,kj->k", e, np.linalg.inv(S), e)
    return d2 <= limit


def run(imu_t, f_b, w_b, images: Images, setup: Setup, mode: str, cfg: NavConfig = NavConfig(), R_const=None):
    """Navigate; ``mode`` is ``"ins"``, ``"dop"`` or ``"const"``. Returns a :class:`NavLog`
    (logged at every image time) and the list of per-image records."""
    import time

    if mode not in ("ins", "dop", "const"):
        raise ValueError(f"mode: expected 'ins', 'dop' or 'const', got {mode!r}")
    t0 = time.perf_counter()
    n = len(imu_t)
    st = setup.init
    P = np.diag(
        [cfg.init_sigma_pos_m**2] * 3
        + [cfg.init_sigma_vel_mps**2] * 3
        + list(np.asarray(setup.init_sigma_att_rad) ** 2)
        + [cfg.accel_bias_sigma_mps2**2] * 3
        + [cfg.gyro_bias_sigma_radps**2] * 3
    )
    td = 0.0  # the time offset's estimate (s), a state when cfg.time_offset
    if cfg.time_offset and mode != "ins":
        P = np.pad(P, ((0, 1), (0, 1)))
        P[15, 15] = (cfg.init_sigma_time_offset_ms * 1e-3) ** 2
    ba = np.zeros(3)
    bg = np.zeros(3)
    sig_n = cfg.sigma_landmark_px / images.f_px  # rad
    ctx = FixContext(images, setup, mode, cfg, sig_n, R_const)
    img_t = images.t_s
    m = len(img_t)
    # image k is processed after the IMU step that reaches its time, the state carried on to it
    img_at = np.searchsorted(imu_t, img_t - 1e-9)
    log = NavLog(
        img_t.copy(), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros((m, 3)), np.zeros((m, 3)),
        np.zeros((m, 15)), np.zeros((m, 6)), np.zeros((m, 9, 9)),
    )  # fmt: skip
    if P.shape[0] > em.N_STATES:
        log.time_offset_s, log.time_offset_sigma_s = np.zeros(m), np.zeros(m)
    since = 0
    f_sum = np.zeros(3)
    j = 0
    gated_in_row = 0  # consecutive fixes taken by a gate (the landmark gate or the NIS gate)

    def images_at(k_done: int, st, P, ba, bg, j):
        nonlocal gated_in_row, td
        while j < m and img_at[j] == k_done:
            rec = {"t_s": float(img_t[j]), "landmarks": 0, "updated": False}
            if mode != "ins":
                gate = gated_in_row < cfg.nis_max_rejections
                w = w_b[k_done] - bg  # the body rate at the image
                # the image's time less the sample's (<= 0, under one IMU interval), then the offset
                gap = float(img_t[j] - imu_t[k_done])
                shift = gap if abs(gap) > 1e-9 else 0.0
                st, P, ba, bg, td = _vision_update(st, P, ba, bg, td, shift, w, j, ctx, rec, gate)
                if rec.get("nis_rejected") or rec.get("fix_gated"):
                    gated_in_row += 1
                elif rec["updated"]:
                    gated_in_row = 0
                    rec["gates_open"] = not gate
            log.lat[j], log.lon[j], log.h[j] = st.lat, st.lon, st.h
            log.vel_n[j] = st.vel_n
            log.rpy[j] = rpy_from_C_nb(st.C_nb)
            log.sigma[j] = np.sqrt(np.diag(P))[:15]
            log.bias[j] = np.r_[ba, bg]
            log.P_nav[j] = P[:9, :9]
            if log.time_offset_s is not None:
                log.time_offset_s[j], log.time_offset_sigma_s[j] = td, math.sqrt(P[15, 15])
            log.epochs.append(rec)
            j += 1
        return st, P, ba, bg, j

    st, P, ba, bg, j = images_at(0, st, P, ba, bg, j)  # images at (or before) the first sample
    for k in range(n - 1):
        dt = imu_t[k + 1] - imu_t[k]
        fa, fb = f_b[k] - ba, f_b[k + 1] - ba
        if mode != "ins" and since == 0:
            st_block = st  # F is evaluated at the start of each covariance interval
        st = step(st, fa, fb, w_b[k] - bg, w_b[k + 1] - bg, dt)
        since += 1
        f_sum += fa + fb
        at_image = j < m and img_at[j] == k + 1
        if mode != "ins" and (since >= cfg.cov_every or at_image):
            T = imu_t[k + 1] - imu_t[k + 1 - since]
            F = em.F_matrix(st_block, f_sum / (2 * since))
            G, Qc = em.noise_matrices(st_block, cfg.accel_vrw, cfg.gyro_arw)
            Phi, Qd = em.discretise(F, G, Qc, T)
            if P.shape[0] > em.N_STATES:  # the time offset: a random constant
                Phi, Qd = np.pad(Phi, ((0, 1), (0, 1))), np.pad(Qd, ((0, 1), (0, 1)))
                Phi[15, 15] = 1.0
            P = kalman.predict(P, Phi, Qd)
            since, f_sum = 0, np.zeros(3)
        elif mode == "ins":
            since, f_sum = 0, np.zeros(3)
        if at_image:
            st, P, ba, bg, j = images_at(k + 1, st, P, ba, bg, j)
    log.wall_s = time.perf_counter() - t0
    return log


@dataclass(frozen=True)
class FixContext:
    """What every image's fix of one run shares."""

    images: Images
    setup: Setup
    mode: str  # "dop" or "const"
    cfg: NavConfig
    sig_n: float  # the landmarks' detection sigma (rad, normalised image units)
    R_const: np.ndarray | None  # the fix's covariance with mode "const"


@dataclass(frozen=True)
class VisionFix:
    """One image's landmark resection as a measurement of the error state (eqs. 20-22), as
    pyins's ``Measurement``: :meth:`compute_matrices` gives ``(z, H, R)``."""

    lla: np.ndarray  # the body's latitude, longitude (rad) and height (m) from the resection
    rpy: np.ndarray  # its roll, pitch and yaw (rad)
    rms_rad: float  # the resection's residual RMS
    Hl: np.ndarray  # the landmarks' observation matrix at the corrected INS state, eqs. (7)-(15)
    DOP: float
    PDOP: float
    ADOP: float
    R_dop: np.ndarray  # (6, 6) paper B's covariance from PDOP and ADOP

    def compute_matrices(self, st: NavState, w, with_td: bool, ctx: FixContext):
        """``z = INS - vision`` (NED position in m, Euler angles in rad), ``H`` (6 x 15, or 16
        with the time offset's column) and ``R`` for the INS state ``st`` at the image's time."""
        cfg = ctx.cfg
        rpy_i = rpy_from_C_nb(st.C_nb)
        R_M, R_N = _radii(st.lat)
        z = np.r_[
            (st.lat - self.lla[0]) * (R_M + st.h),
            (st.lon - self.lla[1]) * (R_N + st.h) * math.cos(st.lat),
            -(st.h - self.lla[2]),
            _wrap(rpy_i - self.rpy),
        ]
        if ctx.mode == "dop" and cfg.r_model == "dop":
            R = self.R_dop
        elif ctx.mode == "dop":  # the full covariance of the fix, attitude mapped to Euler angles by H23
            T = np.zeros((6, 6))
            T[:3, :3] = np.eye(3)
            T[3:, 3:] = H23(rpy_i)
            R = T @ (ctx.sig_n**2 * np.linalg.inv(self.Hl.T @ self.Hl)) @ T.T
        else:
            R = ctx.R_const
        H = measurement_matrix(rpy_i)
        if with_td or cfg.time_jitter_ms > 0:
            c = timing.rates(st, w)
            if cfg.time_jitter_ms > 0:  # the image's own timing noise
                R = R + (cfg.time_jitter_ms * 1e-3) ** 2 * np.outer(c, c)
            if with_td:  # z = dx - c (td_true - td): the column -c
                H = np.column_stack([H, -c])
        return z, H, R

    def record(self, nu, S, R) -> dict:
        """The image's record of an update made with this fix."""
        return {
            "updated": True,
            "vision_lat_lon_h": [float(self.lla[0]), float(self.lla[1]), float(self.lla[2])],
            "vision_rpy_rad": self.rpy.tolist(),
            "vision_rms_rad": self.rms_rad,
            "DOP": self.DOP,
            "PDOP": self.PDOP,
            "ADOP": self.ADOP,
            "innovation": nu.tolist(),
            "nis": float(nu @ np.linalg.solve(S, nu)),
            "R_diag": np.diag(R).tolist(),
            "R": R.tolist(),  # the fix's covariance as used (m^2, rad^2; NED position, roll pitch yaw)
        }


def _vision_update(st, P, ba, bg, td, shift, w, j, ctx: FixContext, rec, gate=True):
    """One image's fix (see the module's docstring): the landmarks it may use, their
    resection, the innovation gate, the update and the feedback; returns ``st, P, ba, bg, td``.
    The fix is compared with the state carried ``shift`` (the image's stamp less the IMU
    sample's time) plus, with the time offset (a 16-state ``P``), ``td`` on at body rate ``w``
    (:mod:`.timing`); the corrections apply to the state at the sample."""
    st_ins = st
    with_td = P.shape[0] > em.N_STATES
    shift = shift + td if with_td else shift
    if shift:
        st = timing.shifted(st, w, shift)
    seen = _landmarks(st, st_ins, P, w, shift, j, ctx, rec, gate)
    fix = None if seen is None else _resect(st, *seen, ctx, rec)
    if fix is None:
        return st_ins, P, ba, bg, td
    z, H, R = fix.compute_matrices(st, w, with_td, ctx)
    R = _innovation_gate(z, H, R, P, fix, ctx.cfg, gate, rec)
    if R is None:
        return st_ins, P, ba, bg, td
    x, P, nu, S = kalman.update(np.zeros(len(P)), P, z, H, R)
    st, ba, bg, td = _feedback(st_ins, x, ba, bg, td, with_td, rec)
    rec.update(fix.record(nu, S, R))
    return st, P, ba, bg, td


def _landmarks(st, st_ins, P, w, shift, j, ctx: FixContext, rec, gate):
    """The landmarks ``X (k, 3)`` and detections ``xy (k, 2)`` of image ``j`` that its fix may
    use, or None when fewer than ``min_landmarks`` remain: within the visible range, the
    shape check passed and, with ``gate``, inside the prediction gate (at the INS state)."""
    images, setup, cfg = ctx.images, ctx.setup, ctx.cfg
    _, p_w, _ = _camera_pose_w(st, setup)
    X = images.X_w[j]
    xy = images.xy_n[j]
    if len(X) and cfg.rolling_shutter and images.dt_s is not None:  # each row's time to the image's
        xy = xy - timing.row_shift(st, w, lambda s: _camera_pose_w(s, setup)[:2], X, images.dt_s[j])
    if len(X):
        near = np.linalg.norm(X - p_w, axis=1) <= cfg.visible_range_m
        X, xy = X[near], xy[near]
    if len(X) and images.shape_rad is not None:  # a detection that is no image of its square
        good = images.shape_rad[j][near] * images.f_px <= cfg.marker_shape_px
        rec["landmarks_misshapen"] = int((~good).sum())
        X, xy = X[good], xy[good]
    rec["landmarks"] = int(len(X))
    if gate and cfg.landmark_gate < 1 and len(X) >= cfg.min_landmarks:
        ok = prediction_gate(st_ins, P, setup, X, xy, ctx.sig_n, chi2.ppf(cfg.landmark_gate, 2), w, shift)
        rec["landmarks_gated"] = int((~ok).sum())
        if ok.sum() < cfg.min_landmarks:  # the gate took the fix: it counts as a gated fix
            rec["fix_gated"] = True
            return None
        X, xy = X[ok], xy[ok]
    if len(X) < cfg.min_landmarks:
        return None
    return X, xy


def _resect(st, X, xy, ctx: FixContext, rec) -> VisionFix | None:
    """The robust resection of the landmarks as a :class:`VisionFix` of the body, or None
    when it fails (the reason recorded)."""
    setup, cfg, sig_n = ctx.setup, ctx.cfg, ctx.sig_n
    C_wc, p_w, C_wn = _camera_pose_w(st, setup)
    try:
        sol, inl = robust_resect(xy, X, C_wc, p_w, cfg.outlier_px * sig_n / cfg.sigma_landmark_px)
    except VisionError as e:
        rec["vision_error"] = str(e)
        return None
    rec["landmarks_rejected"] = int((~inl).sum())
    X = X[inl]
    # vision solution as a navigation state of the body
    C_wb_v = sol.C_wc @ setup.C_bc.T
    pb_w = sol.pos_w - C_wb_v @ setup.lever_b_m
    lla_v = setup.anchor.lla_from_w(pb_w)
    C_nb_v = setup.anchor.C_wn(lla_v).T @ C_wb_v
    # DOP at the corrected (current) INS state, eqs. (7)-(15); normalised image units (f = 1)
    delta_n = (X - p_w) @ C_wn  # landmark minus camera, NED at the vehicle
    Hl = observation_matrix(st.C_nb, setup.C_bc, delta_n, 1.0)
    DOP, PDOP, ADOP = dop(Hl)
    R_dop = np.diag([(sig_n * PDOP) ** 2 / 3] * 3 + [(sig_n * ADOP) ** 2 / 3] * 3)  # paper B's split
    rec["R_dop_diag"] = np.diag(R_dop).tolist()
    return VisionFix(lla_v, rpy_from_C_nb(C_nb_v), sol.rms_rad, Hl, DOP, PDOP, ADOP, R_dop)


def _innovation_gate(z, H, R, P, fix: VisionFix, cfg: NavConfig, gate: bool, rec):
    """``R`` when the fix's NIS passes the chi-square(6) gate, None when the gate rejects it;
    a forced fix (``gate`` False: the gates opened after rejections in a row) gets ``R``
    inflated so that its innovation sits at the gate (S -> a S)."""
    S0 = H @ P @ H.T + R
    nis = float(z @ np.linalg.solve(S0, z))
    limit = chi2.ppf(cfg.nis_gate, 6) if cfg.nis_gate < 1 else np.inf
    if gate and nis > limit:
        rec.update({"nis_rejected": True, "nis": nis, "DOP": fix.DOP, "PDOP": fix.PDOP, "ADOP": fix.ADOP})
        return None
    if nis > limit:
        a = nis / limit
        R = a * R + (a - 1.0) * (H @ P @ H.T)
        rec["R_inflation"] = a
    return R


def _feedback(st_ins, x, ba, bg, td, with_td, rec):
    """The estimated errors fed back into the state at the IMU sample, the biases and the time
    offset (the error state is then reset)."""
    st = em.perturb(st_ins, -x[:9])
    st = NavState(st.lat, st.lon, st.h, st.vel_n, st.C_nb)
    ba = ba + x[em.BA]
    bg = bg + x[em.BG]
    if with_td:
        td = td + float(x[15])
        rec["time_offset_s"] = td
    return st, ba, bg, td
