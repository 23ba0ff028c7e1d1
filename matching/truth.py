"""Ground truth of tie points and landmark detections (read by the scoring only).

A track's true 3D point comes from the rendered depth and the true pose of the image
where it is seen best (nearest to that image's principal point); every observation's
true error is its measured pixel minus the true point projected with the true pose.
"""

from __future__ import annotations

import numpy as np

from scenegen.camera import Camera, project_c, rays_c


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


def backproject(cam: Camera, C_wc, pos_w, uv, z) -> np.ndarray:
    """3D points in w (n, 3) of pixels with z-depth z (n,)."""
    return np.asarray(pos_w) + (np.asarray(z)[:, None] * rays_c(cam, uv)) @ np.asarray(C_wc).T


def project_w(cam: Camera, C_wc, pos_w, X_w) -> np.ndarray:
    """Pixels (n, 2) of world points (n, 3) through a true pose."""
    return project_c(cam, (np.asarray(X_w) - pos_w) @ np.asarray(C_wc))
