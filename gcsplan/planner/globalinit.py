"""Global initialisation of the BVP: grid geodesics of the metric ``(f + λ)|dx|`` and homotopy classes.

The BVP (20)-(23) finds local optima only.  The line integral ``∫ f dl`` is the length of the path
in the metric ``f |dx|``; a fixed-length optimum is a geodesic of ``(f + λ)|dx|`` where
``λ = H`` is the length multiplier of (19) (see :mod:`gcsplan.planner.bvp`).  A shortest path on
a 16-connected grid graph (scipy's Dijkstra) with edge weights ``∫ (f + λ) dl`` therefore gives the
global basin, and bisection on ``λ >= 0`` gives the length-constrained variant (the bound
``Ṽ <= V2 T2`` is typically active).  Candidates in other homotopy classes (passing on the
other side of a strong threat) come from the same graph with the edges that cross a cut (a ray
from the threat centre, perpendicular to AB, to the box edge) removed.

Points are ``(2, n)`` arrays in metres; boxes are ``(x_min, x_max, y_min, y_max)`` in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..errors import PlanningError
from ..threats import ThreatField

__all__ = [
    "GridGraph",
    "GridPath",
    "reachable_box",
    "build_grid_graph",
    "grid_shortest_path",
    "length_constrained_grid_path",
    "winding_signature",
    "strong_threat_centres",
    "cut_edges",
    "homotopy_grid_paths",
]

Box = tuple[float, float, float, float]

# 16-connected neighbourhood (one direction of each undirected edge).
# The longest too-long grid path kept as a class seed, in multiples of the length bound.
_OVERLONG = 1.1

_OFFSETS = ((1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2))


def reachable_box(start_m: NDArray[np.float64], goal_m: NDArray[np.float64], max_length_m: float) -> Box:
    """Bounding box of the ellipse ``{P : |PA| + |PB| <= L}`` holding every path of length ``<= L``."""
    a, b = np.asarray(start_m, float), np.asarray(goal_m, float)
    c = 0.5 * (a + b)
    d = float(np.hypot(*(b - a)))
    semi_major = 0.5 * max_length_m
    semi_minor = math.sqrt(max(semi_major**2 - (0.5 * d) ** 2, 0.0))
    cos, sin = (b - a) / d
    ex = math.hypot(semi_major * cos, semi_minor * sin)
    ey = math.hypot(semi_major * sin, semi_minor * cos)
    return (c[0] - ex, c[0] + ex, c[1] - ey, c[1] + ey)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GridGraph:
    """A 16-connected grid graph over ``box`` with per-edge length and mean hazard rate.

    ``x`` ``(nx,)``, ``y`` ``(ny,)`` node coordinates (metres); node ``k = i * ny + j`` is
    ``(x[i], y[j])``; ``tails``, ``heads`` ``(E,)`` node indices; ``lengths_m`` ``(E,)``;
    ``mean_rate`` ``(E,)`` the Simpson mean of f along the edge (per second); ``tail_xy_m``,
    ``head_xy_m`` ``(2, E)`` the edges' end points (metres, ``node_xy`` of ``tails`` and ``heads``,
    kept for the homotopy cuts).  Read-only arrays.
    """

    box: Box
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    tails: NDArray[np.int64]
    heads: NDArray[np.int64]
    lengths_m: NDArray[np.float64]
    mean_rate: NDArray[np.float64]
    tail_xy_m: NDArray[np.float64]
    head_xy_m: NDArray[np.float64]

    @property
    def node_count(self) -> int:
        return self.x.size * self.y.size

    def node_xy(self, k: NDArray[np.int64]) -> NDArray[np.float64]:
        """Coordinates ``(2, n)`` of nodes ``k`` ``(n,)``."""
        k = np.asarray(k)
        return np.vstack((self.x[k // self.y.size], self.y[k % self.y.size]))

    def nearest_node(self, p_m: NDArray[np.float64]) -> int:
        i = int(np.clip(np.rint((p_m[0] - self.x[0]) / (self.x[1] - self.x[0])), 0, self.x.size - 1))
        j = int(np.clip(np.rint((p_m[1] - self.y[0]) / (self.y[1] - self.y[0])), 0, self.y.size - 1))
        return i * self.y.size + j


def build_grid_graph(field: ThreatField, box: Box, cells: int) -> GridGraph:
    """The grid graph over ``box`` with about ``cells`` square cells along its longer side."""
    x0, x1, y0, y1 = box
    h = max(x1 - x0, y1 - y0) / cells
    nx = max(3, math.ceil((x1 - x0) / h) + 1)
    ny = max(3, math.ceil((y1 - y0) / h) + 1)
    x = np.linspace(x0, x1, nx)
    y = np.linspace(y0, y1, ny)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    tails, heads = [], []
    for di, dj in _OFFSETS:
        ok = (ii + di < nx) & (jj + dj >= 0) & (jj + dj < ny)
        tails.append((ii * ny + jj)[ok])
        heads.append(((ii + di) * ny + jj + dj)[ok])
    t = np.concatenate(tails)
    hd = np.concatenate(heads)
    node_f = field.value(np.vstack((np.repeat(x, ny), np.tile(y, nx))))
    pt = np.vstack((x[t // ny], y[t % ny]))
    ph = np.vstack((x[hd // ny], y[hd % ny]))
    mid_f = field.value(0.5 * (pt + ph))
    mean_rate = (node_f[t] + 4.0 * mid_f + node_f[hd]) / 6.0
    lengths = np.hypot(*(ph - pt))
    for a in (x, y, t, hd, lengths, mean_rate, pt, ph):
        a.setflags(write=False)
    return GridGraph(box=box, x=x, y=y, tails=t, heads=hd, lengths_m=lengths, mean_rate=mean_rate,
                     tail_xy_m=pt, head_xy_m=ph)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GridPath:
    """A grid shortest path from A to B: ``path_m`` ``(2, m)`` metres, its length (m), its line
    integral ``∫ f dl`` on the grid (hazard·m) and the multiplier ``λ`` (per second) it was found with."""

    path_m: NDArray[np.float64]
    length_m: float
    line_integral: float
    multiplier_per_s: float


class _Pattern:
    """The sparse pattern of ``graph`` with each edge in both directions, built once for every cut.

    ``indptr`` ``(n + 1,)``, ``indices`` ``(2E,)``: the CSR structure (columns sorted in each
    row); ``rows`` ``(2E,)`` the row of each stored entry; ``order`` ``(2E,)`` the doubled edge
    (``e`` or ``E + e`` for edge ``e`` reversed) each stored entry is; ``lengths`` and
    ``rate_lengths`` ``(2E,)`` per doubled edge (m, hazard·m).
    """

    def __init__(self, graph: GridGraph):
        t, h = graph.tails, graph.heads
        n = graph.node_count
        # Stored entry k of the CSR matrix is doubled edge ``order[k]`` (the data are 1-based ids).
        ids = np.arange(1, 2 * t.size + 1, dtype=float)
        matrix = csr_matrix((ids, (np.concatenate((t, h)), np.concatenate((h, t)))), shape=(n, n))
        self.n = n
        self.indptr, self.indices = matrix.indptr, matrix.indices
        self.order = matrix.data.astype(np.int64) - 1
        self.rows = np.repeat(np.arange(n, dtype=self.indices.dtype), np.diff(self.indptr))
        self.lengths = np.tile(graph.lengths_m, 2)
        self.rate_lengths = np.tile(graph.lengths_m * graph.mean_rate, 2)


class _Search:
    """Dijkstra over ``graph`` minus ``blocked`` edges, the sparse pattern built once for every ``λ``
    (``pattern``: the graph's full pattern when the caller has it, else built here)."""

    def __init__(self, graph: GridGraph, start_m: NDArray[np.float64], goal_m: NDArray[np.float64],
                 blocked: NDArray[np.bool_] | None, pattern: _Pattern | None = None):
        full = _Pattern(graph) if pattern is None else pattern
        self.graph = graph
        self.start_m, self.goal_m = np.asarray(start_m, float), np.asarray(goal_m, float)
        if blocked is None:
            order, indices, indptr = full.order, full.indices, full.indptr
        else:
            # The full pattern's entries minus the blocked edges' (both directions), in the same order.
            kept = ~np.concatenate((blocked, blocked))[full.order]
            order, indices = full.order[kept], full.indices[kept]
            indptr = np.concatenate(([0], np.cumsum(np.bincount(full.rows[kept], minlength=full.n))))
            indptr = indptr.astype(full.indptr.dtype)
        self.matrix = csr_matrix((np.zeros(order.size), indices, indptr), shape=(full.n, full.n))
        # Per stored entry, in the matrix's order: each λ's weights are then one multiply-add.
        self.lengths, self.rate_lengths = full.lengths[order], full.rate_lengths[order]
        self.src, self.dst = graph.nearest_node(self.start_m), graph.nearest_node(self.goal_m)

    def path(self, multiplier: float) -> GridPath | None:
        return self.path_and_cost(multiplier)[0]

    def path_and_cost(self, multiplier: float) -> tuple[GridPath | None, float, float]:
        """The geodesic at ``multiplier`` (``None``: B unreachable), its length along the grid (m,
        from node A' to node B') and its grid cost ``∫ (f + multiplier) dl`` there."""
        # Written in place (the same sums: rate_lengths + multiplier * lengths).
        data = self.matrix.data
        np.multiply(self.lengths, multiplier, out=data)
        data += self.rate_lengths
        # scipy-stubs type ``indices`` as an N-d array only; a scalar index (scipy documents
        # "array_like or int") gives 1-d distances and predecessors.
        dist, pred = dijkstra(self.matrix, indices=self.src, return_predecessors=True)  # type: ignore[call-overload]
        cost = float(dist[self.dst])
        if not math.isfinite(cost):
            return None, math.inf, cost
        nodes = [self.dst]
        while nodes[-1] != self.src:
            nodes.append(int(pred[nodes[-1]]))
        xy = self.graph.node_xy(np.array(nodes[::-1]))
        graph_length = float(np.hypot(*np.diff(xy, axis=1)).sum())
        integral = cost - multiplier * graph_length
        xy[:, 0] = self.start_m
        xy[:, -1] = self.goal_m
        xy.setflags(write=False)
        length = float(np.hypot(*np.diff(xy, axis=1)).sum())
        grid_path = GridPath(path_m=xy, length_m=length, line_integral=max(integral, 0.0), multiplier_per_s=multiplier)
        return grid_path, graph_length, cost


def grid_shortest_path(
    graph: GridGraph, start_m: NDArray[np.float64], goal_m: NDArray[np.float64], multiplier: float,
    blocked: NDArray[np.bool_] | None = None,
) -> GridPath | None:
    """Dijkstra shortest path for weights ``∫ (f + multiplier) dl``; ``None`` if B is unreachable.

    The end nodes are the grid nodes nearest to A and B, replaced by A and B themselves.
    ``blocked`` ``(E,)`` removes edges (homotopy cuts).
    """
    return _Search(graph, start_m, goal_m, blocked).path(multiplier)


def length_constrained_grid_path(
    graph: GridGraph, start_m: NDArray[np.float64], goal_m: NDArray[np.float64], max_length_m: float,
    blocked: NDArray[np.bool_] | None = None, iterations: int = 8, multiplier_hint: float | None = None,
) -> GridPath | None:
    """The grid geodesic of ``(f + λ)|dx|`` with the least ``λ >= 0`` whose length is ``<= max_length_m``.

    Lagrangian relaxation of the length-constrained problem: ``λ = 0`` if the free optimum is
    short enough, else a bracket ``[lo, hi]`` (a too-long path at ``lo``, starting at ``λ = 0``;
    a short enough one at ``hi``) narrowed in ``iterations`` steps.  ``hi`` starts at
    ``multiplier_hint`` (per second; e.g. the ``λ`` of a neighbouring homotopy class), else at
    ``1e-2`` times the largest edge rate, and grows by factors of 2 (4 without a hint) while its
    path is too long.  Each step tries the ``λ`` where the two paths' costs ``I + λ L`` (grid
    integral ``I``, grid length ``L``) are equal, the geometric mean when that is not inside the
    bracket; it stops there when no path is cheaper at that ``λ``: the two paths are then
    neighbours on the grid's lower envelope and that ``λ`` is exact.  Returns the shortest path
    found if no ``λ`` meets the bound (grid too coarse for it).
    """
    return _bracketed_grid_paths(graph, start_m, goal_m, max_length_m, blocked, iterations, multiplier_hint)[0]


def _bracketed_grid_paths(
    graph: GridGraph, start_m: NDArray[np.float64], goal_m: NDArray[np.float64], max_length_m: float,
    blocked: NDArray[np.bool_] | None, iterations: int, multiplier_hint: float | None,
    pattern: _Pattern | None = None, give_up_above: float = math.inf,
) -> tuple[GridPath | None, GridPath | None]:
    """:func:`length_constrained_grid_path` and the path at the largest ``λ`` tried that was too long.

    The second (``None`` when ``λ = 0`` meets the bound) matters where the relaxation has a
    duality gap: as ``λ`` crosses the bracket the geodesic jumps from a class whose paths are
    all too long on the grid to a shorter, costlier class, and the too-long one may hold the
    optimum of the bounded problem (measured: a 10-threat field whose optimum, 1836 hazard·m at
    the 30 km bound, lies in the too-long class; the shorter class's best is 1984).
    ``(None, None)`` when the ``λ = 0`` geodesic's line integral exceeds ``give_up_above``
    (hazard·m): every path of the graph, so the bounded one too, has at least that integral; and
    when a too-long geodesic's does: the line integral of the geodesic grows with ``λ`` (for
    ``λ₁ < λ₂`` optimality at both gives ``L₁ >= L₂`` and ``I₂ >= I₁ + λ₁ (L₁ - L₂) >= I₁``), and
    the bounded path's ``λ`` lies above that one's.
    """
    search = _Search(graph, start_m, goal_m, blocked, pattern)
    free, free_graph_length, free_cost = search.path_and_cost(0.0)
    if free is not None and free.line_integral > give_up_above:
        return None, None
    if free is None or free.length_m <= max_length_m:
        return free, None

    def path(multiplier: float) -> tuple[GridPath, tuple[float, float]]:
        # B was reached at λ = 0, so it is reachable at every λ unless a weight overflows.
        p, graph_length, cost = search.path_and_cost(multiplier)
        if p is None:
            raise PlanningError(
                f"planner: the grid search's path costs overflow a double at the length multiplier"
                f" {multiplier:.3g} /s (peak mean rate {float(np.max(graph.mean_rate)):.3g} /s on the grid):"
                " the threat rates are too large")
        # The line (grid length, ∫ f dl on the grid) of this path's cost as a function of λ.
        return p, (graph_length, cost - multiplier * graph_length)

    over, over_line = free, (free_graph_length, free_cost)
    hint = multiplier_hint if multiplier_hint is not None and math.isfinite(multiplier_hint) and multiplier_hint > 0.0 else None
    factor = 2.0 if hint is not None else 4.0
    lo = 0.0
    hi = float(hint) if hint is not None else 1e-2 * max(float(np.max(graph.mean_rate)), 1e-300)
    best, best_line = path(hi)
    if best.length_m > max_length_m:
        for _ in range(40):
            lo, hi, over, over_line = hi, hi * factor, best, best_line
            if over.line_integral > give_up_above:
                return None, None
            best, best_line = path(hi)
            if best.length_m <= max_length_m:
                break
        else:
            return best, over
    for _ in range(iterations):
        # The λ where the too-long path's cost line meets the short one's (a Newton step on the
        # concave dual): if no path is cheaper there, the two are neighbours on the lower envelope
        # and that λ is the least one at which a short enough path is a geodesic.
        (long_l, long_i), (short_l, short_i) = over_line, best_line
        cross = (short_i - long_i) / (long_l - short_l) if long_l > short_l else math.nan
        # Else the geometric mean: sqrt(lo) sqrt(hi), not sqrt(lo hi), which overflows for rates above ~1e154 /s.
        geometric = math.sqrt(lo) * math.sqrt(hi) if lo > 0.0 else 0.5 * hi
        mid = cross if lo < cross < hi else geometric
        p, line = path(mid)
        if mid == cross and line[1] + mid * line[0] >= (short_i + mid * short_l) * (1.0 - 1e-12):
            return replace(best, multiplier_per_s=mid), over
        if p.length_m <= max_length_m:
            hi, best, best_line = mid, p, line
        else:
            lo, over, over_line = mid, p, line
            if over.line_integral > give_up_above:
                return None, None
    return best, over


def winding_signature(path_m: NDArray[np.float64], points_m: NDArray[np.float64]) -> tuple[int, ...]:
    """Homotopy signature of a path A -> B relative to ``points_m`` ``(2, K)``: one int per point.

    The path is closed by a detour far to the left of AB (B, B + R n, A + R n, A with ``n`` the
    left normal and R large); entry k is the winding number of that loop about point k
    (1: the point lies to the left of the path, 0: to its right, other values: loops).
    """
    a, b = path_m[:, 0], path_m[:, -1]
    d = b - a
    n = np.array([-d[1], d[0]]) / float(np.hypot(*d))
    span = np.ptp(np.hstack((path_m, points_m)), axis=1).max() + float(np.hypot(*d))
    r = 100.0 * span
    loop = np.hstack((path_m, (b + r * n)[:, None], (a + r * n)[:, None], a[:, None]))
    rel = loop[:, None, :] - points_m[:, :, None]  # (2, K, m)
    ang = np.arctan2(rel[1], rel[0])
    turn = np.diff(ang, axis=1)
    turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
    return tuple(int(v) for v in np.rint(turn.sum(axis=1) / (2.0 * np.pi)))


def strong_threat_centres(
    field: ThreatField, box: Box, max_count: int, merge_distance_m: float,
    start_m: NDArray[np.float64] | None = None, goal_m: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Centres ``(2, K)`` of the sources inside ``box`` that obstruct the route most.

    With ``start_m`` and ``goal_m`` a source's weight is its own line integral along the
    segment AB and along the two edges of the box's bounding triangle through its centre
    (how much it costs to fly past it closely), else its peak rate.  Sources closer than
    ``merge_distance_m`` to a heavier one are merged into it (one cut per cluster), and sources
    weighing less than 5 % of the heaviest are ignored.
    """
    if len(field) == 0 or max_count <= 0:
        return np.zeros((2, 0))
    c = field.centres_m
    inside = (c[0] >= box[0]) & (c[0] <= box[1]) & (c[1] >= box[2]) & (c[1] <= box[3])
    weight = np.zeros(c.shape[1])
    t = np.linspace(0.0, 1.0, 65)
    for k, src in enumerate(field.sources):
        if not inside[k]:
            continue
        one = ThreatField((src,))
        if start_m is None or goal_m is None:
            weight[k] = one.value(c[:, k : k + 1])[0]
            continue
        a, b = np.asarray(start_m, float), np.asarray(goal_m, float)
        # The cheaper of AB itself and the detour A -> centre -> B: how much it is in the way.
        seg = a[:, None] + (b - a)[:, None] * t
        straight = one.value(seg).mean() * float(np.hypot(*(b - a)))
        weight[k] = straight
    order = [int(k) for k in np.argsort(-weight) if inside[k] and weight[k] > 0.0]
    chosen: list[int] = []
    for k in order:
        if weight[k] < 0.05 * weight[order[0]]:
            break
        if all(np.hypot(*(c[:, k] - c[:, j])) > merge_distance_m for j in chosen):
            chosen.append(k)
        if len(chosen) == max_count:
            break
    return c[:, chosen].reshape(2, -1)


def cut_edges(graph: GridGraph, origin_m: NDArray[np.float64], direction: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Edges ``(E,)`` that cross the ray from ``origin_m`` along ``direction`` to the box edge."""
    span = max(graph.box[1] - graph.box[0], graph.box[3] - graph.box[2])
    p = np.asarray(origin_m, float)
    q = p + 4.0 * span * np.asarray(direction, float) / float(np.hypot(*direction))
    a, b = graph.tail_xy_m, graph.head_xy_m

    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    o1 = orient(p[:, None], q[:, None], a)
    o2 = orient(p[:, None], q[:, None], b)
    o3 = orient(a, b, p[:, None])
    o4 = orient(a, b, q[:, None])
    return (o1 * o2 <= 0.0) & (o3 * o4 <= 0.0)


def homotopy_grid_paths(
    graph: GridGraph, start_m: NDArray[np.float64], goal_m: NDArray[np.float64], max_length_m: float,
    centres_m: NDArray[np.float64], iterations: int = 6, forced_iterations: int = 3, drop_above: float = math.inf,
) -> tuple[tuple[GridPath, tuple[int, ...]], ...]:
    """Length-constrained grid paths, one per distinct homotopy class, best (grid cost) first.

    The unconstrained-class path, then for each of the ``2^K`` choices of sides of the ``K``
    centres in ``centres_m`` ``(2, K)`` the path forced to those sides by cuts (a ray from each
    centre, perpendicular to AB, on the side the path must not pass); each with its
    :func:`winding_signature` about ``centres_m``.  Paths longer than ``max_length_m`` (a
    class the bound does not admit on this grid) are left out, but for one: the free class's
    path just above the bound where the ``λ`` search jumped to another class (a duality gap,
    see :func:`_bracketed_grid_paths`), last, when it is at most ``_OVERLONG`` times the bound.  ``iterations`` and
    ``forced_iterations``: the most narrowing steps on ``λ`` (:func:`length_constrained_grid_path`)
    of the free class and of the forced ones (measured on the seed's example and on 10- and
    100-threat fields: 8 and 5 bisection steps found the same classes and optima with 25 % more
    Dijkstra runs).  A forced class's bracket is ``[0, λ of the free class]`` when that ``λ``'s
    path is short enough.  ``drop_above``: a forced class whose cheapest path (``λ = 0``) has a
    line integral above ``drop_above`` times the free class's bounded one is left out after that
    one search (its bounded path costs at least as much; the planner drops classes above
    ``class_cost_ratio`` times the best).  The seed's grid stage: 28 Dijkstra searches instead of 67.
    """
    d = np.asarray(goal_m, float) - np.asarray(start_m, float)
    normal = np.array([-d[1], d[0]])
    found: dict[tuple[int, ...], GridPath] = {}
    pattern = _Pattern(graph)
    first, over = _bracketed_grid_paths(graph, start_m, goal_m, max_length_m, None, iterations, None, pattern)
    trials = [first]
    # The forced classes start their λ search at the free class's λ, with fewer bisection steps:
    # the BVP meets the bound exactly, the grid only has to find the class's basin.
    hint = trials[0].multiplier_per_s if trials[0] is not None else None
    admissible = first is not None and first.length_m <= max_length_m * (1.0 + 1e-9)
    give_up = drop_above * first.line_integral if first is not None and admissible else math.inf
    k = centres_m.shape[1]
    cuts = [[cut_edges(graph, centres_m[:, i], sign * normal) for sign in (1.0, -1.0)] for i in range(k)]
    for choice in range(2**k if k else 0):
        blocked = np.zeros(graph.tails.size, bool)
        for i in range(k):
            blocked |= cuts[i][(choice >> i) & 1]
        # A start or goal sitting on a cut disconnects them: that class is left out.
        trials.append(_bracketed_grid_paths(graph, start_m, goal_m, max_length_m, blocked, forced_iterations, hint,
                                            pattern, give_up)[0])
    for p in trials:
        if p is None or p.length_m > max_length_m * (1.0 + 1e-9):
            continue
        sig = winding_signature(p.path_m, centres_m)
        cost = p.line_integral + p.multiplier_per_s * p.length_m
        old = found.get(sig)
        if old is None or cost < old.line_integral + old.multiplier_per_s * old.length_m:
            found[sig] = p
    ranked = [(p, sig) for sig, p in sorted(found.items(), key=lambda kv: kv[1].line_integral)]
    if over is not None and over.length_m <= _OVERLONG * max_length_m:
        # The free class's too-long path where the relaxation jumped classes (_bracketed_grid_paths),
        # for the BVP to shorten to the bound.  Its signature may be an admissible path's: the
        # difference can lie at a threat that has no cut.
        ranked.append((over, winding_signature(over.path_m, centres_m)))
    return tuple(ranked)
