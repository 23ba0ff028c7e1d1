"""Landmark-based vision navigation (paper B, section II).

Eq. (1): ``p_i^n - p_u^n = k_i C_b^n C_c^b p_i^c`` with the line of sight
``p_i^c = [f, u_i, v_i]`` in the paper's camera frame v (x optical axis, y right, z down).
:func:`resect` solves it for the camera position and attitude from >= 3 landmarks in
one image by Gauss-Newton on the image residuals (started from the INS prediction, or
from OpenCV's SQPnP when there is none). :func:`observation_matrix` is the linearisation
of eqs. (4)-(11), ``dp_i^c = H_i dx`` with ``dx = (dp_n, psi)``, and :func:`dop` gives
eqs. (12)-(15).

Landmarks are ArUco markers: the landmark point is the marker centre, measured as the
intersection of the diagonals of the four detected corners (a projective invariant).
:func:`marker_shape_residual` checks a detection on its own: its four corners must be the
image of the surveyed square under some camera pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from scenegen.errors import UavBenchError
from scenegen.geometry.axes import C_cv
from scenegen.geometry.rolling import pose_at
from scenegen.geometry.rotations import rotvec_log

from .strapdown import _skew, exp_so3


class VisionError(UavBenchError):
    """A resection that cannot be solved (too few landmarks, degenerate geometry)."""


def marker_shape_residual(xy_n, X_w) -> np.ndarray:
    """How far detected corners ``xy_n (k, 4, 2)`` (undistorted normalised image points, OpenCV
    axes, ArUco order) are from the image of their surveyed square ``X_w (k, 4, 3)`` (m) under
    the best camera pose for that marker alone: 8 measurements, 6 unknowns, so 2 degrees of
    freedom check the detection. The pose is OpenCV's IPPE (both planar solutions) refined by
    Levenberg-Marquardt; returns the root sum of squares of the 4 corner residuals at the
    better one ``(k,)`` (rad; times the focal length in px: px). With independent corner
    errors of sigma s, ``residual^2 / s^2`` follows chi-square(2) on a marker large in the
    image; a small, nearly fronto-parallel one leaves less (its two planar poses merge). A
    marker cut by the image border, partly hidden or with one corner wrong gives a large one;
    one whose corners cannot be fitted at all gives inf."""
    xy = np.asarray(xy_n, dtype=np.float64)
    X = np.asarray(X_w, dtype=np.float64)
    out = np.full(len(xy), np.inf)
    K = np.eye(3)
    for i in range(len(xy)):
        # the square in its own plane (z = 0): OpenCV's IPPE finds no pose for some
        # placements of a plane given in map coordinates
        c = X[i] - X[i].mean(axis=0)
        local = c @ np.linalg.svd(c)[2].T
        local[:, 2] = 0.0
        obj = np.ascontiguousarray(local).reshape(4, 1, 3)
        img = np.ascontiguousarray(xy[i]).reshape(4, 1, 2)
        try:
            n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
        except cv2.error:
            continue
        for rv, tv in zip(rvecs[:n], tvecs[:n]):
            rv, tv = cv2.solvePnPRefineLM(obj, img, K, None, rv, tv)
            proj, _ = cv2.projectPoints(obj, rv, tv, K, None)
            out[i] = min(out[i], float(np.sqrt(np.sum((proj.reshape(4, 2) - xy[i]) ** 2))))
    return out


@dataclass(frozen=True)
class Resection:
    C_wc: np.ndarray  # (3, 3) OpenCV camera to map w
    pos_w: np.ndarray  # (3,) projection centre in w (m)
    iterations: int
    rms_rad: float  # RMS residual (normalised image units = rad)
    cov: np.ndarray  # (6, 6) of (pos_w, rotation vector in w), for a unit residual sigma (per rad^2)


def _project(C_wc, p, X):
    Xc = (X - p) @ C_wc
    return Xc[:, :2] / Xc[:, 2:3], Xc


def resect(xy_n, X_w, C_wc0=None, pos0=None, iterations: int = 10) -> Resection:
    """Camera pose from normalised image points ``xy_n (k, 2)`` (undistorted, OpenCV axes)
    of landmarks ``X_w (k, 3)``. Starts from ``(C_wc0, pos0)`` if given, else SQPnP."""
    xy = np.asarray(xy_n, dtype=float)
    X = np.asarray(X_w, dtype=float)
    if len(xy) < 3:
        raise VisionError(f"resection: needs >= 3 landmarks, got {len(xy)}")
    if C_wc0 is None or pos0 is None:
        ok, rvec, tvec = cv2.solvePnP(
            X.reshape(-1, 1, 3), xy.reshape(-1, 1, 2), np.eye(3), None, flags=cv2.SOLVEPNP_SQPNP
        )
        if not ok:
            raise VisionError("resection: SQPnP found no pose")
        C_cw = cv2.Rodrigues(rvec)[0]
        C_wc0, pos0 = C_cw.T, -C_cw.T @ tvec.ravel()
    C, p = np.array(C_wc0, dtype=float), np.array(pos0, dtype=float)
    it = 0
    while it < iterations:
        it += 1
        proj, Xc = _project(C, p, X)
        r = (xy - proj).ravel()
        z = Xc[:, 2]
        if np.any(z <= 0):
            raise VisionError("resection: a landmark is behind the camera")
        Gx = np.zeros((len(X), 2, 3))
        Gx[:, 0, 0] = 1 / z
        Gx[:, 0, 2] = -Xc[:, 0] / z**2
        Gx[:, 1, 1] = 1 / z
        Gx[:, 1, 2] = -Xc[:, 1] / z**2
        J = np.zeros((len(X), 2, 6))
        J[:, :, :3] = Gx @ (-C.T)
        J[:, :, 3:] = Gx @ (C.T @ np.stack([_skew(d) for d in X - p]))
        J = J.reshape(-1, 6)
        N = J.T @ J
        if np.linalg.cond(N) > 1e14:
            raise VisionError("resection: degenerate landmark geometry")
        d = np.linalg.solve(N, J.T @ r)
        p = p + d[:3]
        C = exp_so3(d[3:]) @ C
        if np.max(np.abs(d[:3])) < 1e-6 and np.max(np.abs(d[3:])) < 1e-9:
            break
    proj, _ = _project(C, p, X)
    res = (xy - proj).ravel()
    return Resection(C, p, it, float(np.sqrt(np.mean(res**2))), np.linalg.inv(N))


def robust_resect(xy_n, X_w, C_wc0, pos0, threshold_rad: float) -> tuple[Resection, np.ndarray]:
    """:func:`resect` that survives wrong detections (a wrong marker id, a corner far off):
    with 5 or more landmarks, a RANSAC over minimal sets (OpenCV's ``solvePnPRansac``, SQPnP
    refinement; its generator has a fixed seed, so the result is repeatable) picks the
    largest consistent set; then the least-squares pose is refined from the INS start and the
    worst landmark dropped while any residual exceeds ``threshold_rad``. Returns the pose and
    the inlier mask ``(k,)``; raises :class:`VisionError` when fewer than 3 landmarks agree."""
    xy = np.asarray(xy_n, dtype=float)
    X = np.asarray(X_w, dtype=float)
    keep = np.ones(len(X), dtype=bool)
    if len(X) >= 5:
        ok, _, _, inl = cv2.solvePnPRansac(
            X.reshape(-1, 1, 3), xy.reshape(-1, 1, 2), np.eye(3), None, iterationsCount=200,
            reprojectionError=float(threshold_rad), confidence=0.999, flags=cv2.SOLVEPNP_SQPNP,
        )  # fmt: skip
        if ok and inl is not None and len(inl) >= 3:
            keep[:] = False
            keep[inl.ravel()] = True

    def fit(mask):
        try:
            sol = resect(xy[mask], X[mask], C_wc0, pos0)
        except VisionError:
            return None, np.inf, None
        proj, _ = _project(sol.C_wc, sol.pos_w, X)
        err = np.linalg.norm(xy - proj, axis=1)
        return sol, float(err[mask].max()), err

    if len(X) == 3:  # exactly determined: nothing to check the landmarks against
        return resect(xy, X, C_wc0, pos0), keep
    while True:
        if keep.sum() < 3:
            raise VisionError(f"resection: only {int(keep.sum())} of {len(X)} landmarks agree")
        sol, worst, err = fit(keep)
        if worst <= threshold_rad:
            return sol, keep
        if keep.sum() == 3:
            raise VisionError("resection: three landmarks that do not agree")
        # drop the landmark whose removal leaves the most consistent set
        best = None
        for k in np.nonzero(keep)[0]:
            m = keep.copy()
            m[k] = False
            cand = fit(m)
            if best is None or cand[1] < best[1]:
                best = (k, cand[1])
        keep[best[0]] = False


@dataclass(frozen=True)
class SigmaEstimate:
    """The landmark-centre detection sigma estimated from the resections' redundancy."""

    sigma_px: float  # per axis (px); nan without redundancy
    dof: int  # sum over the images of 2 k - 6 (k landmarks kept in the image's resection)
    images: int  # images with >= 4 kept landmarks
    dropped: int  # landmarks the robust resections left out


