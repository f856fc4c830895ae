"""The 2D risk-optimal path: Proposition 1's sweep over specified speeds, globally initialised.

The seed's algorithm (section III.D): for a series of admissible specified speeds ``Ṽ`` (path
lengths, metres) solve the maximum-principle BVP (20)-(23) of the auxiliary problem, form
``Ṽ J_aux`` (the line integral ``∫ f dl`` of the path, hazard·m), take the minimum; then for
each admissible speed ``V`` the flight time is ``T = Ṽ / V`` and the risk ``J = T J_aux``, with
success probability ``P = exp(-J)``.

What gcsplan adds (:mod:`gcsplan.planner.globalinit`): the BVP is started from grid geodesics
of ``(f + λ)|dx|``, one per homotopy class of paths around the strongest threats, so every
local optimum the sweep follows is the best of its class and the chosen one is the global
optimum up to the grid's resolution of the classes.  For each class the exact optimum over
the admissible lengths ``[Ṽ_min, Ṽ_max]`` (:func:`~gcsplan.planner.problem.length_bounds`) is
solved directly: at ``Ṽ_max`` when the length multiplier ``H`` of (19) is positive there (a
longer path would still be cheaper: the upper bound is active), else as the free-length BVP
with ``H = 0`` (the stationary point of ``Ṽ ↦ Ṽ J_aux``), clamped to ``Ṽ_min``.  The sweep
over ``Ṽ`` (the seed's Fig. 2) is then traced by continuation from each class's optimum.

Every BVP solve is kept as a :class:`SweepSample`; a sample is converged only when the
collocation solver (:mod:`.collocation`) converged, the terminal miss ``|x(1) - B|`` is within
the tolerance, the Hamiltonian is constant along the path and the path stays inside the
planning area.  Only converged samples are ever chosen.

The polish, :func:`~gcsplan.planner.polish.polish_path` (a dense polyline, the area as box
bounds, the length range by an augmented Lagrangian, Newton's method with the exact banded
Hessian off the area's edge), refines the classes the BVP does not settle:

* the planning area is a state constraint that no extremal of (20)-(23) respects: where a
  class's best path rides along the area's edge its BVP solutions leave the area and are
  rejected.  A class whose grid geodesic already runs along the edge is not given to the BVP
  at all; one whose solves left the area is polished as well;
* a class none of whose solves converged (a field finer than the mesh limit resolves), and a
  class whose grid geodesic crosses such a field (its polyline starts the BVP);
* a check on the BVP: the classes within 2 % of the best grid value are polished coarsely, and
  when such a polyline (a path: its exact line integral is achievable) is cheaper than every
  BVP optimum, the BVP has left the global basin and that class is refined too.

Each is polished coarsely from its grid path; those within 2 % of the best known value to the
final resolution.  A polished path off the area's edge is handed back to the BVP (at the bound
its length sits on, else free), whose extremal replaces it when it is no worse; otherwise the
polished path stands for its class, and, when chosen, is reported as its own polyline (its
``line_integral_of_polyline``, terminal miss 0).  With the seed's penalised end condition
(``terminal_weight``) only the area's classes are polished: the planner is the seed's method.  The sweep
table stays BVP-only.

A field finer than the mesh limit (line-of-sight sites whose spline cells along a path outnumber
half ``max_nodes``, :func:`_finer_than_mesh`) runs the BVP at that limit: there a class is not
solved from its grid geodesic but polished first (with 8 and 6 Gauss points per segment, the
coarse and the fine polish, so that the polish's value is the path's: ``_ROUGH_COARSE_GAUSS``),
the BVP is tried from its coarse polyline first (standing for the class when it converges no
worse than that polyline), else its polyline goes to the finest polish level at once and, when it
stands for the class, stops at ``_ROUGH_FTOL``; a class the coarse values leave out of the fine
polish (they can rank a class far above its extremal there) but within ``class_cost_ratio`` of the
best is still tried by the BVP from its coarse polyline, and a converged extremal joins the classes;
and the sweep tries each entry once and ends a branch at its first failure.  Points are ``(2, n)`` arrays in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..errors import InfeasibleError, PlanningError
from ..threats import FINEST_SIMPSON_SAMPLES
from ._blas import single_blas_thread
from .bvp import BvpSolution, Scaling, initial_state, solve_fixed_length, solve_free_length
from .globalinit import (
    GridPath,
    build_grid_graph,
    homotopy_grid_paths,
    reachable_box,
    strong_threat_centres,
    winding_signature,
)
from .polish import FINAL_FTOL, PolishedPath, polish_path, resample_polyline, touches_area
from .problem import PlanningProblem, admissible_speed_range, fastest_speed, length_bounds

__all__ = [
    "PlannerOptions",
    "SweepSample",
    "Candidate",
    "SpeedRisk",
    "PathPlan",
    "ActiveBound",
    "plan_path",
    "line_integral_of_polyline",
]

# How far outside its length range a solved path may lie (relative to the bound, and to |AB|): the
# BVP's acceptance (1e-9 of the bound) and the polished polylines' (1e-6 |AB|), see solved_length.
_SOLVED_REL = 1e-9
_SOLVED_ABS = 1e-6

# Relative length overhead allowed to grid paths over the bound (16-connected grids: <= 2.7 %).
_GRID_SLACK = 0.03

# Relative spread of the Hamiltonian (19) along a solution above which it is not an extremal.
_SPREAD_LIMIT = 1e-3

# Segments of the coarse and of the final polish of a class held by the planning area.
_POLISH_COARSE_SEGMENTS = 50
_POLISH_SEGMENTS = 400
# L-BFGS-B's tolerance for the coarse polish, a screening (its values are compared at 2 %).
_COARSE_FTOL = 1e-8
# Coarsely polished classes within this factor of the best known value are polished finely.
_POLISH_KEEP = 1.02
# L-BFGS-B's relative reduction tolerance of a fine polish whose polyline only starts the BVP (issue 15:
# on bench_viewshed's three masked sites the default 1e-10 there costs 2.1 s of 2.8 s, and the BVP's
# optimum from the 1e-6 polyline is the same to 8 digits).  A polyline that is the class's answer (on
# the area's edge, or the BVP failed from it) is polished at polish.FINAL_FTOL.
_FINE_FTOL = 1e-6
# ... and for those of a field finer than the mesh (:func:`_finer_than_mesh`), where L-BFGS-B crawls on the
# spline's cells.  Measured on bench_viewshed's three sites over reliefs of other seeds, where the BVP fails
# from the polyline and it is the answer: 3.3-3.5 -> 2.4-2.5 s and 1.8-2.0 -> 1.4-1.6 s, risks within 2e-6
# relative (1e-8 saves more but moved the short ridge's polyline by 1e-6).
_ROUGH_FTOL = 1e-9
# The polish's inner solver (polish.polish_path's ``method``): Newton's method with the exact banded Hessian.
_POLISH_METHOD = "newton"
# Gauss points per segment of the coarse and of the fine polish of a field finer than the mesh
# (:func:`_finer_than_mesh`; elsewhere 3).  At 3 points the 50 coarse segments of ~1 km sample a spline
# of 30 m cells every ~330 m, and the polish finds polylines whose quadrature nodes sit in the shadows
# while the segments cross lit ground: on bench_viewshed's sites over the relief of seed 4 a 3-point
# value of 1.1e-7 for a polyline whose line integral is 0.205; over seed 3 Newton's 3-point polish
# found 0.0142 (exact 0.0329) where L-BFGS-B's found 0.0283 (exact 0.0315).  With 8 and 6 points the
# polish's value is the path's, the screening compares real values and the fine polyline lies near the
# continuum optimum.  Measured on bench_viewshed's three sites over its relief and those of seeds 1-11
# (sweep 0, with the grid BVP of such classes skipped, see _plan), against L-BFGS-B, 3 points and the grid
# BVP: 12.7 s -> 5.6 s in all (the bench's own relief 0.80 -> 0.35 s; seed 4 1.1 -> 1.8 s, its coarse
# Newton polish falls back to L-BFGS-B on a field mostly in shadow), every risk the same (to 1e-8) or
# lower (seed 1 by 1.1e-6, seed 6 by 6 %, seed 11 by 13 %; seed 7's 0 became 1e-19).
_ROUGH_COARSE_GAUSS = 8
# The coarse polish of such a field: L-BFGS-B's tolerance where it finishes a Newton solve that
# stopped short (Newton's iteration limit on the 30 m spline) or holds the area's edge, instead of the
# level's 1e-8.  The coarse polyline only starts the BVP or the fine polish, which settle the same
# optimum: measured on bench_viewshed's sites over 12 reliefs, the same risks to 1e-14 at 3e-6 .. 1e-4,
# all 12 plans 4.5 -> 2.8 s (seed 4 1.6 -> 0.57 s), the bench's 0.21 -> 0.19 s.  Above ~2e-5 the bench's
# L-BFGS-B stops within a few evaluations of where Newton failed, Newton fails again from there,
# and the level takes twice as long (the same optimum).
_ROUGH_FALLBACK_FTOL = 5e-6
_ROUGH_FINE_GAUSS = 6
# Largest relative shortening of the chosen path that a warm start continues (plan_path's ``warm``).
_WARM_MAX_CHANGE = 0.01


class ActiveBound:
    """Names of the constraint that decides the chosen path's length (``PathPlan.active_bound``).

    ``max_length``: the scenario's ``route.max_length``; ``speed_time``: ``V2 T2``;
    ``search_limit``: neither bounds the length below ``PlannerOptions.length_limit_factor``
    times ``|AB|``, and that limit binds (a slowly decaying field, such as the seed's 1/r²
    threats, rewards paths that wander far away); ``min_length``: ``V1 T1``; ``straight``: the
    straight segment, the shortest path there is, is the best (``H = +inf``); ``area``: no length
    bound binds and the path touches the edge of the planning area (a polished path that rides
    along it, see the module docstring); ``none``: the free optimum (``H = 0``) lies inside the
    range and the area.
    """

    MAX_LENGTH = "max_length"
    SPEED_TIME = "speed_time"
    SEARCH_LIMIT = "search_limit"
    MIN_LENGTH = "min_length"
    STRAIGHT = "straight"
    AREA = "area"
    NONE = "none"


@dataclass(frozen=True, slots=True, kw_only=True)
class PlannerOptions:
    """Numerical settings of :func:`plan_path` (defaults suit the seed's example and km scenarios).

    ``grid_cells``: cells along the longer side of the global-initialisation grid;
    ``homotopy_threats``: how many of the most obstructing threats get their own homotopy
    classes (``2^K`` of them);
    ``class_cost_ratio``: classes whose grid line integral exceeds the best class's by more
    than this factor are not refined (they cannot win; the BVP solves are the planner's cost);
    ``sweep_points``: specified speeds sampled for the sweep table (0: no sweep);
    ``tol``: the collocation solver's tolerance (the line integral is stationary at an extremal, so its error
    is second order in the path's: measured, 1e-5 instead of 1e-6 moves the chosen value by
    < 3e-8 relative on the seed's and on 10- and 100-threat fields, and cuts the solves by a
    third); ``max_nodes``: its mesh limit;
    ``terminal_weight``: the seed's ``k`` of (18)/(21) in 1/(s m²), or ``None`` for the hard
    terminal condition ``x(1) = B`` (the limit ``k -> ∞``);
    ``terminal_tolerance_m``: largest terminal miss ``|x(1) - B|`` of a converged sample, metres;
    ``length_limit_factor``: the longest path considered, in multiples of ``Ṽ_min`` (``|AB|``
    or ``V1 T1``), when the problem's own bounds allow longer ones (:class:`ActiveBound`
    ``search_limit``).
    """

    grid_cells: int = 80
    homotopy_threats: int = 3
    class_cost_ratio: float = 1.5
    sweep_points: int = 8
    tol: float = 1e-5
    max_nodes: int = 2000
    terminal_weight: float | None = None
    terminal_tolerance_m: float = 1e-3
    length_limit_factor: float = 3.0

    def __post_init__(self) -> None:
        for name, low in (("grid_cells", 8), ("homotopy_threats", 0), ("sweep_points", 0), ("max_nodes", 100)):
            v = getattr(self, name)
            if not isinstance(v, int) or v < low:
                raise ValueError(f"planner: {name}: must be an integer >= {low}, got {v!r}")
        if not (isinstance(self.length_limit_factor, (int, float)) and self.length_limit_factor > 1.0
                and math.isfinite(self.length_limit_factor)):
            raise ValueError(f"planner: length_limit_factor: must be a finite number > 1, got {self.length_limit_factor!r}")
        if not (isinstance(self.class_cost_ratio, (int, float)) and self.class_cost_ratio >= 1.0):
            raise ValueError(f"planner: class_cost_ratio: must be a number >= 1, got {self.class_cost_ratio!r}")
        for name in ("tol", "terminal_tolerance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"planner: {name}: must be a finite number > 0, got {v!r}")
        if self.terminal_weight is not None and not (math.isfinite(self.terminal_weight) and self.terminal_weight > 0):
            raise ValueError(f"planner: terminal_weight: must be > 0 or None, got {self.terminal_weight!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepSample:
    """One BVP solve of the sweep (the seed's Fig. 2), kept whether it converged or not.

    ``specified_speed_m`` is ``Ṽ`` (the path length, metres); ``j_aux`` the auxiliary cost
    ``∫_0^1 f ds`` of (13) (per second); ``product`` is ``Ṽ J_aux``, the line integral
    (hazard·m); ``candidate`` the index of the homotopy class in ``PathPlan.candidates``;
    ``multiplier_per_s`` the constant ``H`` of (19) (``-d(Ṽ J_aux)/dṼ``); ``residual``
    the collocation solver's largest relative residual; ``reason`` why it did not converge (``""`` if it did).
    """

    specified_speed_m: float
    j_aux: float
    product: float
    terminal_miss_m: float
    multiplier_per_s: float
    residual: float
    candidate: int
    converged: bool
    reason: str


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Candidate:
    """The best path of one homotopy class (a local optimum of the seed's Fig. 1).

    ``signature``: winding numbers about the strong threats (see
    :func:`~gcsplan.planner.globalinit.winding_signature`); ``path_m`` ``(2, n)`` metres,
    read-only; ``grid_line_integral`` the grid estimate the class was seeded with.  A class the
    planning area holds may be represented by its polished polyline (terminal miss 0,
    ``converged`` L-BFGS-B's verdict, see :func:`~gcsplan.planner.polish.polish_path`).
    """

    index: int
    signature: tuple[int, ...]
    path_m: NDArray[np.float64]
    path_length_m: float
    line_integral: float
    terminal_miss_m: float
    multiplier_per_s: float
    grid_line_integral: float
    converged: bool
    reason: str


@dataclass(frozen=True, slots=True, kw_only=True)
class SpeedRisk:
    """The chosen path flown at one admissible speed: ``T = Ṽ / V`` s, ``J = T J_aux``, ``P = exp(-J)``."""

    speed_m_s: float
    flight_time_s: float
    risk: float
    success_probability: float


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PathPlan:
    """The chosen 2D path and everything that led to it.

    ``path_m`` ``(2, n)`` metres (read-only), dense enough that its polyline has the reported
    ``line_integral`` (hazard·m) to 1e-4 relative; ``path_length_m`` its length (the seed's
    ``Ṽ``); ``speed_m_s`` the chosen ``V`` (the fastest admissible, Proposition 1);
    ``flight_time_s`` ``T``; ``risk`` ``J``; ``success_probability`` ``exp(-J)``;
    ``length_range_m`` the admissible ``(Ṽ_min, Ṽ_max)``; ``active_bound`` an :class:`ActiveBound`
    name; ``speed_risks`` the chosen path at admissible speeds (the seed's V = 2 / V = 4
    comparison); ``sweep`` every BVP solve; ``candidates`` the best path of each homotopy class,
    ``chosen`` the index of the chosen one; ``warm_started`` whether :func:`plan_path` continued
    a previous plan's classes to this problem's bound (its ``warm`` argument) instead of planning afresh.
    """

    problem: PlanningProblem
    options: PlannerOptions
    path_m: NDArray[np.float64]
    path_length_m: float
    line_integral: float
    terminal_miss_m: float
    multiplier_per_s: float
    speed_m_s: float
    flight_time_s: float
    risk: float
    success_probability: float
    length_range_m: tuple[float, float]
    active_bound: str
    speed_risks: tuple[SpeedRisk, ...]
    sweep: tuple[SweepSample, ...]
    candidates: tuple[Candidate, ...]
    chosen: int
    warm_started: bool = False

    @property
    def j_aux(self) -> float:
        """``J_aux`` of the chosen path, ``line_integral / path_length_m`` (per second)."""
        return self.line_integral / self.path_length_m

    def at_speed(self, speed_m_s: float) -> PathPlan:
        """The same path flown at ``speed_m_s`` (m/s): ``T = Ṽ / V``, ``J = ∫ f dl / V``, ``P = exp(-J)``.

        The speed must be admissible for the path's length (:func:`admissible_speed_range`);
        slower than the fastest one is what the 3D limits may ask for (Proposition 1 picks the
        fastest for the 2D problem).  Raises ``ValueError`` otherwise.
        """
        v = float(speed_m_s)
        lo, hi = admissible_speed_range(self.problem, self.path_length_m)
        if not (math.isfinite(v) and lo * (1.0 - 1e-9) <= v <= hi * (1.0 + 1e-9)):
            raise ValueError(f"planner: speed_m_s: {v!r} is not admissible for {self.path_length_m:.6g} m; "
                             f"needs V in [{lo:.6g}, {hi:.6g}] m/s")
        risk = self.line_integral / v
        return replace(self, speed_m_s=v, flight_time_s=self.path_length_m / v, risk=risk,
                       success_probability=math.exp(-risk))

    def rated_on(self, problem: PlanningProblem) -> PathPlan:
        """The chosen path with its figures on ``problem``'s threat field (a path planned on another field).

        The line integral is computed on the polyline (:func:`line_integral_of_polyline`); the
        sweep and the other candidates are dropped: they belong to the field they were solved on.
        The speed is kept.
        """
        li = line_integral_of_polyline(problem.threats, self.path_m, samples_per_segment=16)
        c = self.candidates[self.chosen]
        cand = Candidate(index=0, signature=c.signature, path_m=self.path_m, path_length_m=self.path_length_m,
                         line_integral=li, terminal_miss_m=self.terminal_miss_m, multiplier_per_s=self.multiplier_per_s,
                         grid_line_integral=li, converged=c.converged, reason=c.reason)
        risk = li / self.speed_m_s
        return replace(self, problem=problem, line_integral=li, risk=risk, success_probability=math.exp(-risk),
                       speed_risks=_speed_risks(problem, self.path_length_m, li), sweep=(), candidates=(cand,),
                       chosen=0)

    def with_candidate(self, index: int) -> PathPlan:
        """The plan with candidate ``index`` (another homotopy class) as the chosen path, at its fastest speed.

        Its length bound is named as :func:`plan_path` names it.  Raises ``IndexError`` for an
        unknown index.
        """
        c = self.candidates[index]
        lo, hi = self.length_range_m
        judged = solved_length(c.path_length_m, lo, hi, self.problem.chord_m)
        v = fastest_speed(self.problem, judged)
        risk = c.line_integral / v
        return replace(
            self, path_m=c.path_m, path_length_m=c.path_length_m, line_integral=c.line_integral,
            terminal_miss_m=c.terminal_miss_m, multiplier_per_s=c.multiplier_per_s, speed_m_s=v,
            flight_time_s=c.path_length_m / v, risk=risk, success_probability=math.exp(-risk),
            active_bound=_bound_name(self.problem, c.path_m, c.path_length_m, c.multiplier_per_s, lo, hi,
                                     _upper_name(self.problem, hi)),
            speed_risks=_speed_risks(self.problem, judged, c.line_integral), chosen=index,
        )


def line_integral_of_polyline(field, path_m: NDArray[np.float64], samples_per_segment: int = 8) -> float:
    """``∫ f dl`` along the polyline ``path_m`` ``(2, n)`` (metres), Simpson on each segment."""
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 2 or p.shape[1] < 2:
        raise ValueError(f"planner: path_m: expected shape (2, n) with n >= 2, got {p.shape}")
    k = 2 * max(1, samples_per_segment // 2)
    t = np.linspace(0.0, 1.0, k + 1)
    a, d = p[:, :-1], np.diff(p, axis=1)
    pts = a[:, :, None] + d[:, :, None] * t[None, None, :]
    f = field.value(pts.reshape(2, -1)).reshape(d.shape[1], k + 1)
    w = np.ones(k + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return float(np.sum((f @ w) / (3.0 * k) * np.hypot(d[0], d[1])))


# --------------------------------------------------------------------------- one BVP state


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _State:
    """A BVP solution with its figures (internal)."""

    sol: BvpSolution
    length_m: float
    product: float
    miss_m: float
    converged: bool
    reason: str
    left_area: bool = False

    def sample(self, candidate: int) -> SweepSample:
        return SweepSample(
            specified_speed_m=self.length_m, j_aux=self.product / self.length_m, product=self.product,
            terminal_miss_m=self.miss_m, multiplier_per_s=self.sol.multiplier_per_s, residual=self.sol.residual,
            candidate=candidate, converged=self.converged, reason=self.reason,
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _Context:
    problem: PlanningProblem
    options: PlannerOptions
    scaling: Scaling
    lo: float
    hi: float


def _simpson_uniform(values: NDArray[np.float64], step: float) -> float:
    """Composite Simpson's rule of ``values`` ``(n,)`` (``n`` odd) sampled every ``step``."""
    return step / 3.0 * float(values[0] + values[-1] + 4.0 * np.sum(values[1:-1:2]) + 2.0 * np.sum(values[2:-1:2]))


def _evaluate(ctx: _Context, sol: BvpSolution) -> _State:
    """Figures and convergence verdict of one BVP solve's outcome."""
    problem, opts = ctx.problem, ctx.options
    length = sol.length_m
    if sol.sol is None or not np.all(np.isfinite(sol.y)):
        return _State(sol=sol, length_m=length, product=math.nan, miss_m=math.nan, converged=False,
                      reason=f"BVP: {sol.message}")
    n = 2 * max(2000, 4 * sol.s.size) + 1
    s = np.linspace(0.0, 1.0, n)
    xy = sol.path_m(s)
    product = float(length * _simpson_uniform(problem.threats.value(xy), 1.0 / (n - 1)))
    miss = float(np.hypot(*(xy[:, -1] - problem.goal_m)))
    reasons = []
    if sol.status != 0:
        reasons.append(f"BVP: {sol.message}")
    if not miss <= opts.terminal_tolerance_m:
        reasons.append(f"terminal miss {miss:.3g} m exceeds {opts.terminal_tolerance_m:.3g} m")
    if not sol.multiplier_spread <= _SPREAD_LIMIT:
        reasons.append(f"Hamiltonian varies by {sol.multiplier_spread:.2g} (not an extremal)")
    left = False
    if problem.area_m is not None:
        x0, x1, y0, y1 = problem.area_m
        slack = 1e-9 * max(x1 - x0, y1 - y0)
        left = bool(np.any((xy[0] < x0 - slack) | (xy[0] > x1 + slack) | (xy[1] < y0 - slack) | (xy[1] > y1 + slack)))
        if left:
            reasons.append("leaves the planning area")
    return _State(sol=sol, length_m=length, product=product, miss_m=miss, converged=not reasons,
                  reason="; ".join(reasons), left_area=left)


def _fixed(ctx: _Context, s: NDArray, y: NDArray, length_m: float, max_nodes: int | None = None) -> _State:
    opts = ctx.options
    sol = solve_fixed_length(ctx.problem.threats, ctx.problem.goal_m, length_m, s, y, ctx.scaling,
                             terminal_weight=opts.terminal_weight, tol=opts.tol,
                             max_nodes=opts.max_nodes if max_nodes is None else max_nodes)
    return _evaluate(ctx, sol)


def _free(ctx: _Context, s: NDArray, y: NDArray, length_m: float) -> _State:
    opts = ctx.options
    sol = solve_free_length(ctx.problem.threats, ctx.problem.goal_m, length_m, s, y, ctx.scaling,
                            tol=opts.tol, max_nodes=opts.max_nodes)
    return _evaluate(ctx, sol)


def _restart(state: _State, length_m: float) -> tuple[NDArray, NDArray]:
    """The mesh and state of ``state`` as a guess for ``length_m``: ``|φ| ∝ 1/v̂`` by (19)."""
    y = np.array(state.sol.y)
    y[2:] *= state.length_m / length_m
    return np.array(state.sol.s), y


def _stretched(ctx: _Context, state: _State, length_m: float) -> tuple[NDArray, NDArray]:
    """A guess for ``length_m`` from ``state``: its path with the offsets from the chord AB scaled to that length.

    Unlike :func:`_restart` the guess has the target length, so ``u' = v̂ φ/|φ|`` holds on it;
    ``φ`` comes from :func:`~gcsplan.planner.bvp.initial_state` with the state's ``H``.  Measured
    on the seed's example: continuation towards ``|AB|`` (``H`` growing from 0.3 to 5) fails on
    the mesh limit from :func:`_restart`'s guess and converges in one solve from this one.
    """
    problem, scaling = ctx.problem, ctx.scaling
    nodes = int(min(max(state.sol.s.size, 61), 400))
    path = state.sol.path_m(np.linspace(0.0, 1.0, 4 * nodes))
    a, b = problem.start_m, problem.goal_m
    d = b - a
    t = ((path - a[:, None]).T @ d) / float(d @ d)
    base = a[:, None] + d[:, None] * t[None, :]
    offset = path - base

    def length(alpha: float) -> float:
        return float(np.hypot(*np.diff(base + alpha * offset, axis=1)).sum())

    lo, hi = 0.0, 1.0
    while length(hi) < length_m and hi < 1e6:
        lo, hi = hi, 2.0 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if length(mid) < length_m:
            lo = mid
        else:
            hi = mid
    guess = base + 0.5 * (lo + hi) * offset
    mult = state.sol.multiplier_per_s if math.isfinite(state.sol.multiplier_per_s) else 0.0
    return initial_state(guess, mult / scaling.rate_per_s, length_m / scaling.length_m, problem.threats, scaling, nodes)


def _smooth(path_m: NDArray[np.float64], points: int = 201, width: int = 7) -> NDArray[np.float64]:
    """A grid path resampled at uniform arc length and smoothed by a moving average (ends fixed)."""
    seg = np.hypot(*np.diff(path_m, axis=1))
    keep = np.concatenate(([True], seg > 0.0))
    p = path_m[:, keep]
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(p, axis=1)))))
    t = np.linspace(0.0, arc[-1], points)
    q = np.vstack((np.interp(t, arc, p[0]), np.interp(t, arc, p[1])))
    kernel = np.ones(width) / width
    for _ in range(3):
        padded = np.pad(q, ((0, 0), (width // 2, width // 2)), mode="edge")
        r = np.vstack([np.convolve(padded[d], kernel, mode="valid") for d in range(2)])
        r[:, 0], r[:, -1] = q[:, 0], q[:, -1]
        q = r
    return q


def _continue(ctx: _Context, start: _State, target: float, tried: list[_State],
              max_nodes: int | None = None, halvings: int = 4, stretch: bool = False) -> _State:
    """Continuation from the converged ``start`` to the length ``target``.

    A failed step is retried from intermediate lengths (up to ``halvings`` halvings); the
    result is the solve at ``target`` (converged or not).  Every solve goes to ``tried``.
    Guesses come from :func:`_restart`, or with ``stretch`` from :func:`_stretched` (the
    sweep's long steps towards ``|AB|``; measured on a 100-threat field, the short steps of a
    class's optimum to its bound take 2.0 s of solves from :func:`_restart`, 3.1 s from
    :func:`_stretched`, for the same optimum).
    """
    guess = _stretched if stretch else (lambda _ctx, state, length: _restart(state, length))
    st = _fixed(ctx, *guess(ctx, start, target), target, max_nodes)
    tried.append(st)
    step = start
    for _ in range(halvings):
        if st.converged:
            break
        mid = 0.5 * (step.length_m + target)
        inter = _fixed(ctx, *guess(ctx, step, mid), mid, max_nodes)
        tried.append(inter)
        if not inter.converged:
            break
        step = inter
        st = _fixed(ctx, *guess(ctx, step, target), target, max_nodes)
        tried.append(st)
    return st


def _optimum_of_class(ctx: _Context, guess: GridPath, tried: list[_State]) -> _State | None:
    """The class's optimum over ``[lo, hi]`` from a grid geodesic; every solve goes to ``tried``.

    The BVP is first solved at the guess's own length (a consistent start), then released to
    the free-length BVP, or continued towards the bound the sign of ``H`` points at.  When the
    last step fails (a nearly free field, where ``f + H`` vanishes far from the threats and the
    extremals degenerate), the cheapest converged admissible solve of the class is kept.
    """
    first = len(tried)
    st = _class_search(ctx, guess, tried)
    lo, hi = ctx.lo, ctx.hi
    ok = [t for t in tried[first:] if t.converged and lo * (1 - 1e-9) <= t.length_m <= hi * (1 + 1e-9)]
    if st is not None and st.converged:
        return st
    return min(ok, key=lambda t: t.product) if ok else None


def _class_search(ctx: _Context, guess: GridPath, tried: list[_State]) -> _State | None:
    """The search of :func:`_optimum_of_class` (``None`` when its last step failed)."""
    lo, hi, scaling = ctx.lo, ctx.hi, ctx.scaling
    smooth = _smooth(guess.path_m)
    length0 = float(np.hypot(*np.diff(smooth, axis=1)).sum())
    if length0 > hi:
        # A grid path longer than the bound (see _GRID_SLACK): solve at its own length, then shorten.
        first = _fixed(ctx, *initial_state(smooth, guess.multiplier_per_s / scaling.rate_per_s,
                                           length0 / scaling.length_m, ctx.problem.threats, scaling, 61), length0)
        tried.append(first)
        if not first.converged:
            return None
        return _finish_at(ctx, first, hi, tried)
    length0 = max(length0, lo * (1 + 1e-3))
    mult_hat = guess.multiplier_per_s / scaling.rate_per_s
    s0, y0 = initial_state(smooth, mult_hat, length0 / scaling.length_m, ctx.problem.threats, scaling, 61)

    def in_range(st: _State) -> bool:
        return st.converged and lo * (1 - 1e-9) <= st.length_m <= hi * (1 + 1e-9)

    st = _fixed(ctx, s0, y0, length0)
    tried.append(st)
    if not st.converged:
        if st.sol.status == 1 and _finer_than_mesh(ctx, smooth):
            # Past the mesh limit on a field finer than it: the free-length solve from the same
            # guess does too (measured on bench_viewshed's sites over 11 reliefs: 11 of 11 failed,
            # 0.08-0.1 s each).
            return None
        free = _free(ctx, s0, y0, length0)
        tried.append(free)
        if not free.converged:
            return None
        if in_range(free):
            return free
        return _finish_at(ctx, free, hi if free.length_m > hi else lo, tried)
    if st.sol.multiplier_per_s > 0.0 and length0 >= hi * (1 - 1e-12):
        return st
    if st.sol.multiplier_per_s > 0.0 and guess.multiplier_per_s > 0.0 and math.isfinite(hi):
        # Longer is cheaper, and the grid's own geodesic needed λ > 0 to meet the bound: continue
        # to the bound first.  Where H is still > 0 there the bound is the class's optimum (KKT)
        # and the free-length solve, which would run past it, is saved (measured: 1.7 -> 0.5 M
        # field evaluations on the seed's example); else the free optimum lies between, and is
        # solved from the bound's solution.
        at_hi = _continue(ctx, st, hi, tried)
        if at_hi.converged and at_hi.sol.multiplier_per_s > 0.0:
            return at_hi
        if at_hi.converged:
            free = _free(ctx, *_restart(at_hi, at_hi.length_m), at_hi.length_m)
            tried.append(free)
            return free if in_range(free) else at_hi
    free = _free(ctx, *_restart(st, length0), length0)
    tried.append(free)
    if in_range(free):
        return free
    if free.converged:
        return _finish_at(ctx, st, hi if free.length_m > hi else lo, tried)
    # No free optimum found: follow the sign of H to the bound it points at.
    if st.sol.multiplier_per_s > 0.0:
        return _finish_at(ctx, st, hi, tried)
    if length0 <= lo * (1 + 1e-3) + 1e-12:
        return st
    return _finish_at(ctx, st, lo * (1 + 1e-3) if lo <= ctx.problem.chord_m else lo, tried)


def _finer_than_mesh(ctx: _Context, path_m: NDArray[np.float64]) -> bool:
    """Whether the path ``path_m`` ``(2, n)`` crosses more spline cells of the field's sites than half the mesh limit.

    A site's field (:mod:`gcsplan.site_threat`) is a bicubic B-spline on the terrain's grid whose
    third derivatives jump at every knot; the BVP's collocation needs about one node per cell the
    path crosses inside a site's range (measured: 1992 nodes for 1600 cells of 30 m on
    bench_viewshed's 48 km path, from a polished polyline).  Above ``max_nodes / 2`` cells its
    solves run close to the mesh limit, and most that fail do so on it, so such a class is
    polished before the BVP is tried (:func:`_plan`).  Radial threats count no cells.
    """
    sites = ctx.problem.threats.sites
    if not sites:
        return False
    path = path_m
    seg = np.hypot(*np.diff(path, axis=1))
    mid = 0.5 * (path[:, 1:] + path[:, :-1])
    near = np.zeros(seg.size, dtype=bool)
    for site in sites:
        near |= np.hypot(mid[0] - site.x_m, mid[1] - site.y_m) <= site.max_range_m
    step = min(min(site.spline.dx_m, site.spline.dy_m) for site in sites)
    cells = float(seg[near].sum()) / step
    return cells > 0.5 * ctx.options.max_nodes


def _finish_at(ctx: _Context, start: _State, target: float, tried: list[_State]) -> _State | None:
    st = _continue(ctx, start, target, tried)
    return st if st.converged else None


def _sweep_lengths(ctx: _Context, optima: list[float]) -> NDArray[np.float64]:
    """The specified speeds of the sweep table: evenly spaced over the admissible range."""
    n = ctx.options.sweep_points
    if n == 0:
        return np.zeros(0)
    lo = ctx.lo
    hi = ctx.hi if math.isfinite(ctx.hi) and ctx.hi <= 4.0 * max(optima + [lo]) else 1.25 * max(optima + [lo])
    if hi <= lo:
        return np.array([lo])
    if lo <= ctx.problem.chord_m:
        # Only the straight segment has the length |AB|: start one step above it.
        return np.linspace(lo, hi, n + 1)[1:]
    return np.linspace(lo, hi, n)


def _trace(ctx: _Context, start: _State, lengths: NDArray[np.float64], tried: list[_State],
           progress: Callable[[int], None] | None = None) -> list[_State]:
    """Continuation of one class from its optimum ``start`` outward to each of ``lengths``.

    The sweep's solves get fewer step halvings than the optima and a mesh limit between 1000
    nodes and ``max_nodes``: a table entry may fail (and says why), the chosen path may not.
    """
    # At least half again the mesh the class's optimum needed (measured: a 100-threat field's
    # optima need ~1500 nodes, and every sample failed on a fixed limit of 1000).
    nodes = min(ctx.options.max_nodes, max(1000, 3 * start.sol.s.size // 2))
    # On a field finer than the mesh limit a step that fails does so on the mesh limit, and so do
    # the shorter steps of its halvings (measured on bench_viewshed's sites: 7 entries, 14 solves,
    # none converged, 0.7 s): one attempt per entry, the sample a failed halving would report.
    halvings = 0 if _finer_than_mesh(ctx, start.sol.path_m(np.linspace(0.0, 1.0, 801))) else 3
    out: list[_State] = []
    tol = 1e-9 * start.length_m
    above = [v for v in lengths if v > start.length_m + tol]
    below = [v for v in lengths[::-1] if v < start.length_m - tol]
    for branch in (above, below):
        prev = start
        for k, v in enumerate(branch):
            scratch: list[_State] = []
            st = _continue(ctx, prev, v, scratch, nodes, halvings=halvings, stretch=True)
            tried.extend(scratch)
            out.append(st)
            if progress is not None:
                progress(1)
            if st.converged:
                prev = st
            elif halvings == 0:
                # There, too, the entries further out would start from the same solution, farther
                # from it (measured on bench_viewshed's sites over 12 reliefs: every entry but the
                # optimum's own failed; the 8-entry sweep 0.17 s less a plan): the branch ends at its first failure.
                if progress is not None:
                    progress(len(branch) - k - 1)
                break
    return out


def _dense_path(ctx: _Context, st: _State) -> NDArray[np.float64]:
    """The chosen path sampled so that its polyline's line integral matches ``st.product`` to 2e-5."""
    n = 501
    while True:
        xy = st.sol.path_m(np.linspace(0.0, 1.0, n))
        xy[:, 0] = ctx.problem.start_m
        value = line_integral_of_polyline(ctx.problem.threats, xy)
        if abs(value - st.product) <= 2e-5 * max(abs(st.product), 1e-300) or n > 64000:
            xy.setflags(write=False)
            return xy
        n = 2 * n - 1


def _straight(problem: PlanningProblem, options: PlannerOptions, lo: float, hi: float) -> PathPlan:
    """The zero field: every path is free of risk, the straight segment is the shortest."""
    if lo > problem.chord_m:
        # A limit the user set that no path meets: bad input (exit 2), as every InfeasibleError.
        raise InfeasibleError(
            f"vehicle.flight_time_s: with no threat on the way the straight segment is optimal, but V1*T1 = {lo:.6g} m"
            f" exceeds |AB| = {problem.chord_m:.6g} m: the path would have to loiter, which gcsplan does not plan"
        )
    path = np.vstack((np.linspace(problem.start_m[0], problem.goal_m[0], 2),
                      np.linspace(problem.start_m[1], problem.goal_m[1], 2)))
    path.setflags(write=False)
    chord = problem.chord_m
    cand = Candidate(index=0, signature=(), path_m=path, path_length_m=chord, line_integral=0.0, terminal_miss_m=0.0,
                     multiplier_per_s=0.0, grid_line_integral=0.0, converged=True, reason="")
    return _assemble(problem, options, path, chord, 0.0, 0.0, 0.0, lo, hi, ActiveBound.NONE, (), (cand,), 0)


def _speed_risks(problem: PlanningProblem, length: float, integral: float) -> tuple[SpeedRisk, ...]:
    v_lo, v_hi = admissible_speed_range(problem, length)
    speeds = sorted({v_lo, v_hi} | ({*problem.speed_range_m_s} & {v for v in problem.speed_range_m_s if v_lo <= v <= v_hi}))
    out = []
    for v in speeds:
        risk = integral / v
        out.append(SpeedRisk(speed_m_s=v, flight_time_s=length / v, risk=risk, success_probability=math.exp(-risk)))
    return tuple(out)


def solved_length(length_m: float, lo: float, hi: float, chord_m: float) -> float:
    """The length (m) a path found for the range ``[lo, hi]`` is judged at: ``length_m`` clamped to the range
    when it lies outside by no more than the solvers hold a bound (a polished polyline to ``1e-6 |AB|``,
    a BVP optimum to ``1e-9`` of the bound), else ``length_m`` itself.

    A path 6e-9 (relative) longer than ``V2 T2`` is the optimum at that bound, flown at ``V2``; judged
    at its own length it would need a speed above ``V2`` and no speed would be admissible.
    """
    slack = _SOLVED_ABS * chord_m
    if hi < length_m <= hi * (1.0 + _SOLVED_REL) + slack:
        return hi
    if lo * (1.0 - _SOLVED_REL) - slack <= length_m < lo:
        return lo
    return length_m


def _assemble(problem, options, path, length, integral, miss, multiplier, lo, hi, bound, sweep, candidates, chosen,
              warm_started: bool = False) -> PathPlan:
    judged = solved_length(length, lo, hi, problem.chord_m)
    v = fastest_speed(problem, judged)
    risk = integral / v
    return PathPlan(
        problem=problem, options=options, path_m=path, path_length_m=length, line_integral=integral,
        terminal_miss_m=miss, multiplier_per_s=multiplier, speed_m_s=v, flight_time_s=length / v, risk=risk,
        success_probability=math.exp(-risk), length_range_m=(lo, hi), active_bound=bound,
        speed_risks=_speed_risks(problem, judged, integral), sweep=tuple(sweep), candidates=tuple(candidates),
        chosen=chosen, warm_started=warm_started,
    )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _ClassBest:
    """The best path of one homotopy class (internal): a BVP solve or a polished polyline.

    ``state`` the class's converged BVP optimum (the sweep starts from it), or ``None``;
    ``polished`` the polished polyline when it is the better, else ``None``; ``product`` the
    line integral of whichever path is the class's best.
    """

    state: _State | None
    polished: PolishedPath | None
    product: float
    length_m: float
    multiplier_per_s: float
    miss_m: float
    guess: GridPath
    signature: tuple[int, ...]


def _keep_better(optima: list[_ClassBest], new: _ClassBest) -> None:
    """Add ``new`` to ``optima``, or, when its class is there already, keep the better path.

    A BVP state of the class is kept for the sweep whichever path wins.
    """
    k = next((i for i, o in enumerate(optima) if o.signature == new.signature), None)
    if k is None:
        optima.append(new)
        return
    old = optima[k]
    win, lose = (new, old) if new.product < old.product else (old, new)
    state = win.state if win.state is not None else lose.state
    optima[k] = _ClassBest(state=state, polished=win.polished, product=win.product, length_m=win.length_m,
                           multiplier_per_s=win.multiplier_per_s, miss_m=win.miss_m, guess=win.guess,
                           signature=win.signature)


def _class_path(ctx: _Context, best: _ClassBest) -> NDArray[np.float64]:
    """The class's best path ``(2, n)``: the polished polyline, else its BVP optimum sampled densely."""
    if best.polished is not None:
        return best.polished.path_m
    assert best.state is not None  # a class without a polished path is a BVP optimum
    return _dense_path(ctx, best.state)


def _coarse_polish(ctx: _Context, guess: GridPath, st: _State | None) -> tuple[PolishedPath, float] | None:
    """The class's grid path polished at ``_POLISH_COARSE_SEGMENTS`` segments, with its exact value.

    The value is the line integral of the polyline itself (32 samples per segment: the
    polish's own 3-point quadrature misses threats smaller than a coarse segment); ``None``
    when the result breaks the length range.
    """
    problem = ctx.problem
    mult = st.sol.multiplier_per_s if st is not None else guess.multiplier_per_s
    rough = _finer_than_mesh(ctx, guess.path_m)
    done = polish_path(problem.threats, _smooth(guess.path_m), area_m=problem.area_m, length_range_m=(ctx.lo, ctx.hi),
                       multiplier_per_s=mult, segments=_POLISH_COARSE_SEGMENTS, ftol=_COARSE_FTOL,
                       method=_POLISH_METHOD, gauss_points=_ROUGH_COARSE_GAUSS if rough else 3,
                       fallback_ftol=_ROUGH_FALLBACK_FTOL if rough else None)
    if done.length_violation_m > 1e-6 * problem.chord_m:
        return None
    return done, line_integral_of_polyline(problem.threats, done.path_m, samples_per_segment=32)


def _bvp_from_polyline(ctx: _Context, done: PolishedPath, tried: list[_State]) -> _State | None:
    """The BVP started from a polished polyline: at the bound its length sits on, else free (``H = 0``).

    ``None`` unless it converged inside the admissible lengths (and the area).
    """
    problem, scaling, lo, hi = ctx.problem, ctx.scaling, ctx.lo, ctx.hi
    nodes = int(min(max(2 * done.path_m.shape[1] - 1, 61), 801))
    s0, y0 = initial_state(done.path_m, done.multiplier_per_s / scaling.rate_per_s, done.length_m / scaling.length_m,
                           problem.threats, scaling, nodes)
    rel = 1e-6 * done.length_m
    if math.isfinite(hi) and abs(done.length_m - hi) <= rel:
        st = _fixed(ctx, s0, y0, hi)
    elif lo > problem.chord_m and abs(done.length_m - lo) <= rel:
        st = _fixed(ctx, s0, y0, lo)
    else:
        st = _free(ctx, s0, y0, done.length_m)
    tried.append(st)
    ok = st.converged and lo * (1 - 1e-9) <= st.length_m <= hi * (1 + 1e-9)
    return st if ok else None


def _bvp_class(st: _State, guess: GridPath, centres: NDArray[np.float64]) -> _ClassBest:
    """A class's best as the BVP optimum ``st`` started from its polished polyline (grid path ``guess``)."""
    return _ClassBest(state=st, polished=None, product=st.product, length_m=st.length_m,
                      multiplier_per_s=st.sol.multiplier_per_s, miss_m=st.miss_m, guess=guess,
                      signature=winding_signature(st.sol.path_m(np.linspace(0, 1, 801)), centres))


def _polish_classes(ctx: _Context, todo: list[tuple[GridPath, _State | None, tuple[PolishedPath, float] | None]],
                    centres: NDArray[np.float64], known: list[float], tried: list[_State]) -> list[_ClassBest]:
    """Classes the BVP did not settle, polished (module docstring).

    ``todo``: the class's grid path, its BVP optimum (or ``None``) and its coarse polish if
    already made; ``known`` the line integrals of the BVP optima.  Every class is polished
    coarsely from its grid path; those within ``_POLISH_KEEP`` of the best known value, one per
    signature, to ``_POLISH_SEGMENTS`` segments.  A finely polished path that does not touch the
    planning area's edge is then handed to the BVP (:func:`_bvp_from_polyline`), whose solution
    replaces it when it is no worse (it is exact where the polyline is ``O(1/M²)`` above the
    optimum).  Results outside the admissible lengths are dropped.  On a field finer than the mesh
    (:func:`_finer_than_mesh`) the others within ``class_cost_ratio`` of the best, off the area's
    edge, are ranked by the BVP from their coarse polyline, whose converged extremals join the classes.
    """
    problem = ctx.problem
    field, area, span = problem.threats, problem.area_m, (ctx.lo, ctx.hi)
    tol = 1e-6 * problem.chord_m
    coarse = []
    for guess, st, given in todo:
        made = given if given is not None else _coarse_polish(ctx, guess, st)
        if made is not None:
            coarse.append((made[0], made[1], guess))
    if not coarse:
        return []
    best_known = min(known + [value for _d, value, _g in coarse])
    out: list[_ClassBest] = []
    for done, value, guess in sorted(coarse, key=lambda item: item[1]):
        held = area is not None and touches_area(done.path_m, area)
        rough = _finer_than_mesh(ctx, guess.path_m)
        sig = winding_signature(done.path_m, centres)
        if value > _POLISH_KEEP * best_known or any(o.signature == sig for o in out):
            if rough and not held and value <= ctx.options.class_cost_ratio * best_known:
                # A field finer than the mesh: the coarse values rank the classes poorly, so a class
                # outside the keep (or sharing a kept class's signature: the grid's too-long class,
                # see homotopy_grid_paths) is ranked by its extremal instead, the BVP from its coarse
                # polyline as it is (101 nodes; resampled to 801 it failed where this converged).
                # Measured on bench_viewshed's sites over the relief of seed 11: a class whose coarse
                # value was 16 % above the best converged at the bound to a line integral 53 % below
                # the planned one.  50 segments of ~1 km cannot follow its shadows (the extremal's own
                # 50-segment polyline is worth 2.3 times its value), and 8 Gauss points on them still
                # alias the 30 m spline (the polish's own value of that class's coarse polyline was a
                # third of the polyline's line integral; polished at 50 segments from the extremal's
                # own polyline, the line integral rose 0.0038 -> 0.0056), where from 100 segments up
                # the polish lands within 2 % of the extremal.  Over 12 reliefs no other risk moved
                # (over 30 more, two fell by 5e-8 and 2e-8 relative); 12 plans 2.74 -> 3.11 s (best
                # of 3), the bench's masked plan 0.18 -> 0.21 s (one more BVP solve, failing on the
                # mesh limit).
                st = _bvp_from_polyline(ctx, done, tried)
                if st is not None and st.product <= value * (1.0 + 1e-9):
                    out.append(_bvp_class(st, guess, centres))
            continue
        if rough and not held:
            # A field finer than the mesh: the BVP is tried from the coarse polyline first (resampled
            # to the fine polish's vertices, so that it starts on the same 801 nodes as from a fine
            # polyline); a converged extremal no worse than that polyline (a path: its value is
            # achievable) stands for the class without the fine polish.  Measured on bench_viewshed's
            # sites over 12 reliefs (gcsplan's own BVP solver): the same risks to 1e-14 but seed 3's,
            # 2.2e-9 higher on the same extremal (paths within 3.4 mm: the BVP's tolerance), and seed
            # 6's, 8e-10 lower; 8 % less time in all, the bench's masked plan 0.20 -> 0.19 s.
            start = replace(done, path_m=resample_polyline(done.path_m, _POLISH_SEGMENTS))
            st = _bvp_from_polyline(ctx, start, tried)
            if st is not None and st.product <= value * (1.0 + 1e-9):
                out.append(_bvp_class(st, guess, centres))
                continue
        # A field finer than the mesh: its polyline goes from the coarse polish to the last level at
        # once (the levels between only alias the spline's cells; measured on bench_viewshed's sites
        # over 5 reliefs: 0.1-0.4 s less on 4, the same optima, polylines within 2e-6).
        first_level = _POLISH_SEGMENTS if rough and not held else 2 * _POLISH_COARSE_SEGMENTS
        fine = polish_path(field, done.path_m, area_m=area, length_range_m=span,
                           multiplier_per_s=done.multiplier_per_s, segments=_POLISH_SEGMENTS,
                           coarsest_segments=first_level, ftol=FINAL_FTOL if held else _FINE_FTOL,
                           method=_POLISH_METHOD, gauss_points=_ROUGH_FINE_GAUSS if rough else 3)
        if fine.length_violation_m > tol:
            continue
        product = line_integral_of_polyline(field, fine.path_m)
        st = None if area is not None and touches_area(fine.path_m, area) else _bvp_from_polyline(ctx, fine, tried)
        if st is not None and st.product <= product * (1.0 + 1e-9):
            out.append(_bvp_class(st, guess, centres))
            continue
        if not held:
            # The loose polyline is the class's answer: finish its last level at the default tolerance.
            tight = polish_path(field, fine.path_m, area_m=area, length_range_m=span,
                                multiplier_per_s=fine.multiplier_per_s, segments=_POLISH_SEGMENTS,
                                coarsest_segments=_POLISH_SEGMENTS, ftol=_ROUGH_FTOL if rough else FINAL_FTOL,
                                method=_POLISH_METHOD, gauss_points=_ROUGH_FINE_GAUSS if rough else 3)
            if tight.length_violation_m <= tol:
                fine, product = tight, line_integral_of_polyline(field, tight.path_m)
        out.append(_ClassBest(state=None, polished=fine, product=product,
                              length_m=fine.length_m, multiplier_per_s=fine.multiplier_per_s, miss_m=0.0,
                              guess=guess, signature=winding_signature(fine.path_m, centres)))
    return out


def _search_box(problem: PlanningProblem, hi: float) -> tuple[float, float, float, float]:
    """The grid's box: every point a path of length ``hi`` can reach, inside the planning area."""
    box = reachable_box(problem.start_m, problem.goal_m, hi)
    if problem.area_m is not None:
        ar = problem.area_m
        box = (max(box[0], ar[0]), min(box[1], ar[1]), max(box[2], ar[2]), min(box[3], ar[3]))
    # A straight route leaves a degenerate box: give it a width.
    w = 0.05 * problem.chord_m
    if box[1] - box[0] < w:
        box = (box[0] - w, box[1] + w, box[2], box[3])
    if box[3] - box[2] < w:
        box = (box[0], box[1], box[2] - w, box[3] + w)
    return box


def _upper_name(problem: PlanningProblem, hi: float) -> str:
    """The name of the upper length bound ``hi`` (m) of ``problem`` (as :func:`plan_path` finds it)."""
    _lo, top, which = length_bounds(problem)
    return which if abs(top - hi) <= 1e-12 * max(top, 1.0) else ActiveBound.SEARCH_LIMIT


def _bound_name(problem: PlanningProblem, path: NDArray[np.float64], length: float, mult: float, lo: float,
                hi: float, upper_name: str) -> str:
    """The :class:`ActiveBound` of a path of ``length`` m with length multiplier ``mult`` (per s)."""
    rel = 1e-6 * length
    if math.isinf(mult):
        return ActiveBound.STRAIGHT
    if abs(length - hi) <= rel and mult > 0.0:
        return {"max_length": ActiveBound.MAX_LENGTH, "speed_time": ActiveBound.SPEED_TIME}.get(upper_name, upper_name)
    if abs(length - lo) <= rel and lo > problem.chord_m and mult < 0.0:
        return ActiveBound.MIN_LENGTH
    if problem.area_m is not None and touches_area(path, problem.area_m):
        return ActiveBound.AREA
    return ActiveBound.NONE


def _length_range(problem: PlanningProblem, options: PlannerOptions) -> tuple[float, float, str]:
    """``(Ṽ_min, Ṽ_max, name of the upper bound)`` searched: :func:`length_bounds` capped at the search limit."""
    lo, hi, upper_name = length_bounds(problem)
    limit = options.length_limit_factor * lo
    if hi > limit:
        hi, upper_name = limit, ActiveBound.SEARCH_LIMIT
    return lo, hi, upper_name


def plan_path(
    problem: PlanningProblem, options: PlannerOptions = PlannerOptions(),
    progress: Callable[[int, int], None] | None = None, *, warm: PathPlan | None = None,
) -> PathPlan:
    """The risk-optimal 2D path of ``problem`` (module docstring), with the sweep and candidates.

    ``progress(done, total)``, if given, is called as the sweep's solves complete.

    ``warm``: a previous plan of the same problem with a looser upper length bound (the
    pipeline's re-plan for the 3D length, which tightens the 2D bound by well under 1 %).  When
    it applies (:func:`_warm_plan`: same field, ends, area and options, an upper bound no
    looser, and at most ``_WARM_MAX_CHANGE`` below the chosen path's length), each of its candidates that the new bound
    excludes is continued to that bound from its own path, instead of redoing the grid geodesics
    and every class; the result has ``warm_started`` set.  Otherwise, or when a continuation
    fails where it could matter, the problem is planned afresh.

    Raises :class:`~gcsplan.errors.InfeasibleError` when no path length is admissible (naming
    the numbers) and :class:`~gcsplan.errors.PlanningError` when no candidate converged (saying
    how many solves were tried and why they failed).
    """
    if not isinstance(options, PlannerOptions):
        raise TypeError(f"planner: options: expected PlannerOptions, got {type(options).__name__}")
    if warm is not None and not isinstance(warm, PathPlan):
        raise TypeError(f"planner: warm: expected PathPlan or None, got {type(warm).__name__}")
    # One BLAS thread: the planner's dense algebra is small (see gcsplan.planner._blas).
    with single_blas_thread():
        return _plan(problem, options, progress, warm)


def _plan(problem: PlanningProblem, options: PlannerOptions, progress: Callable[[int, int], None] | None,
          warm: PathPlan | None) -> PathPlan:
    """:func:`plan_path` after its argument checks."""
    lo, hi, upper_name = _length_range(problem, options)
    if warm is not None:
        warmed = _warm_plan(problem, options, warm)
        if warmed is not None:
            return warmed
    box = _search_box(problem, hi)
    graph = build_grid_graph(problem.threats, box, options.grid_cells)
    peak = float(np.max(graph.mean_rate)) if graph.mean_rate.size else 0.0
    if len(problem.threats) == 0 or not peak > 0.0:
        return _straight(problem, options, lo, hi)
    if not math.isfinite(peak):
        raise PlanningError(f"planner: the threat field's rate overflows a double on the search grid (peak {peak} /s):"
                            " the threat rates are too large")
    scaling = Scaling(origin_m=problem.start_m, length_m=problem.chord_m, rate_per_s=peak)
    ctx = _Context(problem=problem, options=options, scaling=scaling, lo=lo, hi=hi)

    cell = (box[1] - box[0]) / options.grid_cells
    centres = strong_threat_centres(problem.threats, box, options.homotopy_threats, 2.0 * cell,
                                    problem.start_m, problem.goal_m)
    if centres.shape[1]:
        # A threat on top of A or B has no sides to pass it on.
        da = np.hypot(*(centres - problem.start_m[:, None]))
        db = np.hypot(*(centres - problem.goal_m[:, None]))
        centres = centres[:, (da > 3.0 * cell) & (db > 3.0 * cell)]
    # Grid paths are longer than the smooth paths near them (up to a few per cent on a
    # 16-connected grid): the grid gets that much slack, the BVP then holds the exact bound.
    # Classes the loops below would skip (grid integral above the cutoff or the polish's keep) need no λ search.
    classes = homotopy_grid_paths(graph, problem.start_m, problem.goal_m, hi * (1.0 + _GRID_SLACK), centres,
                                  drop_above=max(options.class_cost_ratio, _POLISH_KEEP))

    tried: list[_State] = []
    optima: list[_ClassBest] = []
    todo: list[tuple[GridPath, _State | None, tuple[PolishedPath, float] | None]] = []
    # A too-long class seed (globalinit._bracketed_grid_paths) does not set the cutoff: its value is that of a longer path.
    best_grid = min((g.line_integral for g, _ in classes if g.length_m <= hi * (1.0 + _GRID_SLACK) * (1.0 + 1e-9)),
                    default=min((g.line_integral for g, _ in classes), default=0.0))
    exact_end = options.terminal_weight is None
    cutoff = options.class_cost_ratio * best_grid
    for guess, _sig in classes:
        if guess.line_integral > cutoff:
            continue
        if problem.area_m is not None and touches_area(guess.path_m, problem.area_m):
            # The grid geodesic runs along the area's edge: the class's extremals would leave the
            # area (measured: most of the planning time of such cases), so it is polished only.
            todo.append((guess, None, None))
            continue
        if exact_end and _finer_than_mesh(ctx, guess.path_m):
            # A field finer than the mesh limit resolves along this path: the class is polished and
            # its polyline starts the BVP.  (From the grid geodesic the BVP mostly stops on the mesh
            # limit, 0.08-0.1 s a solve; where it did converge, on the relief of seed 2, the polish
            # of 8- and 6-point quadrature now finds the same risk to 9 digits: see _ROUGH_COARSE_GAUSS.)
            todo.append((guess, None, None))
            continue
        first = len(tried)
        st = _optimum_of_class(ctx, guess, tried)
        left = problem.area_m is not None and any(t.left_area for t in tried[first:])
        if left or (st is None and (problem.area_m is not None or exact_end)):
            # An extremal left the area, or none converged (a field too fine for the mesh limit):
            # the polish refines the class.
            todo.append((guess, st, None))
        if st is None:
            continue
        sig = winding_signature(st.sol.path_m(np.linspace(0, 1, 801)), centres)
        _keep_better(optima, _ClassBest(state=st, polished=None, product=st.product, length_m=st.length_m,
                                        multiplier_per_s=st.sol.multiplier_per_s, miss_m=st.miss_m,
                                        guess=guess, signature=sig))
    # A check on the BVP: the best grid classes polished coarsely.  A polyline is a path, so one
    # cheaper than every BVP optimum proves that the BVP left the global basin (measured: 300
    # threats of 100-300 m, where the continuation to the bound ended in a basin 3.9 % worse).
    # With the seed's penalised end condition (21) the planner is the seed's method alone.
    best_bvp = min((o.product for o in optima), default=math.inf)
    queued = {id(g) for g, _st, _c in todo}
    for guess, _sig in classes:
        if not exact_end or guess.line_integral > _POLISH_KEEP * best_grid or id(guess) in queued:
            continue
        made = _coarse_polish(ctx, guess, None)
        if made is not None and made[1] < best_bvp * (1.0 - 1e-6):
            todo.append((guess, None, made))
    if todo:
        for best in _polish_classes(ctx, todo, centres, [o.product for o in optima], tried):
            _keep_better(optima, best)
    # Only the straight segment has the length |AB|; the BVP cannot reach it (H -> inf), so it is
    # evaluated directly: it wins when even the shortest detour costs more (a threat behind A).
    straight: tuple[NDArray[np.float64], float] | None = None
    if lo <= problem.chord_m * (1.0 + 1e-12):
        seg = np.vstack((np.linspace(problem.start_m[0], problem.goal_m[0], 2),
                         np.linspace(problem.start_m[1], problem.goal_m[1], 2)))
        straight = (seg, line_integral_of_polyline(problem.threats, seg, samples_per_segment=FINEST_SIMPSON_SAMPLES))
    if not optima and straight is None:
        reasons = sorted({t.reason for t in tried if t.reason}) or ["no solve was attempted"]
        raise PlanningError(
            f"planner: no candidate converged: {len(tried)} BVP solves from {len(classes)} grid paths; "
            + "; ".join(reasons[:4])
        )
    optima.sort(key=lambda o: o.product)

    candidates = []
    for i, o in enumerate(optima):
        if o.polished is not None:
            path = o.polished.path_m
            converged, reason = o.polished.converged, "" if o.polished.converged else f"polish: {o.polished.message}"
        else:
            assert o.state is not None  # a class without a polished path is a BVP optimum
            path = o.state.sol.path_m(np.linspace(0.0, 1.0, 401))
            path.setflags(write=False)
            converged, reason = True, ""
        candidates.append(Candidate(
            index=i, signature=o.signature, path_m=path, path_length_m=o.length_m, line_integral=o.product,
            terminal_miss_m=o.miss_m, multiplier_per_s=o.multiplier_per_s,
            grid_line_integral=o.guess.line_integral, converged=converged, reason=reason,
        ))
    straight_wins = straight is not None and (not optima or straight[1] < optima[0].product)
    if straight is not None and straight_wins:
        seg, value = straight
        seg.setflags(write=False)
        candidates.insert(0, Candidate(
            index=0, signature=winding_signature(seg, centres), path_m=seg, path_length_m=problem.chord_m,
            line_integral=value, terminal_miss_m=0.0, multiplier_per_s=math.inf, grid_line_integral=value,
            converged=True, reason="",
        ))
        candidates = [Candidate(**{**{f: getattr(c, f) for f in Candidate.__slots__}, "index": i})
                      for i, c in enumerate(candidates)]

    sweep: list[SweepSample] = []
    starts = [(i, o.state) for i, o in enumerate(optima) if o.state is not None]
    lengths = _sweep_lengths(ctx, [st.length_m for _i, st in starts])
    total = len(starts) * lengths.size
    done = 0

    def step(k: int) -> None:
        nonlocal done
        done += k
        if progress is not None:
            progress(min(done, total), total)

    shift = 1 if straight_wins else 0
    for i, st in starts:
        sweep.append(st.sample(i + shift))
        sweep.extend(t.sample(i + shift) for t in _trace(ctx, st, lengths, tried, step))
    if progress is not None:
        progress(total, total)
    sweep.sort(key=lambda smp: (smp.specified_speed_m, smp.candidate))

    if straight_wins:
        c = candidates[0]
        return _assemble(problem, options, c.path_m, c.path_length_m, c.line_integral, 0.0, math.inf, lo, hi,
                         ActiveBound.STRAIGHT, sweep, candidates, 0)
    best = optima[0]
    mult = best.multiplier_per_s
    path = _class_path(ctx, best)
    bound = _bound_name(problem, path, best.length_m, mult, lo, hi, upper_name)
    return _assemble(problem, options, path, best.length_m, best.product, best.miss_m, mult, lo, hi, bound,
                     sweep, candidates, 0)


# --------------------------------------------------------------------------- warm start


def _warm_applies(problem: PlanningProblem, options: PlannerOptions, warm: PathPlan, lo: float, hi: float) -> bool:
    """Whether ``warm`` is ``problem`` with a looser upper bound (``lo``, ``hi`` metres: ``problem``'s range).

    The new bound ``hi`` may cut ``warm``'s chosen path by at most ``_WARM_MAX_CHANGE`` of its length.
    """
    old = warm.problem
    same_field = old.threats is problem.threats or old.threats.sources == problem.threats.sources
    old_lo, old_hi = warm.length_range_m
    return (
        options == warm.options and same_field
        and np.array_equal(old.start_m, problem.start_m) and np.array_equal(old.goal_m, problem.goal_m)
        and old.area_m == problem.area_m and abs(lo - old_lo) <= 1e-12 * lo
        and (1.0 - _WARM_MAX_CHANGE) * warm.path_length_m <= hi <= old_hi * (1.0 + 1e-12)
        and len(warm.candidates) > 0 and math.isfinite(warm.multiplier_per_s)
    )


def _warm_scaling(problem: PlanningProblem, hi: float) -> Scaling | None:
    """The BVP's scaling for a warm start: the peak of f on a 41 x 41 lattice over the search box (``None``: f = 0)."""
    x0, x1, y0, y1 = _search_box(problem, hi)
    gx, gy = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
    peak = float(np.max(problem.threats.value(np.vstack((gx.ravel(), gy.ravel())))))
    if not (math.isfinite(peak) and peak > 0.0):
        return None
    return Scaling(origin_m=problem.start_m, length_m=problem.chord_m, rate_per_s=peak)


def _warm_class(ctx: _Context, c: Candidate, tried: list[_State]) -> _ClassBest | None:
    """Candidate ``c`` of a looser plan continued to the upper bound ``ctx.hi``, or ``None``.

    Off the area's edge: the fixed-length BVP at ``ctx.hi`` started from ``c``'s path and
    multiplier (:func:`~gcsplan.planner.bvp.initial_state`).  Held by the area, or where that
    solve fails: the fine polish (as :func:`_polish_classes` makes it) started from ``c``'s path.
    """
    problem, scaling, lo, hi = ctx.problem, ctx.scaling, ctx.lo, ctx.hi
    area = problem.area_m
    guess = GridPath(path_m=c.path_m, length_m=c.path_length_m, line_integral=c.grid_line_integral,
                     multiplier_per_s=c.multiplier_per_s)
    mult = max(c.multiplier_per_s, 0.0)
    if area is None or not touches_area(c.path_m, area):
        nodes = int(min(max(2 * c.path_m.shape[1] - 1, 61), 801))
        s0, y0 = initial_state(c.path_m, mult / scaling.rate_per_s, hi / scaling.length_m, problem.threats,
                               scaling, nodes)
        st = _fixed(ctx, s0, y0, hi)
        tried.append(st)
        if st.converged:
            return _ClassBest(state=st, polished=None, product=st.product, length_m=st.length_m,
                              multiplier_per_s=st.sol.multiplier_per_s, miss_m=st.miss_m, guess=guess,
                              signature=c.signature)
    fine = polish_path(problem.threats, c.path_m, area_m=area, length_range_m=(lo, hi), multiplier_per_s=mult,
                       segments=_POLISH_SEGMENTS, coarsest_segments=2 * _POLISH_COARSE_SEGMENTS, method=_POLISH_METHOD,
                       gauss_points=_ROUGH_FINE_GAUSS if _finer_than_mesh(ctx, c.path_m) else 3)
    if fine.length_violation_m > 1e-6 * problem.chord_m:
        return None
    product = line_integral_of_polyline(problem.threats, fine.path_m)
    return _ClassBest(state=None, polished=fine, product=product, length_m=fine.length_m,
                      multiplier_per_s=fine.multiplier_per_s, miss_m=0.0, guess=guess, signature=c.signature)


def _warm_plan(problem: PlanningProblem, options: PlannerOptions, warm: PathPlan) -> PathPlan | None:
    """``problem`` planned from ``warm``, a plan of it with a looser upper bound, or ``None`` (plan afresh).

    The optimum over a smaller set that contains the larger set's optimum is that optimum; so a
    candidate of ``warm`` whose length meets the new bound is still its class's best and is
    kept, and only the others are continued (:func:`_warm_class`).  The classes ``warm`` did not
    refine cost more than ``class_cost_ratio`` times the best on the grid, far beyond what
    shortening the chosen path by ``_WARM_MAX_CHANGE`` adds.  ``None`` when the warm start does not apply
    (:func:`_warm_applies`), when a candidate whose continuation failed was cheaper than the new
    best (it might still win), or when the straight segment would now win.  The sweep is
    ``warm``'s samples inside the new range (a BVP solve at a given ``Ṽ`` does not depend on the
    bound) plus the continued classes' solves at the new bound; nothing is traced again, so the
    chosen path is the same with and without a sweep.
    """
    lo, hi, upper_name = _length_range(problem, options)
    if not _warm_applies(problem, options, warm, lo, hi):
        return None
    scaling = _warm_scaling(problem, hi)
    if scaling is None:
        return None
    ctx = _Context(problem=problem, options=options, scaling=scaling, lo=lo, hi=hi)
    tried: list[_State] = []
    optima: list[tuple[_ClassBest, int]] = []  # continued classes, with their index in ``warm``
    failed: list[float] = []
    kept: list[Candidate] = []
    for c in warm.candidates:
        if lo * (1.0 - 1e-9) <= c.path_length_m <= hi * (1.0 + 1e-9):
            kept.append(c)
            continue
        best = _warm_class(ctx, c, tried)
        if best is None:
            failed.append(c.line_integral)
        else:
            optima.append((best, c.index))
    values = [o.product for o, _k in optima] + [c.line_integral for c in kept]
    if not values:
        return None
    top = min(values)
    if any(v < top for v in failed):
        return None
    if lo <= problem.chord_m * (1.0 + 1e-12):
        seg = np.vstack((np.linspace(problem.start_m[0], problem.goal_m[0], 2),
                         np.linspace(problem.start_m[1], problem.goal_m[1], 2)))
        if line_integral_of_polyline(problem.threats, seg, samples_per_segment=FINEST_SIMPSON_SAMPLES) < top:
            return None
    entries: list[tuple[float, int, _ClassBest | Candidate]] = (
        [(o.product, k, o) for o, k in optima] + [(c.line_integral, c.index, c) for c in kept])
    entries.sort(key=lambda e: e[0])
    candidates: list[Candidate] = []
    sweep: list[SweepSample] = []
    renumber: dict[int, int] = {}
    for i, (_value, old_index, entry) in enumerate(entries):
        renumber[old_index] = i
        if isinstance(entry, Candidate):
            candidates.append(replace(entry, index=i))
            continue
        o = entry
        if o.polished is not None:
            path = o.polished.path_m
            converged, reason = o.polished.converged, "" if o.polished.converged else f"polish: {o.polished.message}"
        else:
            assert o.state is not None  # a class without a polished path is a BVP optimum
            path = o.state.sol.path_m(np.linspace(0.0, 1.0, 401))
            path.setflags(write=False)
            converged, reason = True, ""
            sweep.append(o.state.sample(i))
        candidates.append(Candidate(
            index=i, signature=o.signature, path_m=path, path_length_m=o.length_m, line_integral=o.product,
            terminal_miss_m=o.miss_m, multiplier_per_s=o.multiplier_per_s, grid_line_integral=o.guess.line_integral,
            converged=converged, reason=reason,
        ))
    # A BVP solve at a given Ṽ does not depend on the bound: warm's samples inside the new range stay.
    sweep.extend(replace(smp, candidate=renumber[smp.candidate]) for smp in warm.sweep
                 if smp.candidate in renumber and smp.specified_speed_m <= hi * (1.0 + 1e-9))
    sweep.sort(key=lambda smp: (smp.specified_speed_m, smp.candidate))
    first = entries[0][2]
    if isinstance(first, Candidate):
        # Still admissible, the old choice stands, with its dense path when it was warm's choice.
        path = warm.path_m if first is warm.candidates[warm.chosen] else first.path_m
        length, product = first.path_length_m, first.line_integral
        miss, mult = first.terminal_miss_m, first.multiplier_per_s
    else:
        path = _class_path(ctx, first)
        length, product, miss, mult = first.length_m, first.product, first.miss_m, first.multiplier_per_s
    bound = _bound_name(problem, path, length, mult, lo, hi, upper_name)
    return _assemble(problem, options, path, length, product, miss, mult, lo, hi, bound, sweep, candidates, 0,
                     warm_started=True)
