"""Many-source radial threat fields fast: exact near sums plus Chebyshev far fields with a proven bound (issue 12).

The field ``F = sum_i f_i`` of :class:`gcsplan.threats.ThreatField` costs one evaluation of
every source at every point: with thousands of sources the planner spends nearly all its time
there.  Far from a point every source is smooth, so :class:`FarField` splits the sum by boxes.

The boxes.  A quadtree of square boxes over the sources' bounding box widened by ``margin``
times its span on each side: the leaves of side ``box_m`` (by default the side that puts about
``near_sources`` source centres in the ``(2 ring + 1)^2`` leaves around a leaf), each level up
doubling the side, the top boxes about half the span.  On each level a source is *index-near*
a box when its centre lies in the ``(2 ring + 1)^2`` boxes around it.

What a box holds (built the first time a point needs it, its parent first):

* its *near* sources, summed exactly at the points it serves (the formulas of
  :class:`~gcsplan.threats.ThreatField`, one source per column): the index-near ones, plus
  the deferred ones below;
* ``P_b``, the tensor Chebyshev interpolant of degree ``p_b`` (in each coordinate, at the
  ``(p_b + 1)^2`` Chebyshev points of the first kind of the box) of everything else:
  ``P_parent`` (a polynomial of degree ``<= p_b``, reproduced exactly) plus the box's *own*
  sources, those near the parent but not near the box.  ``p_b`` is the least degree
  ``>= p_parent`` whose proven bound (below) for the own sources meets this level's share of
  the tolerance (up to ``max_degree``; a box where none does is summed exactly, and so are
  its descendants and every point outside the lattice);
* gaussians that are negligible on the whole box (value, gradient and every Hessian
  component each under their share divided by the number of gaussians) are *dropped* there,
  their bounds added to the box's; gaussians narrower than the box (``1/sqrt(max(beta,
  gamma))`` below its side) and rationals closer in their own metric than an index-far
  isotropic source can be (``B + C u^2 + D v^2 < max(C, D) (2 ring h)^2``, an elongated
  source is narrow across its long axis even far away) are *deferred*: kept near, so they
  are interpolated on smaller boxes, or summed exactly at the leaves.

Where a point is evaluated.  From its top box down, a point stops at the first box with at most
``stop_sources`` near sources, or at a leaf.  Regions with few sources, where a BVP iterate may
stray, are served by large boxes.  The rule depends on the point alone, never on which boxes
happen to be built (evaluations are deterministic), nor on the derivatives asked for: a value is
the value of the same function whose gradient and Hessian are returned.  (Serving values alone
from larger boxes, as tried, is within the bounds but not consistent with the derivatives to the
last bits, and measured on the 2000-threat bench field it turned the planner to a local optimum
13 % worse in three configurations of four; with one rule for all orders all gave the optimum.)

The bound.  For an own source the distance to the box is at least ``2 ring h`` (``h`` the
box's half-side), so ``f_i`` is analytic in each coordinate on a complex disc about every real
point of the box:

* ``f = A Q^-N``, ``Q = B + C u^2 + D v^2`` (``u = x - x_i``, ``v = y - y_i``; every rational
  model): as a function of complex ``u`` at real ``v``, ``Q = C (u - i s)(u + i s)`` with
  ``s^2 = (B + D v^2) / C``, so on the disc of radius ``theta d`` about real ``u_0``
  (``d^2 = u_0^2 + s^2 = Q_0 / C``, ``0 < theta < 1``) ``|Q| >= (1 - theta)^2 Q_0`` and ``Q``
  stays off the branch cut ``(-inf, 0]``; Cauchy's estimate gives
  ``|d^k Q^-M / du^k| <= k! (1 - theta)^-2M theta^-k Q_0^-M (C / Q_0)^(k/2)``, taken at
  ``theta = k / (k + 2M)``.  ``d/dv`` and ``d^2/dv^2`` of ``f`` are sums of such terms
  (``M = N + 1, N + 2``) with coefficients bounded on the box.
* ``f = alpha exp(-beta u^2) exp(-gamma v^2)`` (gaussian): separable;
  ``|d^k exp(-beta u^2)/du^k| <= k! r^-k max_{|z - u_0| <= r} exp(-beta Re z^2)`` for any
  ``r > 0`` (the least over four radii is taken), and the ``v`` factor's derivatives up to
  order 2 are bounded directly.

Summed over the own sources these bound ``sup |d^k_x d^l_y G|`` on the box (``k = p+1 ..
p+3``, ``l = 0 .. 2``, and with ``x``, ``y`` swapped).  The 1D interpolation error is ``e = g w``
with ``g(x) = G[x_0 .. x_p, x]`` (``|g^(j)| <= j! sup |G^(p+1+j)| / (p+1+j)!``, Hermite-Genocchi)
and ``w = 2^-p h^(p+1) T_{p+1}(x/h)`` (``|w| <= 2^-p h^(p+1)``, ``|w'| <= 2^-p h^p (p+1)^2``,
``|w''| <= 2^-p h^(p-1) (p+1)^2 ((p+1)^2 - 1) / 3``, Markov), which bounds ``e``, ``e'`` and
``e''``.  In 2D ``G - I_x I_y G = (G - I_x G) + I_x (G - I_y G)``, and a derivative of order
``j`` of an interpolant in ``x`` is at most ``Lambda_p (p^2 / h)^j`` times its data (Lebesgue
constant ``Lambda_p <= 1 + (2/pi) log(p+1)``, Rivlin; then Markov's inequality); the smaller of
the two orders of splitting is kept.  A box's bounds are its parent's plus its own plus its
dropped gaussians'; each level gets ``1 / (2 levels)`` of the tolerance for its interpolation
and as much for its dropped gaussians, so every box's bounds on ``|f~ - f|``, on each gradient
component and each Hessian component are at most ``eps``, ``eps / length_m`` and
``eps / length_m^2``, ``eps = rtol * max_i peak(f_i)`` (defaults ``1e-10`` and 10 m).  This
bounds the approximation, not floating-point rounding (the exact sum rounds too, at about
``1e-16`` of ``sum_i |f_i|`` per addition).

Continuity.  Inside a box the field is the near sum plus a polynomial: smooth.  Across a box
edge (or where a point's box changes level) the near set and the interpolant change, so value,
gradient and Hessian jump, by at most the sum of the two boxes' bounds: ``2e-10`` of the peak
rate at the defaults, far below the BVP's tolerances, about the exact sum's own rounding.

Points ``(2, n)`` metres, rates per second, gradients ``(2, n)``, Hessians ``(2, 2, n)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .chebyshev_bounds import (
    box_error_bounds,
    chebyshev_basis,
    chebyshev_nodes,
    chebyshev_transform,
    gaussian_derivative_bounds,
    rational_derivative_bounds,
)

__all__ = ["FarFieldOptions", "FarField"]

# Points per chunk times near sources (or coefficients) per point.
_CHUNK_ELEMENTS = 1 << 16


@dataclass(frozen=True, slots=True, kw_only=True)
class FarFieldOptions:
    """How :class:`FarField` splits and bounds the field.

    ``rtol``: the value tolerance as a fraction of the largest source peak rate;
    ``length_m``: the gradient and Hessian tolerances are ``eps / length_m`` and
    ``eps / length_m^2`` (metres); ``box_m``: the box side (metres), ``None`` for a side that
    puts about ``near_sources`` sources in a box's near region; ``ring``: boxes of near
    sources around a box on each side; ``max_degree``: the largest Chebyshev degree tried;
    ``margin``: the lattice covers the sources' bounding box widened by this fraction of its
    size on each side (points beyond are summed exactly); ``stop_sources``: a point is
    evaluated on the largest box around it with at most this many near sources, the smallest
    boxes being of side ``box_m``.
    """

    rtol: float = 1e-10
    length_m: float = 10.0
    box_m: float | None = None
    ring: int = 2
    near_sources: float = 24.0
    max_degree: int = 30
    margin: float = 4.0
    stop_sources: float = 64.0

    def __post_init__(self) -> None:
        for name in ("rtol", "length_m", "near_sources", "margin", "stop_sources"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"far_field: {name}: must be finite and > 0, got {v!r}")
        if self.box_m is not None and not (math.isfinite(self.box_m) and self.box_m > 0.0):
            raise ValueError(f"far_field: box_m: must be finite and > 0, got {self.box_m!r}")
        if not 1 <= self.ring <= 8:
            raise ValueError(f"far_field: ring: must be in 1 .. 8, got {self.ring!r}")
        if not 2 <= self.max_degree <= 60:
            raise ValueError(f"far_field: max_degree: must be in 2 .. 60, got {self.max_degree!r}")


# --------------------------------------------------------------------------- exact sums


def radial_sums(x: NDArray, y: NDArray, gauss: NDArray, rational: NDArray, order: int, unit_power: bool = False):
    """``(f, (fx, fy), (fxx, fxy, fyy))`` of the sources at points ``x``, ``y`` ``(n,)``.

    ``gauss`` ``(5, Mg)`` rows ``x_i, y_i, alpha, beta, gamma``; ``rational`` ``(7, Mr)`` rows
    ``x_i, y_i, A, B, C, D, N`` (``A / (B + C dx^2 + D dy^2)^N``).  Each source's parameters are
    either ``(M,)`` (every point sees every source) or ``(n, K)`` (each point its own ``K``
    sources); the sums run over the last axis.  Entries of orders above ``order`` are ``None``.
    """
    n = x.shape[0]
    f = np.zeros(n)
    g = [np.zeros(n), np.zeros(n)] if order >= 1 else None
    h = [np.zeros(n), np.zeros(n), np.zeros(n)] if order >= 2 else None

    def dot(u: NDArray, v: NDArray) -> NDArray:  # sum over the last axis of u * v, in one pass
        return np.einsum("...k,...k->...", u, np.broadcast_to(v, u.shape))

    if gauss.shape[-1]:
        xi, yi, a, c, d = gauss
        dx = x[:, None] - xi
        dy = y[:, None] - yi
        cdx = c * dx
        ddy = d * dy
        e = cdx * dx
        e += ddy * dy
        np.negative(e, out=e)
        np.exp(e, out=e)
        e *= a  # alpha exp(-(beta dx^2 + gamma dy^2)); df/dx = -2 beta dx e, d2f/dx2 = (4 (beta dx)^2 - 2 beta) e
        f += e.sum(-1)
        if g is not None:
            g[0] -= 2.0 * dot(e, cdx)
            g[1] -= 2.0 * dot(e, ddy)
            if h is not None:
                ex = e * cdx
                h[0] += 4.0 * dot(ex, cdx) - 2.0 * dot(e, c)
                h[1] += 4.0 * dot(ex, ddy)
                h[2] += 4.0 * dot(e * ddy, ddy) - 2.0 * dot(e, d)
    if rational.shape[-1]:
        xi, yi, a, b, c, d, p = rational
        dx = x[:, None] - xi
        dy = y[:, None] - yi
        cdx = c * dx
        ddy = d * dy
        q = cdx * dx
        q += ddy * dy
        q += b
        inv = np.reciprocal(q)
        w = a * (inv if unit_power else np.power(q, -p))
        f += w.sum(-1)
        if g is not None:
            # With r = N w / q: df/dx = -2 C dx r, d2f/dx2 = 4 (N + 1) (C dx)^2 r / q - 2 C r,
            # d2f/dxdy = 4 (N + 1) C dx D dy r / q.
            r = w * inv
            if not unit_power:
                r *= p
            g[0] -= 2.0 * dot(r, cdx)
            g[1] -= 2.0 * dot(r, ddy)
            if h is not None:
                t = r * inv
                t *= 2.0 if unit_power else p + 1.0
                tx = t * cdx
                h[0] += 4.0 * dot(tx, cdx) - 2.0 * dot(r, c)
                h[1] += 4.0 * dot(tx, ddy)
                h[2] += 4.0 * dot(t * ddy, ddy) - 2.0 * dot(r, d)
    return f, g, h


def _node_values(x: NDArray, y: NDArray, gauss: NDArray, rational: NDArray) -> NDArray[np.float64]:
    """The sources' rates at points ``x``, ``y`` ``(n,)``, every point seeing every source (matrix products)."""
    f = np.zeros(x.shape[0])
    if gauss.shape[1]:
        xi, yi, a, c, d = gauss
        e = np.square(x[:, None] - xi) * c
        e += np.square(y[:, None] - yi) * d
        np.negative(e, out=e)
        np.exp(e, out=e)
        f += e @ a
    if rational.shape[1]:
        xi, yi, a, b, c, d, p = rational
        q = np.square(x[:, None] - xi) * c
        q += np.square(y[:, None] - yi) * d
        q += b
        w = np.reciprocal(q) if np.all(p == 1.0) else np.power(q, -p)
        f += w @ a
    return f


