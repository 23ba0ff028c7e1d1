"""One stereo pair: rectification, semi-global matching, back-projection.

**Rectification** (Fusiello, Trucco & Verri 2000): both cameras are turned to one orientation
``C_wr`` whose x axis is the baseline (camera 1 to camera 2) and whose z axis is the mean of the two
optical axes made orthogonal to it; both images are undistorted and resampled into that orientation
with one pinhole ``(f', cx', cy')`` (OpenCV's ``initUndistortRectifyMap`` with the rotation
``C_wr^T C_wi``). A point's rows are then equal in both, and its disparity ``d = u1 - u2`` gives its
depth along ``z_r``: ``Z = f' B / d``.

**Matching**: OpenCV's StereoSGBM (Hirschmüller 2008) in its 3-way mode on the grey images, block
5 px, smoothness penalties ``P1 = 8 * 5^2`` and ``P2 = 32 * 5^2``, uniqueness 10 %, a left-right
check of 1 px, speckle filtering; the disparity range from the scene's height band.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

BLOCK = 5


@dataclass(frozen=True)
class Rectified:
    C_wr: np.ndarray  # (3, 3) the common orientation, rectified camera axes to w
    f: float
    cx: float
    cy: float
    size: tuple[int, int]  # (width, height)
    maps: tuple  # ((map1x, map1y), (map2x, map2y)) for cv2.remap
    baseline_m: float
    c1: np.ndarray  # camera 1's centre in w


def rectify(K: np.ndarray, dist: np.ndarray, size: tuple[int, int], C1, c1, C2, c2) -> Rectified:
    """The rectification of the pair (module docstring); ``K``, ``dist`` of both images (OpenCV),
    ``size`` their (width, height), ``C_i`` camera to w, ``c_i`` centres in w."""
    b = np.asarray(c2, float) - np.asarray(c1, float)
    B = float(np.linalg.norm(b))
    x = b / B
    z = C1[:, 2] + C2[:, 2]
    z = z - (z @ x) * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    C_wr = np.column_stack([x, y, z])
    f = float(K[0, 0])
    w, h = size
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64).reshape(-1, 1, 2)
    pts = []
    for C in (C1, C2):
        R = C_wr.T @ C
        n = cv2.undistortPoints(corners, K, dist).reshape(-1, 2)
        r = np.column_stack([n, np.ones(len(n))]) @ R.T
        pts.append(f * r[:, :2] / r[:, 2:3])
    p = np.concatenate(pts)
    lo, hi = p.min(axis=0), p.max(axis=0)
    W, H = int(np.ceil(hi[0] - lo[0])) + 1, int(np.ceil(hi[1] - lo[1])) + 1
    cx, cy = -lo[0], -lo[1]
    P = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
    maps = tuple(cv2.initUndistortRectifyMap(K, dist, C_wr.T @ C, P, (W, H), cv2.CV_32FC1) for C in (C1, C2))
    return Rectified(C_wr, f, float(cx), float(cy), (W, H), maps, B, np.asarray(c1, float))


def disparity_range(r: Rectified, depth_min_m: float, depth_max_m: float) -> tuple[int, int]:
    """``(minDisparity, numDisparities)`` covering depths (along ``z_r``) between the two (m)."""
    d_lo = r.f * r.baseline_m / depth_max_m
    d_hi = r.f * r.baseline_m / depth_min_m
    lo = int(np.floor(d_lo)) - 8
    n = int(np.ceil((d_hi - lo + 8) / 16.0)) * 16
    return lo, max(n, 16)


def match(r: Rectified, img1: np.ndarray, img2: np.ndarray, d_min: int, n_disp: int) -> np.ndarray:
    """The disparity (float32 px, NaN where none) of rectified image 1's pixels."""
    g = [cv2.cvtColor(np.ascontiguousarray(i), cv2.COLOR_RGB2GRAY) for i in (img1, img2)]
    a, b = (cv2.remap(gi, mx, my, cv2.INTER_LINEAR, borderValue=0) for gi, (mx, my) in zip(g, r.maps))
    sgbm = cv2.StereoSGBM_create(minDisparity=d_min, numDisparities=n_disp, blockSize=BLOCK, P1=8 * BLOCK**2,
                                 P2=32 * BLOCK**2, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)  # fmt: skip
    d = sgbm.compute(a, b).astype(np.float32) / 16.0
    valid = (d > d_min) & (a > 0) & (b > 0)
    return np.where(valid, d, np.nan)


def points(r: Rectified, disparity: np.ndarray, step: int = 1) -> np.ndarray:
    """The points ``(n, 3)`` of w of the valid disparities (every ``step``-th pixel)."""
    d = disparity[::step, ::step]
    v, u = np.nonzero(np.isfinite(d))
    dd = d[v, u].astype(np.float64)
    u, v = u * step, v * step
    Z = r.f * r.baseline_m / dd
    X = np.column_stack([(u - r.cx) * Z / r.f, (v - r.cy) * Z / r.f, Z])
    return r.c1 + X @ r.C_wr.T
