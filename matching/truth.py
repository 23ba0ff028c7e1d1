"""Ground truth of tie points and landmark detections (read by the scoring only).

A track's true 3D point comes from the rendered depth and the true pose of the image
where it is seen best (nearest to that image's principal point); every observation's
true error is its measured pixel minus the true point projected with the true pose.

With a rolling shutter (``cam.readout_s > 0``) every pixel was seen at its own line's time:
the functions take the image's true motion ``rates = (vel_w, omega_c)`` (``eo/true_rates.csv``)
and use the pose of each pixel's line (:mod:`scenegen.geometry.rolling`).
"""

from __future__ import annotations

import numpy as np

from scenegen.geometry import rolling
from scenegen.geometry.camera import Camera, project_c, rays_c


def depth_at(depth: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """z-depth (m) at sub-pixel positions (n, 2): bilinear in 1/z where the four
    neighbours lie on one surface (within 1 %), else the nearest pixel; NaN off-image."""
    h, w = depth.shape
    x0 = np.floor(uv[:, 0]).astype(int)
    y0 = np.floor(uv[:, 1]).astype(int)
    ok = (x0 >= 0) & (y0 >= 0) & (x0 < w - 1) & (y0 < h - 1)
    out = np.full(len(uv), np.nan)
    x0, y0, fx, fy = x0[ok], y0[ok], uv[ok, 0] - x0[ok], uv[ok, 1] - y0[ok]
    nb = np.stack([depth[y0, x0], depth[y0, x0 + 1], depth[y0 + 1, x0], depth[y0 + 1, x0 + 1]]).astype(float)
    inv = 1.0 / nb
    wts = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy])
    bil = 1.0 / np.sum(wts * inv, axis=0)
    same = (np.ptp(nb, axis=0) < 0.01 * nb.min(axis=0)) & np.all(np.isfinite(nb), axis=0)
    near = nb[np.argmax(wts, axis=0), np.arange(nb.shape[1])]
    out[ok] = np.where(same, bil, near)
    return out


def backproject(cam: Camera, C_wc, pos_w, uv, z, rates=None) -> np.ndarray:
    """3D points in w (n, 3) of pixels with z-depth z (n,); a rolling shutter's through each
    pixel's line's pose (``rates``: the image's ``(vel_w, omega_c)``)."""
    if cam.readout_s > 0:
        return rolling.points_w(cam, C_wc, pos_w, *_rates(rates), np.asarray(uv, float), z)
    return np.asarray(pos_w) + (np.asarray(z)[:, None] * rays_c(cam, uv)) @ np.asarray(C_wc).T


def project_w(cam: Camera, C_wc, pos_w, X_w, rates=None) -> np.ndarray:
    """Pixels (n, 2) of world points (n, 3) through a true pose; a rolling shutter's where each
    point's own line's pose puts it (``rates`` as in :func:`backproject`)."""
    if cam.readout_s > 0:
        return rolling.project_w(cam, C_wc, pos_w, *_rates(rates), np.asarray(X_w, float))
    return project_c(cam, (np.asarray(X_w) - pos_w) @ np.asarray(C_wc))


def _checked(rates):
    if rates is None:
        raise ValueError("rates: a rolling-shutter camera needs the image's true motion (eo/true_rates.csv)")
    return rates


def _rates(rates):
    r = np.asarray(_checked(rates), dtype=float).reshape(-1)
    return r[:3], r[3:6]


