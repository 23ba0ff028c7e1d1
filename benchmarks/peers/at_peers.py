"""What the AT peers (``uavbench peer gtsam-at``, ``colmap-ba``, ``theia-at``) share: our cost
of a solution, evaluated with our collinearity whatever solver found it, and the largest
differences between two solutions."""

from __future__ import annotations

import numpy as np

from estimators.at.collinearity import project
from estimators.at.problem import Block


def wrap(a):
    """Angles (rad) to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def our_cost(block: Block, use: np.ndarray, eo: np.ndarray, X_w: np.ndarray, sigma_px: float,
             huber_k: float | None) -> float:  # fmt: skip
    """Our AT's cost at (``eo``, ``X_w``) over the observations ``use`` (bool ``(n,)``): half
    the sum of the squared whitened image residuals (Huber at ``huber_k`` on each 2-D
    residual; None: least squares) and of the whitened GPS/IMU prior residuals, the angles'
    wrapped (``estimators.at.bundle``'s cost, halved: the cost GTSAM and Ceres report)."""
    o = np.flatnonzero(use)
    r = (project(eo[block.image[o]], X_w[block.point[o]], block.c_m) - block.xy_m[o]) / (sigma_px * block.pixel_m)
    e = np.linalg.norm(r, axis=1)
    if huber_k is None:
        img = 0.5 * e**2
    else:
        img = np.where(e <= huber_k, 0.5 * e**2, huber_k * e - 0.5 * huber_k**2)
    d = eo - block.eo_prior
    d[:, 3:] = wrap(d[:, 3:])
    return float(img.sum() + 0.5 * np.sum((d / block.eo_sigma) ** 2))


def largest_difference(a: dict, b_eo: np.ndarray, b_X: np.ndarray, points: np.ndarray) -> dict:
    """The largest differences between the solution ``a`` (``{"eo", "X_w"}``) and (``b_eo``,
    ``b_X``): EO positions (m), EO angles (deg) and the ground points in ``points`` solved by
    both (m)."""
    both = points & np.isfinite(a["X_w"][:, 0]) & np.isfinite(b_X[:, 0])
    return {
        "eo_position_m": float(np.max(np.abs(a["eo"][:, :3] - b_eo[:, :3]))),
        "eo_angle_deg": float(np.degrees(np.max(np.abs(wrap(a["eo"][:, 3:] - b_eo[:, 3:]))))),
        "ground_m": float(np.max(np.abs(a["X_w"][both] - b_X[both]))) if both.any() else float("nan"),
    }
