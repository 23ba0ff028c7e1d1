"""Two-view matching: ratio test, mutual check, RANSAC on the essential matrix."""

from __future__ import annotations

import cv2
import numba
import numpy as np
from threadpoolctl import threadpool_limits

from scenegen.geometry.camera import Camera

from .config import MatchConfig
from .features import Features


@numba.njit(cache=True, nogil=True)
def _scan_distances(P, a2, b2, s, ra, r1, r2, cb, c1, c2):
    """One pass over the rows ``s ..`` of the distance matrix ``|a|^2 + |b|^2 - 2 P`` (``P``
    the chunk's products): each row's nearest column and its two smallest distances into
    ``ra, r1, r2``, and each column's running nearest row and two smallest into ``cb, c1,
    c2``. The first of equal distances stays nearest, and an equal one is the second."""
    two = np.float32(2.0)
    for i in range(P.shape[0]):
        ai = a2[s + i]
        best = np.float32(np.inf)
        second = np.float32(np.inf)
        bi = -1
        for j in range(P.shape[1]):
            d = (ai + b2[j]) - two * P[i, j]
            if d < best:
                second = best
                best = d
                bi = j
            elif d < second:
                second = d
            if d < c1[j]:
                c2[j] = c1[j]
                c1[j] = d
                cb[j] = s + i
            elif d < c2[j]:
                c2[j] = d
        ra[s + i] = bi
        r1[s + i] = best
        r2[s + i] = second


def _two_nearest(A: np.ndarray, B: np.ndarray, chunk: int = 1024):
    """For every row of ``A`` its nearest row of ``B`` and the squared distances to the
    nearest and the second nearest; and the same for every row of ``B`` in ``A``. Squared
    distances ``|a|^2 + |b|^2 - 2 a.b`` from one matrix product per chunk of ``A``'s rows,
    scanned once by a compiled loop (the numbers are integers float32 holds exactly, see
    :func:`_exact_in_float32`, so the order of the sums does not matter)."""
    a2 = np.einsum("ij,ij->i", A, A)
    b2 = np.einsum("ij,ij->i", B, B)
    na, nb = len(A), len(B)
    ra, r1, r2 = np.empty(na, np.int64), np.empty(na, A.dtype), np.empty(na, A.dtype)
    cb, c1, c2 = np.full(nb, -1, np.int64), np.full(nb, np.inf, A.dtype), np.full(nb, np.inf, A.dtype)
    for s in range(0, na, chunk):
        _scan_distances(A[s : s + chunk] @ B.T, a2, b2, s, ra, r1, r2, cb, c1, c2)
    return (ra, r1, r2), (cb, c1, c2)


def _exact_in_float32(desc: np.ndarray) -> bool:
    """Integer-valued descriptors (SIFT's are, 0-255) whose squared norms stay below 2^24:
    then every distance term is an integer float32 holds exactly, in any summation order."""
    if desc.dtype != np.float32 or len(desc) == 0:
        return False
    top = float(np.abs(desc).max())
    return top * top * desc.shape[1] * 2 < 2**24 and bool(np.all(desc == np.round(desc)))


def _putative_bf(fa: Features, fb: Features, cfg: MatchConfig) -> np.ndarray:
    """:func:`putative` with OpenCV's brute-force matcher (binary descriptors; the reference)."""
    norm = cv2.NORM_L2 if fa.desc.dtype == np.float32 else cv2.NORM_HAMMING
    bf = cv2.BFMatcher(norm)

    def one_way(a, b):
        knn = bf.knnMatch(a, b, k=2)
        best = np.full(len(a), -1)
        for m in knn:
            if len(m) == 2 and m[0].distance < cfg.ratio * m[1].distance:
                best[m[0].queryIdx] = m[0].trainIdx
        return best

    return _mutual(one_way(fa.desc, fb.desc), one_way(fb.desc, fa.desc))


def _mutual(ab: np.ndarray, ba: np.ndarray) -> np.ndarray:
    i = np.nonzero(ab >= 0)[0]
    mutual = ba[ab[i]] == i
    return np.column_stack([i[mutual], ab[i[mutual]]])


