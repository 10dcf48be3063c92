"""Geodetic conversion: CARLA's formula on (x, -y), and its exact inverse, for every shared town."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps.geodesy import EARTH_RADIUS_EQUA, GeoReference, to_geodetic, to_map

TOWNS = ["Town01", "Town02", "Town04", "Town06", "Town07", "Town10HD"]


@pytest.mark.parametrize("name", TOWNS)
def test_round_trip_below_a_centimetre_over_each_town(town, name):
    rm = town(name)
    ref = GeoReference.of(rm)
    assert (ref.lat_0, ref.lon_0) == (rm.header.lat_0 or 0.0, rm.header.lon_0 or 0.0)
    xs = np.concatenate([lane.x for lane in list(rm.lanes.values())[:200]])
    ys = np.concatenate([lane.y for lane in list(rm.lanes.values())[:200]])
    # the town's lane points plus its bounding box corners, widened by 1 km
    xs = np.concatenate([xs, [xs.min() - 1e3, xs.max() + 1e3]])
    ys = np.concatenate([ys, [ys.min() - 1e3, ys.max() + 1e3]])
    zs = np.linspace(-5.0, 50.0, xs.size)
    lat, lon, alt = to_geodetic(ref, xs, ys, zs)
    assert np.all(np.abs(lat) < 1.0) and np.all(np.abs(lon) < 1.0)
    x2, y2, z2 = to_map(ref, lat, lon, alt)
    err = np.hypot(x2 - xs, y2 - ys)
    assert err.max() <= 0.01, err.max()
    assert np.abs(z2 - zs).max() <= 0.01


def test_matches_carla_formula_on_the_flipped_frame():
    """CARLA: LatLonAddMeters(lat0, lon0, xc, -yc) with xc = x, yc = -y (so north = +y in the map frame)."""
    ref = GeoReference(0.0, 0.0)
    lat, lon, alt = to_geodetic(ref, 100.0, 0.0, 2.0)
    assert lon == pytest.approx(100.0 * 180.0 / (math.pi * EARTH_RADIUS_EQUA), rel=1e-12)
    assert lat == pytest.approx(0.0, abs=1e-15) and alt == 2.0
    lat, lon, _ = to_geodetic(ref, 0.0, 100.0)
    expected = 360.0 * math.atan(math.exp(100.0 / EARTH_RADIUS_EQUA)) / math.pi - 90.0
    assert lat == pytest.approx(expected, rel=1e-12) and lat > 0.0, "map +y is north"
    assert lon == 0.0


def test_non_zero_anchor_round_trip_and_scale():
    ref = GeoReference(48.137, 11.575, 519.0)
    lat, lon, alt = to_geodetic(ref, 0.0, 0.0, 0.0)
    assert (lat, lon, alt) == pytest.approx((48.137, 11.575, 519.0), abs=1e-9)
    x, y, z = to_map(ref, *to_geodetic(ref, 1234.5, -987.6, 3.0))
    assert (x, y, z) == pytest.approx((1234.5, -987.6, 3.0), abs=1e-6)
    # one degree of longitude spans cos(lat_0) * R * pi / 180 m on CARLA's scaled Mercator
    x1, _, _ = to_map(ref, 48.137, 12.575)
    assert x1 == pytest.approx(math.cos(math.radians(48.137)) * EARTH_RADIUS_EQUA * math.pi / 180.0, rel=1e-12)
