"""A two-point boundary value solver: fourth-order collocation with residual control.

Solves ``y'(x) = f(x, y, p)`` on ``[x_0, x_m]`` for ``y`` ``(n,)`` and unknown parameters ``p``
``(k,)`` under ``bc(y(x_0), y(x_m), p) = 0`` (``n + k`` equations), the method of Kierzenka and
Shampine (ACM TOMS 2001; MATLAB's bvp4c), here with analytic Jacobians only.  The planner's
maximum-principle BVP (:mod:`gcsplan.planner.bvp`) is its user; the solver is generic.

Discretisation.  On each interval ``[x_i, x_i + h_i]`` the solution is the cubic that takes the
node values ``y_i``, ``y_{i+1}`` with slopes ``f_i``, ``f_{i+1}`` (cubic Hermite) and also
satisfies the equation at the midpoint (three-stage Lobatto IIIA, the Simpson collocation)::

    y_mid = (y_i + y_{i+1}) / 2 - h_i (f_{i+1} - f_i) / 8
    R_i   = y_{i+1} - y_i - h_i (f_i + 4 f(x_mid, y_mid) + f_{i+1}) / 6 = 0.

The Hermite cubic is then C¹ on the whole interval and fourth-order accurate at the nodes.

Newton.  The ``n m`` collocation equations and the boundary conditions are solved together by a
damped Newton method: the sparse Jacobian (block bidiagonal, plus the parameters' columns and the
boundary rows) is factorised by SuperLU; the step length is chosen by backtracking on the
affine-invariant measure ``|J⁻¹ F(y)|²`` with the current factorisation (a full step accepted keeps
the factorisation for the next iteration).  A mesh's Newton iteration has converged when every
``|R_i| / h_i`` is below ``tol / 30`` relative to ``1 + |f(x_mid)|`` and every boundary residual is
below ``bc_tol``.

Residual control.  The relative residual ``r(x) = (S'(x) - f(x, S(x))) / (1 + |f(x, S(x))|)`` of
the cubic ``S`` vanishes at each interval's ends and midpoint; its root mean square over the
interval is estimated by the five-point Lobatto rule from its values at ``x_mid ± (h/2)·√(3/7)``.
Intervals where it exceeds ``tol`` are split in two (or in three where it exceeds ``100 tol``),
the new nodes taking their values from ``S``, until every interval is within ``tol`` or the next mesh
would exceed ``max_nodes``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csc_matrix
from scipy.sparse.linalg import splu

__all__ = ["CollocationResult", "HermiteSpline", "solve_collocation"]

Array = NDArray[np.float64]
#: ``f(x (m,), y (n, m), p (k,)) -> (n, m)``
Rhs = Callable[[Array, Array, Array], Array]
#: ``(x, y, p) -> (df/dy (n, n, m), df/dp (n, k, m))``
RhsJacobian = Callable[[Array, Array, Array], tuple[Array, Array]]
#: ``(ya (n,), yb (n,), p (k,)) -> (n + k,)``
Boundary = Callable[[Array, Array, Array], Array]
#: ``(ya, yb, p) -> (dbc/dya (n+k, n), dbc/dyb (n+k, n), dbc/dp (n+k, k))``
BoundaryJacobian = Callable[[Array, Array, Array], tuple[Array, Array, Array]]
ArrayLikeFloat = Array | float | list[float]

#: Newton iterations per mesh, and of them Jacobian evaluations.
_NEWTON_ITERATIONS = 8
_JACOBIAN_EVALUATIONS = 4
#: Backtracking: sufficient decrease ``1 - 2 σ α`` of ``|J⁻¹ F|²``, step shrink ``τ``, trials.
_SIGMA = 0.2
_TAU = 0.5
_TRIALS = 4
#: Newton's collocation tolerance as a fraction of ``tol`` (per unit of ``h``).
_NEWTON_FRACTION = 1.0 / 30.0
#: Lobatto five-point rule on ``[-1, 1]``: interior abscissae ``± √(3/7)``, their weight.
_LOBATTO_X = math.sqrt(3.0 / 7.0)
_LOBATTO_W = 49.0 / 90.0
#: Residual above this many ``tol``: split an interval in three rather than two.
_SPLIT_THREE = 100.0


@dataclass(frozen=True, slots=True, eq=False)
class HermiteSpline:
    """The piecewise cubic Hermite interpolant through ``y`` ``(n, m+1)`` with slopes ``yp``.

    ``x`` ``(m+1,)`` strictly increasing.  Calling it at ``t`` ``(q,)`` gives ``(n, q)``; outside
    ``[x_0, x_m]`` the end intervals' cubics are continued.
    """

    x: Array
    y: Array
    yp: Array

    def _interval(self, t: Array) -> tuple[NDArray[np.intp], Array, Array]:
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.x.size - 2)
        h = self.x[i + 1] - self.x[i]
        return i, (t - self.x[i]) / h, h

    def __call__(self, t: ArrayLikeFloat) -> Array:
        """Values ``(n, q)`` at ``t`` ``(q,)``."""
        t = np.asarray(t, dtype=float)
        i, u, h = self._interval(t)
        u2 = u * u
        u3 = u2 * u
        a0 = 2.0 * u3 - 3.0 * u2 + 1.0
        a1 = (u3 - 2.0 * u2 + u) * h
        b0 = 3.0 * u2 - 2.0 * u3
        b1 = (u3 - u2) * h
        return a0 * self.y[:, i] + a1 * self.yp[:, i] + b0 * self.y[:, i + 1] + b1 * self.yp[:, i + 1]

    def derivative(self, t: ArrayLikeFloat) -> Array:
        """Slopes ``(n, q)`` at ``t`` ``(q,)``."""
        t = np.asarray(t, dtype=float)
        i, u, h = self._interval(t)
        u2 = u * u
        c = 6.0 * (u2 - u) / h
        return (c * (self.y[:, i] - self.y[:, i + 1]) + (3.0 * u2 - 4.0 * u + 1.0) * self.yp[:, i]
                + (3.0 * u2 - 2.0 * u) * self.yp[:, i + 1])


@dataclass(frozen=True, slots=True, eq=False)
class CollocationResult:
    """The outcome of :func:`solve_collocation` (data, never raised).

    ``status``: 0 converged, 1 the mesh would exceed ``max_nodes``, 2 a singular Newton matrix or
    a diverging iteration (non-finite values), 3 the boundary conditions are not met within
    ``bc_tol`` (the collocation residuals are); ``message`` says which.  ``x`` ``(m+1,)``,
    ``y`` ``(n, m+1)``, ``p`` ``(k,)`` the last mesh and solution; ``yp`` ``(n, m+1)`` ``f``
    there; ``sol`` the C¹ cubic interpolant; ``rms_residuals`` ``(m,)`` each interval's relative
    residual (root mean square); ``newton_iterations`` over all meshes.
    """

    status: int
    message: str
    x: Array
    y: Array
    p: Array
    yp: Array
    sol: HermiteSpline
    rms_residuals: Array
    newton_iterations: int

    @property
    def success(self) -> bool:
        """``status == 0``."""
        return self.status == 0


_MESSAGES = {
    0: "converged: every interval's relative residual within tol",
    1: "the mesh would exceed max_nodes before the residuals were within tol",
    2: "singular Newton matrix or diverging iteration",
    3: "the boundary conditions are not met within bc_tol",
}


class _System:
    """The collocation equations on one mesh, their Jacobian's sparsity and its assembly."""

    def __init__(self, fun: Rhs, jac: RhsJacobian, bc: Boundary, bc_jac: BoundaryJacobian, x: Array, n: int, k: int):
        self.fun, self.jac, self.bc, self.bc_jac = fun, jac, bc, bc_jac
        self.x = x
        self.h = np.diff(x)
        self.mid = x[:-1] + 0.5 * self.h
        self.n, self.k = n, k
        m = self.h.size
        self.m = m
        size = n * (m + 1) + k
        self.size = size
        # Collocation rows ``n i + a`` against the columns of y_i, y_{i+1} (n each) and p (k):
        # entries in the order (interval, a, column), the value arrays are laid out alike.
        row = (np.arange(m)[:, None] * n + np.arange(n)[None, :])[:, :, None]  # (m, n, 1)
        cy = (np.arange(m)[:, None] * n + np.arange(2 * n)[None, :])[:, None, :]  # (m, 1, 2n)
        cp = n * (m + 1) + np.arange(k)[None, None, :]
        rows_c = np.broadcast_to(row, (m, n, 2 * n + k))
        cols_c = np.concatenate((np.broadcast_to(cy, (m, n, 2 * n)), np.broadcast_to(cp, (m, n, k))), axis=2)
        nb = n + k
        rows_b = np.broadcast_to((n * m + np.arange(nb))[:, None], (nb, 2 * n + k))
        cols_b = np.broadcast_to(np.concatenate((np.arange(n), n * m + np.arange(n), n * (m + 1) + np.arange(k)))[None, :],
                                 (nb, 2 * n + k))
        self.rows = np.concatenate((rows_c.ravel(), rows_b.ravel()))
        self.cols = np.concatenate((cols_c.ravel(), cols_b.ravel()))

    def residual(self, y: Array, p: Array) -> tuple[Array, Array, Array, Array, Array]:
        """``(F (size,), f at nodes (n, m+1), y_mid (n, m), f_mid (n, m), bc (n+k,))``."""
        f = self.fun(self.x, y, p)
        h = self.h
        y_mid = 0.5 * (y[:, 1:] + y[:, :-1]) - 0.125 * h * (f[:, 1:] - f[:, :-1])
        f_mid = self.fun(self.mid, y_mid, p)
        col = y[:, 1:] - y[:, :-1] - h / 6.0 * (f[:, :-1] + f[:, 1:] + 4.0 * f_mid)
        b = np.asarray(self.bc(y[:, 0], y[:, -1], p), dtype=float)
        return np.concatenate((col.T.ravel(), b)), f, y_mid, f_mid, b

    def jacobian(self, y: Array, p: Array, y_mid: Array) -> csc_matrix:
        """The sparse Jacobian of :meth:`residual`'s ``F`` at ``(y, p)``."""
        n, k, h = self.n, self.k, self.h
        m = self.m
        jy_all, jp_all = self.jac(np.concatenate((self.x, self.mid)), np.concatenate((y, y_mid), axis=1), p)
        jy, my = jy_all[:, :, : m + 1], jy_all[:, :, m + 1:]  # at the nodes, at the midpoints
        jp, mp = jp_all[:, :, : m + 1], jp_all[:, :, m + 1:]
        ja, jb = jy[:, :, :-1], jy[:, :, 1:]
        eye = np.eye(n)[:, :, None]
        # d y_mid / d y_i = I/2 + h J_i / 8, d y_mid / d y_{i+1} = I/2 - h J_{i+1} / 8.
        mja = np.einsum("abm,bcm->acm", my, ja)
        mjb = np.einsum("abm,bcm->acm", my, jb)
        d_left = -eye - h / 6.0 * ja - h / 3.0 * my - h * h / 12.0 * mja
        d_right = eye - h / 6.0 * jb - h / 3.0 * my + h * h / 12.0 * mjb
        blocks = [d_left, d_right]
        if k:
            pa, pb = jp[:, :, :-1], jp[:, :, 1:]
            # d y_mid / d p = -h (K_{i+1} - K_i) / 8
            d_mid_p = mp - 0.125 * h * np.einsum("abm,bcm->acm", my, pb - pa)
            blocks.append(-h / 6.0 * (pa + pb + 4.0 * d_mid_p))
        col_vals = np.concatenate([np.moveaxis(b, 2, 0) for b in blocks], axis=2)  # (m, n, 2n+k)
        dya, dyb, dp = self.bc_jac(y[:, 0], y[:, -1], p)
        bc_vals = np.concatenate((dya, dyb, np.reshape(dp, (n + k, k))), axis=1)
        vals = np.concatenate((col_vals.ravel(), np.asarray(bc_vals, dtype=float).ravel()))
        return csc_matrix((vals, (self.rows, self.cols)), shape=(self.size, self.size))

    def converged(self, col_and_bc: Array, f_mid: Array, b: Array, tol: float, bc_tol: float) -> bool:
        """Newton's stop on this mesh: collocation residuals ``|R_i|/h_i`` and ``bc`` small."""
        col = col_and_bc[: self.n * self.m].reshape(self.m, self.n).T
        return bool(np.all(np.abs(col) <= _NEWTON_FRACTION * tol * self.h * (1.0 + np.abs(f_mid)))
                    and np.all(np.abs(b) <= bc_tol))


