"""WGS-84 Earth model: geodetic and ECEF coordinates, local frames, normal gravity.

Frames: ``e`` ECEF; ``n`` NED at a geodetic position; ``w`` ENU at the anchor.
Latitude and longitude in radians, heights above the ellipsoid in metres.
"""

from __future__ import annotations

import numpy as np

A = 6378137.0  # semi-major axis (m)
F = 1 / 298.257223563  # flattening
E2 = F * (2 - F)  # first eccentricity squared
B = A * (1 - F)
RATE = 7.2921151467e-5  # Earth rotation rate (rad/s)
GM = 3.986004418e14  # (m^3/s^2)
GAMMA_E = 9.7803253359  # normal gravity at the equator (m/s^2)
K_SOMIGLIANA = 0.00193185265241
M_RATIO = RATE**2 * A**2 * B / GM


def radii(lat) -> tuple[np.ndarray, np.ndarray]:
    """Meridian (R_N) and transverse (R_E) radii of curvature (m)."""
    s2 = np.sin(lat) ** 2
    d = 1 - E2 * s2
    return A * (1 - E2) / d**1.5, A / np.sqrt(d)


def ecef_from_lla(lla) -> np.ndarray:
    """ECEF position (m) from (lat, lon, h), ``(..., 3) -> (..., 3)``."""
    lla = np.asarray(lla, dtype=float)
    lat, lon, h = lla[..., 0], lla[..., 1], lla[..., 2]
    _, re = radii(lat)
    cl = np.cos(lat)
    return np.stack(
        [(re + h) * cl * np.cos(lon), (re + h) * cl * np.sin(lon), (re * (1 - E2) + h) * np.sin(lat)], axis=-1
    )


def lla_from_ecef(r_e) -> np.ndarray:
    """(lat, lon, h) from ECEF (m), iterated to sub-micrometre accuracy."""
    r = np.asarray(r_e, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1 - E2))
    for _ in range(8):
        _, re = radii(lat)
        h = p / np.cos(lat) - re
        lat = np.arctan2(z, p * (1 - E2 * re / (re + h)))
    _, re = radii(lat)
    h = p / np.cos(lat) - re
    return np.stack([lat, lon, h], axis=-1)


def C_en(lat, lon) -> np.ndarray:
    """Rotation from local NED at (lat, lon) into ECEF, ``(...,) -> (..., 3, 3)``."""
    lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    out = np.empty(lat.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = -sl * co, -so, -cl * co
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = -sl * so, co, -cl * so
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = cl, 0.0, -sl
    return out


def C_ew(lat0, lon0) -> np.ndarray:
    """Rotation from the ENU map frame at the anchor into ECEF."""
    from .axes import C_wa

    return C_en(lat0, lon0) @ C_wa.T


def normal_gravity(lat, h) -> np.ndarray:
    """Magnitude of WGS-84 normal gravity (m/s^2), Somigliana with the 2nd-order height term."""
    s2 = np.sin(lat) ** 2
    g0 = GAMMA_E * (1 + K_SOMIGLIANA * s2) / np.sqrt(1 - E2 * s2)
    return g0 * (1 - 2 / A * (1 + F + M_RATIO - 2 * F * s2) * h + 3 / A**2 * h**2)


def gravity_n(lat, h) -> np.ndarray:
    """Normal gravity vector in NED (m/s^2): ``[0, 0, g]``, ``(...,) -> (..., 3)``."""
    g = normal_gravity(np.asarray(lat, dtype=float), np.asarray(h, dtype=float))
    z = np.zeros_like(g)
    return np.stack([z, z, g], axis=-1)


class Anchor:
    """The geodetic origin of a scenario's map frame w (ENU) and conversions from it.

    A small value class (immutable after construction): lat, lon in radians, h in metres.
    """

    __slots__ = ("lat", "lon", "h", "r0_e", "C_ew")

    def __init__(self, lat: float, lon: float, h: float):
        object.__setattr__(self, "lat", float(lat))
        object.__setattr__(self, "lon", float(lon))
        object.__setattr__(self, "h", float(h))
        object.__setattr__(self, "r0_e", ecef_from_lla([lat, lon, h]))
        object.__setattr__(self, "C_ew", C_ew(lat, lon))

    def __setattr__(self, *_):
        raise AttributeError("Anchor is immutable")

    def ecef_from_w(self, p_w) -> np.ndarray:
        return self.r0_e + np.asarray(p_w) @ self.C_ew.T

    def w_from_ecef(self, r_e) -> np.ndarray:
        return (np.asarray(r_e) - self.r0_e) @ self.C_ew

    def lla_from_w(self, p_w) -> np.ndarray:
        return lla_from_ecef(self.ecef_from_w(p_w))

    def C_wn(self, lla) -> np.ndarray:
        """Rotation from local NED at positions ``lla (..., 3)`` into w."""
        lla = np.asarray(lla)
        return self.C_ew.T @ C_en(lla[..., 0], lla[..., 1])
