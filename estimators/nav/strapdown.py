"""Strapdown INS mechanisation in the local-level NED frame n.

State: geodetic ``lat, lon`` (rad), ``h`` (m), ``vel_n`` (m/s, NED), ``C_nb`` (body FRD to
NED). Kinematics:

    C_nb' = C_nb [omega_ib_b x] - [omega_in_n x] C_nb
    v_n'  = C_nb f_b - (2 omega_ie_n + omega_en_n) x v_n + g_n
    lat'  = v_N / (R_M + h),  lon' = v_E / ((R_N + h) cos lat),  h' = -v_D

One step uses the IMU samples at both ends of the interval (point samples):
attitude ``C(k+1) = exp(-[zeta x]) C(k) exp([phi x])`` with the body rotation vector
``phi = (w0 + w1) dt / 2 + (w0 x w1) dt^2 / 12`` (coning) and the navigation-frame
rotation ``zeta = omega_in_n dt`` at the mid-interval state; velocity by the
trapezoidal rule on ``C f`` and on the Coriolis and gravity terms at a predicted
mid-point; position by the trapezoidal rule. Second-order accurate; exact rotations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenegen.geometry.earth import E2, GAMMA_E, K_SOMIGLIANA, M_RATIO, RATE, A, F


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def exp_so3(phi) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), Rodrigues."""
    a = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    K = _skew(phi)
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (math.sin(a) / a) * K + ((1.0 - math.cos(a)) / (a * a)) * (K @ K)


def _radii(lat: float) -> tuple[float, float]:
    """Scalar :func:`scenegen.geometry.earth.radii` (meridian, transverse), for the per-sample loop."""
    s2 = math.sin(lat) ** 2
    d = 1.0 - E2 * s2
    return A * (1.0 - E2) / d**1.5, A / math.sqrt(d)


def _gravity(lat: float, h: float) -> float:
    """Scalar :func:`scenegen.geometry.earth.normal_gravity` (m/s^2)."""
    s2 = math.sin(lat) ** 2
    g0 = GAMMA_E * (1 + K_SOMIGLIANA * s2) / math.sqrt(1 - E2 * s2)
    return g0 * (1 - 2 / A * (1 + F + M_RATIO - 2 * F * s2) * h + 3 / A**2 * h**2)


def earth_rates(lat: float, h: float, vel_n) -> tuple[np.ndarray, np.ndarray, float, float]:
    """``omega_ie_n``, transport rate ``omega_en_n`` (rad/s) and the radii ``R_M``, ``R_N`` (m)."""
    R_M, R_N = _radii(lat)
    cl, sl = math.cos(lat), math.sin(lat)
    w_ie = np.array([RATE * cl, 0.0, -RATE * sl])
    w_en = np.array([vel_n[1] / (R_N + h), -vel_n[0] / (R_M + h), -vel_n[1] * sl / cl / (R_N + h)])
    return w_ie, w_en, R_M, R_N


@dataclass(frozen=True)
class NavState:
    lat: float  # rad
    lon: float  # rad
    h: float  # m
    vel_n: np.ndarray  # (3,) m/s NED
    C_nb: np.ndarray  # (3, 3)


def step(s: NavState, f0, f1, w0, w1, dt: float) -> NavState:
    """Advance one IMU interval ``dt`` with specific force ``f`` (m/s^2) and rate ``w``
    (rad/s) sampled in frame b at both ends."""
    phi = 0.5 * (w0 + w1) * dt + _cross(w0, w1) * (dt * dt / 12.0)
    Cb = s.C_nb @ exp_so3(phi)  # body rotation only
    w_ie, w_en, R_M, R_N = earth_rates(s.lat, s.h, s.vel_n)
    dv_f = 0.5 * (s.C_nb @ f0 + Cb @ f1) * dt
    acc0 = -_cross(2.0 * w_ie + w_en, s.vel_n)
    acc0[2] += _gravity(s.lat, s.h)
    # predicted mid-point for the Earth terms
    v_mid = s.vel_n + 0.5 * (dv_f + acc0 * dt)
    h_mid = s.h - 0.5 * dt * v_mid[2]
    lat_mid = s.lat + 0.5 * dt * v_mid[0] / (R_M + s.h)
    w_ie_m, w_en_m, R_Mm, R_Nm = earth_rates(lat_mid, h_mid, v_mid)
    zeta = (w_ie_m + w_en_m) * dt
    acc_m = -_cross(2.0 * w_ie_m + w_en_m, v_mid)
    acc_m[2] += _gravity(lat_mid, h_mid)
    vel = s.vel_n + dv_f - 0.5 * _cross(zeta, dv_f) + acc_m * dt
    C = exp_so3(-zeta) @ Cb
    vm = 0.5 * (s.vel_n + vel)
    h = s.h - dt * vm[2]
    lat = s.lat + dt * vm[0] / (R_Mm + h_mid)
    lon = s.lon + dt * vm[1] / ((R_Nm + h_mid) * math.cos(lat_mid))
    return NavState(lat, lon, h, vel, C)


def orthonormalise(C: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(C)
    return u @ vt
