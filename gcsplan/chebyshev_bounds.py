"""Chebyshev interpolation on a box and proven bounds of its error for the radial threat models.

The pieces :mod:`gcsplan.far_field` builds its far fields from (see its docstring for the
derivation): the Chebyshev points of the first kind, the transform from values at them to
Chebyshev coefficients, the basis ``T_k`` with its first two derivatives, Cauchy-estimate bounds
of high derivatives of sums of rational (``A (B + C u^2 + D v^2)^-N``) and gaussian sources over
a box, and the resulting bounds on the tensor interpolant's value, gradient and Hessian errors.

Lengths in metres; a box is ``[x_c - h, x_c + h] x [y_c - h, y_c + h]``; derivative-bound
arrays are indexed ``[l, k]``: ``sup |d^k_x d^l_y G|`` for ``l = 0, 1, 2``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "chebyshev_nodes",
    "chebyshev_transform",
    "chebyshev_basis",
    "rational_derivative_bounds",
    "gaussian_derivative_bounds",
    "interpolation_errors_1d",
    "box_error_bounds",
]

_LOG_FACT = np.array([math.lgamma(k + 1.0) for k in range(200)])


def rational_derivative_bounds(k: NDArray, u_min, v_min, v_max, a, b, c, d, p) -> NDArray[np.float64]:
    """``sup |d^k_u d^l_v f|`` over a box, summed over rational sources: ``(3, len(k))`` for ``l = 0, 1, 2``.

    ``u_min``, ``v_min``, ``v_max`` ``(M,)``: the least ``|u|``, ``|v|`` and largest ``|v|``
    over the box (metres); ``a .. p`` the sources' ``A, B, C, D, N`` ``(M,)``.  See the module
    docstring for Cauchy's estimate.
    """
    q0 = b + c * u_min * u_min + d * v_min * v_min
    kk = k[:, None].astype(float)
    log_q0 = np.log(q0)
    log_scale = 0.5 * (np.log(c) - log_q0)

    def bound(m: NDArray) -> NDArray:
        # k! (1 - theta)^-2m theta^-k Q0^-m (C / Q0)^(k/2) at theta = k / (k + 2m).
        log_k = 2.0 * m * np.log((kk + 2.0 * m) / (2.0 * m))
        log_k = log_k + np.where(kk > 0, kk * np.log(np.where(kk > 0, (kk + 2.0 * m) / np.maximum(kk, 1.0), 1.0)), 0.0)
        return np.exp(_LOG_FACT[k][:, None] + log_k - m * log_q0 + kk * log_scale)

    b0, b1, b2 = bound(p), bound(p + 1.0), bound(p + 2.0)
    out = np.empty((3, k.size))
    out[0] = (a * b0).sum(-1)
    out[1] = (2.0 * p * a * d * v_max * b1).sum(-1)
    out[2] = (a * (2.0 * p * d * b1 + 4.0 * p * (p + 1.0) * d * d * v_max * v_max * b2)).sum(-1)
    return out


def gaussian_derivative_bounds(k: NDArray, u_min, v_min, v_max, alpha, beta, gamma) -> NDArray[np.float64]:
    """As :func:`rational_derivative_bounds` for gaussians ``alpha exp(-beta u^2 - gamma v^2)``."""
    kk = k[:, None, None].astype(float)
    u = u_min[None, None, :]
    bt = beta[None, None, :]
    shares = np.array([0.25, 0.5, 1.0])[None, :, None]
    natural = np.sqrt(np.maximum(kk, 0.5) / (2.0 * bt)) * np.ones_like(shares[:, :1])
    radii = np.concatenate([np.broadcast_to(shares * u, (k.size, shares.shape[1], u.shape[-1])),
                            np.broadcast_to(natural, (k.size, 1, u.shape[-1]))], axis=1)
    radii = np.where(radii > 0.0, radii, np.broadcast_to(natural, radii.shape))
    # min over |z - u| <= r of Re z^2 (u >= 0 real): u^2/2 - r^2 if r >= u/2, else (u - r)^2.
    m = np.where(radii >= 0.5 * u, 0.5 * u * u - radii * radii, (u - radii) ** 2)
    log_b = (-bt * m - kk * np.log(radii)).min(axis=1) + _LOG_FACT[k][:, None]
    xb = np.exp(log_b)
    ev = np.exp(-gamma * v_min * v_min)
    out = np.empty((3, k.size))
    out[0] = (alpha * ev * xb).sum(-1)
    out[1] = (alpha * 2.0 * gamma * v_max * ev * xb).sum(-1)
    out[2] = (alpha * (4.0 * gamma * gamma * v_max * v_max + 2.0 * gamma) * ev * xb).sum(-1)
    return out


def interpolation_errors_1d(dk: NDArray, p: int, h: float) -> NDArray[np.float64]:
    """Bounds of ``|e|``, ``|e'|``, ``|e''|`` for the degree-``p`` Chebyshev interpolant on ``[-h, h]``.

    ``dk`` ``(..., 3)``: bounds of ``|G^(p+1)|``, ``|G^(p+2)|``, ``|G^(p+3)|`` on the interval.
    Returns ``(..., 3)``.
    """
    lf = _LOG_FACT
    g0 = dk[..., 0] * math.exp(-lf[p + 1])
    g1 = dk[..., 1] * math.exp(-lf[p + 2])
    g2 = 2.0 * dk[..., 2] * math.exp(-lf[p + 3])
    n2 = (p + 1.0) ** 2
    w0 = math.exp((p + 1) * math.log(h) - p * math.log(2.0))
    w1 = w0 * n2 / h
    w2 = w0 * n2 * (n2 - 1.0) / (3.0 * h * h)
    return np.stack([g0 * w0, g1 * w0 + g0 * w1, g2 * w0 + 2.0 * g1 * w1 + g0 * w2], axis=-1)


def box_error_bounds(dx_: NDArray, dy_: NDArray, p: int, h: float) -> tuple[float, float, float]:
    """Value, gradient and Hessian error bounds of the 2D interpolant of degree ``p`` on a box of half-side ``h``.

    ``dx_[l, k]``: bounds of ``|d^(p+1+k)_x d^l_y G|`` (``l, k = 0 .. 2``); ``dy_`` the same with
    ``x`` and ``y`` swapped.  A component's bound is the smaller of the two orders of splitting.
    """
    ex = interpolation_errors_1d(dx_, p, h)  # ex[l, j]: order-j x-error of d^l_y G
    ey = interpolation_errors_1d(dy_, p, h)  # ey[j, l]: order-l y-error of d^j_x G
    lam = 1.0 + (2.0 / math.pi) * math.log(p + 1.0)
    markov = [lam * (p * p / h) ** j for j in range(3)]

    def err(j: int, i: int) -> float:  # d^j_x d^i_y
        return min(ex[i, j] + markov[j] * ey[0, i], ey[j, i] + markov[i] * ex[0, j])

    return err(0, 0), max(err(1, 0), err(0, 1)), max(err(2, 0), err(1, 1), err(0, 2))


# --------------------------------------------------------------------------- Chebyshev


def chebyshev_nodes(p: int) -> NDArray[np.float64]:
    return np.cos((2.0 * np.arange(p + 1) + 1.0) * math.pi / (2.0 * (p + 1)))


def chebyshev_transform(p: int) -> NDArray[np.float64]:
    """``W`` ``(p+1, p+1)`` with ``c = W F W^T`` the coefficients of the interpolant of node values ``F``."""
    t = chebyshev_nodes(p)
    v = np.cos(np.outer(np.arange(p + 1), np.arccos(t)))
    w = np.full(p + 1, 2.0 / (p + 1))
    w[0] = 1.0 / (p + 1)
    return w[:, None] * v


def chebyshev_basis(t: NDArray, size: int, order: int) -> list[NDArray[np.float64]]:
    """``T_k(t)`` and its first ``order`` derivatives, each ``(n, size)``."""
    n = t.shape[0]
    out = [np.empty((n, size)) for _ in range(order + 1)]
    tt, d1, d2 = out[0], (out[1] if order >= 1 else None), (out[2] if order >= 2 else None)
    tt[:, 0] = 1.0
    if d1 is not None:
        d1[:, 0] = 0.0
    if d2 is not None:
        d2[:, 0] = 0.0
    if size > 1:
        tt[:, 1] = t
        if d1 is not None:
            d1[:, 1] = 1.0
        if d2 is not None:
            d2[:, 1] = 0.0
    for k in range(1, size - 1):
        tt[:, k + 1] = 2.0 * t * tt[:, k] - tt[:, k - 1]
        if d1 is not None:
            d1[:, k + 1] = 2.0 * tt[:, k] + 2.0 * t * d1[:, k] - d1[:, k - 1]
        if d2 is not None:
            d2[:, k + 1] = 4.0 * d1[:, k] + 2.0 * t * d2[:, k] - d2[:, k - 1]  # type: ignore[index]
    return out
