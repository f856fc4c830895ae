"""Local refinement as a dense polyline, optimised under box bounds (the planning area).

The BVP (20)-(23) describes unconstrained extremals only.  Where the best path of a homotopy
class rides along the edge of the planning area (a state constraint ``x(s) ∈ area``), no
solution of (20)-(23) represents it: the extremal through that basin leaves the area and is
rejected.  (The planner also uses it where the BVP does not converge in a field finer than
its mesh limit, and as a check that the BVP stayed in the global basin: see
:mod:`gcsplan.planner.solve`.)  This module refines such a class directly, as a polyline
``P = (p_0 = A, p_1, ..., p_M = B)`` whose interior vertices are the variables and the area
their box bounds (L-BFGS-B's bounds: every iterate, hence the result, lies inside exactly).
It minimises::

    Φ(P) = J(P) + μ R(P) + ψ_hi(L(P) - L_max) + ψ_lo(L_min - L(P))

``J(P) = Σ_k |d_k| Σ_q w_q f(p_k + t_q d_k)``, ``d_k = p_{k+1} - p_k``
    the line integral ``∫ f dl`` of the polyline (the seed's ``Ṽ J_aux``), by ``q``-point
    Gauss-Legendre on each segment, with its analytic gradient (:func:`polyline_integral_and_gradient`);
``R(P) = Σ_k (|d_k| - L/M)²``
    the spread of the segment lengths; its gradient vanishes at every evenly spaced polyline, so
    it removes the tangential freedom of the vertices (a flat direction of ``J`` that stalls
    L-BFGS-B) without pulling an evenly spaced path off its course; ``μ = 0.1 J M / L²``;
``ψ(g) = (max(0, y + ρ g)² - y²) / (2ρ)``
    the augmented Lagrangian of the length bounds ``L_min <= L(P) <= L_max`` (the admissible
    ``Ṽ`` of :func:`~gcsplan.planner.problem.length_bounds`); ``y`` converges to the multiplier
    ``H`` of (19) (``-dJ/dL``, per second) and starts from the class's own.

Two inner solvers (``polish_path``'s ``method``): L-BFGS-B, and Newton's method on the exact
Hessian (:func:`_objective_hessian`), which is block-tridiagonal (a vertex couples to its
neighbours only) plus ``c ∇L∇Lᵀ`` (R's mean term, ``-2μ/M``, and an active length bound's ``ρ``):
a banded Cholesky factor and Sherman-Morrison give each step in ``O(M)`` (the solver,
:mod:`gcsplan.planner.newton`, knows only that structure), Levenberg-Marquardt damping handles
indefinite Hessians, and the stop is the Newton decrement (half of it, the
predicted reduction, below a tenth of ``ftol |Φ|``).  Newton keeps to the interior: a polyline
on the area's edge, one whose steps keep leaving the area, or one Newton does not settle within
its iterations (a rough field's coarse level), is handed to L-BFGS-B for that inner solve; the
next round of the augmented Lagrangian goes back to Newton when the polyline is off the edge.

Coarse to fine: ``M`` doubles from ``coarsest_segments`` to ``segments``; each level starts from the
previous one resampled at uniform arc length (:func:`resample_polyline`).  The result is an
admissible path whose value is its own polyline integral: an upper bound of the continuum
optimum of its class, above it by ``O(1/M²)``.

Points are ``(2, n)`` arrays in metres; an area is ``(x_min, x_max, y_min, y_max)`` in metres.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..threats import ThreatField
from .newton import Evaluation, newton_minimise

__all__ = [
    "PolishedPath",
    "polyline_integral_and_gradient",
    "resample_polyline",
    "touches_area",
    "polish_path",
]

Box = tuple[float, float, float, float]

# Weight of the spacing regulariser R, in units of J M / L² (see the module docstring).
_SPACING_WEIGHT = 0.1
# Outer iterations of the augmented Lagrangian per level.
_OUTER = 25
# L-BFGS-B's relative reduction tolerance on the levels that only start the next one.
_LEVEL_FTOL = 1e-8
# ... and on the final level, by default.
FINAL_FTOL = 1e-10


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PolishedPath:
    """The outcome of :func:`polish_path`.

    ``path_m`` ``(2, M + 1)`` metres (read-only), A first and B last, inside the area;
    ``line_integral`` its Gauss-Legendre ``∫ f dl`` (hazard·m); ``length_m`` its length;
    ``multiplier_per_s`` the length multiplier ``y`` (``> 0`` when ``L_max`` binds, ``< 0`` when
    ``L_min`` does, else 0); ``length_violation_m`` how far the length lies outside
    ``[L_min, L_max]`` (0 when admissible); ``converged`` whether the last level met its
    tolerances, ``message`` L-BFGS-B's or the augmented Lagrangian's word on it.
    """

    path_m: NDArray[np.float64]
    line_integral: float
    length_m: float
    multiplier_per_s: float
    length_violation_m: float
    converged: bool
    message: str


@functools.lru_cache(maxsize=16)
def _gauss_legendre(points: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Nodes ``t`` in ``[0, 1]``, weights ``w`` (summing to 1), ``w (1 - t)`` and ``w t`` of ``points``-point
    Gauss-Legendre (read-only, cached)."""
    t, w = np.polynomial.legendre.leggauss(points)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    out = (t, w, w * (1.0 - t), w * t)
    for a in out:
        a.setflags(write=False)
    return out


