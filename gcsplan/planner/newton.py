"""Damped Newton's method for a Hessian that is banded plus rank one (the polish's inner solver).

:mod:`gcsplan.planner.polish` minimises a polyline objective ``Φ(z)`` whose Hessian, with the
variables interleaved vertex by vertex (``z = (x_1, y_1, x_2, y_2, ...)``, ``N = 2n`` entries for
``n`` free vertices), is ``B + c v vᵀ``: ``B`` block-tridiagonal (a vertex couples to its
neighbours only), stored as LAPACK's upper band ``(4, N)`` (``band[3]`` the diagonal,
:func:`scipy.linalg.cholesky_banded`'s layout), ``v`` ``(N,)`` a dense vector (the gradient of
the polyline's length) and ``c`` a scalar.  Each step then costs ``O(N)``: a banded Cholesky factor
of ``B + τ I`` and Sherman-Morrison for the rank-one part (:func:`newton_direction`), or, where
``B`` alone is indefinite but the sum is definite, a banded LU (:func:`rank_one_step`).

:func:`newton_minimise` is the loop: Levenberg-Marquardt damping ``τ`` driven by how well the
quadratic model predicted the reduction, Newton's own step tried first each iteration, the Newton
decrement as the stop, and a box ``[lower, upper]`` that no iterate leaves (a step that would is
rejected unevaluated).  Units are those of the caller's scaled variables; this module knows no
geometry.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgbtrf, dgbtrs, dpbtrf, dpbtrs

__all__ = ["Evaluation", "full_band", "rank_one_step", "newton_direction", "newton_minimise"]

# ``(value, grad (N,), band (4, N), v (N,), c)``: Φ, its gradient and its Hessian ``B + c v vᵀ``.
Evaluation = tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]

# Newton iterations per inner solve before it gives up (the polish then hands the level to L-BFGS-B).
ITERATIONS = 60
# Steps in a row that would leave the box (each retried with 4 times the damping) before it does so.
OUTSIDE = 6
# The stop: half the Newton decrement λ² (the predicted reduction of Φ) below this fraction of
# ftol |Φ| (L-BFGS-B stops on the reduction it achieved, ftol relative; Newton, quadratically
# convergent, gets the tenth for about one more iteration).
STOP = 0.1


def full_band(band: NDArray[np.float64]) -> NDArray[np.float64]:
    """The upper band ``(4, N)`` of a symmetric matrix in LAPACK's general band storage for ``dgbtrf`` ``(10, N)``."""
    n = band.shape[1]
    out = np.zeros((10, n))
    out[3:7] = band
    for k in range(1, 4):
        out[6 + k, : n - k] = band[3 - k, k:]
    return out


