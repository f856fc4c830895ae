"""An independent reference for the risk-optimal 2D path: the global minimum of ``∫ f dl``.

This module checks the planner and must never import :mod:`gcsplan.planner`; it uses only the
threat field (:class:`gcsplan.threats.ThreatField`), numpy and scipy.

Problem.  Over the paths ``P`` from ``A`` to ``B`` with ``length(P) <= L`` (``L = None``: no bound,
but then the paths stay in a box, see below) minimise ``J(P) = ∫_P f dl``, the seed's ``Ṽ J^aux``
of eqs. (16)-(17): the paper's specified speed ``Ṽ`` is the path length, so the seed's best
``Ṽ J^aux`` over a range of ``Ṽ <= L`` is ``min J`` over lengths ``<= L``.

Method, in two independent stages.

1. Global: a shortest path on a 16-connected grid graph over a box (scipy's Dijkstra), with the
   weight of an edge ``e`` the Simpson value of ``∫_e (f + λ) dl``.  ``λ >= 0`` is a Lagrange
   multiplier of the length bound (Lagrangian relaxation), found by bisection until the grid path
   just meets ``L``; both paths of the final bracket are kept, because the relaxation has a duality
   gap where the optimum jumps between homotopy classes.  The same search runs in forced homotopy
   classes: for the ``homotopy_threats`` sources that obstruct the segment AB most, every
   assignment of sides (pass left or right of the source) is forced by deleting the grid edges that
   cross a ray from the source centre, perpendicular to AB, on the forbidden side.  A class is
   dropped as soon as a Lagrangian (dual) bound shows it cannot come within 5 % of the best path.
2. Local: every candidate is polished as a polyline of ``M`` equal segments with fixed ends, in
   the variables ``θ`` (segment headings).  The vertices are ``z_k = A + c Σ_{j<k} exp(iθ_j)`` with
   the complex factor ``c = (B - A) / Σ_j exp(iθ_j)``, so both ends are exact, the spacing is exactly
   uniform (segment length ``|c|``) and the length is ``M |c|``.  The objective is the line integral
   of the polyline itself (3-point Gauss-Legendre per segment, analytic gradient through the
   threat field's gradient); the length bound and the box are inequality constraints of an
   augmented Lagrangian minimised by L-BFGS-B, on a coarse-to-fine sequence of ``M``, met to
   ``1e-8 |AB|``.  The segment AB is always a candidate too.  All candidates are polished at the
   coarsest level (24 to 47 segments); those within 2 % of the best, less duplicates, go on to
   the finest.  A polished path may leave the class its start was forced into.

The returned ``line_integral`` is the integral of ``f`` along the returned polyline, an admissible
path: it is an upper bound of the continuum optimum, above it by ``O(1/M²)``.  The two finest levels
(``M`` and about ``M/2`` segments) give the Richardson estimate ``extrapolated_line_integral``.

The box.  Without a length bound the infimum need not be attained: for a field that decays like
``1/r²`` a path that runs far out and back costs less than any path near the threats.  Such
problems are posed in a box: with ``max_length_m=None`` the paths stay in ``box_m`` (default: the
bounding box of A, B and the source centres, padded by ``|AB|``), in both stages.  With a length
bound the box defaults to the bounding box of the ellipse ``|PA| + |PB| <= L`` and constrains
only when it is given.

Units: metres for points, lengths and boxes; ``f`` per second, so ``J`` and ``λ ·`` length carry
``f``'s unit times metres and ``λ`` carries ``f``'s unit.  Points are ``(2, n)`` arrays; a box is
``(x_min, x_max, y_min, y_max)``.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from gcsplan.threats import ThreatField

__all__ = ["ReferencePath", "reference_optimum", "line_integral_of_polyline", "polyline_length"]

Box = tuple[float, float, float, float]

# One direction of each undirected edge of the 16-connected neighbourhood, in grid steps.
_OFFSETS = ((1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2))
_GAUSS_POINTS = 3
# A class whose Lagrangian bound exceeds the best grid path by this factor is dropped.
_PRUNE_FACTOR = 1.05
# Candidates whose coarse polished value is within this factor of the best go to the finest level.
_KEEP_FACTOR = 1.02
_COARSEST_SEGMENTS = 24


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ReferencePath:
    """The reference optimum.

    ``path_m`` ``(2, n)``: the optimal polyline, ``n = polyline_points`` equally spaced vertices,
    ``path_m[:, 0] = A``, ``path_m[:, -1] = B``.  ``line_integral``: ``∫ f dl`` along it;
    ``length_m``: its length.  ``multiplier``: ``λ >= 0`` of the length bound (``-dJ/dL``; 0 when
    the bound is inactive).  ``extrapolated_line_integral``: the Richardson estimate of the continuum
    optimum from the two finest levels (``coarse_segments`` and ``n - 1`` segments, whose value is
    ``coarse_line_integral``).  ``grid_line_integral``, ``grid_multiplier``: the best admissible path
    of the global stage (on the grid) and its ``λ``.  ``winding_numbers``: per source, the winding
    number about its centre of the loop "path from A to B, then the segment from B back to A": +1
    if the path keeps the centre on its left and the segment AB keeps it on its right, -1 the
    other way round, 0 if both keep it on the same side (undefined if AB passes through the
    centre); it names the homotopy class.  ``candidate_line_integrals``:
    the coarse polished value of every candidate, ascending.  ``converged``/``message``: whether the
    final augmented Lagrangian met its tolerances, and why not.
    """

    path_m: NDArray[np.float64]
    line_integral: float
    length_m: float
    multiplier: float
    extrapolated_line_integral: float
    coarse_line_integral: float
    coarse_segments: int
    grid_line_integral: float
    grid_multiplier: float
    winding_numbers: tuple[int, ...]
    candidate_line_integrals: tuple[float, ...]
    max_length_m: float | None
    box_m: Box
    converged: bool
    message: str

    def __post_init__(self) -> None:
        path = np.array(self.path_m, dtype=float)
        path.setflags(write=False)
        object.__setattr__(self, "path_m", path)


# --------------------------------------------------------------------------- polyline integrals


@functools.cache
def _gauss_legendre(q: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Nodes and weights of the ``q``-point Gauss-Legendre rule on ``[0, 1]``."""
    t, w = np.polynomial.legendre.leggauss(q)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    t.setflags(write=False)
    w.setflags(write=False)
    return t, w