def polyline_integral_and_gradient(
    field: ThreatField, path_m: NDArray[np.float64], points: int = 3,
) -> tuple[float, NDArray[np.float64]]:
    """``J = ∫ f dl`` along the polyline ``path_m`` ``(2, n)`` and ``dJ/dpath_m`` ``(2, n)``.

    ``points``-point Gauss-Legendre per segment.  For a segment ``a -> b`` with ``d = b - a``,
    ``e = d / |d|`` and ``F = Σ_q w_q f(a + t_q d)``, ``J_k = |d| F`` and::

        dJ_k/da = |d| Σ_q w_q (1 - t_q) ∇f_q - F e,     dJ_k/db = |d| Σ_q w_q t_q ∇f_q + F e.
    """
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 2 or p.shape[1] < 2:
        raise ValueError(f"planner: path_m: expected shape (2, n) with n >= 2, got {p.shape}")
    value, grad, _seg, _e = _integral_parts(field, p, points)
    return value, grad


def _integral_parts(
    field: ThreatField, p: NDArray[np.float64], points: int,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`polyline_integral_and_gradient` of a checked ``p`` ``(2, n)``, with the segments' lengths ``(n - 1,)``
    and unit directions ``(2, n - 1)`` (the polish's objective needs them too)."""
    t, w, w_tail, w_head = _gauss_legendre(points)
    a = p[:, :-1]
    d = p[:, 1:] - a
    m = d.shape[1]
    pts = a[:, :, None] + d[:, :, None] * t[None, None, :]
    f, g = field.value_and_gradient(pts.reshape(2, -1))
    f = f.reshape(m, points)
    g = g.reshape(2, m, points)
    seg = np.hypot(d[0], d[1])
    mean = f @ w
    e = d / np.where(seg > 0.0, seg, 1.0)
    grad = np.zeros_like(p)
    grad[:, :-1] += seg * (g @ w_tail) - mean * e
    grad[:, 1:] += seg * (g @ w_head) + mean * e
    return float(np.dot(mean, seg)), grad, seg, e


def resample_polyline(path_m: NDArray[np.float64], segments: int) -> NDArray[np.float64]:
    """The polyline ``path_m`` ``(2, n)`` resampled at ``segments + 1`` points of uniform arc length.

    The ends are kept exactly; the result ``(2, segments + 1)`` lies on the input polyline, so it
    stays inside any convex region (the area) that holds the input.
    """
    p = np.asarray(path_m, dtype=float)
    step = np.hypot(*np.diff(p, axis=1))
    keep = np.concatenate(([True], step > 0.0))
    p = p[:, keep]
    if p.shape[1] < 2:
        raise ValueError("planner: path_m: a polyline of zero length cannot be resampled")
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(p, axis=1)))))
    s = np.linspace(0.0, arc[-1], segments + 1)
    out = np.vstack((np.interp(s, arc, p[0]), np.interp(s, arc, p[1])))
    out[:, 0], out[:, -1] = p[:, 0], p[:, -1]
    return out


