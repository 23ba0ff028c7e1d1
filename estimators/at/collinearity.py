"""Collinearity, paper A eq. (1), with analytic Jacobians.

Photo coordinates ``xy_m`` are metres on the sensor in frame p (x right, y up, origin
at the principal point, so ``x_p = y_p = 0``). The exterior orientation of an image is
``eo = (X_c, Y_c, Z_c, omega, phi, kappa)`` (m, rad) with
``C_wp = Rx(omega) Ry(phi) Rz(kappa)`` and the matrix of eq. (1)
``R = C_pw = C_wp.T`` (ground to camera):

    u = R (X - X_c),   x = -c u_x / u_z,   y = -c u_y / u_z.

All functions work on stacks: ``eo (n, 6)``, ``X_w (n, 3)`` -> ``(n, 2)``.
"""

from __future__ import annotations

import numpy as np

from scenegen.geometry.rotations import rot_x, rot_y, rot_z

_E = np.eye(3)


def R_from_opk(opk) -> np.ndarray:
    """Eq. (1)'s R = C_pw (ground to camera) from omega-phi-kappa (rad), ``(n, 3) -> (n, 3, 3)``."""
    opk = np.asarray(opk, dtype=float)
    return np.swapaxes(rot_x(opk[..., 0]) @ rot_y(opk[..., 1]) @ rot_z(opk[..., 2]), -1, -2)


def project(eo, X_w, c_m: float, image=None) -> np.ndarray:
    """Photo coordinates (m) of ground points ``X_w (n, 3)`` seen from ``eo`` (``(n, 6)``,
    or per image with ``image`` indices); eq. (1)."""
    eo = np.asarray(eo, dtype=float)
    if image is None:
        image = np.arange(len(eo))
    R = R_from_opk(eo[:, 3:6])[image]
    d = np.asarray(X_w, dtype=float) - eo[image, :3]
    u = R[:, :, 0] * d[:, 0:1] + R[:, :, 1] * d[:, 1:2] + R[:, :, 2] * d[:, 2:3]
    return -c_m * u[:, :2] / u[:, 2:3]


def depth(eo, X_w, image=None) -> np.ndarray:
    """Distance of the point in front of the camera, ``-u_z`` (m; positive in front); ``eo``
    per point, or per image with ``image`` indices as in :func:`project`."""
    eo = np.asarray(eo, dtype=float)
    if image is None:
        image = np.arange(len(eo))
    Rz = R_from_opk(eo[:, 3:6])[:, 2, :][image]  # the third row of R
    return -np.sum(Rz * (np.asarray(X_w, dtype=float) - eo[image, :3]), axis=1)


def _mv(M, v):
    """Stacked 3 x 3 times 3-vector, ``(n, 3, 3) @ (n, 3) -> (n, 3)`` (faster than einsum here)."""
    return M[:, :, 0] * v[:, 0:1] + M[:, :, 1] * v[:, 1:2] + M[:, :, 2] * v[:, 2:3]


def jacobians(eo, X_w, c_m: float, image=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (1) and its derivatives.

    ``eo`` is ``(n, 6)``, one row per observation, or with ``image`` (``(n,)`` int) one
    row per image, indexed by ``image``. Returns ``xy (n, 2)`` (m), ``J_eo (n, 2, 6)`` =
    d xy / d (X_c, Y_c, Z_c, omega, phi, kappa) and ``J_X (n, 2, 3)`` = d xy / d (X, Y, Z).
    """
    eo = np.asarray(eo, dtype=float)
    if image is None:
        image = np.arange(len(eo))
    o, p, k = eo[:, 3], eo[:, 4], eo[:, 5]
    Rxt = np.swapaxes(rot_x(o), -1, -2)
    Ryt = np.swapaxes(rot_y(p), -1, -2)
    Rzt = np.swapaxes(rot_z(k), -1, -2)
    RzRy = (Rzt @ Ryt)[image]
    R = RzRy @ Rxt[image] if len(eo) < len(image) else (Rzt @ Ryt @ Rxt)[image]
    d = np.asarray(X_w, dtype=float) - eo[image, :3]
    a = _mv(Rxt[image], d)  # Rx^T d
    b = _mv(Ryt[image], a)  # Ry^T Rx^T d
    u = _mv(Rzt[image], b)  # R d
    # d(Rx(w)^T)/dw = -[e_x]x Rx^T, likewise for y and z
    du_do = -_mv(RzRy, np.cross(_E[0], a))
    du_dp = -_mv(Rzt[image], np.cross(_E[1], b))
    du_dk = -np.cross(_E[2], u)
    iz = 1.0 / u[:, 2]
    gx = c_m * u[:, 0] * iz * iz
    gy = c_m * u[:, 1] * iz * iz
    ci = -c_m * iz
    J_X = np.empty((len(u), 2, 3))
    J_X[:, 0, :] = ci[:, None] * R[:, 0, :] + gx[:, None] * R[:, 2, :]
    J_X[:, 1, :] = ci[:, None] * R[:, 1, :] + gy[:, None] * R[:, 2, :]
    J_eo = np.empty((len(u), 2, 6))
    J_eo[:, :, :3] = -J_X
    for j, du in ((3, du_do), (4, du_dp), (5, du_dk)):
        J_eo[:, 0, j] = ci * du[:, 0] + gx * du[:, 2]
        J_eo[:, 1, j] = ci * du[:, 1] + gy * du[:, 2]
    xy = -c_m * u[:, :2] * iz[:, None]
    return xy, J_eo, J_X