SIGMA_GATE = 4.29  # sqrt of chi-square(2) at 0.9999: a landmark residual beyond this many sigmas is an outlier


def sigma_from_resections(images, shape_px_max: float, outlier_px: float, rolling: bool = False) -> SigmaEstimate:
    """Per-axis sigma of the landmark centres from the flight's own detections, as an
    adjustment's sigma0: every image with >= 4 landmarks that pass the shape check is resected
    from its detections alone (SQPnP start, :func:`robust_resect`), and the squared residuals
    are pooled over the redundancy, ``sigma^2 = sum r^2 / sum (2 k - 6)``. The resections'
    outlier threshold starts at ``outlier_px`` and is then :data:`SIGMA_GATE` times the
    estimate, until it settles: four landmarks with one wrong detection fit within a few px
    (the pose absorbs most of it) and would otherwise inflate the estimate. No truth and no INS
    enter it, so it is the same for every Monte-Carlo draw of a dataset. ``images`` is an
    :class:`estimators.nav.filter.Images`. With ``rolling`` (and the images' row times) each
    detection is first moved to its image's time by the camera's motion between the resections
    of its neighbours in time (:func:`_rows_to_image_time`): a rolling shutter's rows are
    otherwise pooled as noise."""
    f = images.f_px
    views, idx = [], []
    for j, (xy, X) in enumerate(zip(images.xy_n, images.X_w)):
        keep = np.ones(len(X), dtype=bool)
        if images.shape_rad is not None:
            keep = images.shape_rad[j] * f <= shape_px_max
        if keep.sum() >= 4:
            views.append((xy[keep], X[keep]))
            idx.append((j, keep))
    if rolling and images.dt_s is not None:
        t_s = [images.t_s[j] for j, _ in idx]
        views = _rows_to_image_time(views, t_s, [images.dt_s[j][k] for j, k in idx], outlier_px / f)

    def pooled(threshold_px: float) -> SigmaEstimate:
        ssr, dof, used, dropped = 0.0, 0, 0, 0
        for xy, X in views:
            try:
                sol, inl = robust_resect(xy, X, None, None, threshold_px / f)
            except VisionError:
                continue
            if inl.sum() < 4:
                continue
            proj, _ = _project(sol.C_wc, sol.pos_w, X[inl])
            ssr += float(np.sum((xy[inl] - proj) ** 2)) * f * f
            dof += 2 * int(inl.sum()) - 6
            used += 1
            dropped += int((~inl).sum())
        return SigmaEstimate(math.sqrt(ssr / dof) if dof else math.nan, dof, used, dropped)

    threshold = float(outlier_px)
    est = pooled(threshold)
    for _ in range(8):
        if not est.dof:
            break
        nxt = min(float(outlier_px), SIGMA_GATE * est.sigma_px)
        if abs(nxt - threshold) <= 1e-3 * threshold:
            break
        threshold = nxt
        est = pooled(threshold)
    return est


