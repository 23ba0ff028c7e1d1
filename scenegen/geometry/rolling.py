"""Rolling-shutter timing and projection: when each line of an image is exposed, the camera's
pose at that time, and the pixel of a world point through a moving rolling-shutter camera.

A rolling-shutter sensor exposes its lines one after another over the **readout time** ``T``
(s): line ``r`` of ``n`` (rows for ``top-down`` / ``bottom-up``, columns for ``left-right`` /
``right-left``, in the stored image's pixels) is exposed ``dt = (r - (n - 1) / 2) * T / n``
after the image's own time (the middle line's mid-exposure; ``eo/true.csv`` is the pose then),
and ``-dt`` when it is read from the other side. A point seen at pixel ``(u, v)`` was seen at
the time of the line it is in, through the camera's pose at that time.

Between the middle line and a line ``dt`` later the camera moves with its linear velocity
``vel_w`` (m/s, frame w) and turns with its angular rate ``omega_c`` (rad/s, in the camera's
own axes c: ``dC_wc/dt = C_wc [omega_c]x``): :func:`pose_at` is that first-order motion (the
renderer draws the exact trajectory; ``docs/rolling-shutter.md`` bounds the difference).
The pixel of a world point is where its projection at its own line's pose lands: the line
time depends on the pixel and the pixel on the line time, so :func:`project_w` iterates; each
step shrinks the error by the image's motion per line (px per line, ~0.005 at survey speeds),
so it converges in a few steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import check_shape
from .camera import READOUTS, Camera, project_c, rays_c
from .rotations import rotvec_exp

DIRECTIONS = READOUTS  # which line is read first


@dataclass(frozen=True)
class LineTiming:
    """When each line of an image is exposed, relative to the image's time (the middle line's)."""

    readout_s: float  # first line to last (s); 0: a global shutter
    direction: str  # one of DIRECTIONS
    width_px: int  # the image's size (pixels)
    height_px: int

    def __post_init__(self):
        if self.direction not in DIRECTIONS:
            raise ValueError(f"readout: expected one of {', '.join(DIRECTIONS)}, got {self.direction!r}")
        if not (np.isfinite(self.readout_s) and self.readout_s >= 0):
            raise ValueError(f"readout_s: expected a finite number >= 0, got {self.readout_s!r}")

    @property
    def lines(self) -> int:
        """The number of lines read out (rows or columns)."""
        return self.height_px if self.direction in ("top-down", "bottom-up") else self.width_px

    @property
    def line_period_s(self) -> float:
        return self.readout_s / self.lines

    def dt_s(self, uv_px) -> np.ndarray:
        """Time (s) of the lines of pixels ``uv_px`` (n, 2) after the image's time (n,)."""
        uv = check_shape("uv_px", uv_px, (None, 2))
        along = uv[:, 1] if self.direction in ("top-down", "bottom-up") else uv[:, 0]
        dt = (along - 0.5 * (self.lines - 1)) * self.line_period_s
        return -dt if self.direction in ("bottom-up", "right-left") else dt


def timing_of(cam: Camera) -> LineTiming:
    """The line timing of a camera record (its ``readout_s`` and ``readout``)."""
    return LineTiming(cam.readout_s, cam.readout, cam.width_px, cam.height_px)


def pose_at(C_wc, pos_w, vel_w, omega_c, dt_s) -> tuple[np.ndarray, np.ndarray]:
    """The camera's attitudes (n, 3, 3) and centres (n, 3) ``dt_s`` (n,) after a pose ``C_wc``
    (3, 3), ``pos_w`` (3,) (m) moving with ``vel_w`` (3,) (m/s, w) and ``omega_c`` (3,) (rad/s,
    camera axes): ``C_wc expm([omega_c dt]x)``, ``pos_w + vel_w dt``."""
    dt = np.asarray(dt_s, dtype=float).reshape(-1)
    C = np.asarray(C_wc, dtype=float) @ rotvec_exp(dt[:, None] * np.asarray(omega_c, dtype=float)[None, :])
    return C, np.asarray(pos_w, dtype=float)[None, :] + dt[:, None] * np.asarray(vel_w, dtype=float)[None, :]


def points_w(cam: Camera, C_wc, pos_w, vel_w, omega_c, uv_px, z) -> np.ndarray:
    """The points (n, 3) in w of pixels ``uv_px`` (n, 2) at z-depths ``z`` (n,) (m) along their
    own line's optical axis: each pixel through the pose of its line's time."""
    uv = check_shape("uv_px", uv_px, (None, 2))
    C, c = pose_at(C_wc, pos_w, vel_w, omega_c, timing_of(cam).dt_s(uv))
    ray = rays_c(cam, uv) * np.asarray(z, dtype=float)[:, None]
    return c + np.einsum("nij,nj->ni", C, ray)


def project_w(cam: Camera, C_wc, pos_w, vel_w, omega_c, X_w, iterations: int = 6) -> np.ndarray:
    """Pixels (n, 2) of world points ``X_w`` (n, 3) through a moving rolling-shutter camera: the
    pixel whose line's pose projects the point onto it (fixed-point iteration from the middle
    line's pose). NaN behind the camera. A global shutter (``readout_s = 0``) is one projection."""
    X = check_shape("X_w", X_w, (None, 3))
    C0, c0 = np.asarray(C_wc, dtype=float), np.asarray(pos_w, dtype=float)
    uv = project_c(cam, (X - c0) @ C0)
    if cam.readout_s == 0:
        return uv
    timing = timing_of(cam)
    for _ in range(iterations):
        dt = timing.dt_s(np.nan_to_num(uv))
        C, c = pose_at(C0, c0, vel_w, omega_c, dt)
        uv = project_c(cam, np.einsum("nji,nj->ni", C, X - c))
    return uv