def polyline_length(path_m: ArrayLike) -> float:
    """Length in metres of the polyline ``path_m`` ``(2, n)``."""
    p = np.asarray(path_m, dtype=float)
    return float(np.hypot(*np.diff(p, axis=1)).sum())


def line_integral_of_polyline(field: ThreatField, path_m: ArrayLike, samples_per_segment: int = 8) -> float:
    """``∫ f dl`` along the polyline ``path_m`` ``(2, n)``, Gauss-Legendre with that many nodes per segment.

    The rule is exact for polynomials of degree ``2 samples_per_segment - 1`` along each segment.
    """
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 2 or p.shape[1] < 2:
        raise ValueError(f"path_m: expected shape (2, n) with n >= 2, got {p.shape}")
    if samples_per_segment < 1:
        raise ValueError(f"samples_per_segment: must be >= 1, got {samples_per_segment}")
    t, w = _gauss_legendre(samples_per_segment)
    d = np.diff(p, axis=1)
    x = p[:, :-1, None] + d[:, :, None] * t
    f = field.value(x.reshape(2, -1)).reshape(d.shape[1], t.size)
    return float(np.hypot(*d) @ (f @ w))


def _integral_and_gradient(field: ThreatField, p: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """``J`` of the polyline ``p`` ``(2, n)`` (3-point Gauss-Legendre) and ``dJ/dp`` ``(2, n)``."""
    t, w = _gauss_legendre(_GAUSS_POINTS)
    d = np.diff(p, axis=1)
    m = d.shape[1]
    ell = np.hypot(*d)
    x = p[:, :-1, None] + d[:, :, None] * t
    f, g = field.value_and_gradient(x.reshape(2, -1))
    f = f.reshape(m, t.size)
    g = g.reshape(2, m, t.size)
    mean_f = f @ w
    tau = d / ell
    gw = g * (w * ell[:, None])
    grad = np.zeros_like(p)
    grad[:, :-1] += (gw * (1.0 - t)).sum(axis=-1) - mean_f * tau
    grad[:, 1:] += (gw * t).sum(axis=-1) + mean_f * tau
    return float(ell @ mean_f), grad


# --------------------------------------------------------------------------- global stage: grid


@dataclass(frozen=True, slots=True, eq=False)
class _Grid:
    """A 16-connected grid graph: node coordinates ``(2, N)``, edge ends, lengths and f-costs ``(E,)``, A's and B's nodes."""

    nodes: NDArray[np.float64]
    src: NDArray[np.intp]
    dst: NDArray[np.intp]
    length: NDArray[np.float64]
    f_cost: NDArray[np.float64]
    i_start: int
    i_goal: int


def _build_grid(field: ThreatField, a: NDArray, b: NDArray, box: Box, cells: int, max_length: float | None) -> _Grid:
    x0, x1, y0, y1 = box
    cell = max(x1 - x0, y1 - y0) / cells
    nx = max(2, math.ceil((x1 - x0) / cell - 1e-9))
    ny = max(2, math.ceil((y1 - y0) / cell - 1e-9))
    # Field values on the half-step grid: nodes at even indices, edge midpoints at the others.
    hx = np.linspace(x0, x1, 2 * nx + 1)
    hy = np.linspace(y0, y1, 2 * ny + 1)
    hgx, hgy = np.meshgrid(hx, hy, indexing="ij")
    fh = field.value(np.stack([hgx.ravel(), hgy.ravel()])).reshape(hgx.shape)
    gx, gy = hgx[::2, ::2], hgy[::2, ::2]
    index = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    if max_length is None:
        alive = np.ones(index.shape, dtype=bool)
    else:
        margin = 3.0 * cell
        alive = np.hypot(gx - a[0], gy - a[1]) + np.hypot(gx - b[0], gy - b[1]) <= max_length + margin
    src, dst, length, f_cost = [], [], [], []
    for da, db in _OFFSETS:
        i0, i1 = max(0, -da), nx + 1 - max(0, da)
        j0, j1 = max(0, -db), ny + 1 - max(0, db)
        keep = alive[i0:i1, j0:j1] & alive[i0 + da : i1 + da, j0 + db : j1 + db]
        ii, jj = np.nonzero(keep)
        ii, jj = ii + i0, jj + j0
        ell = math.hypot(da * (hx[2] - hx[0]), db * (hy[2] - hy[0]))
        simpson = (fh[2 * ii, 2 * jj] + 4.0 * fh[2 * ii + da, 2 * jj + db] + fh[2 * ii + 2 * da, 2 * jj + 2 * db]) / 6.0
        src.append(index[ii, jj])
        dst.append(index[ii + da, jj + db])
        length.append(np.full(ii.size, ell))
        f_cost.append(simpson * ell)
    nodes = np.stack([gx.ravel(), gy.ravel()])

    def nearest(p):
        return int(index[round((p[0] - x0) / (hx[2] - hx[0])), round((p[1] - y0) / (hy[2] - hy[0]))])

    return _Grid(
        nodes=nodes,
        src=np.concatenate(src),
        dst=np.concatenate(dst),
        length=np.concatenate(length),
        f_cost=np.concatenate(f_cost),
        i_start=nearest(a),
        i_goal=nearest(b),
    )


def _ray_cut(grid: _Grid, centre: NDArray, direction: NDArray, reach: float) -> NDArray[np.bool_]:
    """Mask ``(E,)`` of the edges that touch the ray from ``centre`` along ``direction`` (length ``reach``)."""
    p = grid.nodes[:, grid.src]
    q = grid.nodes[:, grid.dst]
    r0 = centre[:, None]
    r1 = (centre + reach * direction)[:, None]

    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    o1 = orient(p, q, r0)
    o2 = orient(p, q, r1)
    o3 = orient(r0, r1, p)
    o4 = orient(r0, r1, q)
    return (o1 * o2 <= 0.0) & (o3 * o4 <= 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class _GridPath:
    path: NDArray[np.float64]  # (2, n), ends replaced by the exact A and B
    length: float
    cost: float  # line integral of f along path
    multiplier: float


class _Dual:
    """Shortest paths of one (possibly cut) grid graph, edges ``keep`` ``(E,)``, for given multipliers ``λ``.

    Edge weights are ``f_cost + (λ + floor) length``: the small ``floor > 0`` keeps every weight
    positive (scipy drops zero-weight edges) and breaks ties in favour of the shorter path.
    """

    def __init__(self, field, grid: _Grid, keep: NDArray[np.bool_], a, b, floor: float):
        self.field, self.grid, self.a, self.b = field, grid, a, b
        self.src, self.dst = grid.src[keep], grid.dst[keep]
        self.length, self.f_cost = grid.length[keep], grid.f_cost[keep]
        self.n = grid.nodes.shape[1]
        self.floor = floor

    def solve(self, lam: float, limit: float = np.inf):
        """``(path, dual value)`` of the grid shortest path for ``λ``; ``(None, inf)`` if B is beyond ``limit``."""
        w = self.f_cost + (lam + self.floor) * self.length
        graph = csr_matrix((w, (self.src, self.dst)), shape=(self.n, self.n))
        # one source as a sequence (the stubs take no scalar): rows (1, n) of distances and predecessors
        dists, preds = dijkstra(graph, directed=False, indices=[self.grid.i_start], return_predecessors=True, limit=limit)
        dist, pred = dists[0], preds[0]
        goal = self.grid.i_goal
        if not np.isfinite(dist[goal]):
            return None, np.inf
        chain = [goal]
        while chain[-1] != self.grid.i_start:
            chain.append(int(pred[chain[-1]]))
        path = self.grid.nodes[:, chain[::-1]].copy()
        path[:, 0], path[:, -1] = self.a, self.b
        return path, float(dist[goal])


def _lagrangian_search(dual: _Dual, max_length, bound: float, f_scale: float) -> list[_GridPath]:
    """Candidate grid paths of one class: the bracket of the bisection on ``λ`` that meets the bound.

    ``bound`` is the best admissible grid value found so far; the class is abandoned (``[]``)
    once its Lagrangian bound ``min_P J + λ (len - L)`` exceeds ``_PRUNE_FACTOR * bound``.
    """

    def at(lam):
        limit = np.inf
        if max_length is not None and np.isfinite(bound):
            limit = _PRUNE_FACTOR * bound + (lam + dual.floor) * max_length
        path, _value = dual.solve(lam, limit * (1.0 + 1e-9) + 1e-300)
        if path is None:
            return None
        length = polyline_length(path)
        return _GridPath(path, length, line_integral_of_polyline(dual.field, path), lam)

    free = at(0.0)
    if free is None:
        return []
    if max_length is None or free.length <= max_length:
        return [free]
    lo, hi = free, None
    lam = max(f_scale, 1e-12)
    for _ in range(60):
        cand = at(lam)
        if cand is None:
            return []
        if cand.length <= max_length:
            hi = cand
            break
        lo = cand
        lam *= 4.0
    if hi is None:
        return [lo]
    for _ in range(14):
        if hi.multiplier - lo.multiplier <= 1e-3 * hi.multiplier:
            break
        mid = 0.5 * (lo.multiplier + hi.multiplier) if lo.multiplier == 0.0 else math.sqrt(lo.multiplier * hi.multiplier)
        cand = at(mid)
        if cand is None:
            return []
        if cand.length <= max_length:
            hi = cand
        else:
            lo = cand
    return [hi, lo]


def _obstructing_sources(field: ThreatField, a, b, box: Box, max_length, k: int) -> list[int]:
    """Indices of the (at most ``k``) sources that obstruct the segment AB most, centres in reach."""
    if k <= 0 or len(field) == 0:
        return []
    seg = a[:, None] + (b - a)[:, None] * np.linspace(0.0, 1.0, 401)
    scores = []
    for i, s in enumerate(field.sources):
        c = np.array([s.x_m, s.y_m])
        inside = box[0] < c[0] < box[1] and box[2] < c[1] < box[3]
        if max_length is not None:
            inside = inside and np.hypot(*(c - a)) + np.hypot(*(c - b)) < max_length
        if inside:
            scores.append((line_integral_of_polyline(ThreatField((s,)), seg, 2), i))
    scores.sort(reverse=True)
    if not scores:
        return []
    top = scores[0][0]
    return [i for score, i in scores[:k] if score >= 0.05 * top]


# --------------------------------------------------------------------------- local stage: polyline


def _headings_to_path(theta, a: complex, d: complex):
    u = np.exp(1j * theta)
    q = np.concatenate(([0.0 + 0.0j], np.cumsum(u)))
    e = q[-1]
    c = d / e
    return a + c * q, u, q, e, c


def _headings_of(path: NDArray, m: int) -> NDArray[np.float64]:
    """Headings of ``m`` equal-arc-length chords of the polyline ``path`` ``(2, n)``."""
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(path, axis=1)))))
    keep = np.concatenate(([True], np.diff(s) > 0.0))
    s, path = s[keep], path[:, keep]
    si = np.linspace(0.0, s[-1], m + 1)
    x = np.interp(si, s, path[0])
    y = np.interp(si, s, path[1])
    return np.arctan2(np.diff(y), np.diff(x))


