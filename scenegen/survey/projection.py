"""The dataset's map projection: the WGS-84 UTM zone of the anchor (:func:`utm_zone`) or a
projected EPSG the scenario names, its definition from pyproj's EPSG database, and the
conversions between WGS-84 geodetic coordinates and it.

Every georeferenced file the survey package writes names its CRS (``EPSG:NNNNN``) and its height
datum (:data:`HEIGHTS_ELLIPSOIDAL` or :data:`HEIGHTS_ORTHOMETRIC`). Heights stay ellipsoidal
(WGS-84) in the projected files; EXIF's GPSAltitude, which its standard defines above sea level,
is the ellipsoidal height minus the scenario's ``[anchor] geoid_undulation_m`` (docs/survey.md).

UTM covers 80 deg S to 84 deg N (the zones' definition; the polar caps use UPS): an anchor beyond
that, an EPSG that is not a projected CRS, or an anchor outside the CRS's area of use is refused
with one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ScenarioError

UTM_LAT_RANGE_DEG = (-80.0, 84.0)
HEIGHTS_ELLIPSOIDAL = "ellipsoidal (WGS-84, m)"
HEIGHTS_ORTHOMETRIC = "orthometric (m): WGS-84 ellipsoidal height minus a constant geoid undulation"


@dataclass(frozen=True)
class MapCrs:
    epsg: int
    name: str  # as the EPSG database spells it, e.g. "WGS 84 / UTM zone 52N"

    @property
    def code(self) -> str:
        return f"EPSG:{self.epsg}"

    def projected_from_lla(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """Easting, northing (m) of geodetic positions (deg)."""
        e, n = _to_projected(self.epsg).transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(e, float), np.asarray(n, float)

    def lla_from_projected(self, easting, northing) -> tuple[np.ndarray, np.ndarray]:
        """Latitude, longitude (deg) of projected positions (m)."""
        lon, lat = _to_projected(self.epsg).transform(
            np.asarray(easting, float), np.asarray(northing, float), direction="INVERSE"
        )
        return np.asarray(lat, float), np.asarray(lon, float)


@lru_cache(maxsize=8)
def _to_projected(epsg: int):
    from pyproj import Transformer

    return Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True)


def utm_zone(lat_deg: float, lon_deg: float) -> int:
    """The UTM zone number of (lat, lon) by the grid's definition (NGA.SIG.0012_2.0.0_UTMUPS):
    6-degree zones from 180 W, with zone 32 widened over 56-64 N, 3-12 E (south-west Norway) and
    the four wide zones 31, 33, 35, 37 over 72-84 N (Svalbard). EPSG's areas of use for the UTM
    CRSs are the regular 6-degree bands, so the exceptions are applied here."""
    lo, hi = UTM_LAT_RANGE_DEG
    if not lo <= lat_deg <= hi:
        raise ScenarioError(
            f"anchor.lat_deg: {lat_deg:g} is outside UTM's {lo:g}..{hi:g} deg; give a projected anchor.epsg "
            "(e.g. a polar stereographic CRS)"
        )
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    zone = min(int((lon + 180.0) // 6.0) + 1, 60)
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    if lat_deg >= 72.0 and 0.0 <= lon < 42.0:
        zone = 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return zone


def utm_epsg(lat_deg: float, lon_deg: float) -> int:
    """The EPSG code of the WGS-84 UTM CRS of (lat, lon): 326NN north of the equator, 327NN south."""
    return (32600 if lat_deg >= 0 else 32700) + utm_zone(lat_deg, lon_deg)


def map_crs(lat_deg: float, lon_deg: float, epsg: int = 0) -> MapCrs:
    """The dataset's projected CRS: ``epsg`` when given (> 0), else the anchor's UTM zone."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    code = epsg if epsg > 0 else utm_epsg(lat_deg, lon_deg)
    try:
        crs = CRS.from_epsg(code)
    except CRSError:
        raise ScenarioError(f"anchor.epsg: {code} is not in the EPSG database") from None
    if not crs.is_projected:
        raise ScenarioError(f"anchor.epsg: EPSG:{code} ({crs.name}) is not a projected CRS; give one in metres")
    if crs.axis_info and crs.axis_info[0].unit_name not in ("metre", "meter"):
        raise ScenarioError(f"anchor.epsg: EPSG:{code} ({crs.name}) is in {crs.axis_info[0].unit_name}, not metres")
    aou = crs.area_of_use
    if epsg > 0 and aou is not None:  # a given CRS must hold the anchor (UTM's own zone holds it by definition)
        w, s, e, n = aou.bounds
        inside_lon = w <= lon_deg <= e if w <= e else (lon_deg >= w or lon_deg <= e)  # across the antimeridian
        if not (s <= lat_deg <= n and inside_lon):
            raise ScenarioError(
                f"anchor.epsg: the anchor ({lat_deg:g}, {lon_deg:g}) is outside EPSG:{code}'s area of use "
                f"({crs.name}: lat {s:g}..{n:g}, lon {w:g}..{e:g})"
            )
    return MapCrs(code, crs.name)
