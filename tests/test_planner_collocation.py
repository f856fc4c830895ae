"""The collocation BVP solver (gcsplan.planner.collocation): accuracy, order, statuses, errors.

Reference values are analytic solutions; scipy.integrate.solve_bvp (the same method, an independent
implementation) is a second reference where no closed form exists.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcsplan.planner.collocation import HermiteSpline, solve_collocation


def _linear(omega: float):
    """``y'' = -ω² y`` as a first-order system: ``(f, df/dy, df/dp)``, no parameters."""
    def f(_x, y, _p):
        return np.vstack((y[1], -omega**2 * y[0]))

    def jac(_x, y, _p):
        m = y.shape[1]
        j = np.zeros((2, 2, m))
        j[0, 1] = 1.0
        j[1, 0] = -omega**2
        return j, np.zeros((2, 0, m))
    return f, jac


def _dirichlet(a: float, b: float):
    """``y(0) = a``, ``y(1) = b`` on the first component, and its Jacobian."""
    def bc(ya, yb, _p):
        return np.array([ya[0] - a, yb[0] - b])

    def bc_jac(_ya, _yb, _p):
        dya = np.zeros((2, 2))
        dyb = np.zeros((2, 2))
        dya[0, 0] = dyb[1, 0] = 1.0
        return dya, dyb, np.zeros((2, 0))
    return bc, bc_jac


def _bratu():
    """Bratu's problem ``y'' + e^y = 0``, ``y(0) = y(1) = 0`` (its lower branch from y = 0)."""
    def f(_x, y, _p):
        return np.vstack((y[1], -np.exp(y[0])))

    def jac(_x, y, _p):
        m = y.shape[1]
        j = np.zeros((2, 2, m))
        j[0, 1] = 1.0
        j[1, 0] = -np.exp(y[0])
        return j, np.zeros((2, 0, m))
    return (f, jac, *_dirichlet(0.0, 0.0))


def test_a_linear_problem_matches_its_closed_form_within_tol():
    # y'' = -4 y, y(0) = 0, y(1) = 1: y = sin(2x) / sin(2).
    f, jac = _linear(2.0)
    res = solve_collocation(f, jac, *_dirichlet(0.0, 1.0), np.linspace(0.0, 1.0, 5), np.zeros((2, 5)), tol=1e-8)
    assert res.status == 0 and res.success
    t = np.linspace(0.0, 1.0, 101)
    exact = np.sin(2.0 * t) / math.sin(2.0)
    assert np.max(np.abs(res.sol(t)[0] - exact)) < 1e-8
    assert np.max(np.abs(res.sol.derivative(t)[0] - 2.0 * np.cos(2.0 * t) / math.sin(2.0))) < 1e-6
    assert np.max(res.rms_residuals) <= 1e-8


