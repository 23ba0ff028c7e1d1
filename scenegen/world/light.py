"""Light: the sun's position from date, time and place (NOAA), and Lambert shading with sky light.

Solar position: the NOAA Global Monitoring Laboratory's solar calculator (the algorithm of
Meeus, *Astronomical Algorithms*, as in NOAA's spreadsheet): Julian century, the sun's
geometric mean longitude and anomaly, the equation of centre, apparent longitude,
obliquity with nutation, declination, the equation of time, the true solar time, the
hour angle, then zenith and azimuth, with NOAA's atmospheric refraction correction.
Accurate to about 0.01 degrees for years 1800-2100 (tested against NREL's SPA example).

Shading: a Lambertian surface of normal ``n`` (unit, frame w) under the sun ``s`` (unit,
towards the sun) and a uniform sky receives
``E = E_sun max(0, n . s) (1 - shadow) + E_sky (1 + n_z) / 2``; rendered colours are the
albedo times ``E / E_ref``, ``E_ref`` being level, unshadowed ground, so level ground keeps
its albedo colour and slopes and shadows are brighter or darker relative to it.
``diffuse_fraction`` (cloud cover) is the sky's share of the level-ground irradiance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

import numpy as np


@dataclass(frozen=True)
class Sun:
    azimuth_rad: float  # clockwise from north
    elevation_rad: float  # above the horizon (refraction included)

    @property
    def direction_w(self) -> np.ndarray:
        """Unit vector towards the sun in the map frame w (ENU)."""
        a, e = self.azimuth_rad, self.elevation_rad
        return np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])


def julian_day(t_utc: datetime) -> float:
    """Julian day of a UTC time."""
    t = t_utc.astimezone(timezone.utc)
    j2000 = datetime(2000, 1, 1, 12, tzinfo=timezone.utc)
    return 2451545.0 + (t - j2000) / timedelta(days=1)


def solar_position(t_utc: datetime, lat_deg: float, lon_deg: float) -> Sun:
    """The sun seen from latitude/longitude (deg, east positive) at UTC time ``t_utc``."""
    jc = (julian_day(t_utc) - 2451545.0) / 36525.0
    L0 = (280.46646 + jc * (36000.76983 + jc * 0.0003032)) % 360.0
    M = 357.52911 + jc * (35999.05029 - 0.0001537 * jc)
    e = 0.016708634 - jc * (0.000042037 + 0.0000001267 * jc)
    Mr = math.radians(M)
    C = (
        math.sin(Mr) * (1.914602 - jc * (0.004817 + 0.000014 * jc))
        + math.sin(2 * Mr) * (0.019993 - 0.000101 * jc)
        + math.sin(3 * Mr) * 0.000289
    )
    true_long = L0 + C
    omega = 125.04 - 1934.136 * jc
    app_long = true_long - 0.00569 - 0.00478 * math.sin(math.radians(omega))
    eps0 = 23 + (26 + (21.448 - jc * (46.815 + jc * (0.00059 - jc * 0.001813))) / 60) / 60
    eps = eps0 + 0.00256 * math.cos(math.radians(omega))
    decl = math.asin(math.sin(math.radians(eps)) * math.sin(math.radians(app_long)))
    y = math.tan(math.radians(eps / 2)) ** 2
    L0r = math.radians(L0)
    eot = 4 * math.degrees(
        y * math.sin(2 * L0r)
        - 2 * e * math.sin(Mr)
        + 4 * e * y * math.sin(Mr) * math.cos(2 * L0r)
        - 0.5 * y * y * math.sin(4 * L0r)
        - 1.25 * e * e * math.sin(2 * Mr)
    )  # minutes
    t = t_utc.astimezone(timezone.utc)
    minutes = t.hour * 60 + t.minute + (t.second + t.microsecond * 1e-6) / 60
    tst = (minutes + eot + 4 * lon_deg) % 1440.0
    ha = tst / 4 - 180.0 if tst / 4 >= 0 else tst / 4 + 180.0
    lat = math.radians(lat_deg)
    har = math.radians(ha)
    cos_z = math.sin(lat) * math.sin(decl) + math.cos(lat) * math.cos(decl) * math.cos(har)
    zen = math.degrees(math.acos(max(-1.0, min(1.0, cos_z))))
    sz = math.sin(math.radians(zen))
    if abs(math.cos(lat) * sz) < 1e-12:
        az = 180.0 if lat_deg > 0 else 0.0
    else:
        ca = (math.sin(lat) * math.cos(math.radians(zen)) - math.sin(decl)) / (math.cos(lat) * sz)
        a = math.degrees(math.acos(max(-1.0, min(1.0, ca))))
        az = (a + 180.0) % 360.0 if ha > 0 else (540.0 - a) % 360.0
    elev = 90.0 - zen
    return Sun(math.radians(az), math.radians(elev + refraction_deg(elev)))


def refraction_deg(elevation_deg: float) -> float:
    """NOAA's approximation of atmospheric refraction (deg) at an apparent elevation."""
    h = elevation_deg
    if h > 85.0:
        return 0.0
    te = math.tan(math.radians(h))
    if h > 5.0:
        r = 58.1 / te - 0.07 / te**3 + 0.000086 / te**5
    elif h > -0.575:
        r = 1735.0 + h * (-518.2 + h * (103.4 + h * (-12.79 + h * 0.711)))
    else:
        r = -20.772 / te
    return r / 3600.0


def irradiance_ratio(normals_w, sun: Sun, diffuse_fraction: float, shadow=0.0) -> np.ndarray:
    """``E / E_ref`` (module docstring) for unit normals ``(..., 3)`` in w; ``shadow`` in
    [0, 1] (1: the sun is blocked) broadcast against the normals' leading shape."""
    n = np.asarray(normals_w, dtype=float)
    s = sun.direction_w
    sin_e = max(s[2], 1e-3)
    direct_ref = (1.0 - diffuse_fraction) / sin_e  # E_sun / E_ref: level ground gets E_sun sin(e)
    lam = np.clip(n @ s, 0.0, None)
    sky = diffuse_fraction * (1.0 + n[..., 2]) / 2.0
    return (direct_ref * lam * (1.0 - np.asarray(shadow, dtype=float)) + sky).astype(np.float32)


def display_multiplier(ratio) -> np.ndarray:
    """The factor on sRGB-coded colours that multiplies their linear values by ``ratio``
    (exact for a pure 2.2 power law; the sRGB curve's linear toe is below 1 % of white)."""
    return np.power(np.clip(np.asarray(ratio, dtype=np.float32), 0.0, None), np.float32(1 / 2.2))
