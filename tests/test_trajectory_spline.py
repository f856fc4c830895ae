"""The trajectory's cubic smoothing spline (Reinsch's banded form) against scipy's
``make_smoothing_spline``, which it replaces in the profile fit (issue 12: scipy's divided
differences are a Python loop over the knots, ~0.013 s per 2001-knot fit of a plan)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from gcsplan.trajectory import _smoothing_spline


def _profile(n: int, length_m: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uneven knots (n,) over ``length_m``, a terrain-like envelope at them, and the stations (3n,)."""
    rng = np.random.default_rng(seed)
    stations = np.linspace(0.0, length_m, 3 * n)
    knots = np.sort(rng.choice(stations[1:-1], n - 2, replace=False))
    x = np.concatenate(([stations[0]], knots, [stations[-1]]))
    u = x / length_m
    y = 120.0 * np.sin(7.0 * u) + 40.0 * np.sin(31.0 * u + 1.0) + 15.0 * np.maximum(0.0, np.sin(90.0 * u))
    return x, y, stations


@pytest.mark.parametrize(("n", "length_m", "seed"), [(2001, 15.0, 1), (2001, 20000.0, 2), (300, 5000.0, 3), (5, 10.0, 4)])
def test_the_smoothing_spline_is_scipys(n: int, length_m: float, seed: int) -> None:
    x, y, stations = _profile(n, length_m, seed)
    lam = (0.01 * length_m) ** 4 / (length_m / (n - 1))  # as the profile fit sets it
    ours = _smoothing_spline(x, y, lam, stations)
    theirs = make_smoothing_spline(x, y, lam=lam)(stations)
    np.testing.assert_allclose(ours, theirs, rtol=0.0, atol=1e-8 * np.abs(theirs).max())


def test_a_straight_line_is_kept_and_extended() -> None:
    # No curvature to penalise: the fit is the line itself, also beyond the end knots.
    x = np.array([0.0, 0.4, 1.5, 2.0, 3.7, 5.0])
    y = 2.5 * x - 1.0
    at = np.array([-1.0, 0.0, 0.2, 2.9, 5.0, 6.5])
    np.testing.assert_allclose(_smoothing_spline(x, y, 1e3, at), 2.5 * at - 1.0, rtol=0.0, atol=1e-12)


def test_no_smoothing_interpolates_and_heavy_smoothing_gives_the_least_squares_line() -> None:
    x, y, _ = _profile(40, 100.0, 5)
    np.testing.assert_allclose(_smoothing_spline(x, y, 0.0, x), y, rtol=0.0, atol=1e-9)
    slope, intercept = np.polyfit(x, y, 1)
    np.testing.assert_allclose(_smoothing_spline(x, y, 1e16, x), slope * x + intercept, rtol=0.0, atol=1e-4)