def rank_one_step(band: NDArray[np.float64], v: NDArray[np.float64], c: float,
                   grad: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``-(B + c v vᵀ)⁻¹ grad`` for an indefinite ``B`` (``c > 0``) that the rank-one term makes definite, or ``None``.

    A positive rank-one term raises at most one eigenvalue of ``B`` above 0, so ``B + c v vᵀ`` is
    definite only if ``det B < 0`` and ``1 + c vᵀB⁻¹v < 0`` (the determinant lemma: ``det`` of the
    sum ``> 0``); both are checked (banded LU, ``dgbtrf``) and so is descent.  (The length bound's
    ``ρ ∇L∇Lᵀ`` does this where lengthening the path would still pay: the Lagrangian's curvature
    along ``∇L`` is negative.)
    """
    lu, piv, info = dgbtrf(full_band(band), 3, 3)
    if info != 0:
        return None
    sign = np.prod(np.sign(lu[6])) * (-1.0) ** int(np.count_nonzero(piv != np.arange(piv.size)))
    x, info = dgbtrs(lu, 3, 3, np.column_stack((grad, v)), piv)
    if info != 0 or not sign < 0.0:
        return None
    den = 1.0 + c * float(v @ x[:, 1])
    if not den < 0.0:
        return None
    step = -(x[:, 0] - (c * float(v @ x[:, 0]) / den) * x[:, 1])
    return step if float(grad @ step) < 0.0 else None


def newton_direction(band: NDArray[np.float64], v: NDArray[np.float64], c: float, grad: NDArray[np.float64],
                      tau: float, climb: bool = True) -> tuple[NDArray[np.float64] | None, float, bool]:
    """The step ``-(B + τ' I + c v vᵀ)⁻¹ grad`` (``(2n,)``), the shift ``τ' >= τ`` it used and whether it is exact.

    ``B`` in the upper band form of :func:`~gcsplan.planner.polish._objective_hessian`.  ``τ'`` is ``τ`` where ``B + τ I``
    has a Cholesky factor, or ``B + τ I + c v vᵀ`` is definite all the same (:func:`rank_one_step`, tried at ``τ`` only);
    else (an indefinite Hessian), with ``climb``, the first of ``max(2 τ, 1e-10 b)``, times 2, ...
    that has one (``b`` the largest diagonal entry), without it ``None``.  The rank-one part is
    applied by Sherman-Morrison with two banded solves; where it would make the matrix indefinite
    (``c < 0``) it is dropped and the step is not exact (not the solve with the matrix named).
    """
    top = float(np.max(np.abs(band[3]))) or 1.0
    shifted = band
    if tau > 0.0:
        shifted = band.copy()
        shifted[3] += tau
    first = True
    while True:
        # LAPACK's banded Cholesky directly (scipy.linalg.cholesky_banded's checks cost more than
        # the factorisation of the polish's few hundred variables).
        factor, info = dpbtrf(shifted, lower=0)
        if info == 0:
            break
        if info < 0:
            raise ValueError(f"planner: newton_direction: dpbtrf: illegal argument {-info}")
        if first and c > 0.0:
            step = rank_one_step(shifted, v, c, grad)
            if step is not None:
                return step, tau, True
        first = False
        if not climb:
            return None, tau, False
        tau = max(2.0 * tau, 1e-10 * top)
        shifted = band.copy()
        shifted[3] += tau
    exact = True
    if c != 0.0:
        both, info = dpbtrs(factor, np.column_stack((grad, v)), lower=0)
        bg, bv = both[:, 0], both[:, 1]
        den = 1.0 + c * float(v @ bv)
        if den > 1e-8:
            bg = bg - (c * float(v @ bg) / den) * bv
        else:
            exact = False
    else:
        bg, info = dpbtrs(factor, grad, lower=0)
    return -bg, tau, exact


def newton_minimise(evaluate: Callable[[NDArray[np.float64]], Evaluation], z: NDArray[np.float64],
                    lower: NDArray[np.float64] | None, upper: NDArray[np.float64] | None,
                    ftol: float) -> tuple[NDArray[np.float64], bool, str, int]:
    """Minimise ``Φ`` from ``z`` ``(N,)`` (interleaved) by a damped Newton method inside ``[lower, upper]``.

    ``evaluate(z)`` gives ``Φ`` with its gradient and Hessian (:data:`Evaluation`).
    Levenberg-Marquardt damping: the step solves ``(∇²Φ + τ I) d = -∇Φ`` (:func:`newton_direction`);
    ``τ`` shrinks (to 0, Newton's own step) while the quadratic model predicts the reduction well and
    grows when it does not; where the Hessian is indefinite it is the least shift (to a factor 2)
    that makes it definite, so along a direction of small negative curvature the steps grow.
    Stops when half the Newton decrement of a definite Hessian is below ``STOP ftol
    max(|Φ|, 1)``, or when no step reduces ``Φ`` and the model predicts less than that.  A step
    that would leave the box ``[lower, upper]`` (``(N,)`` each, or ``None``) is rejected unevaluated
    (more damping).  Returns ``(z, converged, message, evaluations)``; not converged when
    ``OUTSIDE`` steps in a row would leave the box (the polish hands the point to L-BFGS-B) or
    the iterations run out.
    """
    value, grad, band, v, c = evaluate(z)
    evaluations = 1
    tau = 0.0
    outside = 0
    fresh = True  # whether z moved since Newton's own step was last computed
    for _ in range(ITERATIONS):
        stop = STOP * ftol * max(abs(value), 1.0)
        # Newton's own step first (a banded Cholesky costs little): where the Hessian is definite
        # its decrement says whether the level is done.  (After a rejected step z is where it was.)
        if fresh:
            newton, _shift, exact = newton_direction(band, v, c, grad, 0.0, climb=False)
            fresh = False
        if newton is not None and exact and -0.5 * float(grad @ newton) <= stop:
            return z, True, "Newton: decrement below tolerance", evaluations
        if tau == 0.0 and newton is not None:
            step = newton
        else:
            step_, tau, exact = newton_direction(band, v, c, grad, tau)
            assert step_ is not None  # the climb always ends on a definite matrix
            step = step_
        slope = float(grad @ step)
        trial = z + step
        top = float(np.max(np.abs(band[3]))) or 1.0
        if (lower is not None and np.any(trial < lower)) or (upper is not None and np.any(trial > upper)):
            # Rejected unevaluated; a step still outside after a few shortenings means the path
            # presses on the edge, which L-BFGS-B's bounds handle.
            outside += 1
            if outside > OUTSIDE:
                return z, False, "Newton: a step leaves the area", evaluations
            tau = 4.0 * tau if tau > 0.0 else 1e-6 * top
            continue
        outside = 0
        out = evaluate(trial)
        evaluations += 1
        # The quadratic model's reduction: -gᵀd - dᵀ∇²Φd / 2 with dᵀ(∇²Φ + τI)d = -gᵀd.
        predicted = -0.5 * slope + 0.5 * tau * float(step @ step)
        ratio = (value - out[0]) / predicted if predicted > 0.0 else -1.0
        if ratio > 1e-4:
            z = trial
            value, grad, band, v, c = out
            fresh = True
            if ratio > 0.75:
                tau = 0.0 if tau <= 1e-10 * top else 0.1 * tau
            elif ratio < 0.25:
                tau = 4.0 * tau
        elif predicted <= stop:
            # What is left to gain lies in the rounding of Φ.
            return z, True, "Newton: predicted reduction below tolerance", evaluations
        else:
            tau = 4.0 * tau if tau > 0.0 else 1e-6 * top
    return z, False, "Newton: iteration limit", evaluations
