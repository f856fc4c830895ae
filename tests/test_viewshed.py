"""gcsplan.viewshed: closed-form shadows, an independent brute-force line of sight, the softening, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from gcsplan.viewshed import (
    line_of_sight,
    sight_thresholds,
    soft_visibility,
    softening_radius_m,
    viewshed,
    visible_heights,
)


def ridge_grid(step_m: float = 10.0, half_m: float = 4000.0, ridge_x_m: float = 1000.0, ridge_h_m: float = 60.0,
               half_width_m: float = 20.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat ground at 0 m with one straight ridge along y at x = ridge_x_m, a sharp crest of ridge_h_m."""
    x = np.arange(-half_m, half_m + step_m / 2, step_m)
    y = x.copy()
    profile = ridge_h_m * np.clip(1.0 - np.abs(x - ridge_x_m) / half_width_m, 0.0, None)
    return x, y, np.broadcast_to(profile, (y.size, x.size)).copy()


def smooth_hills(step_m: float, half_m: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random smooth relief (sum of Gaussian hills, up to ~250 m) on a square grid."""
    rng = np.random.default_rng(seed)
    x = np.arange(-half_m, half_m + step_m / 2, step_m)
    y = x.copy()
    gx, gy = np.meshgrid(x, y)
    h = np.zeros_like(gx)
    for _ in range(25):
        cx, cy = rng.uniform(-half_m, half_m, 2)
        s = rng.uniform(150.0, 600.0)
        h += rng.uniform(20.0, 150.0) * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    return x, y, h


def test_straight_ridge_casts_the_geometric_shadow():
    # Sensor 100 m above flat ground at the origin, crest 60 m high at x = D, targets 10 m up:
    # a target at x > D is hidden exactly while x < D (h_s - h_t) / (h_s - H), at every bearing.
    step, d, crest, hs, ht = 10.0, 1000.0, 60.0, 100.0, 10.0
    x, y, h = ridge_grid(step, ridge_x_m=d, ridge_h_m=crest)
    rng_m = 3900.0
    seen = viewshed(x, y, h, (0.0, 0.0), sensor_height_m=hs, target_height_m=ht, max_range_m=rng_m)
    x_end = d * (hs - ht) / (hs - crest)  # 2250 m
    gx, gy = np.meshgrid(x, y)
    r = np.hypot(gx, gy)
    within = r <= rng_m
    shadow = (gx > d + 20.0 + step) & (gx < x_end - step) & within
    lit = ((gx > x_end + step) | (gx < d - 20.0)) & within
    assert shadow.sum() > 20_000 and lit.sum() > 100_000
    assert seen[shadow].sum() == 0
    assert seen[lit].all()
    assert not seen[~within].any()
    # Row by row the shadow's far edge is the closed form to the grid's resolution.
    for j in np.flatnonzero(np.abs(y) < math.sqrt(rng_m**2 - (x_end + 200.0) ** 2))[::25]:
        row = seen[j] & (x > d + 20.0)
        first_lit = x[np.argmax(row)]
        assert abs(first_lit - x_end) <= step, (y[j], first_lit)


def test_earth_curvature_horizon_is_the_closed_form():
    # Over a smooth sphere of radius R a sensor h_s up sees a target h_t up to sqrt(2 R h_s) + sqrt(2 R h_t).
    step, re, hs, ht = 50.0, 1.0e6, 20.0, 5.0
    x = np.arange(-11_000.0, 11_000.0 + 1.0, step)
    h = np.zeros((x.size, x.size))
    seen = viewshed(x, x, h, (0.0, 0.0), sensor_height_m=hs, target_height_m=ht, max_range_m=10_900.0,
                    earth_radius_m=re)
    horizon = math.sqrt(2 * re * hs) + math.sqrt(2 * re * ht)  # 9487 m
    r = np.hypot(*np.meshgrid(x, x))
    assert seen[r < horizon - step].all()
    assert not seen[r > horizon + step].any()
    # The segment test agrees along a radial line of 3D targets.
    d = np.linspace(100.0, 10_800.0, 200)
    z = ht - d * 0.0
    pts = np.stack([d * math.cos(0.3), d * math.sin(0.3), z])
    clear = line_of_sight(x, x, h, (0.0, 0.0, hs), pts, earth_radius_m=re)
    assert clear[d < horizon - step].all() and not clear[d > horizon + step].any()


def brute_force_margin(x, y, h, sensor, target, samples=4000):
    """min over the open segment of (line height - bilinear terrain), metres: > 0 is a clear line of sight."""
    terrain = RegularGridInterpolator((y, x), h, method="linear")
    t = np.linspace(0.0, 1.0, samples + 2)[1:-1]
    px = sensor[0] + (target[0] - sensor[0]) * t
    py = sensor[1] + (target[1] - sensor[1]) * t
    line = sensor[2] + (target[2] - sensor[2]) * t
    return float(np.min(line - terrain(np.stack([py, px], axis=-1))))


def test_viewshed_agrees_with_brute_force_line_of_sight():
    step = 20.0
    x, y, h = smooth_hills(step, 3000.0, seed=7)
    site, hs, ht, rng_m = (150.0, -230.0), 15.0, 20.0, 2800.0
    seen = viewshed(x, y, h, site, sensor_height_m=hs, target_height_m=ht, max_range_m=rng_m)
    z0 = float(RegularGridInterpolator((y, x), h)([[site[1], site[0]]])[0]) + hs
    gy, gx = np.gradient(h, step)
    slope = float(np.max(np.hypot(gx, gy)))
    # The sweep's error: half a cell sideways and the last half cell before the target untested.
    tol = slope * step
    rng = np.random.default_rng(3)
    decisive = agree = hidden = 0
    for _ in range(400):
        i, j = rng.integers(0, x.size), rng.integers(0, y.size)
        if math.hypot(x[i] - site[0], y[j] - site[1]) > rng_m:
            continue
        margin = brute_force_margin(x, y, h, (*site, z0), (x[i], y[j], h[j, i] + ht))
        if abs(margin) > tol:
            decisive += 1
            agree += bool(seen[j, i]) == (margin > 0)
            hidden += margin < 0
    assert decisive > 200 and hidden > 20
    assert agree == decisive


def test_line_of_sight_agrees_with_brute_force():
    step = 20.0
    x, y, h = smooth_hills(step, 3000.0, seed=11)
    sensor = (-400.0, 300.0, float(RegularGridInterpolator((y, x), h)([[300.0, -400.0]])[0]) + 25.0)
    rng = np.random.default_rng(5)
    pts = np.stack([rng.uniform(-2900, 2900, 300), rng.uniform(-2900, 2900, 300), rng.uniform(0.0, 300.0, 300)])
    clear = line_of_sight(x, y, h, sensor, pts)
    gy, gx = np.gradient(h, step)
    tol = float(np.max(np.hypot(gx, gy))) * step / 2
    margins = np.array([brute_force_margin(x, y, h, sensor, pts[:, k]) for k in range(pts.shape[1])])
    decisive = np.abs(margins) > tol
    assert decisive.sum() > 250 and (margins[decisive] < 0).sum() > 30
    np.testing.assert_array_equal(clear[decisive], margins[decisive] > 0)


def test_out_of_range_and_the_site_cell():
    x, y, h = ridge_grid(20.0, half_m=2000.0)
    seen = viewshed(x, y, h, (-1500.0, 0.0), sensor_height_m=0.0, target_height_m=0.0, max_range_m=300.0)
    r = np.hypot(*np.meshgrid(x + 1500.0, y))
    assert seen[r <= 300.0].all() and not seen[r > 300.0].any()


def test_soft_visibility_is_a_bounded_smooth_ramp_with_compact_support():
    step, w = 10.0, 25.0
    v = np.zeros((101, 101), dtype=bool)
    v[:, :50] = True  # a straight edge between columns 49 and 50
    s = soft_visibility(v, step, step, w)
    assert s.min() >= 0.0 and s.max() <= 1.0
    reach = int(softening_radius_m(w) / step + 0.5)
    row = s[50]
    # Off the grid counts as unseen: the left edge darkens too.
    np.testing.assert_allclose(row[reach : 49 - reach], 1.0, atol=1e-12)
    assert row[0] < 0.6
    np.testing.assert_array_equal(row[50 + reach :], 0.0)
    # The ramp is the Gaussian's CDF across the edge (at x = 49.5 steps), to the sampled kernel's error.
    xs = (np.arange(101) - 49.5) * step
    erfc = np.array([0.5 * math.erfc(u / (w * math.sqrt(2))) for u in xs])
    np.testing.assert_allclose(row[reach + 1 : 101 - reach - 1], erfc[reach + 1 : 101 - reach - 1], atol=3e-3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(sensor_height_m=-1.0), "sensor_height_m: must be a finite number >= 0, got -1.0"),
        (dict(target_height_m=math.nan), "target_height_m: must be a finite number >= 0, got nan"),
        (dict(max_range_m=0.0), "max_range_m: must be a finite number > 0, got 0.0"),
        (dict(earth_radius_m=-5.0), "earth_radius_m: must be a finite number > 0, got -5.0"),
        (dict(rays_per_cell=0.1), "rays_per_cell: must be in 0.25 ... 8, got 0.1"),
        (dict(rays_per_cell=math.inf), "rays_per_cell: must be a finite number > 0, got inf"),
        (dict(site_xy_m=(5000.0, 0.0)), "site_xy_m: (5000, 0) m is outside the grid x in [-100, 100], y in [-100, 100] m"),
        (dict(site_xy_m=(0.0,)), "site_xy_m: expected 2 finite coordinates (x, y) in metres, got [0.0]"),
    ],
)
def test_viewshed_parameter_errors(kwargs, message):
    x = np.linspace(-100.0, 100.0, 21)
    args = dict(site_xy_m=(0.0, 0.0), sensor_height_m=2.0, target_height_m=1.0, max_range_m=50.0)
    args.update(kwargs)
    site = args.pop("site_xy_m")
    with pytest.raises(ValueError, match="^" + __import__("re").escape(message) + "$"):
        viewshed(x, x, np.zeros((21, 21)), site, **args)


@pytest.mark.parametrize(
    "x, y, h, message",
    [
        (np.array([0.0]), np.arange(3.0), np.zeros((3, 1)), "x_m: expected a 1-D axis of at least 2 nodes, got shape (1,)"),
        (np.array([0.0, 1.0, 3.0]), np.arange(3.0), np.zeros((3, 3)), "x_m: must be evenly spaced (step 1.5 m)"),
        (np.arange(3.0), np.arange(3.0)[::-1], np.zeros((3, 3)), "y_m: must be strictly increasing, got 2.0 ... 0.0"),
        (np.arange(3.0), np.arange(3.0), np.zeros((2, 3)), "heights_m: expected shape (ny, nx) = (3, 3), got (2, 3)"),
        (np.arange(3.0), np.arange(3.0), np.array([[0, 1, 2], [0, np.nan, 1], [0, 0, 0]]),
         "heights_m: 1 of 9 heights are not finite (fill voids first)"),
    ],
)
def test_grid_errors(x, y, h, message):
    with pytest.raises(ValueError, match="^" + __import__("re").escape(message) + "$"):
        viewshed(x, y, h, (1.0, 1.0), sensor_height_m=1.0, target_height_m=1.0, max_range_m=2.0)


def test_soft_visibility_and_line_of_sight_errors():
    with pytest.raises(ValueError, match=r"^width_m: must be a finite number > 0, got 0\.0$"):
        soft_visibility(np.ones((3, 3), bool), 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match=r"^visible: expected a 2-D \(ny, nx\) array, got shape \(3,\)$"):
        soft_visibility(np.ones(3, bool), 1.0, 1.0, 1.0)
    x = np.arange(5.0)
    with pytest.raises(ValueError, match=r"^points_xyz_m: expected shape \(3, n\), got \(2, 4\)$"):
        line_of_sight(x, x, np.zeros((5, 5)), (1.0, 1.0, 1.0), np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"^sensor_xyz_m: expected 3 finite numbers"):
        line_of_sight(x, x, np.zeros((5, 5)), (1.0, 1.0), np.zeros((3, 4)))


def test_sight_thresholds_are_where_the_line_of_sight_opens():
    # Just above the threshold the point is seen, just below it is not: the altitude of each
    # horizontal point at which line_of_sight changes its verdict, for a flat and a curved earth.
    step = 20.0
    x, y, h = smooth_hills(step, 3000.0, seed=11)
    sensor = (-400.0, 300.0, float(RegularGridInterpolator((y, x), h)([[300.0, -400.0]])[0]) + 25.0)
    rng = np.random.default_rng(9)
    xy = np.stack([rng.uniform(-2900, 2900, 400), rng.uniform(-2900, 2900, 400)])
    for earth in (math.inf, 8.5e6):
        ground, sight = sight_thresholds(x, y, h, sensor, xy, earth_radius_m=earth)
        np.testing.assert_allclose(ground, RegularGridInterpolator((y, x), h)(xy[::-1].T), rtol=1e-12)
        lowest = np.maximum(ground, sight)
        assert np.sum(sight > ground + 1.0) > 100  # many points hidden at their own terrain
        for dz, expect in ((1e-6, True), (-1e-6, False)):
            z = lowest + dz * np.maximum(1.0, np.abs(lowest))
            np.testing.assert_array_equal(line_of_sight(x, y, h, sensor, np.vstack((xy, z)), earth_radius_m=earth), expect)
    with pytest.raises(ValueError, match="points_xy_m: expected shape"):
        sight_thresholds(x, y, h, sensor, np.zeros((3, 4)))


def test_visible_heights_hold_the_viewshed_at_every_target_height():
    step = 20.0
    x, y, h = smooth_hills(step, 3000.0, seed=11)
    for earth in (math.inf, 8.5e6):
        least = visible_heights(x, y, h, (-400.0, 300.0), sensor_height_m=25.0, max_range_m=2500.0, earth_radius_m=earth)
        for target in (0.0, 7.5, 30.0, 120.0):
            seen = viewshed(x, y, h, (-400.0, 300.0), sensor_height_m=25.0, target_height_m=target, max_range_m=2500.0,
                            earth_radius_m=earth)
            np.testing.assert_array_equal(least <= target, seen)
        r = np.hypot(*np.meshgrid(x + 400.0, y - 300.0))
        assert np.all(np.isposinf(least[r > 2500.0]))
        assert np.isneginf(least[np.unravel_index(np.argmin(r), r.shape)])  # the site's own cell
        hidden = np.isfinite(least)
        assert hidden.sum() > 1000 and (least[hidden] > 30.0).sum() > 100
