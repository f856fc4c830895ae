"""The 2D planning problem of the seed's section III.A and its admissible path lengths.

Lengths are metres, speeds m/s, times s; points are ``(2,)`` arrays (east, north) in the
local frame.

Derivation of the admissible specified speed (Step 1 of the seed's algorithm)
-----------------------------------------------------------------------------
The seed's printed inequalities before eq. (11) are garbled (both read ``L <= ...``).  With the
change of variable ``s = t / T`` of eq. (11) the specified speed ``Ṽ = V T`` of eq. (13) is the
length of the path.  A path of length ``Ṽ`` is admissible when it can be flown at a constant
speed ``V ∈ [V1, V2]`` in a time ``T = Ṽ / V ∈ [T1, T2]`` (eq. (14)).  The set of products
``{V T : V ∈ [V1, V2], T ∈ [T1, T2]}`` of two intervals of non-negative numbers is the interval
``[V1 T1, V2 T2]``.  A path from A to B is at least as long as the chord, so::

    Ṽ ∈ [max(|AB|, V1 T1), V2 T2]                                   (Ṽ-range)

and the problem is infeasible when ``|AB| > V2 T2`` (the goal cannot be reached in time even
flying straight at full speed) or ``V1 T1 > V2 T2`` (empty limits; impossible once the ranges
are validated).  For a given admissible ``Ṽ`` the admissible speeds are
``V ∈ [max(V1, Ṽ / T2), min(V2, Ṽ / T1)]``, never empty inside (Ṽ-range); by Proposition 1
the risk ``J = Ṽ J_aux / V`` is least at the largest of them, :func:`fastest_speed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InfeasibleError
from ..threats import ThreatField

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = [
    "PlanningProblem",
    "problem_from_scenario",
    "admissible_length_range",
    "length_bounds",
    "admissible_speed_range",
    "fastest_speed",
]


def _point(name: str, value: ArrayLike) -> NDArray[np.float64]:
    p = np.array(value, dtype=float)
    if p.shape != (2,):
        raise ValueError(f"planner: {name}: expected shape (2,), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"planner: {name}: must be finite, got {p.tolist()}")
    p.setflags(write=False)
    return p


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanningProblem:
    """The 2D problem (8)-(10): fly from ``start_m`` to ``goal_m`` minimising ``∫ f dt``.

    ``threats``
        the hazard-rate field f (per second) in metres.
    ``start_m``, ``goal_m``
        A and B, shape ``(2,)``, metres (read-only arrays).
    ``speed_range_m_s``
        ``(V1, V2)``, ``0 < V1 <= V2 < inf``.
    ``time_range_s``
        ``(T1, T2)``, ``0 <= T1 <= T2``; ``T2`` may be ``inf``.
    ``area_m``
        optional planning area ``(x_min, x_max, y_min, y_max)`` in metres that must contain
        the path (for instance the terrain extent); it must contain A and B.
    ``max_length_m``
        optional upper bound on the path length in metres (range, fuel), besides ``V2 T2``.
    """

    threats: ThreatField
    start_m: NDArray[np.float64]
    goal_m: NDArray[np.float64]
    speed_range_m_s: tuple[float, float]
    time_range_s: tuple[float, float]
    area_m: tuple[float, float, float, float] | None = None
    max_length_m: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.threats, ThreatField):
            raise TypeError(f"planner: threats: expected a ThreatField, got {type(self.threats).__name__}")
        a = _point("start_m", self.start_m)
        b = _point("goal_m", self.goal_m)
        object.__setattr__(self, "start_m", a)
        object.__setattr__(self, "goal_m", b)
        if float(np.hypot(*(b - a))) == 0.0:
            raise ValueError(f"planner: goal_m: must differ from start_m, both are {a.tolist()}")
        v1, v2 = (float(v) for v in self.speed_range_m_s)
        if not (math.isfinite(v1) and math.isfinite(v2) and 0.0 < v1 <= v2):
            raise ValueError(f"planner: speed_range_m_s: expected finite 0 < V1 <= V2, got ({v1!r}, {v2!r})")
        t1, t2 = (float(t) for t in self.time_range_s)
        if not (math.isfinite(t1) and not math.isnan(t2) and 0.0 <= t1 <= t2):
            raise ValueError(f"planner: time_range_s: expected 0 <= T1 <= T2 with T1 finite, got ({t1!r}, {t2!r})")
        object.__setattr__(self, "speed_range_m_s", (v1, v2))
        object.__setattr__(self, "time_range_s", (t1, t2))
        if self.area_m is not None:
            box = tuple(float(v) for v in self.area_m)
            if len(box) != 4 or not all(math.isfinite(v) for v in box) or not (box[0] < box[1] and box[2] < box[3]):
                raise ValueError("planner: area_m: expected finite (x_min, x_max, y_min, y_max) with x_min < x_max,"
                                 f" y_min < y_max, got {self.area_m!r}")
            for name, p in (("start_m", a), ("goal_m", b)):
                if not (box[0] <= p[0] <= box[1] and box[2] <= p[1] <= box[3]):
                    raise ValueError(f"planner: {name}: {p.tolist()} lies outside area_m {box}")
            object.__setattr__(self, "area_m", box)
        if self.max_length_m is not None:
            m = float(self.max_length_m)
            if not (m > 0.0) or math.isnan(m):
                raise ValueError(f"planner: max_length_m: must be > 0, got {self.max_length_m!r}")
            object.__setattr__(self, "max_length_m", m)

    @property
    def chord_m(self) -> float:
        """``|AB|``, metres."""
        return float(np.hypot(*(self.goal_m - self.start_m)))


def admissible_length_range(problem: PlanningProblem) -> tuple[float, float]:
    """``(Ṽ_min, Ṽ_max) = (max(|AB|, V1 T1), min(V2 T2, max_length_m))`` in metres (module docstring).

    ``Ṽ_max`` is ``inf`` when ``T2`` is and no ``max_length_m`` is given.  Raises
    :class:`InfeasibleError` naming the numbers when the straight distance exceeds the upper
    bound or the range is empty.
    """
    lo, hi, _ = length_bounds(problem)
    return lo, hi


def length_bounds(problem: PlanningProblem) -> tuple[float, float, str]:
    """:func:`admissible_length_range` plus the name of the binding upper bound.

    The name is ``"speed_time"`` (``V2 T2``) or ``"max_length"`` (``problem.max_length_m``).
    """
    (v1, v2), (t1, t2) = problem.speed_range_m_s, problem.time_range_s
    chord = problem.chord_m
    hi, which = v2 * t2, "speed_time"
    # Messages name the scenario keys the limits come from (vehicle.speed_m_s = [V1, V2],
    # vehicle.flight_time_s = [T1, T2], route.max_length), the words a user can act on.
    if chord > hi:
        raise InfeasibleError(
            f"vehicle.flight_time_s: the straight distance |AB| = {chord:.6g} m exceeds V2*T2 = {v2:.6g} m/s *"
            f" {t2:.6g} s = {hi:.6g} m, the longest path the top speed flies in the longest flight time"
        )
    if problem.max_length_m is not None and problem.max_length_m < hi:
        hi, which = problem.max_length_m, "max_length"
        if chord > hi:
            raise InfeasibleError(
                f"route.max_length: the straight distance |AB| = {chord:.6g} m exceeds the maximum length {hi:.6g} m"
            )
    lo = max(chord, v1 * t1)
    if lo > hi:
        # V1 T1 <= V2 T2 always (V1 <= V2, T1 <= T2): only a maximum length can be shorter.
        raise InfeasibleError(
            f"vehicle.flight_time_s: the shortest admissible length V1*T1 = {v1:.6g} m/s * {t1:.6g} s = {v1 * t1:.6g} m"
            f" exceeds the longest, {hi:.6g} m (route.max_length)"
        )
    return lo, hi, which


def admissible_speed_range(problem: PlanningProblem, length_m: float) -> tuple[float, float]:
    """Speeds ``[max(V1, Ṽ/T2), min(V2, Ṽ/T1)]`` (m/s) that fly ``length_m`` within ``[T1, T2]``.

    Returns ``(lo, hi)``; ``lo > hi`` means no admissible speed for this length.
    """
    (v1, v2), (t1, t2) = problem.speed_range_m_s, problem.time_range_s
    lo = max(v1, length_m / t2) if t2 > 0.0 else math.inf
    hi = min(v2, length_m / t1) if t1 > 0.0 else v2
    return lo, hi


def fastest_speed(problem: PlanningProblem, length_m: float) -> float:
    """The largest admissible speed for a path of ``length_m`` metres (Proposition 1), m/s.

    Raises :class:`InfeasibleError` if no speed is admissible for that length.
    """
    lo, hi = admissible_speed_range(problem, length_m)
    if lo > hi * (1.0 + 1e-12):
        raise InfeasibleError(
            f"vehicle.flight_time_s: no admissible speed flies a path of {length_m:.6g} m within the flight times;"
            f" it needs V in [{lo:.6g}, {hi:.6g}] m/s (vehicle.speed_m_s and length / T2 .. length / T1)")
    return hi


def _intersect(a: tuple[float, float, float, float] | None, b: tuple[float, float, float, float] | None):
    if a is None or b is None:
        return a if b is None else b
    return (max(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), min(a[3], b[3]))


def problem_from_scenario(scenario: Scenario) -> PlanningProblem:
    """The 2D problem of a loaded scenario: its threats, route, vehicle limits and length bound.

    The planning area is the scenario's ``route.area`` intersected with the terrain's extent
    (a path must stay where the terrain is known), or None when neither bounds it.
    """
    v = scenario.vehicle
    area = _intersect(scenario.area_m, scenario.terrain.extent_m)
    return PlanningProblem(
        threats=scenario.threats, start_m=np.array(scenario.start_xy_m), goal_m=np.array(scenario.goal_xy_m),
        speed_range_m_s=(v.speed_min_m_s, v.speed_max_m_s), time_range_s=(v.flight_time_min_s, v.flight_time_max_s),
        area_m=area, max_length_m=scenario.max_length_m,
    )