def touches_area(path_m: NDArray[np.float64], area_m: Box, rtol: float = 1e-7) -> bool:
    """Whether a vertex of ``path_m`` ``(2, n)`` lies on the edge of ``area_m`` (to ``rtol`` of its size).

    The end points A and B do not count: they are fixed, not held by the area.
    """
    x0, x1, y0, y1 = area_m
    tol = rtol * max(x1 - x0, y1 - y0)
    x, y = path_m[0, 1:-1], path_m[1, 1:-1]
    return bool(np.any((x <= x0 + tol) | (x >= x1 - tol) | (y <= y0 + tol) | (y >= y1 - tol)))


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _Level:
    """The fixed data of one level's objective, in the scaled variables ``u = (x - origin) / ℓ``."""

    field: ThreatField
    start_m: NDArray[np.float64]
    goal_m: NDArray[np.float64]
    origin_m: NDArray[np.float64]
    scale_m: float
    value_scale: float
    spacing_weight: float
    length_range_m: tuple[float, float]
    gauss_points: int


def _vertices(level: _Level, u: NDArray[np.float64]) -> NDArray[np.float64]:
    inner = u.reshape(2, -1)
    out = np.empty((2, inner.shape[1] + 2))
    out[:, 0], out[:, -1] = level.start_m, level.goal_m
    np.multiply(level.scale_m, inner, out=out[:, 1:-1])
    out[:, 1:-1] += level.origin_m[:, None]
    return out


def _length(path_m: NDArray[np.float64]) -> float:
    return float(np.hypot(*np.diff(path_m, axis=1)).sum())


def _objective(u: NDArray[np.float64], level: _Level, y_lo: float, y_hi: float, rho: float):
    """``Φ / value_scale`` and its gradient in ``u`` (module docstring)."""
    p = _vertices(level, u)
    value, grad, seg, e = _integral_parts(level.field, p, level.gauss_points)
    length = float(seg.sum())
    mean = length / seg.size
    # R = Σ (|d_k| - L/M)²: dR/dd_k = 2 (|d_k| - L/M) e_k (the L/M terms cancel in the sum).
    dev = seg - mean
    value += level.spacing_weight * float(dev @ dev)
    coef = 2.0 * level.spacing_weight * dev
    # The length multipliers: dψ/dL = max(0, y + ρ g) (upper), -max(0, y + ρ g) (lower).
    lo, hi = level.length_range_m
    if math.isfinite(hi):
        s = max(0.0, y_hi + rho * (length - hi))
        value += (s * s - y_hi * y_hi) / (2.0 * rho)
        coef = coef + s
    if lo > 0.0:
        s = max(0.0, y_lo + rho * (lo - length))
        value += (s * s - y_lo * y_lo) / (2.0 * rho)
        coef = coef - s
    dseg = coef * e
    grad[:, :-1] -= dseg
    grad[:, 1:] += dseg
    factor = level.scale_m / level.value_scale
    return value / level.value_scale, (grad[:, 1:-1] * factor).ravel()


def _bounds(level: _Level, area_m: Box | None, inner: int) -> list[tuple[float, float]] | None:
    if area_m is None:
        return None
    x0, x1, y0, y1 = area_m
    o, s = level.origin_m, level.scale_m
    bx = ((x0 - o[0]) / s, (x1 - o[0]) / s)
    by = ((y0 - o[1]) / s, (y1 - o[1]) / s)
    return [bx] * inner + [by] * inner


