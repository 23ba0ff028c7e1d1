"""Motion blur: the image integrated over the exposure, from the true continuous motion.

The truth (EO, depth) is at **mid-exposure** ``t``; the shutter is open over
``[t - T/2, t + T/2]``. Every pixel's world point (from the mid-exposure z-depth) is
projected into the camera at ``n`` sub-exposure times, translation and rotation both;
the image at each sub-time is the mid-exposure image moved by that displacement
(backward mapping, ``cv2.remap``), and the exposure is their mean. This is exact for a
static world where depth varies slowly over the smear (a few pixels); ``n`` grows with
the longest smear so that samples are at most 0.2 px apart.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from ..geometry.camera import Camera

STEP_PX = 0.2  # largest spacing of sub-exposure samples along a smear (px)
MAX_SAMPLES = 41
LINEAR_PX = 2.0  # smears up to this long are sampled along the straight line between their ends


def displacement_px(cam: Camera, depth: np.ndarray, C_wc_mid, pos_mid, C_wc_s, pos_s) -> np.ndarray:
    """Per-pixel image displacement ``(h, w, 2)`` px of the world point seen at each pixel
    at mid-exposure (pose ``C_wc_mid``, ``pos_mid``) when seen from pose ``C_wc_s``,
    ``pos_s`` (an undistorted pinhole camera; ``depth`` z-depth (h, w) m, inf = nothing)."""
    # into the sub-time camera: X_s = C_cw_s (C_wc_mid X + pos_mid - pos_s)
    R = np.ascontiguousarray(np.asarray(C_wc_s, dtype=np.float64).T @ np.asarray(C_wc_mid, dtype=np.float64))
    t = np.asarray(C_wc_s, dtype=np.float64).T @ (np.asarray(pos_mid, dtype=np.float64) - np.asarray(pos_s))
    out = np.empty(depth.shape + (2,), dtype=np.float32)
    _displacement(np.ascontiguousarray(depth, dtype=np.float32), float(cam.f_px), float(cam.cx_px),
                  float(cam.cy_px), R, np.ascontiguousarray(t), out)  # fmt: skip
    return out


@numba.njit(cache=True, nogil=True)
def _displacement(depth, f, cx, cy, R, t, out):
    """:func:`displacement_px` per pixel (float64 arithmetic; nothing drawn counts as 1e9 m away)."""
    h, w = depth.shape
    for r in range(h):
        for c in range(w):
            z = np.float64(depth[r, c])
            if not np.isfinite(z):
                z = 1e9
            x = (c - cx) / f * z
            y = (r - cy) / f * z
            qx = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
            qy = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
            qz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]
            out[r, c, 0] = f * qx / qz + cx - c
            out[r, c, 1] = f * qy / qz + cy - r


def samples_needed(smear_px: float) -> int:
    return int(min(MAX_SAMPLES, max(2, math.ceil(smear_px / STEP_PX) + 1)))


def integrate(image: np.ndarray, displacements: list[np.ndarray]) -> np.ndarray:
    """The mean over sub-exposure times of ``image (h, w, c)`` float32 moved by each
    displacement field ``(h, w, 2)`` (backward mapping: the sub-time image at pixel x shows
    what the mid-exposure image shows at ``x - d(x)``)."""
    h, w = image.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    acc = np.zeros_like(image, dtype=np.float32)
    for d in displacements:
        moved = cv2.remap(image, u - d[..., 0], v - d[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        acc += moved.reshape(image.shape)
    return acc / len(displacements)


def smear(cam: Camera, image: np.ndarray, depth: np.ndarray, poses) -> tuple[np.ndarray, float]:
    """Blur ``image`` over the exposure. ``poses(s)`` gives ``(C_wc, pos_w)`` at the fraction
    ``s`` in [-1/2, 1/2] of the exposure (0: mid-exposure). Returns the blurred image and the
    longest smear (px) over the frame."""
    C0, p0 = poses(0.0)
    lo, hi = (displacement_px(cam, depth, C0, p0, *poses(s)) for s in (-0.5, 0.5))
    length = float(np.nanmax(np.linalg.norm(hi - lo, axis=-1)))
    n = samples_needed(length)
    if length <= LINEAR_PX:  # over a short smear the image motion is linear in time (to < 0.01 px)
        ds = [lo + np.float32(s + 0.5) * (hi - lo) for s in np.linspace(-0.5, 0.5, n)]
    else:
        ds = [displacement_px(cam, depth, C0, p0, *poses(s)) for s in np.linspace(-0.5, 0.5, n)]
    return integrate(image, ds), length
