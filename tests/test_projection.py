"""The dataset's map projection (scenegen.survey.projection): UTM zones from pyproj's database
against the zones' definition, analytic points of the projection, and one-line refusals."""

from __future__ import annotations

import numpy as np
import pytest

from scenegen import scenario
from scenegen.errors import ScenarioError
from scenegen.survey.projection import map_crs, utm_epsg


@pytest.mark.parametrize(
    "lat, lon, epsg",
    [
        (37.5838, 127.0587, 32652),  # the paper scenarios' anchor: zone 52N
        (-33.9, 18.4, 32734),  # Cape Town: 34S
        (60.0, 4.0, 32632),  # the Norway exception: 32V is widened west, 4 E is in zone 32, not 31
        (78.0, 10.0, 32633),  # Svalbard: zone 33X spans 9-21 E
        (0.5, -0.5, 32630),
    ],
)
def test_utm_zone(lat, lon, epsg):
    assert utm_epsg(lat, lon) == epsg


def test_regular_zones_follow_the_six_degree_rule():
    rng = np.random.default_rng(7)
    for lat, lon in zip(rng.uniform(-79, 55, 40), rng.uniform(-179.5, 179.5, 40)):
        zone = int((lon + 180) // 6) + 1
        if abs(lon - (-180 + 6 * (zone - 1))) < 1e-6:
            continue
        assert utm_epsg(lat, lon) == (32600 if lat >= 0 else 32700) + zone


def test_projection_at_the_central_meridian_and_round_trip():
    crs = map_crs(0.0, 3.0)  # zone 31N; its central meridian is 3 E
    e, n = crs.projected_from_lla(0.0, 3.0)
    assert e == pytest.approx(500000.0, abs=1e-6) and n == pytest.approx(0.0, abs=1e-6)
    # on the central meridian the northing is the meridian arc times k0 = 0.9996 (WGS-84: 1 deg
    # of latitude from the equator is 110,574.389 m of arc)
    _, n1 = crs.projected_from_lla(1.0, 3.0)
    assert n1 == pytest.approx(0.9996 * 110574.389, abs=0.01)
    lat, lon = crs.lla_from_projected(*crs.projected_from_lla(0.7, 3.4))
    assert lat == pytest.approx(0.7, abs=1e-10) and lon == pytest.approx(3.4, abs=1e-10)


@pytest.mark.parametrize(
    "lat, epsg, match",
    [
        (85.0, 0, "outside UTM"),
        (37.0, 4326, "not a projected CRS"),
        (37.0, 32631, "outside EPSG:32631's area of use"),
        (37.0, 999999, "not in the EPSG database"),
    ],
)
def test_refusals(lat, epsg, match):
    with pytest.raises(ScenarioError, match=match):
        map_crs(lat, 127.0, epsg)


def test_scenario_checks_its_projection():
    s = scenario.with_overrides("ci-at-clean", {"anchor": {"epsg": 32652}}, {})
    assert map_crs(s.anchor.lat_deg, s.anchor.lon_deg, s.anchor.epsg).name == "WGS 84 / UTM zone 52N"
    with pytest.raises(ScenarioError, match="anchor.epsg: EPSG:4326"):
        scenario.with_overrides("ci-at-clean", {"anchor": {"epsg": 4326}}, {})
    with pytest.raises(ScenarioError, match="anchor.geoid_undulation_m"):
        scenario.with_overrides("ci-at-clean", {"anchor": {"geoid_undulation_m": 500.0}}, {})
