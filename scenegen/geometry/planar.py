"""Plane geometry of image points."""

from __future__ import annotations

import numpy as np


def diagonal_intersection(corners) -> np.ndarray:
    """Centre of quadrilaterals ``(k, 4, 2)`` (corners in order): where the diagonals (corner 0 to
    2, 1 to 3) meet, ``(k, 2)``. A projective map keeps it: the image of a square's centre."""
    c = np.asarray(corners, dtype=float)
    p, r = c[:, 0], c[:, 2] - c[:, 0]
    q, s = c[:, 1], c[:, 3] - c[:, 1]
    cross = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    qp = q - p
    t = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / cross
    return p + t[:, None] * r