# --------------------------------------------------------------------------- the field


class _Level:
    """One level of the box hierarchy: boxes of side ``side`` on an ``nx`` x ``ny`` lattice.

    Per box: ``status`` (0 not built, 1 interpolated, 2 exact), ``degree``, ``bounds`` ``(3,)``,
    ``count`` of near gaussians and rationals, ``slot``; per slot (built boxes only, in order
    of building): ``coef`` ``(cap, cap)`` and the near sources' parameters ``par[0]``
    ``(5, slots, K)`` (gaussians) and ``par[1]`` ``(7, slots, K)`` (rationals), padded with a
    zero-amplitude source (``pad``).
    """

    __slots__ = ("bounds", "coef", "count", "degree", "nx", "ny", "par", "side", "slot", "src_i", "src_j",
                 "status", "tabled", "used")

    _PADS = (np.array([0.0, 0.0, 0.0, 1.0, 1.0]), np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]))

    def __init__(self, side: float, nx: int, ny: int, sx: NDArray, sy: NDArray, x0: float, y0: float, cap: int) -> None:
        self.side, self.nx, self.ny = side, nx, ny
        self.src_i = np.floor((sx - x0) / side).astype(np.int64)
        self.src_j = np.floor((sy - y0) / side).astype(np.int64)
        nb = nx * ny
        self.status = np.zeros(nb, dtype=np.int8)
        self.degree = np.zeros(nb, dtype=np.int64)
        self.bounds = np.zeros((nb, 3))
        self.count = np.zeros((2, nb), dtype=np.int64)
        self.slot = np.full(nb, -1, dtype=np.int64)
        self.tabled = np.zeros(nb, dtype=bool)
        self.used = 0
        self.coef = np.zeros((16, cap, cap))
        self.par = [self._padded(kind, 16, 1) for kind in range(2)]

    def _padded(self, kind: int, rows: int, width: int) -> NDArray[np.float64]:
        pad = self._PADS[kind]
        return np.broadcast_to(pad[:, None, None], (pad.size, rows, width)).copy()

    def take_slot(self, b: int) -> int:
        """A new slot for box ``b`` (the per-slot arrays doubled when full)."""
        if self.used == self.coef.shape[0]:
            rows = 2 * self.used
            coef = np.zeros((rows, *self.coef.shape[1:]))
            coef[: self.used] = self.coef
            self.coef = coef
            for kind in range(2):
                table = self._padded(kind, rows, self.par[kind].shape[2])
                table[:, : self.used] = self.par[kind]
                self.par[kind] = table
        self.slot[b] = self.used
        self.used += 1
        return self.used - 1

    def set_near(self, b: int, gauss: NDArray[np.float64], rational: NDArray[np.float64]) -> None:
        """Box ``b``'s near sources: gaussian ``(5, kg)`` and rational ``(7, kr)`` parameter columns."""
        s = self.slot[b] if self.slot[b] >= 0 else self.take_slot(b)
        for kind, cols in enumerate((gauss, rational)):
            table = self.par[kind]
            k = cols.shape[1]
            if k > table.shape[2]:
                grown = self._padded(kind, table.shape[1], max(k, 2 * table.shape[2]))
                grown[:, :, : table.shape[2]] = table
                self.par[kind] = table = grown
            table[:, s, :k] = cols
            self.count[kind, b] = k
        self.tabled[b] = True