def _rows_to_image_time(views, t_s, dt_s, threshold_rad: float, max_gap_s: float = 1.0):
    """``views`` ((xy_n, X_w) per image, image times ``t_s``, row times ``dt_s``) with every
    detection moved from its row's time to its image's: each image's velocity and angular rate
    from the resections of its neighbours in time (central, or one-sided at the ends; none
    farther than ``max_gap_s``: left as they are), the shift where that motion over ``dt`` moves
    the landmark in the image (first order, as estimators.at.motion)."""
    poses = []
    for xy, X in views:
        try:
            sol, _ = robust_resect(xy, X, None, None, threshold_rad)
            poses.append((sol.C_wc, sol.pos_w))
        except VisionError:
            poses.append(None)
    t = np.asarray(t_s, dtype=float)
    out = []
    for i, (xy, X) in enumerate(views):
        a = next((k for k in range(i - 1, -1, -1) if poses[k] is not None), None)
        b = next((k for k in range(i + 1, len(views)) if poses[k] is not None), None)
        lo, hi = (a if a is not None else i), (b if b is not None else i)
        if poses[i] is None or lo == hi or t[hi] - t[lo] > 2 * max_gap_s or poses[lo] is None or poses[hi] is None:
            out.append((xy, X))
            continue
        (C0, p0), (C1, p1) = poses[lo], poses[hi]
        span = t[hi] - t[lo]
        vel, om = (p1 - p0) / span, rotvec_log(C0.T @ C1) / span
        C, p = poses[i]
        Cr, pr = pose_at(C, p, vel, om, dt_s[i])
        Xr = np.einsum("nji,nj->ni", Cr, X - pr)
        X0 = (X - p) @ C
        out.append((xy - (Xr[:, :2] / Xr[:, 2:3] - X0[:, :2] / X0[:, 2:3]), X))
    return out


