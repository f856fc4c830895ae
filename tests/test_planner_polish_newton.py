"""The polish's Newton method (:mod:`gcsplan.planner.polish`, ``method="newton"``).

Its exact Hessian of the polyline objective (block-tridiagonal plus the rank-one ``∇L∇Lᵀ`` of the
spacing regulariser's mean and the length bound) against finite differences of the analytic
gradient, which is itself checked against differences of the value; then Newton's polish against
L-BFGS-B's run to a tight tolerance on a radial field and on a line-of-sight site's bicubic
field, with the length bound active (the multiplier), and held by the planning area (where it
hands over to L-BFGS-B and the result stays inside).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcsplan.planner.polish import (
    _Level,
    _objective,
    _objective_hessian,
    _shortened,
    polish_path,
    resample_polyline,
    touches_area,
)
from gcsplan.site_threat import RadarLaw, SiteThreat
from gcsplan.threats import GaussianThreat, RationalSmoothThreat, ThreatField

A, B = np.array([-3000.0, 0.0]), np.array([3000.0, 0.0])

# A uniform background rate (a gaussian far too wide to vary here), so that detours cost length.
BACKGROUND = GaussianThreat(x_m=0.0, y_m=0.0, alpha=1e-4, beta=1 / 1e6**2, gamma=1 / 1e6**2)
# Two threats on either side of the chord, the nearer one stronger: a unique optimum above the chord.
RADIAL = ThreatField((
    RationalSmoothThreat(x_m=-400.0, y_m=-250.0, a=2e-3, b=1.0, c=1 / 900.0**2, d=1 / 700.0**2, n=2.0),
    GaussianThreat(x_m=900.0, y_m=900.0, alpha=1e-3, beta=1 / 800.0**2, gamma=1 / 800.0**2),
    BACKGROUND,
))


def site_field() -> ThreatField:
    """A radar south of the route behind a hill on a 30 m grid: its field is a bicubic spline with shadows."""
    x = np.arange(-4500.0, 4501.0, 30.0)
    gx, gy = np.meshgrid(x, x)
    h = 100.0 + 180.0 * np.exp(-((gx - 300.0) ** 2 + (gy + 900.0) ** 2) / (2 * 400.0**2))
    site = SiteThreat(x_m=200.0, y_m=-2000.0, law=RadarLaw(a=0.02, r0_m=1500.0), sensor_height_m=10.0,
                      target_height_m=60.0, max_range_m=4000.0, grid_x_m=x, grid_y_m=x, grid_heights_m=h)
    return ThreatField((site, BACKGROUND))


def bowed(n: int, height_m: float) -> np.ndarray:
    """A start ``(2, n)`` from A to B bowed by ``height_m`` at its middle."""
    t = np.linspace(0.0, 1.0, n)
    return np.vstack((A[0] + (B[0] - A[0]) * t, height_m * np.sin(np.pi * t)))


def level_of(field: ThreatField, m: int, length_range_m: tuple[float, float]) -> _Level:
    chord = float(np.hypot(*(B - A)))
    return _Level(field=field, start_m=A, goal_m=B, origin_m=0.5 * (A + B), scale_m=chord, value_scale=0.7,
                  spacing_weight=0.03, length_range_m=length_range_m, gauss_points=3)


def dense_hessian(band: np.ndarray, v: np.ndarray, c: float) -> np.ndarray:
    n = band.shape[1]
    h = np.zeros((n, n))
    for row in range(4):
        k = 3 - row
        for j in range(k, n):
            h[j - k, j] = h[j, j - k] = band[row, j]
    return h + c * np.outer(v, v)


@pytest.mark.parametrize("field_name", ["radial", "site"])
@pytest.mark.parametrize("bounds", [(0.0, math.inf), (6100.0, 6300.0)])
def test_objective_gradient_and_hessian_match_finite_differences(field_name, bounds):
    # With (6100, 6300) m and the start's length ~6500 m the upper bound's penalty is active (its ρ∇L∇Lᵀ in the Hessian).
    field = RADIAL if field_name == "radial" else site_field()
    m = 16
    level = level_of(field, m, bounds)
    p = resample_polyline(bowed(9, 1400.0), m)
    p[1, 1:-1] += 40.0 * np.sin(np.arange(1, m) * 1.7)  # uneven spacing: R's terms do not vanish
    u = ((p[:, 1:-1] - level.origin_m[:, None]) / level.scale_m).ravel()
    args = (level, 0.0, 0.2, 30.0)
    value, grad = _objective(u, *args)
    value_h, grad_h, band, v, c = _objective_hessian(u, *args)
    n = u.size // 2
    interleave = np.arange(u.size).reshape(2, n).T.ravel()  # interleaved index -> component-major index
    assert value_h == value
    np.testing.assert_array_equal(grad_h, grad[interleave])
    eps = 1e-7
    fd_grad = np.empty(u.size)
    fd_hess = np.empty((u.size, u.size))
    for col, i in enumerate(interleave):
        du = np.zeros(u.size)
        du[i] = eps
        fd_grad[col] = (_objective(u + du, *args)[0] - _objective(u - du, *args)[0]) / (2 * eps)
        fd_hess[:, col] = (_objective(u + du, *args)[1] - _objective(u - du, *args)[1])[interleave] / (2 * eps)
    scale_g = float(np.max(np.abs(grad_h)))
    np.testing.assert_allclose(grad_h, fd_grad, rtol=0, atol=1e-6 * scale_g)
    hess = dense_hessian(band, v, c)
    np.testing.assert_allclose(hess, fd_hess, rtol=0, atol=1e-6 * float(np.max(np.abs(hess))))
    if bounds[1] < math.inf:
        assert c > 0.0  # the penalty's ρ outweighs R's -2μ/M


def test_objective_hessian_memo_reuses_the_field_only_at_a_known_polyline():
    # The memo keeps the field's derivatives of the last two polylines: a call at one of them with other
    # length multipliers equals a fresh call exactly, a call elsewhere is not served from it.
    field = site_field()
    level = level_of(field, 16, (6100.0, 6300.0))
    p = resample_polyline(bowed(9, 1400.0), 16)
    u = ((p[:, 1:-1] - level.origin_m[:, None]) / level.scale_m).ravel()
    w = u + 1e-3 * np.cos(np.arange(u.size))
    memo: list = []
    _objective_hessian(u, level, 0.0, 0.2, 30.0, memo)
    _objective_hessian(w, level, 0.0, 0.2, 30.0, memo)
    for point, multipliers in ((u, (0.0, 0.5, 300.0)), (w, (0.0, 0.1, 3.0)), (u + 2e-3, (0.0, 0.2, 30.0))):
        served = _objective_hessian(point, level, *multipliers, memo)
        fresh = _objective_hessian(point, level, *multipliers)
        assert served[0] == fresh[0] and served[4] == fresh[4]
        for a, b in zip(served[1:4], fresh[1:4], strict=True):
            np.testing.assert_array_equal(a, b)
    assert len(memo) == 2 and np.array_equal(memo[-1][0], u + 2e-3)


def polish_three(field, start, **kwargs):
    """Newton's polish, L-BFGS-B's at the same (default) tolerance and L-BFGS-B's at 1e-13."""
    newton = polish_path(field, start, method="newton", **kwargs)
    same = polish_path(field, start, method="lbfgsb", **kwargs)
    tight = polish_path(field, start, method="lbfgsb", **{**kwargs, "ftol": 1e-13})
    return newton, same, tight