def _objective_hessian(u: NDArray[np.float64], level: _Level, y_lo: float, y_hi: float, rho: float,
                       memo: list[tuple[NDArray[np.float64], ...]] | None = None) -> Evaluation:
    """``Φ / value_scale`` at ``u``, its gradient and its exact Hessian in ``u``, all in the interleaved order.

    Returns ``(value, grad (2n,), band (4, 2n), v (2n,), c)``: the variables ordered
    ``(x_1, y_1, x_2, y_2, ...)`` so the Hessian is ``B + c v vᵀ`` with ``B`` block-tridiagonal
    (each vertex couples to its neighbours only), stored as LAPACK's upper band (``band[3]`` the
    diagonal, :func:`scipy.linalg.cholesky_banded`'s layout), and ``v = ∇L`` the gradient of the
    length, whose dense rank-one part collects R's mean term (``-2μ/M``) and the active length
    bounds' ``ρ``.  For a segment ``a -> b`` (``s = |d|``, ``e = d / s``, ``P = I - e eᵀ``,
    ``G_a = Σ_q w_q (1 - t_q) ∇f_q``, ``G_b = Σ_q w_q t_q ∇f_q``, ``H_q`` the field's Hessian)::

        ∂²J/∂a² = s Σ w (1-t)² H_q - G_a eᵀ - e G_aᵀ + F P / s
        ∂²J/∂b² = s Σ w t² H_q + G_b eᵀ + e G_bᵀ + F P / s
        ∂²J/∂a∂b = s Σ w t (1-t) H_q + G_a eᵀ - e G_bᵀ - F P / s

    and a term ``α(s)`` of the segment's length adds ``α' P / s + α'' e eᵀ`` with the signs of
    ``F P / s``.  ``memo``: a list this call reads and updates with ``(u, f, ∇f, H_f)`` of the
    last two ``u`` (the field's part, which does not change with ``y_lo``, ``y_hi``, ``ρ``).
    """
    t, w, w_tail, w_head = _gauss_legendre(level.gauss_points)
    p = _vertices(level, u)
    a = p[:, :-1]
    d = p[:, 1:] - a
    m = d.shape[1]
    q = t.size
    pts = a[:, :, None] + d[:, :, None] * t[None, None, :]
    known = next((k for k in (memo or ()) if np.array_equal(k[0], u)), None)
    if known is not None:
        # A polyline of the last two calls (a new round of the augmented Lagrangian starts where
        # the last one stopped): only the length terms changed.
        f, g, hq = known[1:]
    else:
        f, g, hq = level.field.derivatives(pts.reshape(2, -1))
        if memo is not None:
            memo[:] = [*memo[-1:], (u.copy(), f, g, hq)]
    f = f.reshape(m, q)
    g = g.reshape(2, m, q)
    hq = hq.reshape(2, 2, m, q)
    seg = np.hypot(d[0], d[1])
    big = f @ w
    e = d / np.where(seg > 0.0, seg, 1.0)
    ga, gb = g @ w_tail, g @ w_head
    value = float(np.dot(big, seg))
    grad = np.zeros_like(p)
    grad[:, :-1] += seg * ga - big * e
    grad[:, 1:] += seg * gb + big * e
    length = float(seg.sum())
    mu = level.spacing_weight
    dev = seg - length / m
    value += mu * float(dev @ dev)
    coef = 2.0 * mu * dev
    c = -2.0 * mu / m
    lo, hi = level.length_range_m
    if math.isfinite(hi):
        s = max(0.0, y_hi + rho * (length - hi))
        value += (s * s - y_hi * y_hi) / (2.0 * rho)
        coef = coef + s
        c += rho if s > 0.0 else 0.0
    if lo > 0.0:
        s = max(0.0, y_lo + rho * (lo - length))
        value += (s * s - y_lo * y_lo) / (2.0 * rho)
        coef = coef - s
        c += rho if s > 0.0 else 0.0
    dseg = coef * e
    grad[:, :-1] -= dseg
    grad[:, 1:] += dseg
    # The segments' 2 x 2 blocks (i, j, m).
    ee = e[:, None, :] * e[None, :, :]
    proj = np.eye(2)[:, :, None] - ee
    safe = np.where(seg > 0.0, seg, 1.0)
    k = (big + coef) / safe * proj + 2.0 * mu * ee
    h_aa = seg * (hq @ (w_tail * (1.0 - t))) - ga[:, None, :] * e[None, :, :] - e[:, None, :] * ga[None, :, :] + k
    h_bb = seg * (hq @ (w_head * t)) + gb[:, None, :] * e[None, :, :] + e[:, None, :] * gb[None, :, :] + k
    h_ab = seg * (hq @ (w_head * (1.0 - t))) + ga[:, None, :] * e[None, :, :] - e[:, None, :] * gb[None, :, :] - k
    diag = h_bb[:, :, :-1] + h_aa[:, :, 1:]  # interior vertex i: segment i - 1's head, segment i's tail
    off = h_ab[:, :, 1:-1]  # between interior vertices i and i + 1: segment i
    n = m - 1
    band = np.zeros((4, 2 * n))
    band[3, 0::2], band[3, 1::2], band[2, 1::2] = diag[0, 0], diag[1, 1], diag[0, 1]
    band[2, 2::2], band[1, 2::2] = off[1, 0], off[0, 0]
    band[1, 3::2], band[0, 3::2] = off[1, 1], off[0, 1]
    vl = (e[:, :-1] - e[:, 1:]).T.ravel()
    vs, hs = level.scale_m / level.value_scale, level.scale_m**2 / level.value_scale
    return (value / level.value_scale, (grad[:, 1:-1] * vs).T.ravel(), band * hs, vl * level.scale_m,
            c / level.value_scale)


