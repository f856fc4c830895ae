"""A fast-marching baseline for the risk-optimal path: ``min ∫ (f + λ) dl`` on a grid, by scikit-fmm.

The optimal cost-to-go from A, ``T(p) = min_P ∫_P (f + λ) dl`` over paths from A to ``p`` inside a
box, is the viscosity solution of the eikonal equation ``|∇T| = f + λ``, ``T(A) = 0``: the travel
time for the speed ``1 / (f + λ)``.  scikit-fmm's ``travel_time`` solves it on a grid over the box
(first- or second-order upwind stencils); the box edges are walls, so this is the optimum over
paths that stay in the box, with no length bound (``λ = multiplier``, default 0, penalises length
instead).

The source is the circle of radius ``r0 = 1.5`` cells about A (scikit-fmm starts from a zero level
set).  Two values come out:

``line_integral`` (the one :func:`fmm_line_integral` returns)
    The path is traced back from B by steepest descent on ``T`` (midpoint rule, half-cell steps,
    bilinear ``∇T``) to the source circle, closed with a straight segment to A, and ``∫ f dl`` is
    integrated along it (Gauss-Legendre).  This is the cost of an actual path, so it is never below
    the true optimum in the box (for ``λ = 0``), and it is second-order in the error of the path.
``arrival_line_integral``
    ``T(B)`` (bilinear) ``+ (f(A) + λ) r0 - λ · traced length``: the eikonal's own value, with
    its ``O(h)`` (first order) or ``O(h log h)``-type (point source) error, of either sign.

Timings are wall-clock seconds (``time.perf_counter``) for everything from the field evaluation
on the grid to the integral along the traced path.

Units: metres for points, boxes ``(x_min, x_max, y_min, y_max)`` and lengths; ``f`` and ``λ`` per
second.  Point arrays are ``(2, n)``.

Run ``python bench/fmm_baseline.py`` for the figures against ``tests/reference_optimum.py``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import skfmm
from numpy.typing import ArrayLike, NDArray

from gcsplan.threats import GaussianThreat, RationalSmoothThreat, Threat, ThreatField

__all__ = [
    "FmmResult",
    "FmmConvergence",
    "fmm_solve",
    "fmm_line_integral",
    "fmm_cells_to_target",
    "FmmBounded",
    "fmm_bounded",
    "seed_field",
    "random_threat_field",
]

Box = tuple[float, float, float, float]

_SOURCE_RADIUS_CELLS = 1.5
_GL_T, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_T, _GL_W = 0.5 * (_GL_T + 1.0), 0.5 * _GL_W


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FmmResult:
    """One fast-marching solve.

    ``line_integral``: ``∫ f dl`` along the traced path ``path_m`` ``(2, n)`` (A first), of length
    ``length_m``; ``arrival_line_integral``: the same read from ``T(B)``.  ``cells``: cells along the
    longer side of the box, ``cell_m``: their size.  ``seconds``: the whole solve; ``fmm_seconds``:
    scikit-fmm alone.  ``traced``: whether the trace reached A; ``message`` says why not.
    """

    line_integral: float
    arrival_line_integral: float
    length_m: float
    path_m: NDArray[np.float64]
    multiplier: float
    cells: int
    cell_m: float
    seconds: float
    fmm_seconds: float
    traced: bool
    message: str


@dataclass(frozen=True, slots=True, kw_only=True)
class FmmConvergence:
    """Grid refinement until the traced value is within ``rtol`` of a target.

    ``cells``, ``seconds``, ``line_integral``: the first run that met it (``met``), else the last.
    ``total_seconds``: all runs.  ``history``: ``(cells, line_integral, arrival_line_integral,
    seconds)`` of every run.
    """

    cells: int
    seconds: float
    total_seconds: float
    line_integral: float
    target: float
    rtol: float
    met: bool
    history: tuple[tuple[int, float, float, float], ...]


def _polyline_integral(field: ThreatField, path: NDArray[np.float64]) -> float:
    d = np.diff(path, axis=1)
    x = path[:, :-1, None] + d[:, :, None] * _GL_T
    f = field.value(x.reshape(2, -1)).reshape(d.shape[1], _GL_T.size)
    return float(np.hypot(*d) @ (f @ _GL_W))


def _bilinear(values: NDArray, x0: float, y0: float, hx: float, hy: float, p: NDArray) -> NDArray:
    """Bilinear interpolation of ``values`` ``(k, nx+1, ny+1)`` (or ``(nx+1, ny+1)``) at the point ``p`` ``(2,)``."""
    nx, ny = values.shape[-2] - 1, values.shape[-1] - 1
    u = min(max((p[0] - x0) / hx, 0.0), nx)
    v = min(max((p[1] - y0) / hy, 0.0), ny)
    i = min(int(u), nx - 1)
    j = min(int(v), ny - 1)
    s, t = u - i, v - j
    return ((1 - s) * (1 - t) * values[..., i, j] + s * (1 - t) * values[..., i + 1, j]
            + (1 - s) * t * values[..., i, j + 1] + s * t * values[..., i + 1, j + 1])


def _trace(grad_t: NDArray, box: Box, hx: float, hy: float, a: NDArray, b: NDArray, stop_m: float):
    """Steepest descent on ``T`` from ``b`` to within ``stop_m`` of ``a``; returns ``(path A..B, traced, message)``."""
    x0, x1, y0, y1 = box
    step = 0.5 * min(hx, hy)
    budget = int(10.0 * (2.0 * (x1 - x0) + 2.0 * (y1 - y0)) / step)

    def direction(p):
        g = _bilinear(grad_t, x0, y0, hx, hy, p)
        norm = math.hypot(g[0], g[1])
        return None if norm == 0.0 else -g / norm

    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    points = [b.copy()]
    p = b.copy()
    for _ in range(budget):
        if math.hypot(*(p - a)) <= stop_m:
            points.append(a.copy())
            return np.array(points[::-1]).T, True, "traced"
        d1 = direction(p)
        if d1 is None:
            break
        mid = np.clip(p + 0.5 * step * d1, lo, hi)
        d2 = direction(mid)
        if d2 is None:
            break
        p = np.clip(p + step * d2, lo, hi)
        points.append(p.copy())
    points.append(a.copy())
    return np.array(points[::-1]).T, False, f"trace did not reach A in {budget} steps (stagnant gradient or a loop)"


def fmm_solve(
    field: ThreatField, start_m: ArrayLike, goal_m: ArrayLike, box_m: Box, cells: int, multiplier: float = 0.0, *,
    order: int = 2, grid_cache: dict | None = None,
) -> FmmResult:
    """The fast-marching optimum of ``∫ (f + multiplier) dl`` from ``start_m`` to ``goal_m`` (``(2,)``) in ``box_m``.

    ``cells``: cells along the longer side of the box (square-ish cells); ``order``: scikit-fmm's
    stencil order, 1 or 2.  ``grid_cache``: a dict kept between calls on the same field, box and
    grid (a search over ``multiplier``): f is evaluated on the grid once, and the calls after
    the first are timed without it.  See the module docstring for the two values returned.
    """
    t_start = time.perf_counter()
    a = np.asarray(start_m, dtype=float)
    b = np.asarray(goal_m, dtype=float)
    x0, x1, y0, y1 = (float(v) for v in box_m)
    if not (x0 < x1 and y0 < y1):
        raise ValueError(f"box_m: expected (x_min, x_max, y_min, y_max) with min < max, got {box_m!r}")
    for name, p in (("start_m", a), ("goal_m", b)):
        if p.shape != (2,) or not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            raise ValueError(f"{name}: must be a point (2,) inside box_m, got {p!r}")
    if cells < 8:
        raise ValueError(f"cells: must be >= 8, got {cells}")
    if multiplier < 0.0:
        raise ValueError(f"multiplier: must be >= 0, got {multiplier!r}")
    cell = max(x1 - x0, y1 - y0) / cells
    nx = max(8, round((x1 - x0) / cell))
    ny = max(8, round((y1 - y0) / cell))
    hx, hy = (x1 - x0) / nx, (y1 - y0) / ny
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1), indexing="ij")
    key = (id(field), (x0, x1, y0, y1), nx, ny)
    if grid_cache is not None and grid_cache.get("key") == key:
        rate = grid_cache["rate"]
    else:
        rate = field.value(np.stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        if grid_cache is not None:
            grid_cache.update(key=key, rate=rate)
    cost = rate + multiplier
    if not np.all(cost > 0.0):
        raise ValueError("field: f + multiplier must be > 0 on the whole grid for a finite speed 1/(f + multiplier)")
    radius = _SOURCE_RADIUS_CELLS * max(hx, hy)
    phi = np.hypot(gx - a[0], gy - a[1]) - radius
    t_fmm = time.perf_counter()
    arrival = np.asarray(skfmm.travel_time(phi, 1.0 / cost, dx=(hx, hy), order=order))
    fmm_seconds = time.perf_counter() - t_fmm
    grad_t = np.stack(np.gradient(arrival, hx, hy))
    path, traced, message = _trace(grad_t, (x0, x1, y0, y1), hx, hy, a, b, radius + 2.0 * max(hx, hy))
    length = float(np.hypot(*np.diff(path, axis=1)).sum())
    value = _polyline_integral(field, path)
    f_a = float(field.value(a[:, None])[0])
    arrival_value = float(_bilinear(arrival, x0, y0, hx, hy, b)) + (f_a + multiplier) * radius - multiplier * length
    return FmmResult(
        line_integral=value,
        arrival_line_integral=arrival_value,
        length_m=length,
        path_m=path,
        multiplier=float(multiplier),
        cells=int(cells),
        cell_m=max(hx, hy),
        seconds=time.perf_counter() - t_start,
        fmm_seconds=fmm_seconds,
        traced=traced,
        message=message,
    )


def fmm_line_integral(
    field: ThreatField, start_m: ArrayLike, goal_m: ArrayLike, box_m: Box, cells: int, multiplier: float = 0.0,
) -> tuple[float, float]:
    """``(∫ f dl along the traced FMM path, wall-clock seconds)``; see :func:`fmm_solve`."""
    result = fmm_solve(field, start_m, goal_m, box_m, cells, multiplier)
    return result.line_integral, result.seconds


def fmm_cells_to_target(
    field: ThreatField, start_m: ArrayLike, goal_m: ArrayLike, box_m: Box, target: float, *,
    rtol: float = 1e-3, cells: int = 50, max_cells: int = 3200, multiplier: float = 0.0,
) -> FmmConvergence:
    """Double ``cells`` from ``cells`` up to ``max_cells`` until the traced value is within ``rtol`` of ``target``."""
    history = []
    total = 0.0
    n = int(cells)
    while True:
        r = fmm_solve(field, start_m, goal_m, box_m, n, multiplier)
        total += r.seconds
        history.append((n, r.line_integral, r.arrival_line_integral, r.seconds))
        met = abs(r.line_integral - target) <= rtol * abs(target)
        if met or 2 * n > max_cells:
            return FmmConvergence(cells=n, seconds=r.seconds, total_seconds=total, line_integral=r.line_integral,
                                  target=float(target), rtol=rtol, met=met, history=tuple(history))
        n *= 2


@dataclass(frozen=True, slots=True, kw_only=True)
class FmmBounded:
    """The best traced path of length ``<= max_length_m`` found by a search on ``λ`` at one grid.

    ``result``: that solve (``None`` if no solve met the bound); ``solves``: fast-marching runs
    made; ``seconds``: all of them.  ``met``: ``result`` reached the target (when one was given).
    ``history``: after each solve, ``(seconds so far, line integral of the best feasible path so
    far or inf)``.
    """

    result: FmmResult | None
    solves: int
    seconds: float
    met: bool
    history: tuple[tuple[float, float], ...]


def fmm_bounded(
    field: ThreatField, start_m: ArrayLike, goal_m: ArrayLike, box_m: Box, cells: int, max_length_m: float, *,
    target: float | None = None, rtol: float = 1e-3, first_multiplier: float | None = None,
    max_solves: int = 30,
) -> FmmBounded:
    """The length-bounded problem by fast marching alone: search ``λ`` until the traced path is short enough.

    The length of the traced geodesic of ``(f + λ)|dx|`` falls as ``λ`` grows; a path of
    length ``<= max_length_m`` is feasible, and the cheapest feasible one is kept.  The search:
    ``λ = 0`` (or ``first_multiplier``, e.g. the multiplier another solver found), a bracket by
    factors of 4, then geometric bisection, stopping after ``max_solves`` solves, or as soon as
    a feasible path's line integral is within ``rtol`` of ``target`` (a stop a user without the
    answer could not make: this is the baseline's best case).  f is evaluated on the grid once
    for the whole search.
    """
    total, solves, best = 0.0, 0, None
    cache: dict = {}
    history: list[tuple[float, float]] = []

    def run(lam: float) -> FmmResult:
        nonlocal total, solves, best
        r = fmm_solve(field, start_m, goal_m, box_m, cells, lam, grid_cache=cache)
        total += r.seconds
        solves += 1
        if r.traced and r.length_m <= max_length_m and (best is None or r.line_integral < best.line_integral):
            best = r
        history.append((total, math.inf if best is None else best.line_integral))
        return r

    def done() -> bool:
        return best is not None and target is not None and abs(best.line_integral - target) <= rtol * abs(target)

    def feasible(r: FmmResult) -> bool:
        return r.traced and r.length_m <= max_length_m

    lam0 = 0.0 if first_multiplier is None else max(float(first_multiplier), 0.0)
    r = run(lam0)
    if feasible(r):
        if lam0 == 0.0:
            return FmmBounded(result=best, solves=solves, seconds=total, met=done(), history=tuple(history))
        lo, hi = 0.0, lam0
    else:
        a, b = np.asarray(start_m, float), np.asarray(goal_m, float)
        scale = float(np.max(field.value(np.column_stack((a, b, 0.5 * (a + b)))))) or 1.0
        lo, hi = lam0, max(4.0 * lam0, 1e-2 * scale)
        r = run(hi)
        while not feasible(r) and solves < max_solves:
            lo, hi = hi, 4.0 * hi
            r = run(hi)
    while not done() and solves < max_solves:
        mid = math.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi
        if feasible(run(mid)):
            hi = mid
        else:
            lo = mid
    return FmmBounded(result=best, solves=solves, seconds=total, met=done(), history=tuple(history))


# --------------------------------------------------------------------------- benchmark fields


def seed_field() -> ThreatField:
    """The seed's section III.E field (four rational-smooth threats, metres)."""
    return ThreatField(
        (
            RationalSmoothThreat(x_m=-1.3, y_m=-1.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
            RationalSmoothThreat(x_m=1.9, y_m=1.6, a=2.0, b=1.0, c=1.0, d=1.0, n=1),
            RationalSmoothThreat(x_m=0.4, y_m=0.1, a=1.0, b=1.0, c=1.0, d=1.0, n=1),
            RationalSmoothThreat(x_m=0.6, y_m=0.1, a=1.0, b=0.5, c=1.0, d=1.0, n=1),
        )
    )


def random_threat_field(count: int = 100, side_m: float = 20_000.0, seed: int = 2024) -> ThreatField:
    """``count`` threats with centres uniform in ``[0, side_m]²``, alternately gaussian and rational-smooth.

    Gaussian: ``alpha`` in [0.5, 2] per second, radii ``1/sqrt(beta)``, ``1/sqrt(gamma)`` in
    [300, 1500] m.  Rational-smooth: ``a / (1 + (dx² + dy²) / r²)``, ``a`` in [0.5, 2] per second,
    ``r`` in [200, 1000] m, so ``f`` falls off like ``1/ρ²`` (a passive sensor).
    """
    rng = np.random.default_rng(seed)
    threats: list[Threat] = []
    for i in range(count):
        x, y = rng.uniform(0.0, side_m, 2)
        if i % 2 == 0:
            rx, ry = rng.uniform(300.0, 1500.0, 2)
            threats.append(GaussianThreat(x_m=x, y_m=y, alpha=rng.uniform(0.5, 2.0), beta=rx**-2, gamma=ry**-2))
        else:
            r = rng.uniform(200.0, 1000.0)
            threats.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.0, c=r**-2, d=r**-2, n=1))
    return ThreatField(tuple(threats))