def test_node_error_falls_as_the_fourth_power_of_the_mesh_width():
    # Fixed uniform meshes (tol loose enough that no node is added, bc_tol tight so that Newton
    # solves the linear system): the Lobatto IIIA collocation is fourth-order at the nodes, so
    # halving h divides the error by about 16.
    f, jac = _linear(3.0)
    errors = []
    for m in (8, 16, 32):
        x = np.linspace(0.0, 1.0, m + 1)
        res = solve_collocation(f, jac, *_dirichlet(0.0, 1.0), x, np.zeros((2, m + 1)), tol=1.0, bc_tol=1e-12)
        assert res.x.size == m + 1
        errors.append(float(np.max(np.abs(res.y[0] - np.sin(3.0 * x) / math.sin(3.0)))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(14.0 < r < 18.0 for r in ratios), ratios


def test_an_unknown_parameter_is_found_an_eigenvalue():
    # y'' + k² y = 0, y(0) = y(1) = 0 with the normalisation y'(0) = k: the first eigenvalue k = π.
    def f(_x, y, p):
        return np.vstack((y[1], -p[0] ** 2 * y[0]))

    def jac(_x, y, p):
        m = y.shape[1]
        j = np.zeros((2, 2, m))
        j[0, 1] = 1.0
        j[1, 0] = -p[0] ** 2
        dp = np.zeros((2, 1, m))
        dp[1, 0] = -2.0 * p[0] * y[0]
        return j, dp

    def bc(ya, yb, p):
        return np.array([ya[0], yb[0], ya[1] - p[0]])

    def bc_jac(_ya, _yb, _p):
        dya = np.zeros((3, 2))
        dyb = np.zeros((3, 2))
        dp = np.zeros((3, 1))
        dya[0, 0] = dyb[1, 0] = dya[2, 1] = 1.0
        dp[2, 0] = -1.0
        return dya, dyb, dp

    x = np.linspace(0.0, 1.0, 6)
    res = solve_collocation(f, jac, bc, bc_jac, x, np.vstack((np.sin(math.pi * x), math.pi * np.cos(math.pi * x))),
                            np.array([2.5]), tol=1e-8)
    assert res.status == 0
    assert res.p[0] == pytest.approx(math.pi, rel=1e-8)
    t = np.linspace(0.0, 1.0, 51)
    assert np.max(np.abs(res.sol(t)[0] - np.sin(math.pi * t))) < 1e-7


@pytest.mark.parametrize("tol", [1e-3, 1e-6, 1e-8])
def test_bratu_agrees_with_scipy_solve_bvp(tol):
    # No closed form: scipy's solve_bvp, the same method implemented independently, is the peer.
    from scipy.integrate import solve_bvp

    f, jac, bc, bc_jac = _bratu()
    x = np.linspace(0.0, 1.0, 5)
    ours = solve_collocation(f, jac, bc, bc_jac, x, np.zeros((2, 5)), tol=tol, max_nodes=10_000)
    ref = solve_bvp(lambda xx, y: f(xx, y, None), lambda a, b: bc(a, b, None), x, np.zeros((2, 5)),
                    fun_jac=lambda xx, y: jac(xx, y, None)[0], bc_jac=lambda a, b: bc_jac(a, b, None)[:2],
                    tol=tol, max_nodes=10_000)
    assert ours.status == ref.status == 0
    t = np.linspace(0.0, 1.0, 201)
    assert np.max(np.abs(ours.sol(t) - ref.sol(t))) < 10 * tol
    # y'(0) of the lower branch: 0.549352728... (converged to 8 digits at tol 1e-8).
    assert ours.y[1, 0] == pytest.approx(0.5493527287, abs=50 * tol)


def test_the_mesh_limit_stops_with_status_1_and_keeps_the_last_solution():
    f, jac, bc, bc_jac = _bratu()
    res = solve_collocation(f, jac, bc, bc_jac, np.linspace(0.0, 1.0, 5), np.zeros((2, 5)), tol=1e-10, max_nodes=20)
    assert res.status == 1 and not res.success
    assert "max_nodes" in res.message
    assert res.x.size <= 20 and np.max(res.rms_residuals) > 1e-10
    assert np.all(np.isfinite(res.y))


def test_boundary_conditions_that_do_not_fix_the_solution_give_status_2():
    f, jac = _linear(1.0)

    def bc(ya, yb, _p):  # the same condition twice: y(1) is free
        return np.array([ya[0], 2.0 * ya[0]])

    def bc_jac(_ya, _yb, _p):
        dya = np.zeros((2, 2))
        dya[0, 0], dya[1, 0] = 1.0, 2.0
        return dya, np.zeros((2, 2)), np.zeros((2, 0))

    res = solve_collocation(f, jac, bc, bc_jac, np.linspace(0.0, 1.0, 5), np.ones((2, 5)), tol=1e-6)
    assert res.status == 2 and "singular" in res.message


@pytest.mark.parametrize("x, y, tol, message", [
    (np.array([0.0, 0.0, 1.0]), np.zeros((2, 3)), 1e-3, "x: must be a strictly increasing mesh"),
    (np.array([0.0]), np.zeros((2, 1)), 1e-3, "x: must be a strictly increasing mesh"),
    (np.linspace(0, 1, 3), np.zeros((2, 4)), 1e-3, "y: shape (2, 4) does not match the mesh's 3 nodes"),
    (np.linspace(0, 1, 3), np.zeros((2, 3)), 0.0, "tol: must be finite and > 0, got 0.0"),
])
def test_bad_input_names_the_argument(x, y, tol, message):
    f, jac = _linear(1.0)
    with pytest.raises(ValueError, match=r"\Aplanner\.collocation: " + message.replace("(", r"\(").replace(")", r"\)")):
        solve_collocation(f, jac, *_dirichlet(0.0, 1.0), x, y, tol=tol)


def test_conditions_coupling_both_ends_are_refused():
    f, jac = _linear(1.0)

    def bc(ya, yb, _p):  # periodic: not separated
        return ya - yb

    def bc_jac(_ya, _yb, _p):
        return np.eye(2), -np.eye(2), np.zeros((2, 0))

    with pytest.raises(ValueError, match=r"\Aplanner\.collocation: bc_jac: row 0 involves both y\(x_0\) and y\(x_m\)"):
        solve_collocation(f, jac, bc, bc_jac, np.linspace(0.0, 1.0, 5), np.ones((2, 5)))


def test_the_result_is_read_only():
    f, jac = _linear(1.0)
    res = solve_collocation(f, jac, *_dirichlet(0.0, 1.0), np.linspace(0.0, 1.0, 5), np.zeros((2, 5)))
    for a in (res.x, res.y, res.p, res.yp, res.rms_residuals):
        with pytest.raises(ValueError, match="read-only"):
            a[...] = 0.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4), st.integers(1, 6))
def test_hermite_spline_reproduces_any_cubic_with_its_slope(coefficients, intervals):
    c = np.array(coefficients)
    rng = np.random.default_rng(intervals)
    x = np.sort(np.concatenate(([0.0, 1.0], rng.uniform(0.05, 0.95, intervals - 1))))
    assert np.all(np.diff(x) > 1e-3) or intervals == 1
    poly = np.polynomial.Polynomial(c)
    spline = HermiteSpline(x, poly(x)[None, :], poly.deriv()(x)[None, :])
    t = np.linspace(-0.2, 1.2, 57)  # past both ends too: the end cubics continue
    assert np.allclose(spline(t)[0], poly(t), atol=1e-12)
    assert np.allclose(spline.derivative(t)[0], poly.deriv()(t), atol=1e-11)