def putative(fa: Features, fb: Features, cfg: MatchConfig) -> np.ndarray:
    """Matches (m, 2) of feature indices passing the ratio test both ways and the mutual check.

    SIFT descriptors are compared through one float32 matrix product of the two sets (one
    distance matrix for both directions, exact: see :func:`_exact_in_float32`), which gives
    OpenCV's brute-force matches 5 x faster (0.15 s instead of 0.75 s for two full-size
    paper-A images of 4,000 features); other descriptors go to OpenCV's matcher.
    """
    if len(fa) < 2 or len(fb) < 2:
        return np.zeros((0, 2), int)
    if not (_exact_in_float32(fa.desc) and _exact_in_float32(fb.desc)):
        return _putative_bf(fa, fb, cfg)
    with threadpool_limits(limits=1, user_api="blas"):  # matching runs one process per core
        (ra, r1, r2), (cb, c1, c2) = _two_nearest(fa.desc, fb.desc)
    # the ratio test on distances as OpenCV's matcher does it (float32 square roots)
    ratio = np.float32(cfg.ratio)
    ab = np.where(np.sqrt(r1) < ratio * np.sqrt(r2), ra, -1)
    ba = np.where(np.sqrt(c1) < ratio * np.sqrt(c2), cb, -1)
    return _mutual(ab, ba)


def normalised(cam: Camera, xy: np.ndarray) -> np.ndarray:
    """Undistorted normalised image coordinates (n, 2) of pixels."""
    pts = cv2.undistortPoints(xy.reshape(-1, 1, 2).astype(np.float64), cam.K, cam.dist)
    return pts.reshape(-1, 2)


SOLVER_ATTEMPTS = 3  # seeded RANSAC runs tried when OpenCV's five-point solver fails on a sample


def verify(cam: Camera, xa: np.ndarray, xb: np.ndarray, cfg: MatchConfig, rng_seed: int = 0):
    """RANSAC essential matrix on matched pixels; returns (inlier mask (m,), E or None: no
    verified geometry, also when the solver failed ``SOLVER_ATTEMPTS`` seeded runs)."""
    if len(xa) < max(8, cfg.min_inliers):
        return np.zeros(len(xa), bool), None
    na, nb = normalised(cam, xa), normalised(cam, xb)
    E = mask = None
    for attempt in range(SOLVER_ATTEMPTS):
        # OpenCV's five-point solver asserts on a degenerate minimal sample (solvePoly: a zero
        # leading coefficient) instead of skipping it; another seeded draw of samples avoids it
        cv2.setRNGSeed(rng_seed + attempt * 7919)
        try:
            E, mask = cv2.findEssentialMat(
                na, nb, np.eye(3), method=cv2.RANSAC, prob=0.99999, threshold=cfg.ransac_px / cam.f_px, maxIters=5000
            )
            break
        except cv2.error:
            E = mask = None
    if E is None or mask is None:
        return np.zeros(len(xa), bool), None
    return mask.ravel().astype(bool), E[:3]