@dataclass(frozen=True, slots=True, eq=False)
class _Polished:
    theta: NDArray[np.float64]
    path: NDArray[np.float64]
    value: float
    length: float
    multiplier: float
    converged: bool
    message: str


@dataclass(frozen=True, slots=True, eq=False)
class _Constraints:
    """Data of the augmented Lagrangian: bound ``L`` (or None), length weight, box rows ``(2, 1)``, multipliers, ``ρ``."""

    max_length: float | None
    tie_break: float
    lo: NDArray[np.float64] | None
    hi: NDArray[np.float64] | None
    y_len: float
    y_box: NDArray[np.float64]
    rho: float


def _evaluate_headings(theta, a: complex, d: complex, con: _Constraints):
    """Vertices ``z`` (complex ``(M+1,)``), length, and the constraint values ``g_len``, ``g_box`` ``(4, M-1)``."""
    m = theta.size
    z, u, q, e, c = _headings_to_path(theta, a, d)
    length = m * abs(d) / abs(e)
    g_len = length - con.max_length if con.max_length is not None else -np.inf
    if con.lo is None:
        g_box = np.full((4, m - 1), -np.inf)
    else:
        xy = np.stack([z.real[1:-1], z.imag[1:-1]])
        g_box = np.concatenate([con.lo - xy, xy - con.hi])
    return z, u, q, e, c, length, g_len, g_box


