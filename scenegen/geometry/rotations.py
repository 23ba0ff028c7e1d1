"""Rotation conventions: elementary rotations, omega-phi-kappa, roll-pitch-yaw, quaternions.

All functions are pure and work on stacks: an angle array of shape ``(...,)`` gives
matrices of shape ``(..., 3, 3)``. Elementary rotations are *active* (they rotate a
vector; equivalently ``C_ab = rot_x(a)`` takes coordinates in a frame b, obtained by
rotating a by ``a`` about its x axis, into a).

- OPK (paper A): ``C_wp = rot_x(omega) @ rot_y(phi) @ rot_z(kappa)``; the matrix R of
  the collinearity equation (eq. 1), which maps ground into camera coordinates, is
  ``C_pw = C_wp.T`` (the classical ``M = M_kappa M_phi M_omega``).
- RPY (paper B, eq. 3): ``C_nb = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)``.
- Quaternions are Hamilton, scalar first: ``q_wxyz``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import check_shape


def _elementary(angle: np.ndarray, i: int, j: int) -> np.ndarray:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    k = 3 - i - j
    out[..., k, k] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def rot_x(angle) -> np.ndarray:
    """Active rotation about x by ``angle`` (rad); shape ``angle.shape + (3, 3)``."""
    return _elementary(angle, 1, 2)


def rot_y(angle) -> np.ndarray:
    """Active rotation about y by ``angle`` (rad)."""
    return _elementary(angle, 2, 0)


def rot_z(angle) -> np.ndarray:
    """Active rotation about z by ``angle`` (rad)."""
    return _elementary(angle, 0, 1)


def skew(v) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``; ``(..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def C_wp_from_opk(opk) -> np.ndarray:
    """Camera-to-ground rotation from omega, phi, kappa (rad), ``(..., 3) -> (..., 3, 3)``."""
    opk = np.asarray(opk, dtype=float)
    return rot_x(opk[..., 0]) @ rot_y(opk[..., 1]) @ rot_z(opk[..., 2])


def opk_from_C_wp(C_wp) -> np.ndarray:
    """Inverse of :func:`C_wp_from_opk`; phi in [-pi/2, pi/2], ``(..., 3, 3) -> (..., 3)``.

    With ``C_wp = Rx(o) Ry(p) Rz(k)``: ``C[0,2] = sin p``, ``C[0,0] = cos p cos k``,
    ``C[0,1] = -cos p sin k``, ``C[1,2] = -sin o cos p``, ``C[2,2] = cos o cos p``.
    """
    C = np.asarray(C_wp, dtype=float)
    phi = np.arcsin(np.clip(C[..., 0, 2], -1.0, 1.0))
    omega = np.arctan2(-C[..., 1, 2], C[..., 2, 2])
    kappa = np.arctan2(-C[..., 0, 1], C[..., 0, 0])
    return np.stack([omega, phi, kappa], axis=-1)


def C_nb_from_rpy(rpy) -> np.ndarray:
    """Body-to-navigation rotation from roll, pitch, yaw (rad), Z-Y-X."""
    rpy = np.asarray(rpy, dtype=float)
    return rot_z(rpy[..., 2]) @ rot_y(rpy[..., 1]) @ rot_x(rpy[..., 0])


def rpy_from_C_nb(C_nb) -> np.ndarray:
    """Inverse of :func:`C_nb_from_rpy`; pitch in [-pi/2, pi/2], yaw in (-pi, pi]."""
    C = np.asarray(C_nb, dtype=float)
    pitch = np.arcsin(np.clip(-C[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def q_wxyz_from_matrix(C) -> np.ndarray:
    """Unit quaternion (scalar first, w >= 0) of a rotation matrix, ``(..., 3, 3) -> (..., 4)``."""
    C = np.asarray(C, dtype=float)
    flat = C.reshape(-1, 3, 3)
    q = Rotation.from_matrix(flat).as_quat(scalar_first=True)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(C.shape[:-2] + (4,))


def matrix_from_q_wxyz(q_wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion (scalar first); normalised first."""
    q = np.asarray(q_wxyz, dtype=float)
    flat = q.reshape(-1, 4)
    return Rotation.from_quat(flat, scalar_first=True).as_matrix().reshape(q.shape[:-1] + (3, 3))


def rotvec_exp(phi) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), ``(..., 3) -> (..., 3, 3)``."""
    phi = np.asarray(phi, dtype=float)
    return Rotation.from_rotvec(phi.reshape(-1, 3)).as_matrix().reshape(phi.shape[:-1] + (3, 3))


def rotvec_log(C) -> np.ndarray:
    """Rotation vector of a rotation matrix, ``(..., 3, 3) -> (..., 3)``."""
    C = np.asarray(C, dtype=float)
    return Rotation.from_matrix(C.reshape(-1, 3, 3)).as_rotvec().reshape(C.shape[:-2] + (3,))


def angle_between(C_a, C_b) -> np.ndarray:
    """Angle (rad) of the rotation ``C_a.T @ C_b``; ``(..., 3, 3)`` pairs -> ``(...,)``."""
    R = np.swapaxes(np.asarray(C_a), -1, -2) @ np.asarray(C_b)
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def check_rotation(name: str, C) -> np.ndarray:
    """Validate a stack of rotation matrices (orthonormal, det +1)."""
    C = np.asarray(C, dtype=float)
    if C.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got {C.shape}")
    check_shape(name, C.reshape(-1, 9), (None, 9))
    eye = np.swapaxes(C, -1, -2) @ C
    if not np.allclose(eye, np.eye(3), atol=1e-6) or not np.all(np.linalg.det(C) > 0):
        raise ValueError(f"{name}: expected proper rotation matrices (C.T C = I, det = +1)")
    return C