def observation_matrix(C_nb, C_bc, delta_n, f_m: float) -> np.ndarray:
    """H of eqs. (7)-(11): ``(2k, 6)``, focal-plane coordinates (u, v) (m) of each landmark
    in frame v against ``(dp_n (m), psi (rad))`` of the vehicle, at landmarks
    ``delta_n (k, 3)`` = landmark minus camera position, in NED (m).
    """
    C_vn = (C_bc @ C_cv).T @ np.asarray(C_nb).T  # v <- n
    D = np.asarray(delta_n, dtype=float)
    d_v = D @ C_vn.T  # lines of sight in v
    H = np.zeros((len(D), 2, 6))
    for i, (dv, dn) in enumerate(zip(d_v, D)):
        G = (f_m / dv[0]) * np.array([[-dv[1] / dv[0], 1.0, 0.0], [-dv[2] / dv[0], 0.0, 1.0]])
        H[i, :, :3] = G @ (-C_vn)
        H[i, :, 3:] = G @ (-C_vn @ _skew(dn))
    return H.reshape(-1, 6)


def dop(H: np.ndarray) -> tuple[float, float, float]:
    """Eqs. (12)-(15): ``DOP = sqrt(tr((H^T H)^-1))``, PDOP over the position, ADOP over the attitude."""
    D = np.linalg.inv(H.T @ H)
    d = np.diag(D)
    return float(np.sqrt(d.sum())), float(np.sqrt(d[:3].sum())), float(np.sqrt(d[3:].sum()))