def _newton(system: _System, y: Array, p: Array, tol: float, bc_tol: float) -> tuple[Array, Array, bool, bool, int]:
    """Damped Newton on one mesh: ``(y, p, converged, singular, iterations)``."""
    n, m = system.n, system.m
    F, _, y_mid, f_mid, b = system.residual(y, p)
    lu = None
    step = None
    cost = math.inf
    jacobians = 0
    for it in range(_NEWTON_ITERATIONS):
        if system.converged(F, f_mid, b, tol, bc_tol):
            return y, p, True, False, it
        if lu is None or step is None:
            if jacobians == _JACOBIAN_EVALUATIONS:
                break
            jacobians += 1
            try:
                lu = splu(system.jacobian(y, p, y_mid))
            except RuntimeError:  # SuperLU: the matrix is exactly singular
                return y, p, False, True, it
            step = lu.solve(F)
            cost = float(step @ step)
            if not math.isfinite(cost):
                return y, p, False, True, it
        alpha = 1.0
        for _ in range(_TRIALS + 1):
            y_try = y - alpha * step[: n * (m + 1)].reshape(m + 1, n).T
            p_try = p - alpha * step[n * (m + 1):]
            F_try, _, ym_try, fm_try, b_try = system.residual(y_try, p_try)
            step_try = lu.solve(F_try)
            cost_try = float(step_try @ step_try)
            if cost_try < (1.0 - 2.0 * alpha * _SIGMA) * cost:
                break
            alpha *= _TAU
        y, p, F, y_mid, f_mid, b = y_try, p_try, F_try, ym_try, fm_try, b_try
        if alpha == 1.0:  # a full step: the next step from the same factorisation
            step, cost = step_try, cost_try
        else:
            lu = step = None
    return y, p, system.converged(F, f_mid, b, tol, bc_tol), False, _NEWTON_ITERATIONS


