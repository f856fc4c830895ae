"""The maximum-principle boundary value problem (20)-(23) of the seed, scaled, with Jacobians.

The auxiliary problem (13)-(16) on ``s ∈ [0, 1]`` with specified speed ``Ṽ`` (the path length)
gives, with the Hamiltonian (19) ``H = Ṽ ψ·e(γ) - f`` maximised by ``e(γ) = ψ / |ψ|`` (22)::

    x' = Ṽ ψ / |ψ|       (23)          ψ' = ∇f(x)       (20)
    x(0) = A,            and either    x(1) = B                     (the limit k -> ∞)
                         or            ψ(1) = -k (x(1) - B)         (21), the seed's penalty.

(Eq. (21) is the transversality condition of the penalty ``(k/2)|x(1) - B|²``; the seed prints
``k |x(1) - B|²`` in (18).)  Along a solution ``H`` is constant: it is the Lagrange multiplier of
the length, ``d(Ṽ J_aux)/dṼ = -H`` (``H > 0``: a longer path would be cheaper), and the path is a
geodesic of the metric ``(f + H) |dx|``.  The free-length problem adds ``Ṽ`` as an unknown with
the transversality condition ``H(0) = 0``.

Scaling.  The collocation solver's (:mod:`.collocation`) residuals are relative to ``1 + |y'|``, so
the problem is solved in the dimensionless variables of :class:`Scaling`: ``x = origin + ℓ u``, ``f = f_s f̂``,
``ψ = (f_s / ℓ) φ``, ``Ṽ = ℓ v̂``, which turn (20)-(23) into::

    u' = v̂ φ / |φ|,    φ' = ∇_u f̂(u),    Ĥ = v̂ |φ| - f̂ = H / f_s,
    (21):  φ(1) = -k̂ (u(1) - u_B)  with  k̂ = k ℓ² / f_s.

State arrays are component-major as in :mod:`.collocation`: ``y`` is ``(4, n)`` with rows
``(u_x, u_y, φ_x, φ_y)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..threats import ThreatField
from .collocation import CollocationResult, solve_collocation

__all__ = [
    "Scaling",
    "BvpSolution",
    "costate_rhs",
    "costate_jacobian",
    "boundary_residual",
    "boundary_jacobian",
    "free_length_boundary_residual",
    "free_length_boundary_jacobian",
    "hamiltonian",
    "initial_state",
    "solve_fixed_length",
    "solve_free_length",
]

# |φ| below this (relative to its typical size 1) makes the direction ψ/|ψ| of (22) undefined.
_PHI_FLOOR = 1e-12


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Scaling:
    """Dimensionless variables: ``x = origin_m + length_m u``, ``f = rate_per_s f̂``.

    ``origin_m`` ``(2,)`` metres (read-only) must be the start A: the boundary conditions
    state ``u(0) = 0``; ``length_m > 0`` metres; ``rate_per_s > 0``.
    """

    origin_m: NDArray[np.float64]
    length_m: float
    rate_per_s: float

    def __post_init__(self) -> None:
        o = np.array(self.origin_m, dtype=float).reshape(2)
        o.setflags(write=False)
        object.__setattr__(self, "origin_m", o)
        for name in ("length_m", "rate_per_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"planner.bvp: {name}: must be finite and > 0, got {v!r}")
            object.__setattr__(self, name, v)

    def to_unit(self, xy_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Metres ``(2, n)`` -> dimensionless ``(2, n)``."""
        return (xy_m - self.origin_m[:, None]) / self.length_m

    def to_metres(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Dimensionless ``(2, n)`` -> metres ``(2, n)``."""
        return self.origin_m[:, None] + self.length_m * u


def _scaled_field(field: ThreatField, scaling: Scaling, u: NDArray[np.float64], order: int):
    """``f̂``, ``∇_u f̂`` and, if ``order == 2``, ``∇²_u f̂`` at ``u`` ``(2, n)``."""
    xy = scaling.to_metres(u)
    if order == 2:
        f, g, h = field.derivatives(xy)
        return f / scaling.rate_per_s, g * (scaling.length_m / scaling.rate_per_s), h * (scaling.length_m**2 / scaling.rate_per_s)
    f, g = field.value_and_gradient(xy)
    return f / scaling.rate_per_s, g * (scaling.length_m / scaling.rate_per_s), None


def costate_rhs(y: NDArray[np.float64], v_hat: float, field: ThreatField, scaling: Scaling) -> NDArray[np.float64]:
    """Right-hand side of (23) and (20), scaled: ``y`` ``(4, n)`` -> ``y'`` ``(4, n)``.

    ``v_hat = Ṽ / ℓ`` is the dimensionless specified speed.
    """
    u, phi = y[:2], y[2:]
    norm = np.maximum(np.hypot(phi[0], phi[1]), _PHI_FLOOR)
    _, grad, _ = _scaled_field(field, scaling, u, 1)
    return np.vstack((v_hat * phi / norm, grad))


def costate_jacobian(
    y: NDArray[np.float64], v_hat: float, field: ThreatField, scaling: Scaling
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Analytic Jacobians of :func:`costate_rhs`: ``(d y'/d y (4, 4, n), d y'/d v̂ (4, 1, n))``.

    ``∂u'/∂φ = v̂ (I - e eᵀ) / |φ|`` with ``e = φ/|φ|``; ``∂φ'/∂u`` is the Hessian of ``f̂``.
    """
    u, phi = y[:2], y[2:]
    n = y.shape[1]
    norm = np.maximum(np.hypot(phi[0], phi[1]), _PHI_FLOOR)
    e = phi / norm
    _, _, hess = _scaled_field(field, scaling, u, 2)
    jac = np.zeros((4, 4, n))
    jac[0, 2] = v_hat * (1.0 - e[0] * e[0]) / norm
    jac[0, 3] = -v_hat * e[0] * e[1] / norm
    jac[1, 2] = jac[0, 3]
    jac[1, 3] = v_hat * (1.0 - e[1] * e[1]) / norm
    jac[2:, :2] = hess
    dp = np.zeros((4, 1, n))
    dp[:2, 0] = e
    return jac, dp


def boundary_residual(
    ya: NDArray[np.float64], yb: NDArray[np.float64], goal_unit: NDArray[np.float64], weight_hat: float | None
) -> NDArray[np.float64]:
    """Boundary conditions, shape ``(4,)``: ``u(0) = 0`` and ``u(1) = u_B`` or (21) if ``weight_hat``.

    ``ya``, ``yb`` are the states ``(4,)`` at ``s = 0`` and ``s = 1``; ``goal_unit`` ``(2,)`` is
    ``u_B``; ``weight_hat`` is ``k̂ = k ℓ² / f_s`` or ``None`` for the hard terminal condition.
    """
    end = yb[:2] - goal_unit if weight_hat is None else yb[2:] + weight_hat * (yb[:2] - goal_unit)
    return np.concatenate((ya[:2], end))


def boundary_jacobian(weight_hat: float | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(d bc/d ya, d bc/d yb)``, each ``(4, 4)``, of :func:`boundary_residual`."""
    dya = np.zeros((4, 4))
    dyb = np.zeros((4, 4))
    dya[0, 0] = dya[1, 1] = 1.0
    if weight_hat is None:
        dyb[2, 0] = dyb[3, 1] = 1.0
    else:
        dyb[2, 0] = dyb[3, 1] = weight_hat
        dyb[2, 2] = dyb[3, 3] = 1.0
    return dya, dyb


def hamiltonian(y: NDArray[np.float64], v_hat: float, field: ThreatField, scaling: Scaling) -> NDArray[np.float64]:
    """Scaled Hamiltonian (19) at its maximum, ``Ĥ = v̂ |φ| - f̂``, shape ``(n,)``."""
    f, _, _ = _scaled_field(field, scaling, y[:2], 1)
    return v_hat * np.hypot(y[2], y[3]) - f


def free_length_boundary_residual(
    ya: NDArray[np.float64], yb: NDArray[np.float64], p: NDArray[np.float64], goal_unit: NDArray[np.float64],
    field: ThreatField, scaling: Scaling,
) -> NDArray[np.float64]:
    """Hard end conditions plus the free-length transversality ``Ĥ(0) = 0``, shape ``(5,)``."""
    h0 = hamiltonian(ya[:, None], float(p[0]), field, scaling)[0]
    return np.concatenate((ya[:2], yb[:2] - goal_unit, [h0]))


def free_length_boundary_jacobian(
    ya: NDArray[np.float64], yb: NDArray[np.float64], p: NDArray[np.float64], field: ThreatField, scaling: Scaling,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(d bc/d ya (5, 4), d bc/d yb (5, 4), d bc/d p (5, 1))`` of :func:`free_length_boundary_residual`."""
    v_hat = float(p[0])
    _, grad, _ = _scaled_field(field, scaling, ya[:2, None], 1)
    norm = max(math.hypot(ya[2], ya[3]), _PHI_FLOOR)
    dya = np.zeros((5, 4))
    dyb = np.zeros((5, 4))
    dp = np.zeros((5, 1))
    dya[0, 0] = dya[1, 1] = 1.0
    dyb[2, 0] = dyb[3, 1] = 1.0
    dya[4, :2] = -grad[:, 0]
    dya[4, 2:] = v_hat * ya[2:] / norm
    dp[4, 0] = norm
    return dya, dyb, dp


def initial_state(
    guess_m: NDArray[np.float64], multiplier_hat: float, v_hat: float, field: ThreatField, scaling: Scaling, nodes: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """An initial mesh ``s`` ``(nodes,)`` and state ``y`` ``(4, nodes)`` from a polyline guess.

    ``guess_m`` ``(2, m)`` runs from A to B (metres); it is resampled at uniform arc length, and
    ``φ`` is put along its tangent with the magnitude ``(f̂ + Ĥ) / v̂`` that a solution with
    multiplier ``Ĥ = multiplier_hat`` has (the Hamiltonian (19) is constant).
    """
    seg = np.hypot(*np.diff(guess_m, axis=1))
    keep = np.concatenate(([True], seg > 0.0))
    g = guess_m[:, keep]
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(g, axis=1)))))
    s = np.linspace(0.0, 1.0, nodes)
    pts = np.vstack((np.interp(s * arc[-1], arc, g[0]), np.interp(s * arc[-1], arc, g[1])))
    u = scaling.to_unit(pts)
    tangent = np.gradient(u, s, axis=1)
    tangent /= np.maximum(np.hypot(tangent[0], tangent[1]), 1e-300)
    f, _, _ = _scaled_field(field, scaling, u, 1)
    mag = np.maximum(f + multiplier_hat, 1e-3 * max(float(np.max(f)), 1e-300)) / v_hat
    return s, np.vstack((u, tangent * mag))


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class BvpSolution:
    """One collocation solve's outcome (data, never raised).

    ``status``/``message``/``residual`` are :func:`.collocation.solve_collocation`'s
    (``residual``: its largest relative collocation residual); ``length_m`` is ``Ṽ``;
    ``multiplier_per_s`` the constant ``H`` of (19)
    (mean over the mesh) and ``multiplier_spread`` its relative variation, a check;
    ``s`` ``(n,)`` and ``y`` ``(4, n)`` the final scaled mesh; ``sol`` its C¹ cubic interpolant
    (:class:`.collocation.HermiteSpline`; the type allows None for solutions made without one).
    """

    status: int
    message: str
    residual: float
    length_m: float
    multiplier_per_s: float
    multiplier_spread: float
    s: NDArray[np.float64]
    y: NDArray[np.float64]
    scaling: Scaling
    sol: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None

    def path_m(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The path at parameters ``s`` ``(n,)`` in metres, ``(2, n)``."""
        if self.sol is None:
            raise ValueError(f"bvp: path_m: this solution has no interpolant (collocation status {self.status})")
        return self.scaling.to_metres(self.sol(s)[:2])


def _finish(res: CollocationResult, v_hat: float, field: ThreatField, scaling: Scaling) -> BvpSolution:
    h = hamiltonian(res.y, v_hat, field, scaling)
    hm = float(np.mean(h))
    spread = float(np.ptp(h) / max(abs(hm), float(np.mean(np.hypot(res.y[2], res.y[3]))) * v_hat, 1e-300))
    residual = float(np.max(res.rms_residuals)) if res.rms_residuals.size else math.nan
    return BvpSolution(
        status=int(res.status), message=str(res.message), residual=residual, length_m=v_hat * scaling.length_m,
        multiplier_per_s=hm * scaling.rate_per_s, multiplier_spread=spread, s=res.x, y=res.y, scaling=scaling,
        sol=res.sol,
    )


def solve_fixed_length(
    field: ThreatField, goal_m: NDArray[np.float64], length_m: float, s: NDArray[np.float64], y: NDArray[np.float64],
    scaling: Scaling, *, terminal_weight: float | None = None, tol: float = 1e-6, max_nodes: int = 4000,
) -> BvpSolution:
    """Solve (20)-(23) for the specified speed ``Ṽ = length_m`` from the scaled guess ``(s, y)``.

    ``s`` ``(n,)``, ``y`` ``(4, n)`` as from :func:`initial_state`; ``terminal_weight`` is the
    seed's ``k`` of (21) in 1/(s m²), or ``None`` for the hard condition ``x(1) = B``.
    Solved by :func:`.collocation.solve_collocation` with the analytic Jacobians
    (:func:`costate_jacobian`, :func:`boundary_jacobian`).
    """
    v_hat = length_m / scaling.length_m
    goal_u = scaling.to_unit(np.asarray(goal_m, dtype=float)[:, None])[:, 0]
    w_hat = None if terminal_weight is None else terminal_weight * scaling.length_m**2 / scaling.rate_per_s
    dya, dyb = boundary_jacobian(w_hat)
    no_p = np.zeros((4, 0))

    def fun_jac(_s: NDArray[np.float64], yy: NDArray[np.float64], _p: NDArray[np.float64]):
        return costate_jacobian(yy, v_hat, field, scaling)[0], np.zeros((4, 0, yy.shape[1]))

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a diverging Newton step is data
        res = solve_collocation(
            lambda _s, yy, _p: costate_rhs(yy, v_hat, field, scaling),
            fun_jac,
            lambda ya, yb, _p: boundary_residual(ya, yb, goal_u, w_hat),
            lambda _ya, _yb, _p: (dya, dyb, no_p),
            s, y, tol=tol, max_nodes=max_nodes,
        )
    return _finish(res, v_hat, field, scaling)


def solve_free_length(
    field: ThreatField, goal_m: NDArray[np.float64], length_m: float, s: NDArray[np.float64], y: NDArray[np.float64],
    scaling: Scaling, *, tol: float = 1e-6, max_nodes: int = 4000,
) -> BvpSolution:
    """Solve (20), (23) with ``x(1) = B`` and ``Ṽ`` unknown (guess ``length_m``) under ``H(0) = 0``.

    The stationary point of ``Ṽ ↦ min Ṽ J_aux`` (Proposition 1 without an active length bound).
    """
    goal_u = scaling.to_unit(np.asarray(goal_m, dtype=float)[:, None])[:, 0]

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a diverging Newton step is data
        res = solve_collocation(
            lambda _s, yy, p: costate_rhs(yy, float(p[0]), field, scaling),
            lambda _s, yy, p: costate_jacobian(yy, float(p[0]), field, scaling),
            lambda ya, yb, p: free_length_boundary_residual(ya, yb, p, goal_u, field, scaling),
            lambda ya, yb, p: free_length_boundary_jacobian(ya, yb, p, field, scaling),
            s, y, np.array([length_m / scaling.length_m]), tol=tol, max_nodes=max_nodes,
        )
    v_hat = float(res.p[0])
    return _finish(res, v_hat, field, scaling)