def _augmented_lagrangian(theta, field: ThreatField, a: complex, d: complex, con: _Constraints):
    """``Φ(θ) = J + ε length + Σ ψ(g_i, y_i)`` and ``dΦ/dθ`` ``(M,)``, ``ψ(g, y) = (max(0, y + ρ g)² - y²) / (2ρ)``.

    ``ε = con.tie_break`` makes the shortest path win where ``J`` cannot tell paths apart (a zero
    field); it is ``1e-9`` of the mean field otherwise.

    With ``δJ = Re(conj(G_k) δz_k)`` (``G = dJ/dx + i dJ/dy``), ``z_k = A + c q_k`` and
    ``c = D / e``: ``dJ/dθ_j = Re(i u_j c (Σ_{k>j} conj(G_k) - Σ_k conj(G_k) q_k / e))``.
    """
    m = theta.size
    z, u, q, e, c, length, g_len, g_box = _evaluate_headings(theta, a, d, con)
    p = np.stack([z.real, z.imag])
    phi, grad = _integral_and_gradient(field, p)
    rho = con.rho
    phi += con.tie_break * length
    dlen = con.tie_break
    if con.max_length is not None:
        s = max(0.0, con.y_len + rho * g_len)
        phi += (s * s - con.y_len**2) / (2.0 * rho)
        dlen += s
    if con.lo is not None:
        s = np.maximum(0.0, con.y_box + rho * g_box)
        phi += float(((s * s - con.y_box**2) / (2.0 * rho)).sum())
        grad[:, 1:-1] += s[2:] - s[:2]
    gc = np.conj(grad[0] + 1j * grad[1])
    total = np.sum(gc * q)
    tail = np.cumsum(gc[1:][::-1])[::-1]
    dtheta = np.real(1j * u * c * (tail - total / e))
    if dlen:
        dtheta += dlen * (-m * abs(d) / abs(e) ** 3) * np.real(np.conj(e) * 1j * u)
    return phi, dtheta