def _rms_residuals(fun: Rhs, sol: HermiteSpline, x: Array, p: Array) -> Array:
    """Each interval's root-mean-square relative residual of ``sol`` (the five-point Lobatto rule)."""
    h = np.diff(x)
    mid = x[:-1] + 0.5 * h
    t = np.concatenate((mid - 0.5 * _LOBATTO_X * h, mid + 0.5 * _LOBATTO_X * h))
    f = fun(t, sol(t), p)
    r = (sol.derivative(t) - f) / (1.0 + np.abs(f))
    r2 = np.sum(r * r, axis=0)
    m = h.size
    return np.sqrt(0.5 * _LOBATTO_W * (r2[:m] + r2[m:]))


def _refined(x: Array, rms: Array, tol: float) -> Array:
    """The mesh ``x`` with each interval above ``tol`` split in two, above ``100 tol`` in three."""
    two = (rms > tol) & (rms < _SPLIT_THREE * tol)
    three = rms >= _SPLIT_THREE * tol
    h = np.diff(x)
    parts = [x, x[:-1][two] + 0.5 * h[two], x[:-1][three] + h[three] / 3.0, x[:-1][three] + 2.0 * h[three] / 3.0]
    return np.sort(np.concatenate(parts))


def solve_collocation(
    fun: Rhs, fun_jac: RhsJacobian, bc: Boundary, bc_jac: BoundaryJacobian, x: Array, y: Array,
    p: Array | None = None, *, tol: float = 1e-3, bc_tol: float | None = None, max_nodes: int = 1000,
) -> CollocationResult:
    """Solve ``y' = fun(x, y, p)``, ``bc(y(x_0), y(x_m), p) = 0`` from the guess ``(x, y, p)``.

    ``x`` ``(m+1,)`` strictly increasing, ``y`` ``(n, m+1)``, ``p`` ``(k,)`` (``None``: none);
    ``fun_jac`` and ``bc_jac`` are the analytic Jacobians (shapes in the module's aliases);
    ``tol`` bounds each interval's relative residual, ``bc_tol`` (default ``tol``) the boundary
    residuals; ``max_nodes`` the mesh size.  Never raises on a failed solve: see ``status``.
    """
    x = np.array(x, dtype=float)
    y = np.array(y, dtype=float)
    p = np.zeros(0) if p is None else np.array(p, dtype=float).reshape(-1)
    if x.ndim != 1 or x.size < 2 or not np.all(np.diff(x) > 0.0):
        raise ValueError("planner.collocation: x: must be a strictly increasing mesh of two or more nodes")
    n = y.shape[0]
    if y.shape != (n, x.size):
        raise ValueError(f"planner.collocation: y: shape {y.shape} does not match the mesh's {x.size} nodes")
    if not (math.isfinite(tol) and tol > 0.0):
        raise ValueError(f"planner.collocation: tol: must be finite and > 0, got {tol!r}")
    bc_tol = tol if bc_tol is None else float(bc_tol)
    k = p.size
    status = None
    iterations = 0
    while True:
        system = _System(fun, fun_jac, bc, bc_jac, x, n, k)
        y, p, _, singular, its = _newton(system, y, p, tol, bc_tol)
        iterations += its
        yp = fun(x, y, p)
        sol = HermiteSpline(x, y, yp)
        rms = np.full(x.size - 1, math.nan) if singular else _rms_residuals(fun, sol, x, p)
        if singular or not (np.all(np.isfinite(rms)) and np.all(np.isfinite(y)) and np.all(np.isfinite(p))):
            status = 2
            break
        # Newton's own verdict is not needed: the residuals judge the solution (a Newton stopped
        # short on a mesh leaves larger residuals, and the finer mesh continues it).
        if np.any(rms > tol):
            new_x = _refined(x, rms, tol)
            if new_x.size > max_nodes:
                status = 1
                break
            y = sol(new_x)
            x = new_x
            continue
        b = np.asarray(bc(y[:, 0], y[:, -1], p), dtype=float)
        status = 0 if np.all(np.abs(b) <= bc_tol) else 3
        break
    for a in (x, y, p, yp, rms):
        a.setflags(write=False)
    return CollocationResult(status=status, message=_MESSAGES[status], x=x, y=y, p=p, yp=yp, sol=sol,
                             rms_residuals=rms, newton_iterations=iterations)
