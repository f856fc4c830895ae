"""The far-field method (gcsplan.far_field): its proven bounds hold against the exact sum, it is
continuous to within them, small fields keep the exact path, and a plan does not move."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcsplan.far_field import FarField, FarFieldOptions
from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path
from gcsplan.threats import (
    FAR_FIELD_MIN_SOURCES,
    GaussianThreat,
    ModifiedRationalThreat,
    RationalSmoothThreat,
    RationalThreat,
    Threat,
    ThreatField,
)

SIDE_M = 10_000.0


def mixed_sources(count: int, seed: int) -> tuple[Threat, ...]:
    """``count`` sources of the four radial models, uniform over a 10 km square, widths 150-900 m."""
    rng = np.random.default_rng(seed)
    out: list[Threat] = []
    for i in range(count):
        x, y = rng.uniform(0.0, SIDE_M, 2)
        kind = i % 5
        if kind == 0:
            rx, ry = rng.uniform(150.0, 900.0, 2)
            out.append(GaussianThreat(x_m=x, y_m=y, alpha=rng.uniform(0.5, 2.0), beta=rx**-2, gamma=ry**-2))
        elif kind == 1:
            r1, r2 = rng.uniform(150.0, 900.0, 2)
            out.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.0, c=r1**-2, d=r2**-2, n=1))
        elif kind == 2:
            r = rng.uniform(200.0, 900.0)
            out.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.5, c=r**-2, d=(1.3 * r) ** -2, n=2.5))
        elif kind == 3:
            out.append(RationalThreat(x_m=x, y_m=y, alpha=rng.uniform(50.0, 200.0), v=1.0, m=1.0,
                                      min_distance_m=rng.uniform(150.0, 400.0)))
        else:
            out.append(ModifiedRationalThreat(x_m=x, y_m=y, alpha=rng.uniform(1e4, 1e5), v=1.0, m=1.0,
                                              n=float(rng.choice([2.0, 4.0])), min_distance_m=rng.uniform(150.0, 400.0)))
    return tuple(out)


@pytest.fixture(scope="module")
def fields() -> tuple[ThreatField, ThreatField]:
    sources = mixed_sources(400, 3)
    return ThreatField(sources, far_field=False), ThreatField(sources, far_field=True)


def _far(field: ThreatField) -> FarField:
    far = field._far_field()
    assert far is not None
    return far


def _components(d):
    """Value ``(1, n)``, gradient ``(2, n)``, Hessian ``(4, n)`` of a ``derivatives`` triple."""
    f, g, h = d
    return f[None, :], g, h.reshape(4, -1)


def test_error_bounds_hold_at_random_points_for_every_model(fields):
    exact, approx = fields
    rng = np.random.default_rng(11)
    xy = rng.uniform(-0.2 * SIDE_M, 1.2 * SIDE_M, (2, 3000))
    far = _far(approx)
    bounds = far.error_bounds(xy)
    handled = far.evaluate(xy[0], xy[1], 2)[0]
    assert handled.mean() > 0.99  # the method, not the exact fallback, is what is tested
    eps = far.options.rtol * max(float(np.max(exact.value(np.array([[s.x_m], [s.y_m]])))) for s in exact.sources[:1])
    ref = _components(exact.derivatives(xy))
    got = _components(approx.derivatives(xy))
    for k, (r, a) in enumerate(zip(ref, got, strict=True)):
        err = np.abs(a - r).max(axis=0)
        rounding = 1e-13 * np.abs(r).max()
        assert np.all(err <= bounds[k] + rounding), (k, float((err - bounds[k]).max()))
        assert err.max() > 0.0  # not trivially exact
    # The bounds themselves meet the documented tolerance.
    peak = max(float(ThreatField((s,), far_field=False).value(np.array([[s.x_m], [s.y_m]]))[0]) for s in exact.sources)
    eps = far.options.rtol * peak
    ell = far.options.length_m
    assert bounds[0].max() <= eps and bounds[1].max() <= eps / ell and bounds[2].max() <= eps / ell**2


def test_values_alone_are_the_values_of_the_derivative_evaluation(fields):
    # One function whatever the order asked (the planner compares values from both).
    exact, approx = fields
    xy = np.random.default_rng(12).uniform(-0.2 * SIDE_M, 1.2 * SIDE_M, (2, 2000))
    f = approx.value(xy)
    assert np.array_equal(f, approx.value_and_gradient(xy)[0])
    assert np.array_equal(f, approx.derivatives(xy)[0])
    assert np.all(np.abs(f - exact.value(xy)) <= _far(approx).error_bounds(xy)[0] + 1e-13 * exact.value(xy).max())


def test_inside_a_box_the_derivatives_are_those_of_the_value(fields):
    _, approx = fields
    far = _far(approx)
    side = far.leaf_side_m
    # Points well inside leaf boxes (a quarter side from every edge).
    rng = np.random.default_rng(5)
    corner = far._x0 + side * rng.integers(10, 20, (2, 40))
    xy = corner + side * rng.uniform(0.25, 0.75, (2, 40))
    h = 0.5  # metres, far below every source's width
    _, g, hess = approx.derivatives(xy)
    for axis in range(2):
        e = np.zeros((2, 1))
        e[axis] = h
        fp, gp, _ = approx.derivatives(xy + e)
        fm, gm, _ = approx.derivatives(xy - e)
        fd_g = (fp - fm) / (2 * h)
        fd_h = (gp - gm) / (2 * h)
        np.testing.assert_allclose(fd_g, g[axis], rtol=1e-5, atol=1e-9 * np.abs(g).max())
        np.testing.assert_allclose(fd_h, hess[:, axis], rtol=1e-5, atol=1e-7 * np.abs(hess).max())


@pytest.mark.parametrize("axis", [0, 1])
def test_across_box_edges_value_gradient_and_hessian_jump_by_at_most_the_bounds(fields, axis):
    exact, approx = fields
    far = _far(approx)
    side = far.leaf_side_m
    rng = np.random.default_rng(21 + axis)
    # Points on leaf edges normal to ``axis`` (the edge coordinate on the lattice, the other one random).
    n = 60
    xy = np.empty((2, n))
    origin = (far._x0, far._y0)
    xy[axis] = origin[axis] + side * rng.integers(8, 30, n)
    xy[1 - axis] = rng.uniform(0.0, SIDE_M, n)
    delta = np.zeros((2, 1))
    delta[axis] = 1e-7
    lo, hi = xy - delta, xy + delta
    assert np.all(far._box_of(len(far._levels) - 1, lo[0], lo[1]) != far._box_of(len(far._levels) - 1, hi[0], hi[1]))
    jump_allowed = far.error_bounds(lo) + far.error_bounds(hi)
    a, b = _components(approx.derivatives(lo)), _components(approx.derivatives(hi))
    ra, rb = _components(exact.derivatives(lo)), _components(exact.derivatives(hi))
    for k in range(3):
        jump = np.abs(b[k] - a[k]).max(axis=0)
        exact_change = np.abs(rb[k] - ra[k]).max(axis=0)  # the field's own change over 2e-7 m
        assert np.all(jump <= jump_allowed[k] + exact_change + 1e-13 * np.abs(ra[k]).max())


def test_small_fields_keep_the_exact_sums_bit_for_bit():
    sources = mixed_sources(10, 4)
    auto = ThreatField(sources)
    exact = ThreatField(sources, far_field=False)
    xy = np.random.default_rng(1).uniform(-1000.0, 11_000.0, (2, 500))
    for got, ref in zip(auto.derivatives(xy), exact.derivatives(xy), strict=True):
        assert np.array_equal(got, ref)
    assert auto._far_field() is None and not auto._far
    big = ThreatField(mixed_sources(FAR_FIELD_MIN_SOURCES, 4))
    assert big._far_field() is not None  # the threshold switches the method on


def test_points_outside_the_lattice_are_summed_exactly(fields):
    exact, approx = fields
    xy = np.array([[-1e6, 5e6, 3000.0], [2000.0, -4e5, 9e6]])
    far = _far(approx)
    handled = far.evaluate(xy[0], xy[1], 2)[0]
    assert not handled.any()
    for got, ref in zip(approx.derivatives(xy), exact.derivatives(xy), strict=True):
        np.testing.assert_allclose(got, ref, rtol=1e-15, atol=0.0)


def test_options_are_validated_with_the_name_and_value():
    with pytest.raises(ValueError, match=r"far_field: rtol: must be finite and > 0, got 0.0"):
        FarFieldOptions(rtol=0.0)
    with pytest.raises(ValueError, match=r"far_field: ring: must be in 1 .. 8, got 0"):
        FarFieldOptions(ring=0)
    with pytest.raises(TypeError, match=r"far_field: expected None, a bool or FarFieldOptions, got str"):
        ThreatField(mixed_sources(3, 1), far_field="yes")


def test_a_plan_on_hundreds_of_threats_is_the_exact_fields_plan():
    sources = mixed_sources(200, 8)
    plans = []
    for far_field in (False, True):
        problem = PlanningProblem(threats=ThreatField(sources, far_field=far_field), start_m=[500.0, 500.0],
                                  goal_m=[9500.0, 9500.0], speed_range_m_s=(15.0, 25.0), time_range_s=(0.0, 1e9),
                                  max_length_m=15_000.0)
        plans.append(plan_path(problem, PlannerOptions(sweep_points=0)))
    exact, approx = plans
    assert abs(approx.line_integral - exact.line_integral) <= 1e-6 * exact.line_integral
    assert np.max(np.abs(np.asarray(approx.path_m) - np.asarray(exact.path_m))) < 1.0  # metres


def test_chebyshev_pieces_against_numpy():
    from gcsplan.chebyshev_bounds import chebyshev_basis, chebyshev_nodes, chebyshev_transform

    p = 9
    t = chebyshev_nodes(p)
    rng = np.random.default_rng(2)
    values = rng.normal(size=(p + 1, p + 1))
    w = chebyshev_transform(p)
    coef = w @ values @ w.T
    # The interpolant reproduces the node values, and is numpy's chebval2d of the coefficients.
    np.testing.assert_allclose(np.polynomial.chebyshev.chebgrid2d(t, t, coef), values, atol=1e-12)
    s = rng.uniform(-1.0, 1.0, 50)
    basis = chebyshev_basis(s, p + 1, 2)
    for order in range(3):
        for k in range(p + 1):
            c = np.zeros(k + 1)
            c[k] = 1.0
            ref = np.polynomial.chebyshev.chebval(s, np.polynomial.chebyshev.chebder(c, order) if order else c)
            np.testing.assert_allclose(basis[order][:, k], ref, atol=1e-9 * max(1.0, k ** (2 * order)))


def test_derivative_bounds_hold_for_one_far_source_of_each_kind():
    from gcsplan.chebyshev_bounds import gaussian_derivative_bounds, rational_derivative_bounds

    # d^k/du^k of 1 / (1 + u^2 + v^2) and exp(-u^2 - v^2) at v = 0 by numpy's polynomial algebra
    # (exact derivatives of the Taylor-free closed forms are checked at sample points), k = 1 .. 6.
    u = np.linspace(4.0, 6.0, 41)
    k = np.arange(1, 7)
    one = np.ones(1)
    rb = rational_derivative_bounds(k, 4.0 * one, 0.0 * one, 0.0 * one, one, one, one, one, one)
    gb = gaussian_derivative_bounds(k, 4.0 * one, 0.0 * one, 0.0 * one, one, one, one)
    h = 1e-2
    for i, kk in enumerate(k):
        # k-th derivative by the k-th central difference (accurate to ~h^2 relative here).
        stencil = np.array([(-1) ** j * math.comb(kk, j) for j in range(kk + 1)], dtype=float)
        offsets = (kk / 2.0 - np.arange(kk + 1)) * h
        rational = sum(c / (1.0 + (u + o) ** 2) for c, o in zip(stencil, offsets, strict=True)) / h**kk
        gauss = sum(c * np.exp(-((u + o) ** 2)) for c, o in zip(stencil, offsets, strict=True)) / h**kk
        assert np.abs(rational).max() <= rb[0, i]
        assert np.abs(gauss).max() <= gb[0, i]


def test_a_site_adds_its_spline_once_to_the_far_field_sum():
    from gcsplan.site_threat import RadarLaw, SiteThreat

    x = np.arange(-1000.0, SIDE_M + 1001.0, 60.0)
    gx, gy = np.meshgrid(x, x)
    heights = 100.0 + 150.0 * np.exp(-((gx - 5000.0) ** 2 + (gy - 4000.0) ** 2) / (2 * 600.0**2))
    site = SiteThreat(x_m=5000.0, y_m=2500.0, law=RadarLaw(a=0.5, r0_m=1500.0), sensor_height_m=10.0,
                      target_height_m=60.0, max_range_m=4000.0, grid_x_m=x, grid_y_m=x, grid_heights_m=heights)
    radial = mixed_sources(FAR_FIELD_MIN_SOURCES, 6)
    xy = np.random.default_rng(3).uniform(0.0, SIDE_M, (2, 800))
    with_site = ThreatField((site, *radial))
    assert with_site._far_field() is not None
    spline = ThreatField((site,)).derivatives(xy)
    alone = ThreatField(radial, far_field=True)
    assert np.abs(spline[0]).max() > 0.1  # the site is seen somewhere
    for got, rad, sp in zip(_components(with_site.derivatives(xy)), _components(alone.derivatives(xy)),
                            _components(spline), strict=True):
        assert np.all(np.abs(got - (rad + sp)) <= 1e-13 * np.abs(rad).max())