def depth_consistent(cam: Camera, xa, xb, R, t, band: float) -> np.ndarray:
    """Mask (m,) of matches whose triangulated depth in image a is positive and within a
    factor ``band`` of the pair's median depth: a wrong match that happens to lie on its
    epipolar line sits at a very different depth (``x_b = R x_a + t``, any scale)."""
    na, nb = normalised(cam, xa), normalised(cam, xb)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([R, np.asarray(t, dtype=float).reshape(3, 1)])
    X = cv2.triangulatePoints(P1, P2, na.T.astype(np.float64), nb.T.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        za = X[2] / X[3]
        zb = (R @ (X[:3] / X[3]) + np.asarray(t, dtype=float).reshape(3, 1))[2]
    ok = (za > 0) & (zb > 0) & np.isfinite(za)
    if ok.sum() < 3:
        return ok
    med = np.median(za[ok])
    return ok & (za < band * med) & (za > med / band)


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _homogeneous(n: np.ndarray) -> np.ndarray:
    return np.column_stack([n, np.ones(len(n))])


def _sampson_parts(E, a, b):
    """``E a``, ``E^T b``, the epipolar products ``b^T E a`` and the Sampson denominators of
    homogeneous normalised correspondences ``a``, ``b`` (n, 3)."""
    Ea = a @ E.T
    Etb = b @ E
    num = np.sum(b * Ea, axis=1)
    den = np.sqrt(Ea[:, 0] ** 2 + Ea[:, 1] ** 2 + Etb[:, 0] ** 2 + Etb[:, 1] ** 2)
    return Ea, Etb, num, np.maximum(den, 1e-15)


def _sampson_jacobian(E, dE, a, b, f_px):
    """Derivatives (n, k) of the Sampson distances (px) under ``E`` along the ``k`` directions
    ``dE (k, 3, 3)``: ``r = f (b^T E a) / d`` with ``d^2 = (Ea)_1^2 + (Ea)_2^2 + (E^T b)_1^2
    + (E^T b)_2^2``, so ``r' = f (b^T dE a - (b^T E a) d' / d) / d`` with ``d' = ((Ea)_1
    (dE a)_1 + (Ea)_2 (dE a)_2 + (E^T b)_1 (dE^T b)_1 + (E^T b)_2 (dE^T b)_2) / d``."""
    Ea, Etb, num, den = _sampson_parts(E, a, b)
    J = np.empty((len(a), len(dE)))
    for k, D in enumerate(dE):
        Da = a @ D.T
        Dtb = b @ D
        dnum = np.sum(b * Da, axis=1)
        dden = (Ea[:, 0] * Da[:, 0] + Ea[:, 1] * Da[:, 1] + Etb[:, 0] * Dtb[:, 0] + Etb[:, 1] * Dtb[:, 1]) / den
        J[:, k] = f_px * (dnum - num * dden / den) / den
    return J


def _so3_left_jacobian(w) -> np.ndarray:
    """``J`` with ``exp([w + e]x) = exp([J e]x) exp([w]x)`` to first order in ``e``."""
    th = float(np.linalg.norm(w))
    W = _skew(w)
    if th < 1e-5:  # the series' next terms are below 1e-11
        return np.eye(3) + W / 2 + W @ W / 6
    return np.eye(3) + (1 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * (W @ W)


def _pose_model(R0, t0, na, nb, f_px):
    """The Sampson distances (px) as functions of 5 parameters ``p`` near ``(R0, t0)``: a
    rotation vector ``p[:3]`` applied to ``R0`` and two tangent coordinates ``p[3:]`` of the
    direction of ``t`` at ``t0``. Returns ``(residuals(p), jacobian(p), R(p), t(p))``; the
    Jacobian is analytic (tests/test_matching.py checks it against finite differences)."""
    from scipy.spatial.transform import Rotation

    t0 = t0 / np.linalg.norm(t0)
    # t on the sphere: the rotation taking z to t0 applied to (p3, p4, 1), normalised
    axis = np.cross([0, 0, 1.0], t0)
    s = np.linalg.norm(axis)
    base = np.eye(3) if s < 1e-12 else Rotation.from_rotvec(axis / s * np.arctan2(s, t0[2])).as_matrix()
    a, b = _homogeneous(na), _homogeneous(nb)

    def v_of(p):
        return base @ np.array([p[3], p[4], 1.0])

    def t_of(p):
        v = v_of(p)
        return v / np.linalg.norm(v)

    def R_of(p):
        return Rotation.from_rotvec(p[:3]).as_matrix() @ R0

    def residuals(p):
        _, _, num, den = _sampson_parts(_skew(t_of(p)) @ R_of(p), a, b)
        return f_px * num / den

    def jacobian(p):
        R = R_of(p)
        v = v_of(p)
        vn = np.linalg.norm(v)
        t = v / vn
        T = _skew(t)
        Jl = _so3_left_jacobian(p[:3])
        P = (np.eye(3) - np.outer(t, t)) / vn  # d t / d v
        dE = [T @ _skew(Jl[:, k]) @ R for k in range(3)]  # dR/dw_k = [J_l e_k]x R
        dE += [_skew(P @ base[:, k]) @ R for k in range(2)]  # dt/dp_k = P base e_k
        return _sampson_jacobian(T @ R, np.array(dE), a, b, f_px)

    return residuals, jacobian, R_of, t_of


def _refine(R0, t0, na, nb, f_px):
    """Robust least squares on the Sampson distances from ``(R0, t0)``: ``(R, t, cost)``."""
    from scipy.optimize import least_squares

    residuals, jacobian, R_of, t_of = _pose_model(R0, t0, na, nb, f_px)
    r = least_squares(residuals, np.zeros(5), jac=jacobian, loss="soft_l1", f_scale=1.0, x_scale=1e-3)
    return R_of(r.x), t_of(r.x), float(np.sum(r.fun**2))


def relative_pose(cam: Camera, xa, xb, E):
    """(R_ba, t_b) of image b relative to a (x_b = R x_a + t, |t| = 1) from inlier pixels.

    The essential matrix of a minimal-sample RANSAC is poorly conditioned for the small
    bases and near-planar ground of aerial strips (rotation trades against translation),
    so the pose is refined by least squares on the Sampson distances of all inliers,
    started from the decomposition of ``E`` and from a least-median-of-squares estimate;
    the lower cost wins."""
    na, nb = normalised(cam, xa), normalised(cam, xb)
    starts = [E]
    try:
        E2, _ = cv2.findEssentialMat(na, nb, np.eye(3), method=cv2.LMEDS, prob=0.99999)
    except cv2.error:  # a degenerate minimal sample (verify): the RANSAC start alone
        E2 = None
    if E2 is not None:
        starts.append(E2[:3])
    best = None
    for Es in starts:
        _, R, t, _ = cv2.recoverPose(Es, na, nb, np.eye(3))
        cand = _refine(R, t.ravel(), na, nb, cam.f_px)
        if best is None or cand[2] < best[2]:
            best = cand
    return best[0], best[1]
