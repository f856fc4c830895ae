"""Tests of gcsplan.terrain: closed forms, an independent implementation, error paths."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.interpolate import LinearNDInterpolator

from gcsplan.errors import InputError, OutOfTerrainError
from gcsplan.geo import LocalFrame
from gcsplan.terrain import (
    DelaunayTerrain,
    FlatTerrain,
    FunctionTerrain,
    GeographicGridTerrain,
    GridTerrain,
    Interpolation,
    ProjectedGridTerrain,
    Terrain,
    planning_window_m,
    seed_terrain,
)

METHODS = ("bilinear", "triangles")
RTOL = 1e-9


def plane(x, y):
    return 250.0 + 0.3 * x - 0.7 * y


@pytest.fixture
def axes():
    # uneven steps in x and y, an origin away from 0
    return np.linspace(-1200.0, 1800.0, 31), np.linspace(400.0, 2400.0, 21)


def grid_terrain(axes, func, method="bilinear", **kw):
    x, y = axes
    return GridTerrain(x_m=x, y_m=y, heights_m=func(*np.meshgrid(x, y)), method=method, **kw)


def random_inside(rng, extent, n):
    x0, x1, y0, y1 = extent
    return np.vstack((rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)))


def boundary_points(extent):
    x0, x1, y0, y1 = extent
    xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return np.array([[x0, x1, x0, x1, xm, xm, x0, x1], [y0, y0, y1, y1, y0, y1, ym, ym]])


FRAME = LocalFrame(origin_lat_deg=36.4, origin_lon_deg=-84.6)


# --------------------------------------------------------------------------- planes are exact


@pytest.mark.parametrize("method", METHODS)
def test_grid_reproduces_a_plane(axes, method):
    t = grid_terrain(axes, plane, method)
    rng = np.random.default_rng(1)
    xy = np.hstack((random_inside(rng, t.extent_m, 2000), boundary_points(t.extent_m)))
    np.testing.assert_allclose(t.height_m(xy), plane(*xy), rtol=RTOL)
    nodes = np.vstack([g.ravel() for g in np.meshgrid(*axes)])
    np.testing.assert_allclose(t.height_m(nodes), plane(*nodes), rtol=RTOL)


@pytest.mark.parametrize("method", METHODS)
def test_geographic_grid_reproduces_a_plane_in_lat_lon(method):
    lat = np.linspace(36.0, 37.0, 121)
    lon = np.linspace(-85.0, -84.0, 241)

    def geo_plane(lat_deg, lon_deg):
        return 100.0 + 400.0 * (lat_deg - 36.0) - 250.0 * (lon_deg + 85.0)

    lon_g, lat_g = np.meshgrid(lon, lat)
    t = GeographicGridTerrain(lat_deg=lat, lon_deg=lon, heights_m=geo_plane(lat_g, lon_g), frame=FRAME, method=method)
    rng = np.random.default_rng(2)
    qlat, qlon = rng.uniform(36.0, 37.0, 3000), rng.uniform(-85.0, -84.0, 3000)
    np.testing.assert_allclose(t.height_at_geodetic(qlat, qlon), geo_plane(qlat, qlon), rtol=RTOL)
    # the same through the local frame: the plane holds in lat/lon of the unprojected point
    xy = random_inside(rng, t.extent_m, 3000)
    plat, plon = FRAME.enu_to_geodetic(*xy)
    np.testing.assert_allclose(t.height_m(xy), geo_plane(plat, plon), rtol=RTOL)


def test_delaunay_reproduces_a_plane():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-500.0, 500.0, (2, 300))
    t = DelaunayTerrain(xy_m=pts, heights_m=plane(*pts))
    q = rng.uniform(-300.0, 300.0, (2, 5000))
    np.testing.assert_allclose(t.height_m(q), plane(*q), rtol=RTOL)
    np.testing.assert_allclose(t.height_m(pts), plane(*pts), rtol=RTOL)


# --------------------------------------------------------------------------- independent implementations


def test_delaunay_matches_scipy_linear_nd_interpolator():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0.0, 2000.0, (2, 1000))
    h = rng.uniform(100.0, 900.0, 1000)
    t = DelaunayTerrain(xy_m=pts, heights_m=h)
    q = rng.uniform(0.0, 2000.0, (2, 20000))
    q = q[:, t.contains(q)]
    assert q.shape[1] > 15000
    reference = LinearNDInterpolator(pts.T, h)(q.T)
    np.testing.assert_allclose(t.height_m(q), reference, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("seed", [5, 6])
def test_grid_triangles_match_the_seed_barycentric_system(seed):
    """Solve the seed's IV.A system (x, y, 1) = sum a_i (x_i, y_i, 1) triangle by triangle."""
    rng = np.random.default_rng(seed)
    x, y = np.linspace(0.0, 90.0, 10), np.linspace(0.0, 40.0, 5)
    h = rng.uniform(0.0, 100.0, (5, 10))
    t = GridTerrain(x_m=x, y_m=y, heights_m=h, method="triangles")
    q = random_inside(rng, t.extent_m, 500)
    expected = np.empty(q.shape[1])
    for n, (px, py) in enumerate(q.T):
        i = min(int(px // 10.0), 8)
        j = min(int(py // 10.0), 3)
        below_diagonal = (px - x[i]) >= (py - y[j])  # SW-NE diagonal
        b = (j, i + 1) if below_diagonal else (j + 1, i)
        verts = [(j, i), b, (j + 1, i + 1)]
        a = np.array([[x[c] for _, c in verts], [y[r] for r, _ in verts], [1.0, 1.0, 1.0]])
        alpha = np.linalg.solve(a, [px, py, 1.0])
        assert np.all(alpha >= -1e-12) and abs(alpha.sum() - 1.0) < 1e-12
        expected[n] = sum(al * h[r, c] for al, (r, c) in zip(alpha, verts, strict=True))
    np.testing.assert_allclose(t.height_m(q), expected, rtol=1e-9)


def test_bilinear_and_triangles_differ_on_a_saddle():
    # one cell, h = 1 at the NE corner only: bilinear gives u v, triangles min(u, v)
    t_bi = GridTerrain(x_m=[0.0, 1.0], y_m=[0.0, 1.0], heights_m=[[0.0, 0.0], [0.0, 1.0]])
    t_tri = GridTerrain(x_m=[0.0, 1.0], y_m=[0.0, 1.0], heights_m=[[0.0, 0.0], [0.0, 1.0]], method="triangles")
    q = np.array([[0.5, 0.2, 0.8], [0.5, 0.6, 0.3]])
    np.testing.assert_allclose(t_bi.height_m(q), q[0] * q[1], rtol=1e-12)
    np.testing.assert_allclose(t_tri.height_m(q), np.minimum(q[0], q[1]), rtol=1e-12)


def test_seed_terrain_scales_with_the_unit():
    t = seed_terrain(500.0)
    assert t.height_m([0.0, -500.0]) == pytest.approx(500.0)  # hill top: unit_m high at (0, -unit)
    xy = np.array([[1000.0, -250.0, 0.0], [0.0, 750.0, -1500.0]])
    xs, ys = xy / 500.0
    np.testing.assert_allclose(t.height_m(xy), 500.0 / (1.0 + 0.5 * xs**2 + (ys + 1.0) ** 2), rtol=1e-12)
    assert t.extent_m is None
    with pytest.raises(ValueError, match=r"^seed_terrain: unit_m: must be finite and > 0, got 0$"):
        seed_terrain(0)


# --------------------------------------------------------------------------- shapes and the protocol


def test_every_terrain_is_a_terrain(axes):
    pts = np.random.default_rng(7).uniform(0.0, 1.0, (2, 10))
    lat, lon = np.linspace(36.0, 36.1, 7), np.linspace(-84.7, -84.5, 9)
    terrains = [
        FlatTerrain(elevation_m=12.0),
        seed_terrain(100.0),
        grid_terrain(axes, plane),
        GeographicGridTerrain(lat_deg=lat, lon_deg=lon, heights_m=np.zeros((7, 9)), frame=FRAME),
        DelaunayTerrain(xy_m=pts, heights_m=np.ones(10)),
    ]
    for t in terrains:
        assert isinstance(t, Terrain)
        assert isinstance(t.describe(), str) and t.name in t.describe()


def test_single_point_gives_a_0d_array(axes):
    t = grid_terrain(axes, plane)
    h = t.height_m([0.0, 1000.0])
    assert h.shape == () and float(h) == pytest.approx(plane(0.0, 1000.0))
    assert t.contains([0.0, 1000.0]).shape == ()
    assert FlatTerrain(elevation_m=3.0).height_m(np.array([1.0, 2.0])).shape == ()
    assert t.height_m(np.zeros((2, 0)) + [[0.0], [1000.0]]).shape == (0,)


@pytest.mark.parametrize(
    "xy, message",
    [
        (np.zeros((3, 4)), r"terrain: xy_m: expected shape (2, n) or (2,), got (3, 4)"),
        (np.zeros(3), r"terrain: xy_m: expected shape (2, n) or (2,), got (3,)"),
        ([[0.0, np.nan], [1.0, 2.0]], r"terrain: xy_m[:, 1]: must be finite, got (nan, 2.0)"),
    ],
)
def test_misuse_raises_value_error(xy, message):
    for t in (FlatTerrain(), seed_terrain(1.0)):
        with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z") as info:
            t.height_m(xy)
        assert not isinstance(info.value, InputError)


def test_flat_terrain_is_flat():
    t = FlatTerrain(elevation_m=42.5)
    xy = np.array([[1e6, -3.0], [0.0, 7e5]])
    np.testing.assert_array_equal(t.height_m(xy), [42.5, 42.5])
    assert t.contains(xy).all() and t.extent_m is None


# --------------------------------------------------------------------------- outside the data


@pytest.mark.parametrize("method", METHODS)
def test_grid_outside_raises_with_the_exact_message(axes, method):
    t = grid_terrain(axes, plane, method)
    xy = np.array([[0.0, 1800.5, 0.0, -1300.0], [1000.0, 1000.0, 399.0, 500.0]])
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m(xy)
    assert str(info.value) == (
        "terrain: xy_m[:, 1]: (1800.5, 1000.0) m is outside the terrain data"
        " x in [-1200.0, 1800.0], y in [400.0, 2400.0] m (3 of 4 points)"
    )
    np.testing.assert_array_equal(t.contains(xy), [True, False, False, False])


@pytest.mark.parametrize("method", METHODS)
def test_grid_boundary_points_are_inside(axes, method):
    t = grid_terrain(axes, plane, method)
    xy = boundary_points(t.extent_m)
    assert t.contains(xy).all()
    np.testing.assert_allclose(t.height_m(xy), plane(*xy), rtol=RTOL)
    eps = np.nextafter(1800.0, np.inf)
    assert not t.contains([eps, 1000.0])


def test_grid_void_raises_and_only_near_it(axes):
    x, y = axes
    h = plane(*np.meshgrid(x, y))
    h[10, 15] = np.nan  # node (x[15], y[10]) = (300.0, 1400.0)
    t = GridTerrain(x_m=x, y_m=y, heights_m=h)
    near = np.array([[310.0, 250.0], [1420.0, 1350.0]])
    far = np.array([[410.0, 0.0], [1400.0, 1000.0]])
    assert not t.contains(near).any()
    assert t.contains(far).all()
    np.testing.assert_allclose(t.height_m(far), plane(*far), rtol=RTOL)
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m(np.hstack((far, near)))
    assert str(info.value) == (
        "terrain: xy_m[:, 2]: (310.0, 1420.0) m touches a void (no-data) sample of the terrain data (2 of 4 points)"
    )


def test_triangles_ignore_a_void_off_the_triangle():
    h = np.array([[0.0, 1.0], [np.nan, 2.0]])  # NW corner void
    t = GridTerrain(x_m=[0.0, 10.0], y_m=[0.0, 10.0], heights_m=h, method="triangles")
    assert t.height_m([7.0, 3.0]) == pytest.approx(0.7 * 1.0 + 0.3 * (2.0 - 1.0))  # SE triangle
    assert not t.contains([3.0, 7.0])
    with pytest.raises(OutOfTerrainError):
        GridTerrain(x_m=[0.0, 10.0], y_m=[0.0, 10.0], heights_m=h).height_m([7.0, 3.0])


def test_function_terrain_extent_and_non_finite_heights():
    t = FunctionTerrain(func=lambda x, y: np.where(x > 5.0, np.nan, x + y), extent_m=(0, 10, -2, 2), name="f")
    assert t.extent_m == (0.0, 10.0, -2.0, 2.0)
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m([[0.0, 11.0], [2.0, 0.0]])
    assert str(info.value) == (
        "terrain: xy_m[:, 1]: (11.0, 0.0) m is outside the terrain data x in [0.0, 10.0], y in [-2.0, 2.0] m (1 of 2 points)"
    )
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m([6.0, 0.0])
    assert str(info.value) == (
        "terrain: xy_m: (6.0, 0.0) m has no height (the terrain function returned nan) (1 of 1 points)"
    )
    np.testing.assert_array_equal(t.contains([[0.0, 6.0, 10.0, 10.5], [2.0, 0.0, -2.0, 0.0]]), [True, False, False, False])
    assert t.height_m([0.0, 2.0]) == 2.0  # boundary is inside


def test_delaunay_outside_hull_inside_box_raises():
    pts = np.array([[0.0, 100.0, 0.0, 100.0, 50.0], [0.0, 0.0, 100.0, 100.0, 120.0]])
    t = DelaunayTerrain(xy_m=pts, heights_m=plane(*pts))
    assert t.extent_m == (0.0, 100.0, 0.0, 120.0)
    corner = [2.0, 118.0]  # inside the bounding box, outside the hull
    assert not t.contains(corner)
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m([[50.0, 2.0], [50.0, 118.0]])
    assert str(info.value) == (
        "terrain: xy_m[:, 1]: (2.0, 118.0) m is outside the convex hull of the terrain data points"
        " (bounding box x in [0.0, 100.0], y in [0.0, 120.0] m) (1 of 2 points)"
    )
    # hull vertices and points on hull edges are inside
    edge = np.array([[0.0, 50.0, 100.0, 25.0, 0.0], [50.0, 0.0, 50.0, 110.0, 100.0]])
    on_hull = np.hstack((pts, edge))
    assert t.contains(on_hull).all()
    np.testing.assert_allclose(t.height_m(on_hull), plane(*on_hull), rtol=RTOL)


def test_geographic_outside_raises_with_the_exact_message():
    lat, lon = np.linspace(36.0, 37.0, 61), np.linspace(-85.0, -84.0, 61)
    t = GeographicGridTerrain(lat_deg=lat, lon_deg=lon, heights_m=np.full((61, 61), 300.0), frame=FRAME, name="N36W085")
    xy = np.array([[0.0, 0.0, 200_000.0], [0.0, -60_000.0, 0.0]])
    plat, plon = FRAME.enu_to_geodetic(0.0, -60_000.0)
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m(xy)
    assert str(info.value) == (
        f"terrain: xy_m[:, 1]: (0.0, -60000.0) m = ({plat:.6f}, {plon:.6f}) deg is outside the terrain data"
        " lat in [36.000000, 37.000000], lon in [-85.000000, -84.000000] deg (2 of 3 points)"
    )
    with pytest.raises(OutOfTerrainError) as info:
        t.height_at_geodetic([36.5, 37.5], [-84.5, -84.5])
    assert str(info.value) == (
        "terrain: (lat_deg, lon_deg)[1]: (37.500000, -84.500000) deg is outside the terrain data"
        " lat in [36.000000, 37.000000], lon in [-85.000000, -84.000000] deg (1 of 2 points)"
    )
    corners_lat, corners_lon = np.array([36.0, 36.0, 37.0, 37.0]), np.array([-85.0, -84.0, -85.0, -84.0])
    np.testing.assert_array_equal(t.height_at_geodetic(corners_lat, corners_lon), 300.0)


def test_geographic_extent_is_inside_and_nearly_tight():
    lat, lon = np.linspace(36.0, 37.0, 61), np.linspace(-85.0, -84.0, 61)
    t = GeographicGridTerrain(lat_deg=lat, lon_deg=lon, heights_m=np.zeros((61, 61)), frame=FRAME)
    x0, x1, y0, y1 = t.extent_m
    s = np.linspace(0.0, 1.0, 2001)
    edge = np.hstack([
        np.vstack((x0 + (x1 - x0) * s, np.full_like(s, y0))),
        np.vstack((x0 + (x1 - x0) * s, np.full_like(s, y1))),
        np.vstack((np.full_like(s, x0), y0 + (y1 - y0) * s)),
        np.vstack((np.full_like(s, x1), y0 + (y1 - y0) * s)),
    ])
    assert t.contains(edge).all()
    assert t.contains(random_inside(np.random.default_rng(8), t.extent_m, 10000)).all()
    # each side pushed 10 m outward leaves the footprint somewhere: no side could move out by 10 m
    xs, ys = x0 + (x1 - x0) * s, y0 + (y1 - y0) * s
    for side in (
        np.vstack((np.full_like(s, x0 - 10.0), ys)),
        np.vstack((np.full_like(s, x1 + 10.0), ys)),
        np.vstack((xs, np.full_like(s, y0 - 10.0))),
        np.vstack((xs, np.full_like(s, y1 + 10.0))),
    ):
        assert not t.contains(side).all()


def test_geographic_void_raises():
    lat, lon = np.linspace(36.0, 36.1, 11), np.linspace(-84.7, -84.5, 21)
    h = np.zeros((11, 21))
    h[5, 10] = np.nan
    t = GeographicGridTerrain(lat_deg=lat, lon_deg=lon, heights_m=h, frame=FRAME, method="triangles")
    with pytest.raises(OutOfTerrainError, match=r"touches a void \(no-data\) sample of the terrain data \(1 of 2 points\)$"):
        t.height_at_geodetic([36.0, lat[5]], [-84.7, lon[10]])
    xy = np.vstack(FRAME.geodetic_to_enu(lat[5], lon[10] + 0.001))
    assert not t.contains(xy).any()


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(x_m=[0.0, 1.0, 3.0], y_m=[0.0, 1.0], heights_m=np.zeros((2, 3))),
         "GridTerrain: x_m: expected evenly spaced values (step 1.5), got step 1 at index 0"),
        (dict(x_m=[0.0, 1.0, 2.0], y_m=[1.0, 0.0], heights_m=np.zeros((2, 3))),
         "GridTerrain: y_m: expected strictly increasing values, got 1.0 then 0.0 at index 0"),
        (dict(x_m=[0.0, 1.0, 2.0], y_m=[0.0, 1.0], heights_m=np.zeros((3, 2))),
         "GridTerrain: heights_m: expected shape (ny, nx) = (2, 3), got (3, 2)"),
        (dict(x_m=[0.0], y_m=[0.0, 1.0], heights_m=np.zeros((2, 1))),
         "GridTerrain: x_m: expected at least 2 values, got 1"),
        (dict(x_m=[0.0, 1.0], y_m=[0.0, 1.0], heights_m=np.full((2, 2), np.nan)),
         "GridTerrain: heights_m: every sample is a void (NaN)"),
        (dict(x_m=[0.0, 1.0], y_m=[0.0, 1.0], heights_m=[[0.0, np.inf], [0.0, 0.0]]),
         "GridTerrain: heights_m[0, 1]: must be finite or NaN (void), got inf"),
        (dict(x_m=[0.0, 1.0], y_m=[0.0, 1.0], heights_m=np.zeros((2, 2)), method="cubic"),
         "GridTerrain: method: expected 'bilinear' or 'triangles', got 'cubic'"),
    ],
)
def test_grid_validation_messages(kw, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        GridTerrain(**kw)


def test_delaunay_validation_messages():
    with pytest.raises(ValueError, match=r"^DelaunayTerrain: xy_m: the 4 points are collinear \(no triangle\)$"):
        DelaunayTerrain(xy_m=[[0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0]], heights_m=np.zeros(4))
    with pytest.raises(ValueError, match=r"^DelaunayTerrain: heights_m: expected shape \(3,\), got \(2,\)$"):
        DelaunayTerrain(xy_m=np.eye(2, 3), heights_m=np.zeros(2))
    with pytest.raises(ValueError, match=r"^DelaunayTerrain: xy_m: expected at least 3 points, got 2$"):
        DelaunayTerrain(xy_m=np.eye(2), heights_m=np.zeros(2))


def test_arrays_are_read_only_and_copied(axes):
    x, y = axes
    h = plane(*np.meshgrid(x, y))
    t = GridTerrain(x_m=x, y_m=y, heights_m=h)
    h[0, 0] = -1e9  # the caller's array is not shared
    assert t.height_m([x[0], y[0]]) == pytest.approx(plane(x[0], y[0]))
    with pytest.raises(ValueError, match="read-only"):
        t.heights_m[0, 0] = 0.0
    assert t.method is Interpolation.BILINEAR
    pts = np.random.default_rng(9).uniform(0.0, 1.0, (2, 5))
    d = DelaunayTerrain(xy_m=pts, heights_m=np.arange(5.0))
    assert not d.xy_m.flags.writeable and not d.heights_m.flags.writeable


# --------------------------------------------------------------------------- projected grids


def utm_terrain(method="bilinear"):
    """A 30 m grid in UTM zone 16N around 36.5 N 84.5 W holding a plane in eastings/northings."""
    from pyproj import CRS

    e = 715000.0 + 30.0 * np.arange(401)
    n = 4030000.0 + 30.0 * np.arange(301)
    h = 700.0 + 0.01 * (e[None, :] - 715000.0) - 0.02 * (n[:, None] - 4030000.0)
    frame = LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.5)
    return ProjectedGridTerrain(x_src=e, y_src=n, heights_m=h, crs=CRS.from_epsg(32616), frame=frame, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_projected_grid_reproduces_a_plane_in_its_own_coordinates(method):
    from pyproj import CRS, Transformer

    t = utm_terrain(method)
    assert isinstance(t, Terrain)
    x0, x1, y0, y1 = t.extent_m
    rng = np.random.default_rng(2)
    xy = np.vstack((rng.uniform(x0, x1, 300), rng.uniform(y0, y1, 300)))
    # pyproj's direct pipeline from the frame's transverse Mercator, not the terrain's two steps
    local = "+proj=tmerc +lat_0=36.5 +lon_0=-84.5 +k_0=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    e, n = Transformer.from_crs(CRS.from_proj4(local), CRS.from_epsg(32616), always_xy=True).transform(xy[0], xy[1])
    np.testing.assert_allclose(t.height_m(xy), 700.0 + 0.01 * (e - 715000.0) - 0.02 * (n - 4030000.0), rtol=0, atol=1e-6)
    assert t.contains(xy).all()
    corners = np.array([[x0, x1, x1, x0], [y0, y0, y1, y1]])
    assert t.contains(corners).all()  # the extent lies inside the grid's footprint
    assert t.transform_accuracy_m is None  # WGS84 to WGS 84 / UTM: no datum shift


def test_projected_grid_refuses_points_outside_it():
    t = utm_terrain()
    x0, x1, y0, y1 = t.extent_m
    far = np.array([[0.5 * (x0 + x1), x1 + 5000.0], [0.5 * (y0 + y1), y1]])
    np.testing.assert_array_equal(t.contains(far), [True, False])
    with pytest.raises(OutOfTerrainError) as info:
        t.height_m(far)
    message = str(info.value)
    assert message.startswith("terrain: xy_m[:, 1]: (")
    assert message.endswith("is outside the terrain data x in [715000.000, 727000.000], y in [4030000.000, 4039000.000]"
                            " of WGS 84 / UTM zone 16N (1 of 2 points)")


def test_projected_grid_needs_a_2d_crs():
    from pyproj import CRS

    message = "ProjectedGridTerrain: crs: expected a 2D horizontal CRS, got 'WGS 84' with 3 axes"
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        ProjectedGridTerrain(x_src=[0.0, 1.0], y_src=[0.0, 1.0], heights_m=np.zeros((2, 2)), crs=CRS.from_epsg(4979),
                             frame=LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0))


# --------------------------------------------------------------------------- the planning window


def test_planning_window_is_the_bounding_box_of_the_reachable_ellipse():
    # A = (-3, 0), B = (3, 0), L = 10: semi-axes 5 and 4
    assert planning_window_m((-3.0, 0.0), (3.0, 0.0), 10.0) == pytest.approx((-5.0, 5.0, -4.0, 4.0), abs=1e-12)
    # rotated: every point of the ellipse lies in the box, and the box touches it on each side
    a, b, length = np.array([100.0, -50.0]), np.array([700.0, 400.0]), 1400.0
    box = planning_window_m(tuple(a), tuple(b), length)
    c, d = 0.5 * (a + b), np.hypot(*(b - a))
    u = (b - a) / d
    v = np.array([-u[1], u[0]])
    t = np.linspace(0.0, 2.0 * np.pi, 20001)
    p = c[:, None] + 0.5 * length * np.cos(t) * u[:, None] + np.sqrt(0.25 * length**2 - 0.25 * d**2) * np.sin(t) * v[:, None]
    np.testing.assert_allclose(np.hypot(*(p - a[:, None])) + np.hypot(*(p - b[:, None])), length, rtol=1e-12)
    assert p[0].min() >= box[0] - 1e-9 and p[0].max() <= box[1] + 1e-9
    assert p[1].min() >= box[2] - 1e-9 and p[1].max() <= box[3] + 1e-9
    np.testing.assert_allclose([p[0].min(), p[0].max(), p[1].min(), p[1].max()], box, atol=1e-3)


def test_planning_window_is_cut_to_the_area_then_widened():
    box = planning_window_m((-3.0, 0.0), (3.0, 0.0), 10.0, area_m=(-4.0, 9.0, -1.0, 2.0), margin_m=0.5)
    assert box == pytest.approx((-4.5, 5.5, -1.5, 2.5), abs=1e-12)
    message = "planning_window_m: max_length_m: expected finite >= |AB| = 6.0, got 5.0"
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        planning_window_m((-3.0, 0.0), (3.0, 0.0), 5.0)