def _newton_inner(u: NDArray[np.float64], level: _Level, y_lo: float, y_hi: float, rho: float,
                  lower: NDArray[np.float64] | None, upper: NDArray[np.float64] | None,
                  ftol: float, memo: list[tuple[NDArray[np.float64], ...]] | None = None,
                  ) -> tuple[NDArray[np.float64], bool, str, int]:
    """Minimise :func:`_objective` over ``u`` (component-major ``(2n,)``) inside ``[lower, upper]`` by
    :func:`~gcsplan.planner.newton.newton_minimise` on :func:`_objective_hessian` (with its ``memo``).

    Returns ``(u, converged, message, evaluations)``.
    """
    n = u.size // 2

    def interleave(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return a.reshape(2, n).T.ravel()

    def back(zz: NDArray[np.float64]) -> NDArray[np.float64]:
        return zz.reshape(n, 2).T.ravel()

    def evaluate(zz: NDArray[np.float64]) -> Evaluation:
        return _objective_hessian(back(zz), level, y_lo, y_hi, rho, memo)

    z, done, message, evaluations = newton_minimise(evaluate, interleave(u), None if lower is None else interleave(lower),
                                                    None if upper is None else interleave(upper), ftol)
    return back(z), done, message, evaluations


def _solve_level(level: _Level, path_m: NDArray[np.float64], area_m: Box | None, multiplier: float,
                 max_iterations: int, ftol: float = FINAL_FTOL, method: str = "lbfgsb",
                 fallback_ftol: float | None = None) -> tuple[NDArray[np.float64], float, float, bool, str]:
    """One level: the augmented Lagrangian over L-BFGS-B or Newton; returns path, multiplier, violation, ok, message.

    ``method`` ``"newton"``: each inner solve by :func:`_newton_inner` while the polyline is off
    the area's edge; a solve that stops short of its tolerance (a step would leave the area, the
    iteration limit) is finished by L-BFGS-B, and the next round of the augmented Lagrangian is
    Newton's again unless L-BFGS-B's polyline touches the area's edge.  ``fallback_ftol``: with
    ``"newton"``, every L-BFGS-B solve's relative reduction tolerance (``None``: ``ftol``).
    """
    inner = path_m.shape[1] - 2
    u = ((path_m[:, 1:-1] - level.origin_m[:, None]) / level.scale_m).ravel()
    bounds = _bounds(level, area_m, inner)
    lower = upper = None
    if bounds is not None:
        lower, upper = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
        u = np.clip(u, lower, upper)
    newton = method == "newton" and not (area_m is not None and touches_area(_vertices(level, u), area_m))
    lo, hi = level.length_range_m
    bounded = math.isfinite(hi) or lo > 0.0
    y_hi, y_lo = max(multiplier, 0.0), max(-multiplier, 0.0)
    rho = 100.0 * level.value_scale / level.scale_m**2
    tol = 1e-8 * level.scale_m
    previous = math.inf
    message = "augmented Lagrangian: no convergence"
    success = False
    memo: list[tuple[NDArray[np.float64], ...]] = []  # the field's derivatives at Newton's last two polylines
    for _ in range(_OUTER if bounded else 1):
        done = False
        if newton:
            u, done, message, _evaluations = _newton_inner(u, level, y_lo, y_hi, rho, lower, upper, ftol, memo)
            success = done
            newton = done
        if not done:
            # imported here: scipy.optimize costs ~0.1 s of a process's start and is rarely needed
            from scipy.optimize import minimize

            inner_ftol = fallback_ftol if method == "newton" and fallback_ftol is not None else ftol
            res = minimize(_objective, u, args=(level, y_lo, y_hi, rho), jac=True, method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": max_iterations, "maxcor": 20, "ftol": inner_ftol, "gtol": 1e-7})
            u = res.x
            message = f"L-BFGS-B: {res.message}"
            success = bool(res.success or "ABNORMAL" in str(res.message))
            if method == "newton":
                # Newton again for the next round unless L-BFGS-B's polyline rests on the area's edge
                # (Newton's fallbacks there are mostly its iteration limit on a rough field: bench_viewshed's
                # masked plan's later rounds took L-BFGS-B 164, 83, 60 ... evaluations, Newton 1-3).
                newton = not (area_m is not None and touches_area(_vertices(level, u), area_m))
        length = _length(_vertices(level, u))
        g_hi, g_lo = length - hi, lo - length
        # Residual with complementarity, max(g, -y/ρ): zero at a KKT point of the length bounds.
        residual = max(abs(max(g_hi, -y_hi / rho)) if math.isfinite(hi) else 0.0,
                       abs(max(g_lo, -y_lo / rho)) if lo > 0.0 else 0.0)
        if math.isfinite(hi):
            y_hi = max(0.0, y_hi + rho * g_hi)
        if lo > 0.0:
            y_lo = max(0.0, y_lo + rho * g_lo)
        if residual <= tol:
            break
        if residual > 0.25 * previous:
            rho *= 10.0
        previous = residual
    path = _vertices(level, u)
    length = _length(path)
    violation = max(length - hi, lo - length, 0.0)
    ok = violation <= tol and success
    return path, y_hi - y_lo, violation, ok, message


def _shortened(path_m: NDArray[np.float64], length_m: float) -> NDArray[np.float64]:
    """``path_m`` ``(2, n)`` moved towards the chord until its length is ``length_m`` (``|AB| <= length_m <= L``).

    Each vertex moves by the same fraction ``β`` towards the point of the chord at its arc-length
    fraction (found by bisection), so the result stays in any convex region (the area) that holds
    the path and the chord.
    """
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(path_m, axis=1)))))
    a, b = path_m[:, :1], path_m[:, -1:]
    straight = a + (b - a) * (arc / arc[-1])[None, :]
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _length(path_m + mid * (straight - path_m)) > length_m:
            lo = mid
        else:
            hi = mid
    out = path_m + hi * (straight - path_m)
    out[:, 0], out[:, -1] = path_m[:, 0], path_m[:, -1]
    return out