def _polish(field, a, b, theta, max_length, box, multiplier, j_ref, tie_break) -> _Polished:
    """Minimise ``J`` over the equal-segment polylines with headings ``theta``, subject to the bound and box.

    An augmented Lagrangian (:func:`_augmented_lagrangian`) for the constraints
    ``length - L <= 0`` and, with a box, ``±(vertex - box edge) <= 0``, each inner problem by
    L-BFGS-B; the multipliers start from ``multiplier`` (length) and 0 (box).
    """
    m = theta.size
    za, d = complex(*a), complex(*(b - a))
    dist = abs(d)
    con = _Constraints(
        max_length=max_length,
        tie_break=tie_break,
        lo=None if box is None else np.array([[box[0]], [box[2]]]),
        hi=None if box is None else np.array([[box[1]], [box[3]]]),
        y_len=float(multiplier) if max_length is not None else 0.0,
        y_box=np.zeros((4, m - 1)),
        rho=100.0 * j_ref / dist**2,
    )
    tol = 1e-8 * dist
    converged, message, previous = False, "augmented Lagrangian: no convergence in 40 iterations", np.inf
    for _ in range(40):
        res = minimize(_augmented_lagrangian, theta, args=(field, za, d, con), jac=True, method="L-BFGS-B",
                       options={"maxiter": 20000, "maxcor": 30, "ftol": 1e-15, "gtol": 1e-13 * j_ref})
        theta = res.x
        *_, g_len, g_box = _evaluate_headings(theta, za, d, con)
        # Residual of the constraint with complementarity, max(g, -y/ρ): zero at a KKT point.
        residual = max(abs(max(g_len, -con.y_len / con.rho)),
                       float(np.max(np.abs(np.maximum(g_box, -con.y_box / con.rho)))))
        y_len = max(0.0, con.y_len + con.rho * g_len) if max_length is not None else 0.0
        y_box = np.maximum(0.0, con.y_box + con.rho * g_box) if box is not None else con.y_box
        rho = con.rho
        if residual > tol and residual > 0.25 * previous:
            rho = min(rho * 10.0, 1e8 * j_ref / dist**2)
        previous = residual
        con = _Constraints(max_length=max_length, tie_break=tie_break, lo=con.lo, hi=con.hi, y_len=y_len, y_box=y_box, rho=rho)
        if residual <= tol:
            converged, message = True, "converged"
            break
    z, *_rest, length, _g, _b = _evaluate_headings(theta, za, d, con)
    path = np.stack([z.real, z.imag])
    return _Polished(theta, path, line_integral_of_polyline(field, path), length, con.y_len, converged, message)


