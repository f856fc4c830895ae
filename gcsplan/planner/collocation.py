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

The piecewise Hermite cubic is C¹ on the whole mesh and fourth-order accurate at the nodes.

Newton.  The ``n m`` collocation equations and the boundary conditions are solved together by a
damped Newton method.  The boundary conditions must be separated (each involves ``y(x_0)`` or
``y(x_m)``, not both; either may involve ``p``); the parameters are carried as constant states, so
the Jacobian is banded (bandwidth about ``2 (n + k)``) and LAPACK's banded LU (``dgbtrf``)
factorises it in time linear in the mesh; the step length is chosen by backtracking on the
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
from scipy.linalg.lapack import dgbtrf, dgbtrs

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
    """The collocation equations on one mesh and their banded Jacobian.

    The unknown parameters are carried as states with ``p' = 0`` (node ``i``'s unknowns are
    ``z_i = (y_i, p_i)``, ``N = n + k`` of them), which keeps the Jacobian banded: its rows are
    the boundary conditions at ``x_0`` (those that do not involve ``y(x_m)``), then each
    interval's ``N`` collocation equations (``R_i`` and ``p_{i+1} - p_i``), then the boundary
    conditions at ``x_m``; with ``l`` conditions at ``x_0``, row ``l + N i + a`` involves only
    ``z_i`` and ``z_{i+1}``.  The equations are mathematically those of one shared ``p``; the
    Newton step's ``p`` is node 0's.
    """

    def __init__(self, fun: Rhs, jac: RhsJacobian, bc: Boundary, bc_jac: BoundaryJacobian, x: Array, n: int, k: int,
                 left: NDArray[np.bool_]):
        self.fun, self.jac, self.bc, self.bc_jac = fun, jac, bc, bc_jac
        self.x = x
        self.h = np.diff(x)
        self.mid = x[:-1] + 0.5 * self.h
        self.n, self.k = n, k
        self.m = m = self.h.size
        big = n + k
        self.left = left
        first = int(np.count_nonzero(left))
        self.first = first
        self.size = big * (m + 1)
        self.kl = first + big - 1
        self.ku = max(big - 1, 2 * big - 1 - first)
        # Band-storage coordinates of each interval's (N, 2N) block: A[r, c] -> ab[kl + ku + r - c, c].
        r = first + big * np.arange(m)[:, None, None] + np.arange(big)[None, :, None]
        c = big * np.arange(m)[:, None, None] + np.arange(2 * big)[None, None, :]
        self.block_at = (self.kl + self.ku + r - c, np.broadcast_to(c, r.shape[:2] + (2 * big,)))
        order = np.concatenate((np.flatnonzero(left), np.flatnonzero(~left)))
        self.bc_order = order

    def residual(self, y: Array, p: Array) -> tuple[Array, Array, Array, Array, Array]:
        """``(F (size,) in the band's row order, f (n, m+1), y_mid (n, m), f_mid (n, m), bc (n+k,))``."""
        f = self.fun(self.x, y, p)
        h = self.h
        y_mid = 0.5 * (y[:, 1:] + y[:, :-1]) - 0.125 * h * (f[:, 1:] - f[:, :-1])
        f_mid = self.fun(self.mid, y_mid, p)
        col = np.zeros((self.m, self.n + self.k))  # the parameters' rows are exactly 0: p is shared
        col[:, : self.n] = (y[:, 1:] - y[:, :-1] - h / 6.0 * (f[:, :-1] + f[:, 1:] + 4.0 * f_mid)).T
        b = np.asarray(self.bc(y[:, 0], y[:, -1], p), dtype=float)
        ordered = b[self.bc_order]
        return np.concatenate((ordered[: self.first], col.ravel(), ordered[self.first:])), f, y_mid, f_mid, b

    def factorised(self, y: Array, p: Array, y_mid: Array) -> tuple[Array, NDArray[np.int32]] | None:
        """LAPACK's banded LU of the Jacobian of :meth:`residual` at ``(y, p)``, or None if singular."""
        n, k, m, h = self.n, self.k, self.m, self.h
        big = n + k
        jy_all, jp_all = self.jac(np.concatenate((self.x, self.mid)), np.concatenate((y, y_mid), axis=1), p)
        jy, my = jy_all[:, :, : m + 1], jy_all[:, :, m + 1:]  # at the nodes, at the midpoints
        ja, jb = jy[:, :, :-1], jy[:, :, 1:]
        eye = np.eye(n)[:, :, None]
        # d y_mid / d y_i = I/2 + h J_i / 8, d y_mid / d y_{i+1} = I/2 - h J_{i+1} / 8.
        block = np.zeros((m, big, 2 * big))
        block[:, :n, :n] = np.moveaxis(-eye - h / 6.0 * ja - h / 3.0 * my - h * h / 12.0 * np.einsum("abm,bcm->acm", my, ja), 2, 0)
        block[:, :n, big: big + n] = np.moveaxis(
            eye - h / 6.0 * jb - h / 3.0 * my + h * h / 12.0 * np.einsum("abm,bcm->acm", my, jb), 2, 0)
        if k:
            jp, mp = jp_all[:, :, : m + 1], jp_all[:, :, m + 1:]
            pa, pb = jp[:, :, :-1], jp[:, :, 1:]
            # f_mid depends on p_mid = (p_i + p_{i+1}) / 2 and on y_mid through f_i(p_i), f_{i+1}(p_{i+1}).
            block[:, :n, n:big] = np.moveaxis(-h / 6.0 * (pa + 2.0 * mp + 0.5 * h * np.einsum("abm,bcm->acm", my, pa)), 2, 0)
            block[:, :n, big + n:] = np.moveaxis(-h / 6.0 * (pb + 2.0 * mp - 0.5 * h * np.einsum("abm,bcm->acm", my, pb)), 2, 0)
            block[:, n:, n:big] = -np.eye(k)
            block[:, n:, big + n:] = np.eye(k)
        ab = np.zeros((2 * self.kl + self.ku + 1, self.size))
        ab[self.block_at] = block
        dya, dyb, dp = self.bc_jac(y[:, 0], y[:, -1], p)
        dya = np.asarray(dya, dtype=float)
        dyb = np.asarray(dyb, dtype=float)
        dp = np.reshape(np.asarray(dp, dtype=float), (big, k))
        both = np.flatnonzero(np.where(self.left[:, None], dyb, dya).any(axis=1))
        if both.size:
            raise ValueError(f"planner.collocation: bc_jac: row {int(both[0])} involves one end at the guess and the"
                             " other now (the conditions must be separated)")
        for pos, row in enumerate(self.bc_order):
            at_end = not self.left[row]
            r = big * m + pos if at_end else pos
            c0 = big * m if at_end else 0
            values = np.concatenate((dyb[row] if at_end else dya[row], dp[row]))
            cols = c0 + np.arange(big)
            ab[self.kl + self.ku + r - cols, cols] = values
        lu, piv, info = dgbtrf(ab, self.kl, self.ku)
        if info != 0:
            return None
        return lu, piv

    def solve(self, lu: tuple[Array, NDArray[np.int32]], rhs: Array) -> tuple[Array, Array]:
        """``(Δy (n, m+1), Δp (k,))`` of the banded system with right-hand side ``rhs``."""
        z, _ = dgbtrs(lu[0], self.kl, self.ku, rhs, lu[1])
        big = self.n + self.k
        zz = z.reshape(self.m + 1, big)
        return zz[:, : self.n].T, zz[0, self.n:]

    def converged(self, col_and_bc: Array, f_mid: Array, b: Array, tol: float, bc_tol: float) -> bool:
        """Newton's stop on this mesh: collocation residuals ``|R_i|/h_i`` and ``bc`` small."""
        col = col_and_bc[self.first: self.first + self.m * (self.n + self.k)].reshape(self.m, self.n + self.k)[:, : self.n].T
        return bool(np.all(np.abs(col) <= _NEWTON_FRACTION * tol * self.h * (1.0 + np.abs(f_mid)))
                    and np.all(np.abs(b) <= bc_tol))