def _main() -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from reference_optimum import reference_optimum

    cases = (
        ("seed example, no bound, box [-10, 10]^2", seed_field(), (-3.0, -4.0), (3.0, 3.0), (-10.0, 10.0, -10.0, 10.0)),
        ("100 random threats, 20 km square", random_threat_field(), (1000.0, 1000.0), (19000.0, 19000.0),
         (0.0, 20000.0, 0.0, 20000.0)),
    )
    for title, field, a, b, box in cases:
        print(f"\n{title}: A = {a}, B = {b}")
        t = time.perf_counter()
        ref = reference_optimum(field, a, b, None, box_m=box)
        print(f"  reference: J = {ref.extrapolated_line_integral:.7g} (polyline {ref.line_integral:.7g}), "
              f"length {ref.length_m:.6g}, winding {ref.winding_numbers if len(field) <= 8 else '...'}, "
              f"{time.perf_counter() - t:.1f} s, converged={ref.converged}")
        target = ref.extrapolated_line_integral
        print("  cells   traced J    rel.err    arrival J   rel.err    length     fmm s   total s")
        for cells in (50, 100, 200, 400, 800, 1600):
            r = fmm_solve(field, a, b, box, cells)
            print(f"  {cells:5d}  {r.line_integral:10.6g}  {(r.line_integral - target) / target:+.2e}  "
                  f"{r.arrival_line_integral:10.6g}  {(r.arrival_line_integral - target) / target:+.2e}  "
                  f"{r.length_m:9.5g}  {r.fmm_seconds:7.3f}  {r.seconds:7.3f}{'' if r.traced else '  ' + r.message}")
        conv = fmm_cells_to_target(field, a, b, box, target, rtol=1e-3)
        print(f"  within 0.1 % of the reference: {conv.met} at {conv.cells} cells, {conv.seconds:.3f} s "
              f"(all refinements {conv.total_seconds:.3f} s)")

    # A length bound through its multiplier: FMM with λ = the reference's multiplier at L = 14.561
    # finds a path of about that length; compare with the reference's J(L) + λ (L - length).
    field, a, b, box, bound = seed_field(), (-3.0, -4.0), (3.0, 3.0), (-10.0, 10.0, -10.0, 10.0), 14.561
    ref = reference_optimum(field, a, b, bound)
    print(f"\nseed example, L = {bound}: reference J = {ref.extrapolated_line_integral:.7g}, λ = {ref.multiplier:.6g}")
    print("  cells   traced J    length     J_ref(L) + λ (L - length)   rel.diff   total s")
    for cells in (200, 400, 800, 1600):
        r = fmm_solve(field, a, b, box, cells, multiplier=ref.multiplier)
        expect = ref.extrapolated_line_integral + ref.multiplier * (bound - r.length_m)
        print(f"  {cells:5d}  {r.line_integral:10.7g}  {r.length_m:9.6g}  {expect:14.7g}             "
              f"{(r.line_integral - expect) / expect:+.2e}  {r.seconds:7.3f}")


if __name__ == "__main__":
    _main()
