"""Local frame <-> WGS84: round trips and agreement with pyproj's geodesics."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pyproj import CRS, Geod, Transformer

from gcsplan.geo import LocalFrame, geodesic_distance_m

ORIGINS = [(36.59, -84.25), (0.0, 0.0), (-33.9, 151.2), (64.1, -21.9), (51.5, 179.9)]


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_round_trip_within_100_km_is_below_a_millimetre(lat0, lon0):
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-100e3, 100e3, size=(2, 2000))
    lat, lon = frame.enu_to_geodetic(x, y)
    x2, y2 = frame.geodetic_to_enu(lat, lon)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_frame_equals_pyprojs_transformation_between_the_two_crs(lat0, lon0):
    # LocalFrame gives PROJ its pipelines directly; they must be the operation that pyproj
    # resolves between EPSG:4326 and the frame's transverse Mercator (same numbers, both ways).
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    local = CRS.from_proj4(f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k_0=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m")
    wgs84 = CRS.from_epsg(4326)
    forward = Transformer.from_crs(wgs84, local, always_xy=True)
    inverse = Transformer.from_crs(local, wgs84, always_xy=True)
    rng = np.random.default_rng(11)
    x, y = rng.uniform(-150e3, 150e3, size=(2, 5000))
    lon_ref, lat_ref = inverse.transform(x, y)
    lat, lon = frame.enu_to_geodetic(x, y)
    assert np.max(np.abs(lat - lat_ref)) <= 1e-12 and np.max(np.abs(lon - lon_ref)) <= 1e-12
    x_ref, y_ref = forward.transform(lon_ref, lat_ref)
    x2, y2 = frame.geodetic_to_enu(lat_ref, lon_ref)
    assert np.max(np.hypot(x2 - x_ref, y2 - y_ref)) <= 1e-9


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_origin_maps_to_zero_and_axes_point_east_and_north(lat0, lon0):
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    x, y = frame.geodetic_to_enu(lat0, lon0)
    assert abs(x) < 1e-6 and abs(y) < 1e-6
    geod = Geod(ellps="WGS84")
    for azimuth, ex, ey in ((0.0, 0.0, 1.0), (90.0, 1.0, 0.0)):
        lon1, lat1, _ = geod.fwd(lon0, lat0, azimuth, 1000.0)
        x, y = frame.geodetic_to_enu(lat1, lon1)
        assert float(x) == pytest.approx(1000.0 * ex, abs=0.2)
        assert float(y) == pytest.approx(1000.0 * ey, abs=0.2)


@pytest.mark.parametrize("lat0, lon0", ORIGINS)
def test_planar_distances_agree_with_geodesics(lat0, lon0):
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    rng = np.random.default_rng(5)
    xy1 = rng.uniform(-50e3, 50e3, size=(2, 500))
    xy2 = rng.uniform(-50e3, 50e3, size=(2, 500))
    lat1, lon1 = frame.enu_to_geodetic(*xy1)
    lat2, lon2 = frame.enu_to_geodetic(*xy2)
    geodesic = geodesic_distance_m(lat1, lon1, lat2, lon2)
    planar = np.hypot(*(xy2 - xy1))
    # Transverse Mercator scale within 50 km of the central meridian: 1 + x^2 / (2 R^2) <= 1 + 3.1e-5.
    np.testing.assert_allclose(planar, geodesic, rtol=4e-5)


def test_geodesic_distance_matches_pyproj():
    d = geodesic_distance_m(36.59, -84.25, 36.70, -84.10)
    _, _, expected = Geod(ellps="WGS84").inv(-84.25, 36.59, -84.10, 36.70)
    assert float(d) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "lat, lon, message",
    [
        (95.0, 0.0, "origin_lat_deg: must be within [-89, 89] degrees, got 95.0"),
        (0.0, 200.0, "origin_lon_deg: must be within [-180, 180] degrees, got 200.0"),
        (float("nan"), 0.0, "origin_lat_deg: must be within [-89, 89] degrees, got nan"),
    ],
)
def test_invalid_origin_is_refused(lat, lon, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        LocalFrame(origin_lat_deg=lat, origin_lon_deg=lon)


def test_shape_mismatch_is_refused():
    frame = LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0)
    with pytest.raises(ValueError, match=r"x_m and y_m: shapes differ, \(2,\) vs \(3,\)"):
        frame.enu_to_geodetic(np.zeros(2), np.zeros(3))
