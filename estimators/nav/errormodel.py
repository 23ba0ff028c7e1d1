"""The 15-state INS error model (paper B, eqs. 16-18), with every first-order term.

State ``dx = [dr (3), dv (3), psi (3), ba (3), bg (3)]`` (see the package docstring).
Linearising :mod:`.strapdown` (``C_nb_ins = (I - [psi x]) C_nb``):

    dr' = -[rho x]-like transport terms (exact below) + dv
    dv' = [f_n x] psi + C_nb ba - [(2 w_ie + w_en) x] dv + [v x] (2 dw_ie + dw_en) + dg
    psi' = -[w_in x] psi + dw_ie + dw_en - C_nb bg

where ``dw_ie``, ``dw_en`` are the changes of Earth rate and transport rate with the
position and velocity errors, and ``dg`` the change of normal gravity with latitude and
height. Paper B's F11 keeps the ``-Omega_en`` (position), ``Omega`` (velocity), ``f^n x``
and ``-Omega_in`` blocks; F12 the ``C_b^n`` and ``-C_b^n`` sensor blocks. Sensor errors
are random constants.
"""

from __future__ import annotations

import math

import numpy as np

from scenegen.geometry.earth import RATE
from scenegen.geometry.rotations import rotvec_log

from .strapdown import NavState, _gravity, _radii, _skew, earth_rates, exp_so3

DR, DV, PSI, BA, BG = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
N_STATES = 15


def F_matrix(s: NavState, f_b) -> np.ndarray:
    """Continuous-time F (15 x 15) at state ``s`` with specific force ``f_b`` (m/s^2, body)."""
    lat, h, v = s.lat, s.h, s.vel_n
    vN, vE, vD = v
    w_ie, w_en, R_M, R_N = earth_rates(lat, h, v)
    rm, rn = R_M + h, R_N + h
    cl, sl = math.cos(lat), math.sin(lat)
    tl = sl / cl
    # d(lat)/d(dr_N) = 1 / rm, d(h)/d(dr_D) = -1
    F = np.zeros((15, 15))
    # position: d/dt of (dlat rm, dlon rn cos lat, -dh)
    F[0, 0] = -vD / rm
    F[0, 2] = vN / rm
    F[0, 3] = 1.0
    F[1, 0] = vE * tl / rm
    F[1, 1] = -vD / rn - vN * tl / rm
    F[1, 2] = vE / rn
    F[1, 4] = 1.0
    F[2, 5] = 1.0
    # rates as functions of (dr, dv): d w_ie / d dr, d w_en / d dr, d w_en / d dv
    dwie_dr = np.zeros((3, 3))
    dwie_dr[:, 0] = np.array([-sl, 0.0, -cl]) * RATE / rm
    dwen_dr = np.zeros((3, 3))
    dwen_dr[0, 2] = vE / rn**2  # dh = -dr_D
    dwen_dr[1, 2] = -vN / rm**2
    dwen_dr[2, 0] = -vE / (cl * cl * rn) / rm
    dwen_dr[2, 2] = -vE * tl / rn**2
    dwen_dv = np.zeros((3, 3))
    dwen_dv[0, 1] = 1.0 / rn
    dwen_dv[1, 0] = -1.0 / rm
    dwen_dv[2, 1] = -tl / rn
    # gravity: dg_D / d lat and / d h
    eps_lat, eps_h = 1e-6, 1.0
    dg_dlat = (_gravity(lat + eps_lat, h) - _gravity(lat - eps_lat, h)) / (2 * eps_lat)
    dg_dh = (_gravity(lat, h + eps_h) - _gravity(lat, h - eps_h)) / (2 * eps_h)
    C = s.C_nb
    Vx = _skew(v)
    F[DV, DR] = Vx @ (2.0 * dwie_dr + dwen_dr)
    F[5, 0] += dg_dlat / rm
    F[5, 2] += -dg_dh
    F[DV, DV] = -_skew(2.0 * w_ie + w_en) + Vx @ dwen_dv
    F[DV, PSI] = _skew(C @ f_b)
    F[DV, BA] = C
    F[PSI, DR] = dwie_dr + dwen_dr
    F[PSI, DV] = dwen_dv
    F[PSI, PSI] = -_skew(w_ie + w_en)
    F[PSI, BG] = -C
    return F


def noise_matrices(s: NavState, accel_vrw: float, gyro_arw: float) -> tuple[np.ndarray, np.ndarray]:
    """``G`` (15 x 6) and the white-noise spectral density ``Q_c`` (6 x 6) of the IMU noise:
    accelerometer velocity random walk (m/s/sqrt(s)) and gyro angle random walk (rad/sqrt(s))."""
    G = np.zeros((15, 6))
    G[DV, 0:3] = s.C_nb
    G[PSI, 3:6] = -s.C_nb
    Qc = np.diag([accel_vrw**2] * 3 + [gyro_arw**2] * 3)
    return G, Qc


def discretise(F: np.ndarray, G: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``Phi = I + F dt + (F dt)^2 / 2`` and ``Q_d`` by the trapezoidal rule."""
    Fd = F * dt
    Phi = np.eye(len(F)) + Fd + 0.5 * (Fd @ Fd)
    GQG = G @ Qc @ G.T
    Qd = 0.5 * (Phi @ GQG @ Phi.T + GQG) * dt
    return Phi, Qd


def state_error(ins: NavState, ref: NavState) -> np.ndarray:
    """The navigation error ``(dr, dv, psi)`` (9,) of ``ins`` with respect to ``ref``."""
    R_M, R_N = _radii(ref.lat)
    dr = np.array(
        [(ins.lat - ref.lat) * (R_M + ref.h), (ins.lon - ref.lon) * (R_N + ref.h) * math.cos(ref.lat), -(ins.h - ref.h)]
    )
    E = ins.C_nb @ ref.C_nb.T  # = I - [psi x] to first order
    psi = rotvec_log(E.T)
    return np.concatenate([dr, ins.vel_n - ref.vel_n, psi])


def perturb(ref: NavState, dx) -> NavState:
    """The state whose :func:`state_error` with respect to ``ref`` is ``dx[:9]``."""
    R_M, R_N = _radii(ref.lat)
    lat = ref.lat + dx[0] / (R_M + ref.h)
    lon = ref.lon + dx[1] / ((R_N + ref.h) * math.cos(ref.lat))
    return NavState(lat, lon, ref.h - dx[2], ref.vel_n + dx[3:6], exp_so3(-np.asarray(dx[6:9])) @ ref.C_nb)
