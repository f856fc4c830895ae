"""The reference optimum (tests/reference_optimum.py) against closed forms, quadrature and the seed.

Reference figures for the seed's example (section III.E: A = (-3, -4), B = (3, 3), the four
rational-smooth threats), default settings (400-cell grid, 400-point polyline); ``J`` is the
Richardson estimate of ``min ∫ f dl`` over paths of length ``<= L``, ``λ`` the length multiplier.
The 800-point polyline on a 600-cell grid reproduces every ``J`` to 1e-8::

    L            J          length      λ
    10         10.972664    10.000000   4.4938
    12          7.057251    12.000000   0.8878
    13.289      6.202681    13.289000   0.4956
    14.052      5.873688    14.052000   0.3751
    14.561      5.698045    14.561000   0.3174
    20          4.777909    20.000000   0.0885
    box [-10, 10]^2, no bound
                4.284314    32.831806   0

Every one passes south-east of all four threats (winding numbers (0, 1, 0, 1)).  Two other
local optima exist at each length: north-west of the cluster (winding (-1, 0, -1, 0); 7.055,
6.614 and 6.380 at L = 13.289, 14.052, 14.561; 4.436 in the box) and through the gap between the
two small threats at (0.4, 0.1) and (0.6, 0.1) (about 15).  The seed's Fig. 2 prints
``Ṽ J^aux = 6.192`` at ``Ṽ = 13.289`` and ``5.865`` at ``14.052``, 0.17 % below the south-east
minima at the same lengths, and ``6.371`` at ``14.561``, 0.13 % below the north-west local optimum;
its 14.999 and 16.191 (at 13.543 and 13.798) are in the class through the gap.  A penalised end
condition, the seed's (18), lets a path stop short of B, which would explain values slightly below
the exact minima.  The minimum over lengths ``<= 14.561``, 5.698, lies below the seed's best, 5.865.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import erf

from gcsplan.threats import GaussianThreat, RationalSmoothThreat, ThreatField

import reference_optimum as ro
from reference_optimum import line_integral_of_polyline, polyline_length, reference_optimum

SEED_FIELD = ThreatField(
    (
        RationalSmoothThreat(x_m=-1.3, y_m=-1.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=1.9, y_m=1.6, a=2.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.4, y_m=0.1, a=1.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.6, y_m=0.1, a=1.0, b=0.5, c=1.0, d=1.0, n=1),
    )
)
SEED_A = (-3.0, -4.0)
SEED_B = (3.0, 3.0)
FAST = {"grid_cells": 120, "polyline_points": 200}

# A Gaussian this flat is constant to 1e-12 over the boxes used here.
FLAT = 1e-14


def _distance_to_line(path, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = (b - a) / np.hypot(*(b - a))
    d = path - a[:, None]
    return np.abs(d[0] * u[1] - d[1] * u[0])


# --------------------------------------------------------------------------- line integrals


def test_line_integral_of_a_segment_through_a_gaussian_is_the_error_function():
    alpha, beta, gamma = 2.0, 0.7, 1.3
    field = ThreatField((GaussianThreat(x_m=0.0, y_m=0.5, alpha=alpha, beta=beta, gamma=gamma),))
    path = np.stack([np.linspace(-3.0, 3.0, 61), np.zeros(61)])
    exact = alpha * math.exp(-gamma * 0.25) * math.sqrt(math.pi / beta) * erf(3.0 * math.sqrt(beta))
    assert line_integral_of_polyline(field, path) == pytest.approx(exact, rel=1e-12)


def test_line_integral_of_a_rational_threat_along_a_bent_polyline_is_an_arctangent():
    # f = a / (b + c x^2 + d y^2) along x = 1 (y from -2 to 3) then y = 3 (x from 1 to 4).
    a, b, c, d = 3.0, 0.5, 2.0, 0.8
    field = ThreatField((RationalSmoothThreat(x_m=0.0, y_m=0.0, a=a, b=b, c=c, d=d, n=1),))
    y = np.linspace(-2.0, 3.0, 51)
    x = np.linspace(1.0, 4.0, 31)
    path = np.concatenate([np.stack([np.ones_like(y), y]), np.stack([x[1:], np.full(x.size - 1, 3.0)])], axis=1)

    def arctan_integral(q, k, lo, hi):  # ∫ dt / (q + k t^2)
        return (math.atan(hi * math.sqrt(k / q)) - math.atan(lo * math.sqrt(k / q))) / math.sqrt(q * k)

    exact = a * (arctan_integral(b + c, d, -2.0, 3.0) + arctan_integral(b + 9.0 * d, c, 1.0, 4.0))
    assert line_integral_of_polyline(field, path) == pytest.approx(exact, rel=1e-12)
    assert polyline_length(path) == pytest.approx(8.0, rel=1e-14)


def test_line_integral_rejects_a_path_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"^path_m: expected shape \(2, n\) with n >= 2, got \(3, 4\)$"):
        line_integral_of_polyline(ThreatField(()), np.zeros((3, 4)))


def test_augmented_lagrangian_gradient_matches_central_differences():
    rng = np.random.default_rng(3)
    m = 17
    theta = math.atan2(7.0, 6.0) + rng.normal(scale=0.4, size=m)
    con = ro._Constraints(
        max_length=10.0, tie_break=0.01, lo=np.array([[-2.0], [-3.5]]), hi=np.array([[2.0], [2.0]]),
        y_len=0.3, y_box=rng.uniform(0.0, 1.0, (4, m - 1)), rho=3.0,
    )
    args = (SEED_FIELD, complex(*SEED_A), complex(6.0, 7.0), con)
    _, grad = ro._augmented_lagrangian(theta, *args)
    h = 1e-6
    numeric = [(ro._augmented_lagrangian(theta + h * e, *args)[0] - ro._augmented_lagrangian(theta - h * e, *args)[0]) / (2 * h)
               for e in np.eye(m)]
    np.testing.assert_allclose(grad, numeric, rtol=0, atol=1e-7)


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("max_length_m", [None, 12.0])
def test_zero_field_gives_the_straight_segment(max_length_m):
    ref = reference_optimum(ThreatField(()), SEED_A, SEED_B, max_length_m, **FAST)
    assert ref.line_integral == 0.0
    assert ref.length_m == pytest.approx(math.hypot(6.0, 7.0), rel=1e-12)
    assert _distance_to_line(ref.path_m, SEED_A, SEED_B).max() < 1e-9
    assert ref.multiplier == 0.0
    assert ref.converged, ref.message


@pytest.mark.parametrize("max_length_m", [None, 12.0])
def test_constant_field_costs_c_times_the_distance(max_length_m):
    field = ThreatField((GaussianThreat(x_m=0.0, y_m=0.0, alpha=2.5, beta=FLAT, gamma=FLAT),))
    ref = reference_optimum(field, SEED_A, SEED_B, max_length_m, **FAST)
    assert ref.line_integral == pytest.approx(2.5 * math.hypot(6.0, 7.0), rel=1e-10)
    assert ref.length_m == pytest.approx(math.hypot(6.0, 7.0), rel=1e-10)
    assert _distance_to_line(ref.path_m, SEED_A, SEED_B).max() < 1e-5


class LayeredField:
    """``f(y) = 1 + 2 exp(-y^2)``: the optimum from (0, -2) to (3, 2) obeys Snell's law.

    With a length multiplier ``λ`` the path is a geodesic of ``f + λ`` and ``(f + λ) cos ψ = K``
    (``ψ`` the heading from the x axis) is constant, so along the path, with ``n = f + λ``,
    ``dx/dy = K / sqrt(n² - K²)``, ``dl/dy = n / sqrt(n² - K²)``.  ``K < 1 + λ <= min n``: the
    path is monotone in y and is the only geodesic, hence the global optimum.
    """

    field = ThreatField(
        (
            GaussianThreat(x_m=0.0, y_m=0.0, alpha=1.0, beta=FLAT, gamma=FLAT),
            GaussianThreat(x_m=0.0, y_m=0.0, alpha=2.0, beta=FLAT, gamma=1.0),
        )
    )
    a = (0.0, -2.0)
    b = (3.0, 2.0)
    box = (-3.0, 6.0, -4.0, 4.0)

    @staticmethod
    def f(y):
        return 1.0 + 2.0 * np.exp(-y * y)

    @classmethod
    def integrals(cls, k, lam, y_end=2.0):
        """``(x, length, J)`` of the Snell path with constant ``K`` from ``y = -2`` to ``y_end``."""

        def q(g):
            return quad(g, -2.0, y_end, epsabs=0.0, epsrel=1e-13, limit=200)[0]

        n = lambda y: cls.f(y) + lam  # noqa: E731
        root = lambda y: np.sqrt(n(y) ** 2 - k * k)  # noqa: E731
        return q(lambda y: k / root(y)), q(lambda y: n(y) / root(y)), q(lambda y: cls.f(y) * n(y) / root(y))

    @classmethod
    def solve(cls, lam):
        """``(K, x, length, J)`` of the Snell path with multiplier ``λ`` that reaches ``x = 3``."""
        k = brentq(lambda k: cls.integrals(k, lam)[0] - 3.0, 1e-9, 1.0 + lam - 1e-12, xtol=1e-15)
        return (k, *cls.integrals(k, lam))


def test_layered_field_free_optimum_matches_snells_law():
    k, _, length, exact = LayeredField.solve(0.0)
    ref = reference_optimum(LayeredField.field, LayeredField.a, LayeredField.b, box_m=LayeredField.box, **FAST)
    # The polyline is an admissible path: never below the optimum, above it by O(1/n²).
    assert exact <= ref.line_integral <= exact * (1.0 + 1e-5)
    assert ref.extrapolated_line_integral == pytest.approx(exact, rel=1e-8)
    assert ref.length_m == pytest.approx(length, rel=1e-5)
    assert ref.multiplier == 0.0
    # The shape: x(y) along the path.
    for y in (-1.0, 0.0, 1.0):
        i = np.argmin(np.abs(ref.path_m[1] - y))
        x_exact = LayeredField.integrals(k, 0.0, y_end=ref.path_m[1, i])[0]
        assert ref.path_m[0, i] == pytest.approx(x_exact, abs=1e-4)


def test_layered_field_with_an_active_bound_meets_it_with_the_right_multiplier():
    max_length = 5.08  # |AB| = 5, the free optimum is 5.167 long
    lam = brentq(lambda lam: LayeredField.solve(lam)[2] - max_length, 0.0, 50.0, xtol=1e-14)
    *_, exact = LayeredField.solve(lam)
    ref = reference_optimum(LayeredField.field, LayeredField.a, LayeredField.b, max_length, **FAST)
    assert max_length * (1.0 - 1e-6) <= ref.length_m <= max_length * (1.0 + 1e-8)
    assert ref.extrapolated_line_integral == pytest.approx(exact, rel=1e-7)
    assert ref.line_integral == pytest.approx(exact, rel=1e-5)
    assert ref.multiplier == pytest.approx(lam, rel=1e-3)


def test_layered_field_with_an_inactive_bound_is_the_free_optimum():
    _, _, length, exact = LayeredField.solve(0.0)
    ref = reference_optimum(LayeredField.field, LayeredField.a, LayeredField.b, 6.0, **FAST)
    assert ref.extrapolated_line_integral == pytest.approx(exact, rel=1e-8)
    assert ref.length_m == pytest.approx(length, rel=1e-5)
    assert ref.multiplier == 0.0


# --------------------------------------------------------------------------- symmetry, homotopy


def _one_threat(offset_m):
    return ThreatField((RationalSmoothThreat(x_m=0.0, y_m=offset_m, a=4.0, b=1.0, c=1.0, d=1.0, n=1),))


def test_threat_on_the_segment_gives_a_detour_symmetric_about_the_bisector():
    a, b = (-3.0, 0.0), (3.0, 0.0)
    ref = reference_optimum(_one_threat(0.0), a, b, 8.0, **FAST)
    straight = line_integral_of_polyline(_one_threat(0.0), np.array([[-3.0, 3.0], [0.0, 0.0]]))
    assert ref.line_integral < 0.75 * straight
    # Equal spacing maps vertex k to vertex n-1-k under the reflection x -> -x with reversal.
    mirrored = np.stack([-ref.path_m[0, ::-1], ref.path_m[1, ::-1]])
    np.testing.assert_allclose(mirrored, ref.path_m, atol=1e-5)
    # The reflection y -> -y is the other optimum, of equal cost.
    other = np.stack([ref.path_m[0], -ref.path_m[1]])
    assert line_integral_of_polyline(_one_threat(0.0), other) == pytest.approx(ref.line_integral, rel=1e-12)


def test_threat_just_off_the_segment_is_passed_on_the_far_side():
    a, b = (-3.0, 0.0), (3.0, 0.0)
    up = reference_optimum(_one_threat(0.05), a, b, 8.0, **FAST)
    down = reference_optimum(_one_threat(-0.05), a, b, 8.0, **FAST)
    assert up.path_m[1].mean() < 0.0 < down.path_m[1].mean()
    assert up.winding_numbers == down.winding_numbers == (0,)
    assert up.line_integral == pytest.approx(down.line_integral, rel=1e-9)
    np.testing.assert_allclose(up.path_m * [[1.0], [-1.0]], down.path_m, atol=1e-5)
    # The forced class on the near side was polished too (to 4.558 against 4.347) and lost.
    assert any(1.03 < v / up.line_integral < 1.1 for v in up.candidate_line_integrals)


# --------------------------------------------------------------------------- the length bound


def test_seed_bound_is_active_and_its_multiplier_is_the_slope_of_the_optimum():
    h = 0.02
    mid = reference_optimum(SEED_FIELD, SEED_A, SEED_B, 13.289, **FAST)
    lo = reference_optimum(SEED_FIELD, SEED_A, SEED_B, 13.289 - h, **FAST)
    hi = reference_optimum(SEED_FIELD, SEED_A, SEED_B, 13.289 + h, **FAST)
    assert mid.length_m == pytest.approx(13.289, rel=1e-6)
    slope = (hi.extrapolated_line_integral - lo.extrapolated_line_integral) / (2 * h)
    assert mid.multiplier == pytest.approx(-slope, rel=1e-3)


def test_seed_without_bound_stays_in_the_box_and_rides_its_edge():
    box = (-10.0, 10.0, -10.0, 10.0)
    ref = reference_optimum(SEED_FIELD, SEED_A, SEED_B, box_m=box, **FAST)
    x, y = ref.path_m
    assert x.min() >= -10.0 - 1e-6 and x.max() <= 10.0 + 1e-6 and y.min() >= -10.0 - 1e-6 and y.max() <= 10.0 + 1e-6
    assert max(x.max(), -y.min()) == pytest.approx(10.0, abs=1e-6)  # a decaying field pulls the path outwards
    assert ref.extrapolated_line_integral == pytest.approx(4.284314, rel=1e-5)


def test_seed_table():
    """The figures of the module docstring (printed with ``pytest -s``), monotone in the bound."""
    rows = []
    for max_length in (10.0, 12.0, 13.289, 14.052, 14.561, 20.0):
        ref = reference_optimum(SEED_FIELD, SEED_A, SEED_B, max_length)
        assert ref.converged, ref.message
        assert max_length * (1.0 - 1e-6) <= ref.length_m <= max_length * (1.0 + 1e-8)
        assert ref.winding_numbers == (0, 1, 0, 1)
        rows.append((max_length, ref.extrapolated_line_integral, ref.line_integral, ref.length_m, ref.multiplier))
    print("\nseed example, A = (-3, -4), B = (3, 3)\n  L        J (Richardson)  J (polyline)  length     λ")
    for row in rows:
        print("  {:<8g} {:.7f}       {:.7f}     {:.6f}  {:.5f}".format(*row))
    values = [r[1] for r in rows]
    assert all(later < earlier for earlier, later in itertools.pairwise(values))
    expected = (10.972664, 7.057251, 6.202681, 5.873688, 5.698045, 4.777909)
    np.testing.assert_allclose(values, expected, rtol=2e-7)
    # The seed's best Ṽ J^aux over Ṽ <= 14.561 is 5.865 (Fig. 2, Ṽ = 14.052).
    assert values[4] < 5.865


# --------------------------------------------------------------------------- errors


def test_bound_shorter_than_the_segment_is_refused():
    with pytest.raises(ValueError, match=r"^max_length_m: must exceed \|AB\| = 9\.21954445729288\d*, got 9\.0$"):
        reference_optimum(SEED_FIELD, SEED_A, SEED_B, 9.0)


def test_end_outside_the_box_is_refused():
    with pytest.raises(ValueError, match=r"^goal_m: \[3\.0, 3\.0\] lies outside box_m \(-5\.0, 2\.0, -5\.0, 5\.0\)$"):
        reference_optimum(SEED_FIELD, SEED_A, SEED_B, box_m=(-5, 2, -5, 5))