class FarField:
    """The radial sources' field by exact near sums and bounded Chebyshev far fields (module docstring).

    ``gauss`` ``(5, Mg)`` and ``rational`` ``(7, Mr)``: the parameter tables of
    :class:`~gcsplan.threats.ThreatField`.  Boxes are built the first time a point falls in
    them (the object caches them; evaluations are otherwise pure).
    """

    __slots__ = (
        "_eps",
        "_g",
        "_is_gauss",
        "_levels",
        "_near",
        "_r",
        "_routes",
        "_transforms",
        "_unit_power",
        "_width",
        "_x0",
        "_y0",
        "options",
    )

    def __init__(self, gauss: NDArray[np.float64], rational: NDArray[np.float64], options: FarFieldOptions | None = None) -> None:
        self.options = options or FarFieldOptions()
        o = self.options
        self._g = np.asarray(gauss, dtype=float).reshape(5, -1)
        self._r = np.asarray(rational, dtype=float).reshape(7, -1)
        mg, mr = self._g.shape[1], self._r.shape[1]
        if mg + mr == 0:
            raise ValueError("far_field: sources: the field has no radial source")
        sx = np.concatenate((self._g[0], self._r[0]))
        sy = np.concatenate((self._g[1], self._r[1]))
        self._is_gauss = np.arange(mg + mr) < mg
        self._unit_power = bool(np.all(self._r[6] == 1.0))
        lo_x, hi_x, lo_y, hi_y = sx.min(), sx.max(), sy.min(), sy.max()
        span = max(hi_x - lo_x, hi_y - lo_y, 1.0)
        if o.box_m is None:
            density = (mg + mr) / max((hi_x - lo_x) * (hi_y - lo_y), 0.01 * span * span)
            side = math.sqrt(o.near_sources / (density * (2 * o.ring + 1) ** 2))
        else:
            side = float(o.box_m)
        width = span * (1.0 + 2.0 * o.margin)
        # Levels: leaf boxes of side ``side``, each level up doubling it, the top about half the sources' span.
        depth = max(0, math.ceil(math.log2(max(span / (2.0 * side), 1.0))))
        top = side * 2**depth
        n_top = max(1, math.ceil(width / top))
        self._x0 = 0.5 * (lo_x + hi_x) - 0.5 * n_top * top
        self._y0 = 0.5 * (lo_y + hi_y) - 0.5 * n_top * top
        cap = o.max_degree + 1
        self._levels = [
            _Level(top / 2**lev, n_top * 2**lev, n_top * 2**lev, sx, sy, self._x0, self._y0, cap)
            for lev in range(depth + 1)
        ]
        # Per leaf box, the (level, box) its points are evaluated on; -2: not yet known.
        nl = self._levels[-1].nx * self._levels[-1].ny
        self._routes = (np.full(nl, -2, dtype=np.int64), np.full(nl, -2, dtype=np.int64))
        # The near sources of the built boxes, for their children and for tabling.
        self._near: dict[tuple[int, int], NDArray[np.bool_]] = {}
        # A gaussian is interpolated only on boxes no wider than its narrowest width (metres): on wider
        # ones its interpolant needs degrees beyond ``max_degree``.
        self._width = np.concatenate((1.0 / np.sqrt(np.maximum(self._g[3], self._g[4])), np.full(mr, np.inf)))
        peaks = np.concatenate((self._g[2], self._r[2] / self._r[3] ** self._r[6]))
        self._eps = o.rtol * float(peaks.max())
        self._transforms: dict[int, NDArray[np.float64]] = {}

    @property
    def leaf_side_m(self) -> float:
        """The side of the smallest boxes (metres)."""
        return self._levels[-1].side

    @property
    def levels(self) -> int:
        """The number of box levels."""
        return len(self._levels)

    def built(self) -> tuple[tuple[int, int, float], ...]:
        """Per level: ``(boxes built, boxes kept exact, mean degree of the interpolated)``."""
        out = []
        for lev in self._levels:
            ok = lev.status == 1
            out.append((int((lev.status > 0).sum()), int((lev.status == 2).sum()), float(lev.degree[ok].mean()) if ok.any() else 0.0))
        return tuple(out)

    # -- lattice

    def _box_of(self, level: int, x: NDArray, y: NDArray) -> NDArray[np.int64]:
        lev = self._levels[level]
        i = np.floor((x - self._x0) / lev.side)
        j = np.floor((y - self._y0) / lev.side)
        inside = (i >= 0) & (i < lev.nx) & (j >= 0) & (j < lev.ny)
        return np.where(inside, i * lev.ny + j, -1).astype(np.int64)

    def _centre(self, lev: _Level, b: int) -> tuple[float, float]:
        i, j = divmod(b, lev.ny)
        return self._x0 + (i + 0.5) * lev.side, self._y0 + (j + 0.5) * lev.side

    def _near_mask(self, lev: _Level, b: int) -> NDArray[np.bool_]:
        i, j = divmod(b, lev.ny)
        return (np.abs(lev.src_i - i) <= self.options.ring) & (np.abs(lev.src_j - j) <= self.options.ring)

    # -- building a box

    def _derivative_bounds(self, xc: float, yc: float, h: float, sel: NDArray[np.bool_], k: NDArray) -> tuple[NDArray, NDArray]:
        """``(dx, dy)`` each ``(3, len(k))``: ``sup |d^k_x d^l_y G|`` over the box (``G``: the sum of the
        sources ``sel``), and the same with ``x`` and ``y`` swapped."""
        mg = self._g.shape[1]
        g = self._g[:, sel[:mg]]
        r = self._r[:, sel[mg:]]
        out = []
        for swap in (False, True):
            acc = np.zeros((3, k.size))
            if g.shape[1]:
                uu, vv = (g[1] - yc, g[0] - xc) if swap else (g[0] - xc, g[1] - yc)
                bu, bv = (g[4], g[3]) if swap else (g[3], g[4])
                acc += gaussian_derivative_bounds(k, np.maximum(np.abs(uu) - h, 0.0), np.maximum(np.abs(vv) - h, 0.0),
                                                   np.abs(vv) + h, g[2], bu, bv)
            if r.shape[1]:
                uu, vv = (r[1] - yc, r[0] - xc) if swap else (r[0] - xc, r[1] - yc)
                cu, cv = (r[5], r[4]) if swap else (r[4], r[5])
                acc += rational_derivative_bounds(k, np.maximum(np.abs(uu) - h, 0.0), np.maximum(np.abs(vv) - h, 0.0),
                                                   np.abs(vv) + h, r[2], r[3], cu, cv, r[6])
            out.append(acc)
        return out[0], out[1]

    def _build(self, level: int, b: int) -> None:
        """Build box ``b`` of level ``level`` (and its ancestors): its degree, coefficients and bounds."""
        o = self.options
        lev = self._levels[level]
        parent = None
        if level > 0:
            up = self._levels[level - 1]
            i, j = divmod(b, lev.ny)
            pb = (i // 2) * up.ny + j // 2
            if up.status[pb] == 0:
                self._build(level - 1, pb)
            if up.status[pb] == 2:
                lev.status[b] = 2
                return
            parent = (up, pb)
        xc, yc = self._centre(lev, b)
        h = 0.5 * lev.side
        # Each level's interpolation and each level's dropped gaussians get an equal share of the tolerance.
        share = 0.5 / len(self._levels)
        tol = np.array([self._eps, self._eps / o.length_m, self._eps / o.length_m**2]) * share
        index_near = self._near_mask(lev, b)
        cand = (self._near[(level - 1, parent[1])] & ~index_near) if parent else ~index_near
        # Gaussians: dropped where negligible on the whole box, kept near where too narrow for it.
        dropped_bounds = np.zeros(3)
        deferred = np.zeros_like(cand)
        gs = cand & self._is_gauss
        if gs.any():
            sel = np.flatnonzero(gs)
            v, drop = self._gaussian_drop(sel, xc, yc, h, tol / max(1, self._g.shape[1]))
            dropped_bounds = v[:, drop].sum(axis=1)
            cand[sel[drop]] = False
            deferred[sel[~drop & (self._width[sel] < 2.0 * h)]] = True
            cand &= ~deferred
        # Rationals: kept near where, in their own metric, they are closer than an index-far
        # isotropic source can be (2 ring h): an elongated source is narrow across its long axis
        # even far away, and its interpolant would need degrees beyond ``max_degree``.
        rs = np.flatnonzero(cand & ~self._is_gauss)
        if rs.size:
            x, y, _, bb, c, d, _ = self._r[:, rs - self._g.shape[1]]
            u_min = np.maximum(np.abs(x - xc) - h, 0.0)
            v_min = np.maximum(np.abs(y - yc) - h, 0.0)
            close = (bb + c * u_min * u_min + d * v_min * v_min) < np.maximum(c, d) * (2.0 * o.ring * h) ** 2
            deferred[rs[close]] = True
            cand[rs[close]] = False
        own = cand
        near = index_near | deferred
        self._near[(level, b)] = near
        mg = self._g.shape[1]
        lev.count[0, b] = int(near[:mg].sum())
        lev.count[1, b] = int(near[mg:].sum())
        p_min = 0 if parent is None else int(parent[0].degree[parent[1]])
        inherited = (np.zeros(3) if parent is None else parent[0].bounds[parent[1]]) + dropped_bounds
        chosen, own_bounds = p_min, np.zeros(3)
        if own.any():
            chosen = -1
            p_lo = max(p_min, 2)
            while chosen < 0 and p_lo <= o.max_degree:
                # Derivative bounds of orders p + 1 .. p + 3 for a window of degrees p_lo .. p_lo + 5.
                p_hi = min(p_lo + 5, o.max_degree)
                k = np.arange(p_lo + 1, p_hi + 4)
                dx, dy = self._derivative_bounds(xc, yc, h, own, k)
                for p in range(p_lo, p_hi + 1):
                    e = np.array(box_error_bounds(dx[:, p - p_lo: p - p_lo + 3], dy[:, p - p_lo: p - p_lo + 3], p, h))
                    if np.all(e <= tol):
                        chosen, own_bounds = p, e
                        break
                p_lo = p_hi + 1
            if chosen < 0:
                lev.status[b] = 2
                return
        p = chosen
        lev.degree[b] = p
        lev.bounds[b] = inherited + own_bounds
        lev.status[b] = 1
        if p == 0 and parent is None and not own.any():
            lev.take_slot(b)  # no far source at all: the zero polynomial
            return
        t = chebyshev_nodes(p)
        xs, ys = xc + h * t, yc + h * t
        vals = np.zeros((p + 1, p + 1))
        if own.any():
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            mg = self._g.shape[1]
            vals += _node_values(gx.ravel(), gy.ravel(), self._g[:, own[:mg]], self._r[:, own[mg:]]).reshape(p + 1, p + 1)
        if parent is not None:
            up, pb = parent
            q = int(up.degree[pb]) + 1
            pxc, pyc = self._centre(up, pb)
            ph = 0.5 * up.side
            tx = chebyshev_basis((xs - pxc) / ph, q, 0)[0]
            ty = chebyshev_basis((ys - pyc) / ph, q, 0)[0]
            vals += tx @ up.coef[up.slot[pb], :q, :q] @ ty.T
        w = self._transforms.get(p)
        if w is None:
            w = self._transforms[p] = chebyshev_transform(p)
        slot = lev.take_slot(b)  # (may grow lev.coef)
        lev.coef[slot, : p + 1, : p + 1] = w @ vals @ w.T

    def _gaussian_drop(self, sel: NDArray[np.int64], xc: float, yc: float, h: float, tol: NDArray) -> tuple[NDArray, NDArray[np.bool_]]:
        """Bounds ``(3, len(sel))`` of the gaussians ``sel`` on the box (value, gradient, Hessian
        components), and whether each is at most ``tol`` ``(3,)`` (then it is dropped there)."""
        x, y, a, bt, gm = self._g[:, sel]
        u = np.abs(x - xc)
        v = np.abs(y - yc)
        u_min, v_min, u_max, v_max = np.maximum(u - h, 0.0), np.maximum(v - h, 0.0), u + h, v + h
        val = a * np.exp(-(bt * u_min * u_min + gm * v_min * v_min))
        grad = val * np.maximum(2.0 * bt * u_max, 2.0 * gm * v_max)
        hess = val * np.maximum(np.maximum(4.0 * bt * bt * u_max * u_max + 2.0 * bt, 4.0 * gm * gm * v_max * v_max + 2.0 * gm),
                                4.0 * bt * gm * u_max * v_max)
        out = np.stack((val, grad, hess))
        return out, np.all(out <= tol[:, None], axis=0)

    def _ensure(self, level: int, boxes: NDArray[np.int64]) -> None:
        lev = self._levels[level]
        touched = np.unique(boxes[boxes >= 0])
        for b in touched[lev.status[touched] == 0]:
            self._build(level, int(b))

    # -- evaluation

    def _locate(self, x: NDArray, y: NDArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(level, box)`` ``(n,)`` each: the box a point is evaluated on (building it), or level -1.

        From the top, a point goes down to a child box until its box has at most
        ``stop_sources`` near sources or is a leaf, so
        that regions with few sources (beyond the sources, where a BVP iterate may stray) are
        served by large boxes.  Level -1: outside the lattice, or in a box kept exact.  The
        route depends on the point's leaf alone and is kept per leaf.
        """
        n = x.shape[0]
        last = len(self._levels) - 1
        leaf = self._box_of(last, x, y)
        level = np.full(n, -1, dtype=np.int64)
        box = np.full(n, -1, dtype=np.int64)
        inside = np.flatnonzero(leaf >= 0)
        route_level, route_box = self._routes
        lb = leaf[inside]
        unknown = route_level[lb] == -2
        if unknown.any():
            new = inside[unknown]
            lv_new, b_new = self._descend(x[new], y[new])
            route_level[leaf[new]] = lv_new
            route_box[leaf[new]] = b_new
        level[inside] = route_level[lb]
        box[inside] = route_box[lb]
        return level, box

    def _descend(self, x: NDArray, y: NDArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """:meth:`_locate`'s descent for points inside the lattice."""
        n = x.shape[0]
        stop = self.options.stop_sources
        level = np.full(n, -1, dtype=np.int64)
        box = np.full(n, -1, dtype=np.int64)
        pending = np.arange(n)
        last = len(self._levels) - 1
        for lv, lev in enumerate(self._levels):
            if pending.size == 0:
                break
            bx = self._box_of(lv, x[pending], y[pending])
            self._ensure(lv, bx)
            ok = lev.status[bx] == 1
            pending, bx = pending[ok], bx[ok]
            done = (lev.count[0, bx] + lev.count[1, bx] <= stop) | (lv == last)
            level[pending[done]] = lv
            box[pending[done]] = bx[done]
            pending = pending[~done]
        return level, box

    def error_bounds(self, xy_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """The proven bounds ``(3, n)`` (value, any gradient component, any Hessian component) at ``xy_m`` ``(2, n)``.

        0 where the field is summed exactly (outside the lattice, or a box kept exact);
        building the boxes the points fall in.
        """
        level, box = self._locate(xy_m[0], xy_m[1])
        out = np.zeros((3, box.size))
        for lv in np.unique(level[level >= 0]):
            at = level == lv
            out[:, at] = self._levels[lv].bounds[box[at]].T
        return out

    def evaluate(self, x: NDArray, y: NDArray, order: int):
        """``(handled, f, grad, hess)`` at points ``x``, ``y`` ``(n,)``.

        ``handled`` ``(n,)`` bool: the points this object evaluated (the others, outside the
        lattice or in a box kept exact, are left to the exact sum); ``f`` ``(n,)``, ``grad``
        ``(2, n)`` or ``None``, ``hess`` ``(2, 2, n)`` or ``None``, zero at the points not handled.
        """
        n = x.shape[0]
        level, box = self._locate(x, y)
        handled = level >= 0
        f = np.zeros(n)
        grad = np.zeros((2, n)) if order >= 1 else None
        hess = np.zeros((2, 2, n)) if order >= 2 else None
        for lv in np.unique(level[handled]):
            idx = np.flatnonzero(level == lv)
            self._evaluate_level(int(lv), idx, box[idx], x, y, order, f, grad, hess)
        return handled, f, grad, hess

    def _evaluate_level(self, lv: int, idx: NDArray[np.int64], bsel: NDArray[np.int64], x: NDArray, y: NDArray,
                        order: int, f: NDArray, grad: NDArray | None, hess: NDArray | None) -> None:
        """Near sums plus interpolants at the points ``idx`` on boxes ``bsel`` of level ``lv``, into ``f``, ``grad``, ``hess``."""
        lev = self._levels[lv]
        used = np.unique(bsel)
        mg = self._g.shape[1]
        for b in used[~lev.tabled[used]]:
            # The near sources' parameters, tabled the first time the box serves a point.
            near = self._near[(lv, int(b))]
            lev.set_near(int(b), self._g[:, near[:mg]], self._r[:, near[mg:]])
        par_g, par_r = lev.par  # (after the tabling, which may grow them)
        kg = int(lev.count[0, used].max())
        kr = int(lev.count[1, used].max())
        size = int(lev.degree[used].max()) + 1
        step = max(1, _CHUNK_ELEMENTS // max(1, kg + kr, size * size // 8))
        for lo in range(0, idx.size, step):
            sel = idx[lo: lo + step]
            bs = bsel[lo: lo + step]
            xs, ys = x[sel], y[sel]
            slots = lev.slot[bs]
            gp = par_g[:, slots, :kg]
            rp = par_r[:, slots, :kr]
            fn, gn, hn = radial_sums(xs, ys, gp, rp, order, self._unit_power)
            ff, gf, hf = self._far_values(lev, xs, ys, bs, size, order)
            f[sel] = fn + ff
            if grad is not None and gn is not None and gf is not None:
                grad[0, sel] = gn[0] + gf[0]
                grad[1, sel] = gn[1] + gf[1]
            if hess is not None and hn is not None and hf is not None:
                hess[0, 0, sel] = hn[0] + hf[0]
                hess[0, 1, sel] = hess[1, 0, sel] = hn[1] + hf[1]
                hess[1, 1, sel] = hn[2] + hf[2]

    def _far_values(self, leaf: _Level, x: NDArray, y: NDArray, boxes: NDArray[np.int64], size: int, order: int):
        i, j = boxes // leaf.ny, boxes % leaf.ny
        h = 0.5 * leaf.side
        tx = (x - (self._x0 + (i + 0.5) * leaf.side)) / h
        ty = (y - (self._y0 + (j + 0.5) * leaf.side)) / h
        both = chebyshev_basis(np.concatenate((tx, ty)), size, order)
        m = tx.shape[0]
        bx = [v[:m] for v in both]
        by = [v[m:] for v in both]
        c = leaf.coef[leaf.slot[boxes], :size, :size]
        a0 = np.einsum("njk,nk->nj", c, by[0])
        f = np.einsum("nj,nj->n", bx[0], a0)
        if order == 0:
            return f, None, None
        a1 = np.einsum("njk,nk->nj", c, by[1])
        g = [np.einsum("nj,nj->n", bx[1], a0) / h, np.einsum("nj,nj->n", bx[0], a1) / h]
        if order == 1:
            return f, g, None
        a2 = np.einsum("njk,nk->nj", c, by[2])
        hh = h * h
        return f, g, [np.einsum("nj,nj->n", bx[2], a0) / hh, np.einsum("nj,nj->n", bx[1], a1) / hh,
                      np.einsum("nj,nj->n", bx[0], a2) / hh]
