"""Least-squares intersection of image rays (paper A, section 3.3) and direct georeferencing.

A ground point observed in several images is the point that minimises the sum of
squared perpendicular distances to its rays: with unit directions ``d_k`` from the
projection centres ``o_k``, ``(sum (I - d d^T)) X = sum (I - d d^T) o``.
"""

from __future__ import annotations

import numpy as np

from .collinearity import R_from_opk


def rays_w(eo, xy_m, c_m: float) -> np.ndarray:
    """Unit ray directions in frame w ``(n, 3)`` of photo coordinates ``xy_m (n, 2)`` from ``eo (n, 6)``."""
    eo = np.asarray(eo, dtype=float)
    xy = np.asarray(xy_m, dtype=float)
    r_p = np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), -c_m)])  # towards the ground, frame p
    r_w = np.einsum("nji,nj->ni", R_from_opk(eo[:, 3:6]), r_p)  # C_wp = R^T
    return r_w / np.linalg.norm(r_w, axis=1, keepdims=True)


def intersect(origins_w, dirs_w, point, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares intersection of rays grouped by ``point`` (int index per ray).

    Returns ``X_w (n_points, 3)`` and the largest angle between two rays of each point
    (rad, approximated by the spread of the directions), NaN rows for points with
    fewer than two rays or parallel rays.
    """
    o = np.asarray(origins_w, dtype=float)
    d = np.asarray(dirs_w, dtype=float)
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A = np.zeros((n_points, 3, 3))
    b = np.zeros((n_points, 3))
    np.add.at(A, point, P)
    np.add.at(b, point, np.einsum("nij,nj->ni", P, o))
    cnt = np.bincount(point, minlength=n_points)
    # spread of directions: angle between each ray and the mean direction, max per point
    mean = np.zeros((n_points, 3))
    np.add.at(mean, point, d)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    ang = np.arccos(np.clip(np.einsum("ni,ni->n", d, mean[point]), -1.0, 1.0))
    spread = np.zeros(n_points)
    np.maximum.at(spread, point, ang)
    X = np.full((n_points, 3), np.nan)
    w = np.linalg.eigvalsh(A)
    ok = (cnt >= 2) & (w[:, 0] > 1e-12 * np.maximum(w[:, 2], 1e-300))
    X[ok] = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
    spread[~ok] = np.nan
    return X, 2.0 * spread


def direct_georeferencing(eo_img, c_m: float, image, point, xy_m, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Ground points from the GPS/IMU EO alone: each point by the intersection of its rays.

    ``eo_img (m, 6)`` per image, ``image``/``point`` int index per observation,
    ``xy_m (n, 2)`` photo coordinates. Returns ``X_w (n_points, 3)`` and the ray spread (rad).
    """
    eo = np.asarray(eo_img, dtype=float)[image]
    return intersect(eo[:, :3], rays_w(eo, xy_m, c_m), point, n_points)