def _winding_number(path: NDArray, centre: NDArray) -> int:
    """Winding number about ``centre`` ``(2,)`` of ``path`` ``(2, n)`` closed by the segment back to its start."""
    z = (path[0] - centre[0]) + 1j * (path[1] - centre[1])
    z = np.concatenate([z, z[:1]])
    return round(float(np.angle(z[1:] / z[:-1]).sum()) / (2.0 * math.pi))


def _levels(segments: int) -> list[int]:
    levels = [segments]
    while levels[-1] >= 2 * _COARSEST_SEGMENTS:
        levels.append(levels[-1] // 2)
    return levels[::-1]


@contextlib.contextmanager
def _one_blas_thread():
    """Run the block with every loaded OpenBLAS on one thread, then restore its thread count.

    scipy's L-BFGS-B makes thousands of tiny BLAS calls; with more than one OpenBLAS thread on a
    busy machine each call can wait a scheduler slice for the other threads, and a polish that
    takes 1.5 s takes 30 s.  Where the libraries cannot be found (not Linux, another BLAS) this
    does nothing.
    """
    restore = []
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and ".so" in line})
    except OSError:
        paths = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in (("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                         ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                         ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get) and hasattr(lib, put):
                getattr(lib, put).argtypes = [ctypes.c_int]
                restore.append((getattr(lib, put), int(getattr(lib, get)())))
                getattr(lib, put)(1)
                break
    try:
        yield
    finally:
        for put, threads in restore:
            put(threads)


# --------------------------------------------------------------------------- entry point


def _default_box(field, a, b, max_length) -> Box:
    if max_length is not None:
        centre = 0.5 * (a + b)
        dist = float(np.hypot(*(b - a)))
        major = 0.5 * max_length
        minor = math.sqrt(max(major**2 - (0.5 * dist) ** 2, 0.0))
        cos, sin = (b - a) / dist
        ex = math.hypot(major * cos, minor * sin)
        ey = math.hypot(major * sin, minor * cos)
        return (centre[0] - ex, centre[0] + ex, centre[1] - ey, centre[1] + ey)
    pts = np.concatenate([np.stack([a, b], axis=1), field.centres_m], axis=1)
    pad = float(np.hypot(*(b - a)))
    return (pts[0].min() - pad, pts[0].max() + pad, pts[1].min() - pad, pts[1].max() + pad)


def reference_optimum(
    field: ThreatField,
    start_m: ArrayLike,
    goal_m: ArrayLike,
    max_length_m: float | None = None,
    *,
    box_m: Box | None = None,
    grid_cells: int = 400,
    polyline_points: int = 400,
    homotopy_threats: int = 3,
) -> ReferencePath:
    """The global minimum of ``∫ f dl`` from ``start_m`` to ``goal_m`` (``(2,)``, metres), length ``<= max_length_m``.

    ``box_m``: ``(x_min, x_max, y_min, y_max)`` in metres; see the module docstring for its defaults
    and when it constrains.  ``grid_cells``: cells along the longer side of the global stage's grid.
    ``polyline_points``: vertices of the returned polyline (``>= 3``).  ``homotopy_threats``: how many
    obstructing sources get forced homotopy classes (``2**k`` classes).
    """
    a = np.asarray(start_m, dtype=float)
    b = np.asarray(goal_m, dtype=float)
    for name, p in (("start_m", a), ("goal_m", b)):
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name}: expected 2 finite coordinates, got {p!r}")
    dist = float(np.hypot(*(b - a)))
    if dist == 0.0:
        raise ValueError("goal_m: must differ from start_m")
    if polyline_points < 3:
        raise ValueError(f"polyline_points: must be >= 3, got {polyline_points}")
    if grid_cells < 4:
        raise ValueError(f"grid_cells: must be >= 4, got {grid_cells}")
    if max_length_m is not None:
        max_length_m = float(max_length_m)
        if not max_length_m > dist * (1.0 + 1e-9):
            raise ValueError(f"max_length_m: must exceed |AB| = {dist!r}, got {max_length_m!r}")
    if box_m is not None:
        box = tuple(float(v) for v in box_m)
        if len(box) != 4 or not (box[0] < box[1] and box[2] < box[3]):
            raise ValueError(f"box_m: expected (x_min, x_max, y_min, y_max) with min < max, got {box_m!r}")
        for name, p in (("start_m", a), ("goal_m", b)):
            if not (box[0] <= p[0] <= box[1] and box[2] <= p[1] <= box[3]):
                raise ValueError(f"{name}: {p.tolist()} lies outside box_m {box}")
        grid_box = box
        if max_length_m is not None:
            e = _default_box(field, a, b, max_length_m)
            grid_box = (max(box[0], e[0]), min(box[1], e[1]), max(box[2], e[2]), min(box[3], e[3]))
    else:
        box = grid_box = _default_box(field, a, b, max_length_m)
    polish_box = box if box_m is not None or max_length_m is None else None
    with _one_blas_thread():
        candidates, floor = _global_stage(field, a, b, max_length_m, grid_box, grid_cells, homotopy_threats)
        return _local_stage(field, a, b, max_length_m, box, polish_box, candidates, floor, polyline_points - 1)


def _global_stage(field, a, b, max_length, grid_box, grid_cells, homotopy_threats) -> tuple[list[_GridPath], float]:
    """Candidate paths: the Lagrangian search without and with forced classes, and the segment AB.

    Also returns the tie-break length weight ``ε`` (see :func:`_augmented_lagrangian`).
    """
    dist = float(np.hypot(*(b - a)))
    grid = _build_grid(field, a, b, grid_box, grid_cells, max_length)
    f_scale = float(np.mean(grid.f_cost / grid.length))
    floor = 1e-9 * f_scale if f_scale > 0.0 else 1.0
    candidates: list[_GridPath] = []
    bound = np.inf

    def add(found):
        nonlocal bound
        for c in found:
            if any(c.path.shape == k.path.shape and np.array_equal(c.path, k.path) for k in candidates):
                continue
            candidates.append(c)
            if max_length is None or c.length <= max_length:
                bound = min(bound, c.cost)

    everything = np.ones(grid.src.size, dtype=bool)
    add(_lagrangian_search(_Dual(field, grid, everything, a, b, floor), max_length, bound, f_scale))
    sources = _obstructing_sources(field, a, b, grid_box, max_length, homotopy_threats)
    normal = np.array([-(b - a)[1], (b - a)[0]]) / dist
    reach = 2.0 * math.hypot(grid_box[1] - grid_box[0], grid_box[3] - grid_box[2])
    cuts = {(i, side): _ray_cut(grid, field.centres_m[:, i], -side * normal, reach) for i in sources for side in (1, -1)}
    for sides in itertools.product((1, -1), repeat=len(sources)):
        keep = everything.copy()
        for key in zip(sources, sides, strict=True):
            keep &= ~cuts[key]
        add(_lagrangian_search(_Dual(field, grid, keep, a, b, floor), max_length, bound, f_scale))
    segment = np.stack([a, b], axis=1)
    candidates.append(_GridPath(segment, dist, line_integral_of_polyline(field, segment), 0.0))
    return candidates, floor


def _local_stage(field, a, b, max_length, box, polish_box, candidates, floor, segments) -> ReferencePath:
    """Polish every candidate at the coarsest level, the best distinct ones up to ``segments``; pick the best."""
    dist = float(np.hypot(*(b - a)))
    levels = _levels(segments)
    j_ref = min(c.cost for c in candidates)
    if not j_ref > 1e-12 * dist:
        j_ref = dist  # a (nearly) zero field: any positive scale
    coarse = []
    for c in candidates:
        done = _polish(field, a, b, _headings_of(c.path, levels[0]), max_length, polish_box, c.multiplier, j_ref, floor)
        coarse.append((done.value, done))
    feasible = [item for item in coarse if max_length is None or item[1].length <= max_length * (1.0 + 1e-6)]
    pool = sorted(feasible or coarse, key=lambda item: item[0])
    finals: list[list[_Polished]] = []
    seen: list[NDArray[np.float64]] = []  # the paths kept, (2, n) each
    for value, done in pool:
        if value > _KEEP_FACTOR * pool[0][0] + 1e-12 * j_ref:
            break
        if any(np.abs(done.path - other).max() <= 1e-3 * dist for other in seen):
            continue  # the same local optimum from another start
        seen.append(done.path)
        history = [done]
        for m in levels[1:]:
            history.append(_polish(field, a, b, _headings_of(history[-1].path, m), max_length, polish_box,
                                   history[-1].multiplier, j_ref, floor))
        finals.append(history)
    history = min(finals, key=lambda h: h[-1].value)
    fine = history[-1]
    if len(history) >= 2:
        m_fine, m_coarse = levels[-1], levels[-2]
        coarse_value = history[-2].value
        extrapolated = (m_fine**2 * fine.value - m_coarse**2 * coarse_value) / (m_fine**2 - m_coarse**2)
    else:
        m_coarse, coarse_value, extrapolated = levels[-1], fine.value, fine.value
    admissible = [c for c in candidates if max_length is None or c.length <= max_length]
    best_grid = min(admissible or candidates, key=lambda c: c.cost)
    return ReferencePath(
        path_m=fine.path,
        line_integral=fine.value,
        length_m=fine.length,
        multiplier=fine.multiplier,
        extrapolated_line_integral=float(extrapolated),
        coarse_line_integral=coarse_value,
        coarse_segments=m_coarse,
        grid_line_integral=best_grid.cost,
        grid_multiplier=best_grid.multiplier,
        winding_numbers=tuple(_winding_number(fine.path, c) for c in field.centres_m.T),
        candidate_line_integrals=tuple(sorted(v for v, _ in coarse)),
        max_length_m=max_length,
        box_m=box,
        converged=fine.converged,
        message=fine.message,
    )