def true_pose_residuals(cam: Camera, C_wc, pos_w, image, track, uv, n_tracks: int, rates=None) -> np.ndarray:
    """Reprojection residual (px) of every observation after triangulating its track from
    **all** its observations with the true poses: how far the matcher's pixels are from
    any consistent geometry (what a bundle adjustment at the true poses would leave).

    Built with OpenCV alone, independent of this project's camera code: ``cv2.undistortPoints``
    for the rays, a linear least-squares ray intersection, ``cv2.projectPoints`` back.
    ``C_wc (m, 3, 3)``, ``pos_w (m, 3)`` per image; ``image``, ``track`` int per observation;
    ``uv (n, 2)`` px. Tracks that do not intersect give NaN. A rolling shutter's rays leave
    from each observation's line's pose and its points are projected where their own line's
    pose puts them (``rates (m, 6)``: every image's ``vel_w``, ``omega_c``)."""
    import cv2

    K, dist = cam.K, cam.dist
    xy = cv2.undistortPoints(np.asarray(uv, np.float64).reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    d_c = np.column_stack([xy, np.ones(len(xy))])
    C_obs, o = np.asarray(C_wc)[image], np.asarray(pos_w)[image]
    if cam.readout_s > 0:
        C_obs, o = _line_poses(cam, C_wc, pos_w, rates, image, np.asarray(uv, float))
    d_w = np.einsum("nij,nj->ni", C_obs, d_c)
    d_w /= np.linalg.norm(d_w, axis=1, keepdims=True)
    P = np.eye(3)[None] - d_w[:, :, None] * d_w[:, None, :]
    A = np.zeros((n_tracks, 3, 3))
    b = np.zeros((n_tracks, 3))
    np.add.at(A, track, P)
    np.add.at(b, track, np.einsum("nij,nj->ni", P, o))
    ok = np.linalg.cond(A) < 1e12
    X = np.full((n_tracks, 3), np.nan)
    X[ok] = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
    if cam.readout_s > 0:
        return _rolling_residuals(cam, C_wc, pos_w, rates, image, track, np.asarray(uv, float), X)
    res = np.full(len(uv), np.nan)
    for k in np.unique(image):
        sel = image == k
        C_cw = np.asarray(C_wc[k]).T
        rvec, _ = cv2.Rodrigues(C_cw)
        tvec = -C_cw @ np.asarray(pos_w[k])
        Xk = X[track[sel]]
        good = np.all(np.isfinite(Xk), axis=1)
        if not good.any():
            continue
        pr, _ = cv2.projectPoints(Xk[good].reshape(-1, 1, 3), rvec, tvec, K, dist)
        idx = np.nonzero(sel)[0][good]
        res[idx] = np.linalg.norm(pr.reshape(-1, 2) - np.asarray(uv)[idx], axis=1)
    return res


def _line_poses(cam: Camera, C_wc, pos_w, rates, image, uv):
    """Every observation's line's pose: attitudes (n, 3, 3) and centres (n, 3)."""
    rates = np.asarray(_checked(rates), dtype=float)
    dt = rolling.timing_of(cam).dt_s(uv)
    C = np.empty((len(image), 3, 3))
    c = np.empty((len(image), 3))
    for k in np.unique(image):
        sel = image == k
        C[sel], c[sel] = rolling.pose_at(C_wc[k], pos_w[k], rates[k, :3], rates[k, 3:], dt[sel])
    return C, c


def _rolling_residuals(cam: Camera, C_wc, pos_w, rates, image, track, uv, X) -> np.ndarray:
    """:func:`true_pose_residuals`' reprojection through a rolling shutter: each point at its own
    line's pose, found by iterating from the middle line's (``cv2.projectPoints`` for the lens)."""
    import cv2

    Xo = X[track]
    good = np.all(np.isfinite(Xo), axis=1)
    res = np.full(len(uv), np.nan)
    if not good.any():
        return res
    Xo, img = Xo[good], image[good]
    pr = uv[good].copy()  # any start converges: a line's pose differs from its neighbour's by microseconds
    for _ in range(6):
        C, c = _line_poses(cam, C_wc, pos_w, rates, img, pr)
        Xc = np.einsum("nji,nj->ni", C, Xo - c)
        pr = cv2.projectPoints(Xc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)[0].reshape(-1, 2)
    res[np.nonzero(good)[0]] = np.linalg.norm(pr - uv[good], axis=1)
    return res