@pytest.mark.parametrize("field_name", ["radial", "site"])
def test_newton_polish_equals_lbfgsb_on_a_free_optimum(field_name):
    field = RADIAL if field_name == "radial" else site_field()
    # The upper bound, 1.5 |AB|, does not bind (measured: the optimum is 6.99 km long on the radial field, 6.46 km on the site's).
    newton, same, tight = polish_three(field, bowed(40, 1000.0), area_m=None, segments=200, length_range_m=(0.0, 9000.0))
    assert newton.converged and newton.message == "Newton: decrement below tolerance"
    # No worse than L-BFGS-B at the same tolerance; L-BFGS-B run far past it reaches Newton's optimum
    # (up to the spacing weight, which each level takes from the previous level's length).
    assert newton.line_integral <= same.line_integral
    assert newton.line_integral == pytest.approx(tight.line_integral, rel=1e-9)
    assert float(np.max(np.hypot(*(newton.path_m - tight.path_m)))) < 0.5
    assert newton.multiplier_per_s == tight.multiplier_per_s == 0.0
    assert newton.length_m == pytest.approx(6990.0 if field_name == "radial" else 6460.0, abs=10.0)


def test_newton_polish_with_the_length_bound_active():
    # The free optimum is longer than 6400 m (measured: 6.9 km), so L_max = 6400 m binds: H > 0.
    newton, same, tight = polish_three(RADIAL, bowed(40, 1000.0), area_m=None, segments=200,
                                       length_range_m=(0.0, 6400.0))
    assert newton.converged and newton.message == "Newton: decrement below tolerance"
    assert newton.length_m == pytest.approx(6400.0, abs=1e-3)
    assert newton.length_violation_m <= 1e-4
    assert newton.multiplier_per_s > 0.0
    assert newton.multiplier_per_s == pytest.approx(tight.multiplier_per_s, rel=1e-4)
    # Within the augmented Lagrangian's length tolerance (1e-8 |AB|) the values differ by H ΔL.
    for other in (same, tight):
        shift = other.multiplier_per_s * (other.length_m - newton.length_m)
        assert newton.line_integral - shift <= other.line_integral * (1.0 + 1e-9)
    assert float(np.max(np.hypot(*(newton.path_m - tight.path_m)))) < 2.0