def _measure(dy: Array, dp: Array) -> float:
    """``|step|²`` over the distinct unknowns (each node's ``y``, the shared ``p`` once)."""
    return float(np.sum(dy * dy) + dp @ dp)


def _newton(system: _System, y: Array, p: Array, tol: float,
            bc_tol: float) -> tuple[Array, Array, Array, bool, bool, int]:
    """Damped Newton on one mesh: ``(y, p, f (n, m+1) at the nodes, converged, singular, iterations)``."""
    F, f, y_mid, f_mid, b = system.residual(y, p)
    lu = None
    step = None
    cost = math.inf
    jacobians = 0
    for it in range(_NEWTON_ITERATIONS):
        if system.converged(F, f_mid, b, tol, bc_tol):
            return y, p, f, True, False, it
        if lu is None or step is None:
            if jacobians == _JACOBIAN_EVALUATIONS:
                break
            jacobians += 1
            lu = system.factorised(y, p, y_mid)
            if lu is None:
                return y, p, f, False, True, it
            step = system.solve(lu, F)
            cost = _measure(*step)
            if not math.isfinite(cost):
                return y, p, f, False, True, it
        alpha = 1.0
        for _ in range(_TRIALS + 1):
            y_try = y - alpha * step[0]
            p_try = p - alpha * step[1]
            F_try, f_try, ym_try, fm_try, b_try = system.residual(y_try, p_try)
            step_try = system.solve(lu, F_try)
            cost_try = _measure(*step_try)
            if cost_try < (1.0 - 2.0 * alpha * _SIGMA) * cost:
                break
            alpha *= _TAU
        y, p, F, f, y_mid, f_mid, b = y_try, p_try, F_try, f_try, ym_try, fm_try, b_try
        if alpha == 1.0:  # a full step: the next step from the same factorisation
            step, cost = step_try, cost_try
        else:
            lu = step = None
    return y, p, f, system.converged(F, f_mid, b, tol, bc_tol), False, _NEWTON_ITERATIONS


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
    dya, dyb, _ = bc_jac(y[:, 0], y[:, -1], p)
    ends = np.any(np.asarray(dya) != 0.0, axis=1) & np.any(np.asarray(dyb) != 0.0, axis=1)
    if np.any(ends):
        raise ValueError(f"planner.collocation: bc_jac: row {int(np.flatnonzero(ends)[0])} involves both y(x_0) and"
                         " y(x_m) (the conditions must be separated)")
    left = ~np.any(np.asarray(dyb) != 0.0, axis=1)
    status = None
    iterations = 0
    while True:
        system = _System(fun, fun_jac, bc, bc_jac, x, n, k, left)
        y, p, yp, _, singular, its = _newton(system, y, p, tol, bc_tol)
        iterations += its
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
