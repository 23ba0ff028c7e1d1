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
import numpy as np

from .camera import Camera

STEP_PX = 0.2  # largest spacing of sub-exposure samples along a smear (px)
MAX_SAMPLES = 41
LINEAR_PX = 2.0  # smears up to this long are sampled along the straight line between their ends


def displacement_px(cam: Camera, depth: np.ndarray, C_wc_mid, pos_mid, C_wc_s, pos_s) -> np.ndarray:
    """Per-pixel image displacement ``(h, w, 2)`` px of the world point seen at each pixel
    at mid-exposure (pose ``C_wc_mid``, ``pos_mid``) when seen from pose ``C_wc_s``,
    ``pos_s`` (an undistorted pinhole camera; ``depth`` z-depth (h, w) m, inf = nothing)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    z = np.where(np.isfinite(depth), depth, 1e9).astype(np.float64)
    x = (u - cam.cx_px) / cam.f_px * z
    y = (v - cam.cy_px) / cam.f_px * z
    P_c = np.stack([x, y, z], axis=-1)  # (h, w, 3) in the mid-exposure camera
    # into the sub-time camera: X_s = C_cw_s (C_wc_mid X + pos_mid - pos_s)
    R = np.asarray(C_wc_s).T @ np.asarray(C_wc_mid)
    t = np.asarray(C_wc_s).T @ (np.asarray(pos_mid) - np.asarray(pos_s))
    Q = P_c @ R.T + t
    us = cam.f_px * Q[..., 0] / Q[..., 2] + cam.cx_px
    vs = cam.f_px * Q[..., 1] / Q[..., 2] + cam.cy_px
    return np.stack([us - u, vs - v], axis=-1).astype(np.float32)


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