def polish_path(
    field: ThreatField, path_m: NDArray[np.float64], *, area_m: Box | None,
    length_range_m: tuple[float, float] = (0.0, math.inf), multiplier_per_s: float = 0.0,
    segments: int = 400, coarsest_segments: int = 25, gauss_points: int = 3, max_iterations: int = 4000,
    ftol: float = FINAL_FTOL, method: str = "lbfgsb", fallback_ftol: float | None = None,
) -> PolishedPath:
    """The best polyline near ``path_m`` ``(2, n)`` (A first, B last) inside ``area_m`` (module docstring).

    ``length_range_m`` ``(L_min, L_max)`` metres (``L_max`` may be ``inf``; ``L_min <= |AB|``
    does not constrain); ``multiplier_per_s`` the starting length multiplier (``H`` of (19));
    ``segments`` the final number of segments, reached by doubling from ``coarsest_segments``;
    ``gauss_points`` per segment; ``max_iterations`` of L-BFGS-B per inner solve; ``ftol`` its
    relative reduction tolerance on the final level (the levels before it, which only start the
    next one, stop at ``_LEVEL_FTOL``: measured, 1e-8 there changes the final value by < 1e-7
    relative and saves a third of the polish).  ``method``: ``"lbfgsb"`` (L-BFGS-B for every
    inner solve) or ``"newton"`` (Newton's method with the exact banded Hessian off the area's
    edge, L-BFGS-B on it: :func:`_newton_inner`); ``fallback_ftol``, with ``"newton"``, the
    tolerance of its L-BFGS-B solves (on the area's edge, and where Newton stopped short)
    instead of the level's (``None``: the level's; looser where the result only starts
    something else, :func:`_solve_level`).
    Points of ``path_m`` outside the area are moved to its nearest point first; a result longer than ``L_max`` (within the augmented
    Lagrangian's tolerance, 1e-8 ``|AB|``) is drawn onto it (:func:`_shortened`).  Non-convergence is reported in the result, not raised.
    """
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 2 or p.shape[1] < 2:
        raise ValueError(f"planner: path_m: expected shape (2, n) with n >= 2, got {p.shape}")
    if method not in ("lbfgsb", "newton"):
        raise ValueError(f"planner: method: expected 'lbfgsb' or 'newton', got {method!r}")
    if fallback_ftol is not None and not 0.0 < fallback_ftol < 1.0:
        raise ValueError(f"planner: fallback_ftol: expected a number in (0, 1) or None, got {fallback_ftol!r}")
    if not (isinstance(segments, int) and isinstance(coarsest_segments, int) and 2 <= coarsest_segments <= segments):
        raise ValueError(f"planner: segments: expected integers 2 <= coarsest_segments <= segments, got "
                         f"{coarsest_segments!r}, {segments!r}")
    a, b = p[:, 0].copy(), p[:, -1].copy()
    chord = float(np.hypot(*(b - a)))
    if not chord > 0.0:
        raise ValueError("planner: path_m: its ends must differ")
    if area_m is not None:
        x0, x1, y0, y1 = area_m
        p = np.vstack((np.clip(p[0], x0, x1), np.clip(p[1], y0, y1)))
        p[:, 0], p[:, -1] = a, b
    lo, hi = (float(v) for v in length_range_m)
    lo = lo if lo > chord * (1.0 + 1e-12) else 0.0
    levels = [segments]
    while levels[-1] >= 2 * coarsest_segments:
        levels.append(levels[-1] // 2)
    multiplier = float(multiplier_per_s) if math.isfinite(multiplier_per_s) else 0.0
    value0 = polyline_integral_and_gradient(field, resample_polyline(p, levels[-1]), gauss_points)[0]
    scale = value0 if value0 > 0.0 else 1.0  # a zero field: any positive scale
    violation, ok, message = 0.0, False, ""
    for m in reversed(levels):
        p = resample_polyline(p, m)
        level = _Level(field=field, start_m=a, goal_m=b, origin_m=0.5 * (a + b), scale_m=chord, value_scale=scale,
                       spacing_weight=_SPACING_WEIGHT * scale * m / max(_length(p), chord) ** 2,
                       length_range_m=(lo, hi), gauss_points=gauss_points)
        level_ftol = ftol if m == segments else max(ftol, _LEVEL_FTOL)
        p, multiplier, violation, ok, message = _solve_level(level, p, area_m, multiplier, max_iterations, level_ftol,
                                                             method, fallback_ftol)
    if _length(p) > hi:
        # Within the augmented Lagrangian's tolerance past L_max: drawn onto the bound exactly.
        p = _shortened(p, hi)
        length = _length(p)
        violation = max(length - hi, lo - length, 0.0)
    p.setflags(write=False)
    value = polyline_integral_and_gradient(field, p, gauss_points)[0]
    return PolishedPath(path_m=p, line_integral=value, length_m=_length(p), multiplier_per_s=multiplier,
                        length_violation_m=violation, converged=ok, message=message)