def test_newton_polish_held_by_the_area_falls_back_and_stays_inside():
    # The free optimum passes ~1 km above the chord; an area 600 m high holds it along its upper edge.
    area = (-3500.0, 3500.0, -600.0, 600.0)
    start = bowed(40, 1000.0)
    start[1] = np.clip(start[1], -590.0, 590.0)
    newton, same, tight = polish_three(RADIAL, start, area_m=area, segments=200, length_range_m=(0.0, 9000.0))
    x0, x1, y0, y1 = area
    p = newton.path_m
    assert np.all((p[0] >= x0) & (p[0] <= x1) & (p[1] >= y0) & (p[1] <= y1))
    assert touches_area(p, area)
    assert newton.message.startswith("L-BFGS-B")
    # L-BFGS-B on the edge stops within ~1e-8 (measured: its 1e-13 run ends 1.1e-8 below its 1e-10 one).
    assert newton.line_integral == pytest.approx(same.line_integral, rel=1e-8)
    assert newton.line_integral == pytest.approx(tight.line_integral, rel=3e-8)


def test_a_looser_fallback_tolerance_ends_the_l_bfgs_b_solves_sooner(monkeypatch):
    # Held by the area, Newton hands each inner solve to L-BFGS-B: with ``fallback_ftol`` those
    # solves stop at that tolerance instead of the level's, inside the area and near the same value.
    import gcsplan.planner.polish as polish

    area = (-3500.0, 3500.0, -600.0, 600.0)
    start = bowed(40, 1000.0)
    start[1] = np.clip(start[1], -590.0, 590.0)
    calls = [0]
    objective = polish._objective

    def counted(*args):
        calls[0] += 1
        return objective(*args)

    monkeypatch.setattr(polish, "_objective", counted)
    runs = {}
    for fallback in (None, 1e-4):
        calls[0] = 0
        done = polish_path(RADIAL, start, area_m=area, segments=50, coarsest_segments=50, length_range_m=(0.0, 9000.0),
                           method="newton", ftol=1e-10, fallback_ftol=fallback)
        runs[fallback] = (calls[0], done)
    (full, exact), (loose, early) = runs[None], runs[1e-4]
    assert early.message.startswith("L-BFGS-B") and exact.message.startswith("L-BFGS-B")
    assert 0 < loose < full, (loose, full)
    x0, x1, y0, y1 = area
    p = early.path_m
    assert np.all((p[0] >= x0) & (p[0] <= x1) & (p[1] >= y0) & (p[1] <= y1))
    assert early.line_integral == pytest.approx(exact.line_integral, rel=1e-3)


def test_polish_rejects_a_fallback_tolerance_outside_0_1():
    with pytest.raises(ValueError, match=r"planner: fallback_ftol: expected a number in \(0, 1\) or None, got 0.0"):
        polish_path(RADIAL, bowed(5, 100.0), area_m=None, method="newton", fallback_ftol=0.0)


def test_polish_rejects_an_unknown_method():
    with pytest.raises(ValueError, match="planner: method: expected 'lbfgsb' or 'newton', got 'bfgs'"):
        polish_path(RADIAL, bowed(5, 100.0), area_m=None, method="bfgs")


def test_a_path_past_the_length_bound_is_drawn_onto_it_inside_the_area():
    # A zigzag inside the box: shortened to 7000 m exactly, ends kept, every vertex still inside.
    x = np.linspace(-3000.0, 3000.0, 41)
    path = np.vstack((x, np.where(np.arange(41) % 2, 590.0, -590.0)))
    path[:, 0], path[:, -1] = A, B
    out = _shortened(path, 7000.0)
    assert float(np.hypot(*np.diff(out, axis=1)).sum()) == pytest.approx(7000.0, rel=1e-12)
    assert np.array_equal(out[:, 0], A) and np.array_equal(out[:, -1], B)
    assert np.all(np.abs(out[1]) <= 590.0)
    # The polish's own result meets L_max exactly (the augmented Lagrangian alone leaves up to 1e-8 |AB|).
    done = polish_path(RADIAL, bowed(40, 1000.0), area_m=None, segments=100, length_range_m=(0.0, 6400.0))
    assert done.length_m <= 6400.0
    assert done.length_violation_m == 0.0
