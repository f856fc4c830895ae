"""gcsplan.site_threat: the masked field's derivatives, its C2 continuity, range, shadows and errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from test_viewshed import ridge_grid, smooth_hills

from gcsplan.site_threat import (
    BicubicField,
    RadarLaw,
    SiteThreat,
    combine_splines,
    polyline_pieces,
    range_law_value,
    risk_3d_along,
    visible_time_s,
)
from gcsplan.threats import GaussianThreat, ModifiedRationalThreat, RationalSmoothThreat, ThreatField
from gcsplan.viewshed import line_of_sight


@pytest.fixture(scope="module")
def hills_site() -> SiteThreat:
    x, y, h = smooth_hills(20.0, 3000.0, seed=7)
    return SiteThreat(x_m=150.0, y_m=-230.0, law=RadarLaw(a=0.02, r0_m=800.0), sensor_height_m=15.0,
                      target_height_m=20.0, max_range_m=2800.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h)


def random_points(n: int, half_m: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-half_m, half_m, (2, n))


def test_gradient_and_hessian_match_central_differences(hills_site):
    s = hills_site
    p = random_points(400, 2500.0, seed=1)
    f, g, hess = s.evaluate(p, order=2)
    assert (f > 0).sum() > 100
    e = 1e-2  # metres: the spline's third derivative is ~f / step^3, so the error is ~ e^2 f / step^3
    for k in range(2):
        d = np.zeros((2, 1))
        d[k] = e
        g_fd = (s.value(p + d) - s.value(p - d)) / (2 * e)
        np.testing.assert_allclose(g[k], g_fd, rtol=0, atol=1e-6 * np.abs(g).max())
        h_fd = (s.gradient(p + d) - s.gradient(p - d)) / (2 * e)
        np.testing.assert_allclose(hess[:, k], h_fd, rtol=0, atol=1e-6 * np.abs(hess).max())
    np.testing.assert_array_equal(hess[0, 1], hess[1, 0])
    np.testing.assert_array_equal(s.value(p), f)
    np.testing.assert_array_equal(s.gradient(p), g)
    np.testing.assert_array_equal(s.hessian(p), hess)


def test_second_derivative_is_continuous_across_cell_boundaries(hills_site):
    # A line crossing many cells diagonally: on each side of every grid line it crosses the
    # Hessian agrees to the size of a step (a C2 spline's third derivative is bounded).
    s = hills_site
    xs, _ = s.window_axes_m
    dx = float(xs[1] - xs[0])
    t_lines = np.array([v for v in xs if -1500.0 < v < 1500.0])  # crossings of x = x_i on y = 0.6 x - 90
    eps = 1e-6 * dx
    left = np.stack([t_lines - eps, 0.6 * (t_lines - eps) - 90.0])
    right = np.stack([t_lines + eps, 0.6 * (t_lines + eps) - 90.0])
    _, _, h_left = s.evaluate(left)
    _, _, h_right = s.evaluate(right)
    scale = np.abs(s.hessian(np.stack([np.linspace(-1500, 1500, 5000), 0.6 * np.linspace(-1500, 1500, 5000) - 90]))).max()
    assert scale > 0
    jump = np.abs(h_right - h_left).max()
    assert jump < 1e-4 * scale, (jump, scale)
    # ... whereas the third derivative does jump there (the test can see a jump).
    third_l = (s.hessian(left) - s.hessian(left - np.array([[eps], [0.6 * eps]]))) / eps
    third_r = (s.hessian(right + np.array([[eps], [0.6 * eps]])) - s.hessian(right)) / eps
    assert np.abs(third_r - third_l).max() > 1e-3 * np.abs(third_l).max()


def test_zero_beyond_max_range_and_outside_the_grid(hills_site):
    s = hills_site
    rng = np.random.default_rng(2)
    ang = rng.uniform(0, 2 * math.pi, 2000)
    r = s.max_range_m + rng.uniform(1e-6, 3000.0, 2000)
    p = np.stack([s.x_m + r * np.cos(ang), s.y_m + r * np.sin(ang)])
    f, g, h = s.evaluate(p)
    assert not f.any() and not g.any() and not h.any()
    far = np.array([[1e7, -1e7, np.nan], [0.0, 5.0, 0.0]])
    np.testing.assert_array_equal(s.value(far), 0.0)
    assert not s.visibility_at(p, np.full(p.shape[1], 5000.0)).any()
    assert not s.rate_at(p, np.full(p.shape[1], 5000.0)).any()


def test_values_are_bounded_by_the_law(hills_site):
    s = hills_site
    p = random_points(20_000, 3000.0, seed=3)
    f = s.value(p)
    law = range_law_value(s.law, s.x_m, s.y_m, p[0], p[1])
    assert f.min() >= 0.0
    assert f.max() <= s.peak_rate_per_s <= s.law.a
    # The spline averages the law over ~a step: nowhere above it by more than that.
    assert np.all(f <= law * 1.01 + 1e-12)


@pytest.mark.parametrize(
    "law",
    [
        RadarLaw(a=0.05, r0_m=900.0),
        GaussianThreat(x_m=100.0, y_m=50.0, alpha=0.1, beta=1e-6, gamma=2e-6),
        RationalSmoothThreat(x_m=100.0, y_m=50.0, a=0.1, b=1.0, c=1e-6, d=1e-6, n=1.5),
        ModifiedRationalThreat(x_m=100.0, y_m=50.0, alpha=0.1, v=1.0, m=1.0, n=2.0, min_distance_m=400.0),
    ],
)
def test_seeing_everything_it_is_the_range_law(law):
    # Over flat ground every cell is visible: away from the range's edge the field is the law,
    # to the spline's smoothing (a relative step^2 / (3 r0^2), a few 1e-3 here).
    step = 25.0
    x = np.arange(-3000.0, 3000.0 + 1, step)
    s = SiteThreat(x_m=100.0, y_m=50.0, law=law, sensor_height_m=2.0, target_height_m=30.0, max_range_m=2900.0,
                   grid_x_m=x, grid_y_m=x, grid_heights_m=np.full((x.size, x.size), 120.0))
    assert s.visible[np.hypot(*np.meshgrid(x - 100.0, x - 50.0)) <= 2900.0].all()
    p = random_points(3000, 1800.0, seed=4) + np.array([[100.0], [50.0]])
    p = p[:, np.hypot(p[0] - 100.0, p[1] - 50.0) < 2000.0]  # the range's edge is softened from 2546 m
    expect = range_law_value(law, 100.0, 50.0, p[0], p[1])
    if not isinstance(law, RadarLaw):
        np.testing.assert_array_equal(expect, ThreatField((law,)).value(p))
    np.testing.assert_allclose(s.value(p), expect, rtol=1e-2)


def test_the_ridge_shadow_is_zero_and_the_lit_side_is_the_law():
    step, d, crest, hs, ht = 10.0, 1000.0, 60.0, 100.0, 10.0
    x, y, h = ridge_grid(step, ridge_x_m=d, ridge_h_m=crest)
    law = RadarLaw(a=0.01, r0_m=1500.0)
    s = SiteThreat(x_m=0.0, y_m=0.0, law=law, sensor_height_m=hs, target_height_m=ht, max_range_m=3900.0,
                   grid_x_m=x, grid_y_m=y, grid_heights_m=h, softening_m=20.0, earth_radius_m=math.inf)
    x_end = d * (hs - ht) / (hs - crest)
    reach = 4 * 20.0 + 3 * step  # the blur's reach and the spline's two steps, with a step to spare
    ys = np.linspace(-1500.0, 1500.0, 301)
    shadow = np.stack([np.full_like(ys, 0.5 * (d + 20 + x_end)), ys])
    assert 0.5 * (x_end - d - 20) > reach
    np.testing.assert_array_equal(s.value(shadow), 0.0)
    lit = np.stack([np.full_like(ys, x_end + reach + 20.0), ys * 0.8])
    np.testing.assert_allclose(s.value(lit), range_law_value(law, 0.0, 0.0, lit[0], lit[1]), rtol=1e-2)
    # Judged at the altitude flown: 10 m over the shadow is hidden, well above it is seen.
    assert not s.visibility_at(shadow, np.full(ys.size, ht)).any()
    assert s.visibility_at(shadow, np.full(ys.size, 80.0)).all()
    np.testing.assert_array_equal(s.rate_at(shadow, np.full(ys.size, 80.0)),
                                  range_law_value(law, 0.0, 0.0, shadow[0], shadow[1]))


def test_visibility_at_the_judging_height_is_the_viewshed(hills_site):
    s = hills_site
    xs, ys = s.grid_x_m, s.grid_y_m
    rng = np.random.default_rng(6)
    i = rng.integers(0, xs.size, 3000)
    j = rng.integers(0, ys.size, 3000)
    p = np.stack([xs[i], ys[j]])
    at = s.visibility_at(p, s.grid_heights_m[j, i] + s.target_height_m)
    agree = at == s.visible[j, i]
    # Both are the bilinear terrain's line of sight; they differ only at grazing cells.
    assert agree.mean() > 0.99 and s.visible[j, i].sum() > 300 and (~s.visible[j, i]).sum() > 300


def test_sight_thresholds_judge_every_altitude_and_are_kept_per_point_set(hills_site):
    s = hills_site
    p = random_points(600, 2950.0, seed=12)
    ground, sight = s.sight_thresholds_m(p)
    assert s.sight_thresholds_m(p.copy())[1] is sight  # the same coordinates: kept, not recomputed
    assert not sight.flags.writeable
    far = np.hypot(p[0] - s.x_m, p[1] - s.y_m) > s.max_range_m
    assert far.sum() > 20 and np.all(np.isinf(sight[far])) and np.all(np.isinf(ground[far]))
    sensor = (s.x_m, s.y_m, s.sensor_altitude_m)
    base = np.where(far, 0.0, ground)
    for z in (base + 5.0, base + 60.0, np.full(p.shape[1], 900.0)):
        pts = np.vstack((p, z))
        expect = line_of_sight(s.grid_x_m, s.grid_y_m, s.grid_heights_m, sensor, pts, earth_radius_m=s.earth_radius_m)
        np.testing.assert_array_equal(s.visibility_at(p, z), expect & ~far)
    # Another unit keeps its own thresholds.
    t = s.scaled(0.001)
    np.testing.assert_allclose(t.sight_thresholds_m(p * 0.001)[1][~far], sight[~far] * 0.001, rtol=1e-9)


def test_scaled_is_the_same_field_in_other_units(hills_site):
    s = hills_site
    k = 0.001
    t = s.scaled(k)
    p = random_points(500, 2500.0, seed=8)
    f, g, h = s.evaluate(p)
    f2, g2, h2 = t.evaluate(p * k)
    np.testing.assert_allclose(f2, f, rtol=1e-12, atol=0)
    np.testing.assert_allclose(g2, g / k, rtol=1e-9, atol=1e-12 * np.abs(g).max() / k)
    np.testing.assert_allclose(h2, h / (k * k), rtol=1e-9, atol=1e-12 * np.abs(h).max() / (k * k))
    assert t.max_range_m == pytest.approx(s.max_range_m * k)
    assert not t.grid_heights_m.flags.writeable


def test_radar_law_halves_at_r0_and_falls_as_r_to_the_fourth():
    law = RadarLaw(a=2.0, r0_m=1000.0)
    v = range_law_value(law, 0.0, 0.0, np.array([1000.0, 1e5]), np.array([0.0, 0.0]))
    assert v[0] == pytest.approx(1.0)
    assert v[1] == pytest.approx(2.0 * 1e-8, rel=1e-7)
    assert law.scaled(2.0) == RadarLaw(a=2.0, r0_m=2000.0)


def test_arrays_are_read_only_and_the_callers_are_not(hills_site):
    x = np.arange(-500.0, 501.0, 10.0)
    h = np.zeros((x.size, x.size))
    s = SiteThreat(x_m=0.0, y_m=0.0, law=RadarLaw(a=1.0, r0_m=100.0), sensor_height_m=1.0, target_height_m=1.0,
                   max_range_m=400.0, grid_x_m=x, grid_y_m=x, grid_heights_m=h)
    assert h.flags.writeable and x.flags.writeable
    for a in (s.grid_x_m, s.grid_heights_m, s.visible, s.visibility):
        assert not a.flags.writeable


def _site(**kw):
    x = np.arange(-500.0, 501.0, 10.0)
    args = dict(x_m=0.0, y_m=0.0, law=RadarLaw(a=1.0, r0_m=100.0), sensor_height_m=1.0, target_height_m=1.0,
                max_range_m=400.0, grid_x_m=x, grid_y_m=x, grid_heights_m=np.zeros((x.size, x.size)))
    args.update(kw)
    return SiteThreat(**args)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(sensor_height_m=-2.0), "sensor_height_m: must be >= 0, got -2.0"),
        (dict(target_height_m=math.inf), "target_height_m: must be a finite number, got inf"),
        (dict(max_range_m=-1.0), "max_range_m: must be > 0, got -1.0"),
        (dict(max_range_m=50.0), ("max_range_m: must exceed the reach of the softening and the spline, 141.421 m"
                                  " (softening 20 m, grid step 10 m), got 50.0")),
        (dict(softening_m=0.0), "softening_m: must be > 0, got 0.0"),
        (dict(earth_radius_m=0.0), "earth_radius_m: must be > 0, got 0.0"),
        (dict(x_m=600.0), "x_m, y_m: the site (600, 0) m is outside the grid x in [-500, 500], y in [-500, 500] m"),
        (dict(y_m=math.nan), "y_m: must be a finite number, got nan"),
        (dict(law=GaussianThreat(x_m=1.0, y_m=0.0, alpha=1.0, beta=1.0, gamma=1.0)),
         "law: must be centred on the site (0, 0) m, got (1, 0) m"),
        (dict(law="radar"), "law: expected a range law (a threats model or RadarLaw), got str"),
        (dict(rays_per_cell=10.0), "rays_per_cell: must be in 0.25 ... 8, got 10.0"),
        (dict(grid_heights_m=np.zeros((3, 3))), "heights_m: expected shape (ny, nx) = (101, 101), got (3, 3)"),
    ],
)
def test_parameter_errors(kwargs, message):
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        _site(**kwargs)


def test_radar_law_and_evaluation_errors(hills_site):
    with pytest.raises(ValueError, match=r"^r0_m: must be > 0, got 0\.0$"):
        RadarLaw(a=1.0, r0_m=0.0)
    with pytest.raises(ValueError, match=r"^a: must be a finite number, got nan$"):
        RadarLaw(a=math.nan, r0_m=1.0)
    with pytest.raises(ValueError, match=r"^xy_m: expected shape \(2, n\), got \(3, 1\)$"):
        hills_site.value(np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"^z_amsl_m: expected shape \(4,\), got \(3,\)$"):
        hills_site.visibility_at(np.zeros((2, 4)), np.zeros(3))
    with pytest.raises(ValueError, match=r"^order: must be 0, 1 or 2, got 3$"):
        hills_site.evaluate(np.zeros((2, 1)), order=3)


def test_visible_time_across_a_ridge_shadow_is_the_closed_form():
    # Flying north-east at the judging height (10 m over flat ground) across the ridge's shadow
    # strip D < x < D (h_s - h_t) / (h_s - H): hidden exactly while inside it.
    step, d, crest, hs, ht = 10.0, 1000.0, 60.0, 100.0, 10.0
    x, y, h = ridge_grid(step, ridge_x_m=d, ridge_h_m=crest)
    s = SiteThreat(x_m=0.0, y_m=0.0, law=RadarLaw(a=0.01, r0_m=1500.0), sensor_height_m=hs, target_height_m=ht,
                   max_range_m=3900.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h, earth_radius_m=math.inf)
    x_end = d * (hs - ht) / (hs - crest)
    xs = np.linspace(200.0, 3000.0, 8)
    xyz = np.stack([xs, 0.5 * xs - 300.0, np.full(xs.size, ht)])
    speed = 20.0
    seg = np.hypot(np.diff(xyz[0]), np.diff(xyz[1]))
    t = np.concatenate(([0.0], np.cumsum(seg))) / speed
    # Flown at 10 m AMSL: inside the ridge where its front slope (20 m wide, 60 m high) passes 10 m,
    # hidden behind it up to x_end.
    per_x = math.hypot(1.0, 0.5) / speed  # seconds per metre of x
    hidden_closed = (x_end - (d - 20.0 * (1.0 - ht / crest))) * per_x
    seen = visible_time_s(s, xyz, t)
    assert seen == pytest.approx(t[-1] - hidden_closed, abs=step * per_x)
    # Flown 100 m higher the whole leg is seen; the risk is then the law's integral.
    high = xyz + np.array([[0.0], [0.0], [100.0]])
    assert visible_time_s(s, high, t) == pytest.approx(t[-1])
    mid, dur = polyline_pieces(high, t, 1.0)
    assert dur.sum() == pytest.approx(t[-1]) and mid.shape[1] == pytest.approx(seg.sum(), abs=seg.size)
    law = range_law_value(s.law, 0.0, 0.0, mid[0], mid[1])
    assert risk_3d_along(s, high, t, max_step_m=1.0) == pytest.approx(float(np.dot(dur, law)))
    assert risk_3d_along(s, xyz, t) < 0.8 * risk_3d_along(s, high, t)
    assert s.shadow[np.argmin(np.abs(y - 0.0)), np.argmin(np.abs(x - 1600.0))]


def test_polyline_pieces_errors():
    with pytest.raises(ValueError, match=r"^t_s: must be non-decreasing$"):
        polyline_pieces(np.zeros((3, 3)), np.array([0.0, 2.0, 1.0]), 1.0)
    with pytest.raises(ValueError, match=r"^xyz_m: expected shape \(3, n\) with n >= 2, got \(2, 3\)$"):
        polyline_pieces(np.zeros((2, 3)), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match=r"^max_step_m: must be > 0, got 0\.0$"):
        polyline_pieces(np.zeros((3, 2)), np.zeros(2), 0.0)


def test_sites_on_one_lattice_combine_into_one_spline():
    x = np.arange(-2000.0, 2001.0, 20.0)
    _, _, h = smooth_hills(20.0, 2000.0, seed=12)
    common = dict(sensor_height_m=5.0, target_height_m=20.0, max_range_m=1500.0, grid_x_m=x, grid_y_m=x, grid_heights_m=h)
    a = SiteThreat(x_m=-300.0, y_m=200.0, law=RadarLaw(a=0.01, r0_m=500.0), **common)
    b = SiteThreat(x_m=400.0, y_m=-100.0, law=RadarLaw(a=0.02, r0_m=700.0), **common)
    off = SiteThreat(x_m=0.0, y_m=0.0, law=RadarLaw(a=0.02, r0_m=700.0), **{**common, "grid_x_m": x + 7.0})
    combined = combine_splines((a.spline, b.spline, off.spline))
    assert len(combined) == 2 and combined[1] is off.spline
    p = random_points(2000, 2100.0, seed=13)
    fa, ga, ha = a.evaluate(p)
    fb, gb, hb = b.evaluate(p)
    fc, gc, hc = combined[0].evaluate(p, 2)
    np.testing.assert_allclose(fc, fa + fb, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(gc, ga + gb, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(hc, ha + hb, rtol=1e-12, atol=1e-18)
    assert not combined[0].coef.flags.writeable
    with pytest.raises(ValueError, match=r"^coef: expected a 2-D array of at least 7 x 7, got shape \(3, 3\)$"):
        BicubicField(np.zeros((3, 3)), 0.0, 0.0, 1.0, 1.0)
