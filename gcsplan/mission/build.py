"""From a time-parameterised 3D trajectory to mission items an autopilot flies.

The autopilot flies straight legs between consecutive NAV_WAYPOINT items, its altitude
linear along each leg.  :func:`simplify_trajectory` picks as few trajectory stations as
waypoints as it can (greedy farthest reach, exponential then binary search over the next
station, with one leg of lookahead: of the farthest leg, it with its item raised, and two
shorter legs, the one whose next leg reaches farthest; near-optimal, not proven optimal)
such that every leg

- stays within ``tolerance_m`` of the planned trajectory horizontally (the distance from
  each station between the leg's ends to the leg),
- and vertically (the leg's altitude against the station's, at the station's projection),
- keeps ``clearance_m`` above the terrain (and below the ceiling) along the whole leg,
  checked every ``check_step_m`` metres against the terrain model at the points a
  validator with that step samples, not only at the items,
- and climbs and descends within the vehicle's gradient limits, over the leg's length
  less what rounding its ends in a mission file can take off it (:data:`POSITION_ERROR_M`).

A waypoint's altitude may be raised above the trajectory by up to the vertical tolerance
when that lets a leg clear the terrain: each leg's end altitude is the lowest value that
satisfies its constraints (a 1D linear feasibility problem), so the mission stays as low as
the trajectory.  On a trajectory that meets the limits along its own polyline, as
:func:`gcsplan.trajectory.lift_path` makes it, the leg from an item on the trajectory to the
next station is always feasible.  A raised item can dead-end where the trajectory runs along
the edge of the band (descending at the gradient limit just under the ceiling, say): the
search then goes back to the last item on the trajectory and continues with legs that end on
it until past that station, so it never dead-ends on such a trajectory.
:func:`build_mission` then adds home, takeoff, the speed command and the end action for the
autopilot flavour, and converts altitudes to the mission's frame.

A build tests a few thousand candidate legs.  What a test needs that does not depend on the
altitudes (the stations' projections on the leg, the terrain under it) is computed once per
station pair and kept for later builds of the same stations; the exponential search's legs from
one station have their terrain fetched in one call; a leg is first checked at the station that
rejected the last leg from the same start; the deviations and clearance are worked out for the
kept legs only.  The tests evaluate the same expressions as a plain search, so the waypoints are
the same to the last bit (``tests/test_mission_build_speed.py``).

Points are ``(3, n)`` arrays: x east, y north (local metres), z metres AMSL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import InfeasibleError, OutOfTerrainError, PlanningError
from ..geo import LocalFrame
from ..scenario import AltitudeFrame, AltitudePolicy, Autopilot, EndAction, MissionOptions
from ..terrain import Terrain
from .items import MavCmd, MavFrame, Mission, MissionItem, frame_for_altitude

__all__ = [
    "TrajectoryLike",
    "Simplification",
    "BuiltMission",
    "simplify_trajectory",
    "build_mission",
    "mission_from_scenario",
    "POSITION_ERROR_M",
    "clear_caches",
]

# Numerical slack of the feasibility tests, metres.
_SLACK_M = 1e-9

# Terrain samples per check step along a leg.
_REFINE = 4
_MIN_CHECK_STEP_M = 0.25
# Terrain under candidate legs, by the leg's ends and sample count, per terrain object: a leg between
# two given stations is tested many times (different start altitudes, rebuilds of a trajectory whose
# altitudes changed but whose stations did not).  Bounded: cleared when it holds this many legs.
_GROUND_CACHE_LEGS = 50_000
_ground_cache: dict[tuple[int, bytes, int], NDArray[np.float64] | None] = {}
_ground_cache_owner: list[object] = []  # the terrains whose ids key the cache (kept alive with it)

# Cached terrain-sample fractions of a leg (see _fractions), by check count; bounded.
_FRACTIONS_MAX = 4096
_FRACTIONS: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}

# Horizontal figures of candidate legs (see _seen_geometry), by station set; bounded.
_GEOMETRY_SETS = 3
_GEOMETRY_FLOATS = 2_000_000
_GEOMETRY: dict[tuple[bytes, float, float], _SeenGeometry] = {}

# Stations of a long candidate leg looked at first for a quick rejection (see _leg).
_SPARSE = 32

# Stations tried after the next one when the leg to the next one fails.
_SCAN = 64

POSITION_ERROR_M = 1e-5
"""How far (m) an item's position may move when written to a mission file: 1e-10 degree of
latitude is 1.1e-5 m, and rounding to it moves a point by at most ~7e-6 m."""


def clear_caches() -> None:
    """Forget what builds keep for the next ones (legs' horizontal figures, terrain under legs): for
    benchmarks that time a cold build, or to free the memory (tens of MB at most)."""
    _ground_cache.clear()
    _ground_cache_owner.clear()
    _GEOMETRY.clear()
    _FRACTIONS.clear()


class TrajectoryLike(Protocol):
    """What mission building reads from a trajectory (see :class:`gcsplan.Trajectory`).

    :func:`build_mission` also reads ``climb_gradient_limit`` and ``descent_gradient_limit``
    (dimensionless) when the trajectory has them, and bounds the legs' slopes by them.
    Read-only members, so a frozen dataclass (a :class:`gcsplan.Trajectory`) matches.
    """

    @property
    def t_s(self) -> NDArray[np.float64]: ...
    @property
    def xyz_m(self) -> NDArray[np.float64]: ...
    @property
    def distance_m(self) -> NDArray[np.float64]: ...
    @property
    def speed_m_s(self) -> float: ...


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Simplification:
    """The chosen waypoints of a trajectory.

    ``indices`` ``(k,)`` the trajectory stations used (first and last included);
    ``xyz_m`` ``(3, k)`` their positions, z possibly raised (m AMSL); read-only arrays.
    ``max_horizontal_deviation_m``, ``max_vertical_deviation_m``: the largest deviation of
    the trajectory from the legs; ``min_leg_clearance_m``: the least height above terrain
    along the legs (checked every ``check_step_m`` metres, m).
    """

    indices: NDArray[np.intp]
    xyz_m: NDArray[np.float64]
    max_horizontal_deviation_m: float
    max_vertical_deviation_m: float
    min_leg_clearance_m: float
    check_step_m: float


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class BuiltMission:
    """A planned mission and how well it follows its trajectory (for reports and summary.json)."""

    mission: Mission
    simplification: Simplification
    altitude_frame: AltitudeFrame

    @property
    def max_deviation_m(self) -> float:
        """The larger of the horizontal and vertical deviations, metres."""
        s = self.simplification
        return max(s.max_horizontal_deviation_m, s.max_vertical_deviation_m)


@dataclass(frozen=True, slots=True)
class _Limits:
    """What every leg must meet (see :func:`simplify_trajectory`); gradients None for no limit."""

    clearance_m: float
    ceiling_m: float | None
    tol_h: float
    tol_v: float
    step_m: float
    climb: float | None
    descent: float | None
    shrink_m: float
    small_descent_m: float | None = None


def _ground_key(terrain: Terrain, a: NDArray, b: NDArray, t: NDArray) -> tuple[int, bytes, int]:
    """The cache key of the leg ``a`` -> ``b`` sampled at ``t``, making room for it (see :data:`_ground_cache`)."""
    if len(_ground_cache) >= _GROUND_CACHE_LEGS:
        _ground_cache.clear()
        _ground_cache_owner.clear()
    if not any(o is terrain for o in _ground_cache_owner):
        _ground_cache_owner.append(terrain)
    return (id(terrain), a.tobytes() + b.tobytes(), t.size)


def _ground(terrain: Terrain, a: NDArray, b: NDArray, t: NDArray) -> NDArray[np.float64] | None:
    """Terrain heights at ``a + t (b - a)`` (None when a sample is outside the data), cached."""
    key = (id(terrain), a.tobytes() + b.tobytes(), t.size)
    if key in _ground_cache:
        return _ground_cache[key]
    key = _ground_key(terrain, a, b, t)
    d = b - a
    try:
        ground: NDArray[np.float64] | None = np.asarray(
            terrain.height_m(np.vstack((a[0] + t * d[0], a[1] + t * d[1]))), dtype=float)
    except OutOfTerrainError:
        ground = None
    _ground_cache[key] = ground
    return ground


def _prefetch_ground(terrain: Terrain, a: NDArray, ends: list[NDArray], ts: list[NDArray]) -> None:
    """Put the terrain heights of the legs from ``a`` to each of ``ends`` (at the fractions ``ts``) in the
    cache (:func:`_ground`), those not there yet in one terrain call: a call costs tens of
    microseconds before its first point.  A height is the same figure among others as alone (the
    terrain models are pointwise); a batch with a point outside the data is done leg by leg."""
    keys: list[tuple[int, bytes, int]] = []
    xs: list[NDArray] = []
    ys: list[NDArray] = []
    for b, t in zip(ends, ts, strict=True):
        if (id(terrain), a.tobytes() + b.tobytes(), t.size) in _ground_cache:
            continue
        keys.append(_ground_key(terrain, a, b, t))
        d = b - a
        xs.append(a[0] + t * d[0])
        ys.append(a[1] + t * d[1])
    if len(keys) < 2:
        return  # _ground does one leg as well
    try:
        heights = np.asarray(terrain.height_m(np.vstack((np.concatenate(xs), np.concatenate(ys)))), dtype=float)
    except OutOfTerrainError:
        return
    start = 0
    for key, x in zip(keys, xs, strict=True):
        _ground_cache[key] = heights[start : start + x.size]
        start += x.size


def _fractions(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t, 1 - t)`` for the ``_REFINE (n - 1)`` terrain samples of a leg checked at ``n`` points
    (``t`` in (0, 1], the leg's start left out), read-only and cached: a build asks for the same
    few sizes thousands of times, and ``linspace`` costs more than the arithmetic on them."""
    got = _FRACTIONS.get(n)
    if got is None:
        t = np.linspace(0.0, 1.0, _REFINE * (n - 1) + 1)[1:]
        one_minus = 1.0 - t
        t.setflags(write=False)
        one_minus.setflags(write=False)
        if len(_FRACTIONS) >= _FRACTIONS_MAX:
            _FRACTIONS.clear()
        got = _FRACTIONS[n] = (t, one_minus)
    return got


# The figures of a candidate leg that depend on the stations' horizontal positions only (not on
# altitudes): None when the leg fails its horizontal tolerance, else (length, horizontal deviation,
# u, 1 - u, pos, u[pos], 1 - u[pos], t, 1 - t) with u the inner stations' projections on the leg,
# pos where u > 0, and t the terrain samples' fractions.
_Geometry = tuple[float, float, NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_] | None,
                  NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def _geometry(xyz: NDArray, i: int, j: int, lim: _Limits, witness: int = -1) -> tuple[_Geometry | None, int]:
    """The horizontal figures of the leg from station ``i`` to ``j`` (see :data:`_Geometry`), None when
    it deviates more than ``lim.tol_h`` or has no length, and the station that rejected it (-1 if none).

    ``witness``: a station looked at first when it is between ``i`` and ``j``, the one that rejected an
    earlier leg from ``i``: the search's longer legs from one station fail on the same few stations.
    A station's distance is the same figure alone as among all of them, so when it alone is over
    the tolerance, so is the largest; the outcome is the same as looking at all of them.
    """
    a, b = xyz[:2, i], xyz[:2, j]
    d = b - a
    length2 = float(d @ d)
    if length2 == 0.0:
        return None, -1
    ax, ay, dx, dy = float(a[0]), float(a[1]), float(d[0]), float(d[1])
    too_far = lim.tol_h + _SLACK_M
    if i < witness < j:
        w = xyz[:2, witness : witness + 1]
        uw = np.minimum(np.maximum(((w[0] - ax) * dx + (w[1] - ay) * dy) / length2, 0.0), 1.0)
        if float(np.hypot(w[0] - (ax + uw * dx), w[1] - (ay + uw * dy))[0]) > too_far:
            return None, witness
    inner = xyz[:2, i + 1 : j]
    if inner.shape[1] > 4 * _SPARSE:
        # A long leg fails on a few of its stations when it fails at all: look at every k-th first
        # (the same distances, so the same outcome when they reject it; else all of them below).
        stride = inner.shape[1] // _SPARSE
        few = inner[:, ::stride]
        uf = np.minimum(np.maximum(((few[0] - ax) * dx + (few[1] - ay) * dy) / length2, 0.0), 1.0)
        dist = np.hypot(few[0] - (ax + uf * dx), few[1] - (ay + uf * dy))
        k = int(dist.argmax())
        if float(dist[k]) > too_far:
            return None, i + 1 + k * stride
    # Horizontal: distance of the stations in between to the segment.
    u = np.minimum(np.maximum(((inner[0] - ax) * dx + (inner[1] - ay) * dy) / length2, 0.0), 1.0)
    horizontal = 0.0
    if inner.shape[1]:
        dist = np.hypot(inner[0] - (ax + u * dx), inner[1] - (ay + u * dy))
        k = int(dist.argmax())
        horizontal = float(dist[k])
        if horizontal > too_far:
            return None, i + 1 + k
    length = math.sqrt(length2)
    pos = u > 1e-12
    if pos.all():
        uu, kept = u, None
    elif pos.any():
        uu, kept = u[pos], pos
    else:
        uu, kept = u[:0], pos
    n = max(2, math.ceil(length / lim.step_m) + 1)
    t, one_minus_t = _fractions(n)
    return (length, horizontal, u, 1.0 - u, kept, uu, 1.0 - uu, t, one_minus_t), -1


class _SeenGeometry:
    """The horizontal figures of the legs already tested between the stations of one station set, by
    ``(i, j)`` (see :func:`_seen_geometry`); forgets them all when they hold :data:`_GEOMETRY_FLOATS`
    numbers.  ``witness``: by station, the station that last rejected a leg from it (see :func:`_geometry`)."""

    __slots__ = ("floats", "legs", "witness")

    def __init__(self) -> None:
        self.legs: dict[tuple[int, int], _Geometry | None] = {}
        self.floats = 0
        self.witness: dict[int, int] = {}

    def get(self, xyz: NDArray, i: int, j: int, lim: _Limits) -> _Geometry | None:
        key = (i, j)
        legs = self.legs
        if key in legs:
            return legs[key]
        geo, worst = _geometry(xyz, i, j, lim, self.witness.get(i, -1))
        if worst >= 0:
            self.witness[i] = worst
        if geo is not None:
            self.floats += 4 * geo[2].size
            if self.floats > _GEOMETRY_FLOATS:
                legs.clear()
                self.floats = 0
        legs[key] = geo
        return geo


def _seen_geometry(pts: NDArray, lim: _Limits) -> _SeenGeometry:
    """The cached horizontal figures of the legs between the stations of ``pts`` (3, m) at ``lim``'s
    tolerance and check step: a build tests each pair at several altitudes, and the rebuilds of a
    trajectory whose altitudes were raised (the flown-clearance rounds, slower speeds) have the same
    stations.  The last :data:`_GEOMETRY_SETS` station sets are kept."""
    key = (pts[:2].tobytes(), lim.tol_h, lim.step_m)
    seen = _GEOMETRY.pop(key, None)
    _GEOMETRY[key] = seen = _SeenGeometry() if seen is None else seen  # most recent last
    while len(_GEOMETRY) > _GEOMETRY_SETS:
        del _GEOMETRY[next(iter(_GEOMETRY))]
    return seen


class _LegTests:
    """The leg tests of one build over the stations ``pts`` (3, m) at ``lim`` (see :meth:`end_altitude`).

    Holds what the tests share: the horizontal figures of each station pair (:class:`_SeenGeometry`,
    kept across builds of the same stations), the terrain under each pair tested with the clearance
    and the ceiling already added (this build's), the stations' vertical band ends as arrays and
    their altitudes as Python floats.  A build tests each pair at several start altitudes and
    thousands of pairs in all: each test is a dozen array operations on these, and the deviations
    and clearance of a leg are worked out only for the legs kept (:meth:`figures`).
    """

    __slots__ = ("grounds", "lim", "pts", "seen", "terrain", "z", "z_high", "z_low")

    def __init__(self, pts: NDArray[np.float64], terrain: Terrain, lim: _Limits) -> None:
        self.pts = pts
        self.terrain = terrain
        self.lim = lim
        self.seen = _seen_geometry(pts, lim)
        self.z: list[float] = pts[2].tolist()
        self.z_low = pts[2] - lim.tol_v
        self.z_high = pts[2] + lim.tol_v
        # (ground, ground + clearance, ground + ceiling or None) by station pair; None off the terrain data.
        self.grounds: dict[tuple[int, int], tuple[NDArray[np.float64], NDArray[np.float64],
                                                  NDArray[np.float64] | None] | None] = {}

    def _ground(self, i: int, j: int, t: NDArray[np.float64]) -> tuple[
            NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None] | None:
        key = (i, j)
        grounds = self.grounds
        if key in grounds:
            return grounds[key]
        ground = _ground(self.terrain, self.pts[:2, i], self.pts[:2, j], t)
        lim = self.lim
        got = None if ground is None else (
            ground, ground + lim.clearance_m, None if lim.ceiling_m is None else ground + lim.ceiling_m)
        grounds[key] = got
        return got

    def end_altitude(self, i: int, j: int, z_i: float, lift: float = 0.0) -> float | None:
        """The end altitude (m AMSL) of the leg from station ``i`` at ``z_i`` to station ``j``, None when
        no altitude makes it feasible.

        It is the lowest in the interval every constraint leaves, each one linear in ``z_j``: the
        band ``[z, z + tol_v]`` of the trajectory at ``j``, the vertical band at every station in
        between, the clearance (and ceiling) at the terrain samples, and the gradient limits over
        the leg's horizontal length less ``shrink_m``; ``lift`` in [0, 1] picks a higher one
        instead, that fraction of the way up the interval.
        """
        band = self._band(i, j, z_i)
        return None if band is None else self._clear(i, j, z_i, lift, *band)

    def end_altitudes(self, i: int, js: list[int], z_i: float) -> list[float | None]:
        """:meth:`end_altitude` of the legs from station ``i`` at ``z_i`` to each of ``js`` in turn, up to
        the first infeasible one (the list is shorter when one is): the terrain under those that pass
        the horizontal and vertical tests is fetched in one call (:func:`_prefetch_ground`)."""
        bands: list[tuple[_Geometry, float, float]] = []
        for j in js:
            band = self._band(i, j, z_i)
            if band is None:
                break
            bands.append(band)
        if len(bands) > 1:
            _prefetch_ground(self.terrain, self.pts[:2, i], [self.pts[:2, j] for j in js[: len(bands)]],
                             [band[0][7] for band in bands])
        out: list[float | None] = []
        for j, band in zip(js, bands, strict=False):
            z_j = self._clear(i, j, z_i, 0.0, *band)
            out.append(z_j)
            if z_j is None:
                return out
        if len(bands) < len(js):
            out.append(None)
        return out

    def _band(self, i: int, j: int, z_i: float) -> tuple[_Geometry, float, float] | None:
        """The leg's geometry and the interval ``(lo, hi)`` the band at ``j``, the gradients and the
        stations in between leave its end altitude, None when it fails those tests."""
        lim = self.lim
        geo = self.seen.get(self.pts, i, j, lim)
        if geo is None:
            return None
        length, _, _, _, kept, uu, one_minus_uu, _, _ = geo
        # Vertical: z(u) = z_i (1 - u) + z_j u within tol_v of each station (its projection u > 0);
        # never below the trajectory at the item itself.
        z_track = self.z[j]
        lo, hi = z_track, z_track + lim.tol_v
        # Gradients over the length the leg may have once its ends are rounded.
        run = max(0.0, length - lim.shrink_m)
        if lim.climb is not None:
            hi = min(hi, z_i + lim.climb * run)
        if lim.descent is not None:
            lo = max(lo, z_i - lim.descent * run)
        if lo > hi + _SLACK_M:
            return None
        if uu.size:
            low, high = self.z_low[i + 1 : j], self.z_high[i + 1 : j]
            if kept is not None:
                low, high = low[kept], high[kept]
            share = z_i * one_minus_uu
            lo = max(lo, float(((low - share) / uu).max()))
            hi = min(hi, float(((high - share) / uu).min()))
            if lo > hi + _SLACK_M:
                return None
        return geo, lo, hi

    def _clear(self, i: int, j: int, z_i: float, lift: float, geo: _Geometry, lo: float, hi: float) -> float | None:
        """The end altitude of :meth:`end_altitude` from :meth:`_band`'s interval, with the terrain."""
        lim = self.lim
        t, one_minus_t = geo[7], geo[8]
        # Clearance (and ceiling) along the whole leg: at the samples a validator at step_m takes,
        # and _REFINE - 1 more between each two (the terrain can kink between them).
        got = self._ground(i, j, t)
        if got is None:
            return None
        ground, ground_clear, ground_ceiling = got
        start_share = z_i * one_minus_t
        lo = max(lo, float(((ground_clear - start_share) / t).max()))
        if ground_ceiling is not None:
            hi = min(hi, float(((ground_ceiling - start_share) / t).min()))
        if lo > hi + _SLACK_M:
            return None
        z_j = min(lo, hi) + lift * max(0.0, hi - lo)
        if lim.small_descent_m is not None and z_i - lim.small_descent_m < z_j < z_i:
            # A descent under GLIDE_SLOPE_MIN is flown at the leg's start: its end altitude must keep the
            # clearance over the whole leg.
            floor = float(ground.max()) + lim.clearance_m
            if floor > z_j:
                if floor > hi + _SLACK_M:
                    return None
                z_j = min(floor, hi)
        return z_j

    def figures(self, i: int, j: int, z_i: float, z_j: float) -> tuple[float, float, float]:
        """``(horizontal deviation, vertical deviation, least clearance)`` (m) of the leg from station
        ``i`` at ``z_i`` to ``j`` at ``z_j``, one :meth:`end_altitude` found feasible."""
        geo = self.seen.get(self.pts, i, j, self.lim)
        got = self._ground(i, j, geo[7]) if geo is not None else None
        if geo is None or got is None:
            raise RuntimeError(f"mission: the leg from station {i} to {j} was kept but is not feasible")
        _, horizontal, u, one_minus_u, _, _, _, t, one_minus_t = geo
        clearance = float((z_i * one_minus_t + z_j * t - got[0]).min())
        inner_z = self.pts[2, i + 1 : j]
        vertical = float(np.abs(z_i * one_minus_u + z_j * u - inner_z).max()) if u.size else 0.0
        return horizontal, max(vertical, abs(z_j - self.z[j])), clearance


def simplify_trajectory(
    xyz_m: NDArray[np.float64], terrain: Terrain, *, clearance_m: float, tolerance_m: float,
    vertical_tolerance_m: float | None = None, check_step_m: float | None = None,
    max_climb_gradient: float | None = None, max_descent_gradient: float | None = None,
    ceiling_m: float | None = None, position_error_m: float = POSITION_ERROR_M, lookahead: bool = True,
    small_descent_m: float | None = None,
) -> Simplification:
    """Fewest-waypoint legs through the stations of ``xyz_m`` ``(3, n)`` (module docstring).

    ``tolerance_m`` bounds the horizontal deviation, ``vertical_tolerance_m`` (default the
    same) the vertical one; ``check_step_m`` (default ``min(tolerance_m, 2 m)`` but at least 0.25 m, the
    validator's step) is the spacing of the terrain checks along legs.  ``max_climb_gradient``
    and ``max_descent_gradient`` (dimensionless, ``max_climb_m_s / V``; None for no limit)
    bound each leg's slope ``Δz / L`` over its horizontal length ``L`` shortened by twice
    ``position_error_m``, how far each item may move when its position is written to a file;
    ``ceiling_m`` (m above terrain, None for none) bounds the legs from above.  ``lookahead``
    (default True) weighs each leg by how far the next one reaches (module docstring); False
    takes the farthest leg with its item as low as it can be, several times faster.
    ``small_descent_m`` (ArduPlane's GLIDE_SLOPE_MIN, m; None: every leg is a straight line) makes
    a leg that descends less than it keep the clearance at its end altitude over its whole length,
    since such a descent is flown at the leg's start (:mod:`gcsplan.altitude_response`).

    When the trajectory itself meets these limits along its polyline (as
    :func:`gcsplan.trajectory.lift_path` makes it), a leg to the next station always exists
    (from an item on or above the trajectory, within the band) and the search cannot dead-end.
    Raises :class:`PlanningError` naming the station when no leg from it is feasible.
    """
    xyz = np.asarray(xyz_m, dtype=float)
    if xyz.ndim != 2 or xyz.shape[0] != 3 or xyz.shape[1] < 2:
        raise ValueError(f"mission: xyz_m: expected shape (3, n) with n >= 2, got {xyz.shape}")
    tol_h = float(tolerance_m)
    tol_v = tol_h if vertical_tolerance_m is None else float(vertical_tolerance_m)
    # At most the validator's 2 m; no finer than _MIN_CHECK_STEP_M, however small the tolerance (the
    # terrain is not resolved finer, and a 1.1 cm step sampled a 10 km leg 4e6 times).
    step = float(check_step_m) if check_step_m is not None else max(min(tol_h, 2.0), _MIN_CHECK_STEP_M)
    for name, v in (("tolerance_m", tol_h), ("vertical_tolerance_m", tol_v), ("check_step_m", step)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"mission: {name}: must be > 0, got {v!r}")
    for name, g in (("max_climb_gradient", max_climb_gradient), ("max_descent_gradient", max_descent_gradient)):
        if g is not None and not (math.isfinite(g) and g > 0.0):
            raise ValueError(f"mission: {name}: must be > 0 or None, got {g!r}")
    if ceiling_m is not None and not math.isfinite(ceiling_m):
        raise ValueError(f"mission: ceiling_m: must be finite or None, got {ceiling_m!r}")
    if not (math.isfinite(position_error_m) and position_error_m >= 0.0):
        raise ValueError(f"mission: position_error_m: must be >= 0, got {position_error_m!r}")
    lim = _Limits(clearance_m=float(clearance_m), ceiling_m=None if ceiling_m is None else float(ceiling_m),
                  tol_h=tol_h, tol_v=tol_v, step_m=step,
                  climb=None if max_climb_gradient is None else float(max_climb_gradient),
                  descent=None if max_descent_gradient is None else float(max_descent_gradient),
                  shrink_m=2.0 * float(position_error_m),
                  small_descent_m=None if small_descent_m is None or small_descent_m <= 0 else float(small_descent_m))
    # Drop repeated stations: a zero-length leg has no direction.
    keep = np.concatenate(([True], np.hypot(*np.diff(xyz[:2], axis=1)) > 0.0))
    keep[-1] = True
    station = np.flatnonzero(keep)
    pts = xyz[:, station]
    m = pts.shape[1]

    tests = _LegTests(pts, terrain, lim)
    test = tests.end_altitude

    reached: dict[tuple[int, float], tuple[int, float | None]] = {}

    def reach(i: int, z_i: float) -> tuple[int, float | None]:
        """The farthest station a leg from station ``i`` at ``z_i`` reaches, and that leg."""
        key = (i, z_i)
        if key in reached:
            return reached[key]
        # The next station is always feasible on a trajectory that meets the limits between
        # stations; a few more are tried for one that does not quite (rounding, short steps).
        best_j, best = i + 1, test(i, i + 1, z_i)
        for j in range(i + 2, min(i + 1 + _SCAN, m)):
            if best is not None:
                break
            best_j, best = j, test(i, j, z_i)
        if best is None:
            reached[key] = (i, best)
            return reached[key]
        # Exponential search for an infeasible reach, then binary search for the farthest feasible one.
        # The exponential search's legs (each tried only when the one before is feasible) are
        # tested as one run (their terrain in one call).
        probes = []
        span, j = 1, best_j
        while j < m - 1:
            span *= 2
            j = min(j + span, m - 1)
            probes.append(j)
        lo_j = best_j
        hi_j = None
        for j, r in zip(probes, tests.end_altitudes(i, probes, z_i), strict=False):  # up to the first failure
            if r is not None:
                lo_j, best_j, best = j, j, r
            else:
                hi_j = j
                break
        if hi_j is not None:
            while hi_j - lo_j > 1:
                mid = (lo_j + hi_j) // 2
                r = test(i, mid, z_i)
                if r is not None:
                    lo_j, best_j, best = mid, mid, r
                else:
                    hi_j = mid
        reached[key] = (best_j, best)
        return reached[key]

    def on_track(j: int, r: float | None) -> bool:
        return r is not None and r <= pts[2, j] + 1e-9

    def reach_on_track(i: int, z_i: float) -> tuple[int, float | None]:
        """The farthest station a leg from ``i`` reaches ending on the trajectory itself (not raised)."""
        best_j, best = i, None
        r = test(i, i + 1, z_i)
        if not on_track(i + 1, r):
            return best_j, best
        best_j, best, span, hi_j = i + 1, r, 1, None
        while best_j < m - 1:
            span *= 2
            j = min(best_j + span, m - 1)
            r = test(i, j, z_i)
            if on_track(j, r):
                best_j, best = j, r
            else:
                hi_j = j
                break
        if hi_j is not None:
            lo_j = best_j
            while hi_j - lo_j > 1:
                mid = (lo_j + hi_j) // 2
                r = test(i, mid, z_i)
                if on_track(mid, r):
                    lo_j, best_j, best = mid, mid, r
                else:
                    hi_j = mid
        return best_j, best

    chosen = [0]
    zs = [float(pts[2, 0])]
    i = 0
    # Up to this station legs must end on the trajectory: set after a dead end (below).
    on_track_until = -1
    retried: set[int] = set()
    while i < m - 1:
        z_i = zs[-1]
        best_j, best = reach_on_track(i, z_i) if i < on_track_until else reach(i, z_i)
        if best is None:  # best_j == i
            # A dead end: an item raised above the trajectory (to let a long leg clear the
            # terrain) where the band leaves no room to come back down within the gradient.
            # Back to the last item on the trajectory, and on from there with legs that end on it.
            back = [k for k in range(len(chosen) - 1) if zs[k] <= pts[2, chosen[k]] + 1e-9]
            if i in retried or not back:
                steep = lim.climb is not None or lim.descent is not None
                raise PlanningError(
                    f"mission: no leg from station {int(station[i])} at {float(pts[0, i]):.1f}, {float(pts[1, i]):.1f} m"
                    f" keeps {clearance_m:g} m above the terrain within {tol_h:g} m"
                    + (" and the gradient limits: the trajectory is too close to the terrain, or too steep,"
                       if steep else ": the trajectory is too close to the terrain")
                    + " between its samples"
                )
            retried.add(i)
            on_track_until = max(on_track_until, i + 1)
            k = back[-1]
            del chosen[k + 1:], zs[k + 1:]
            i = chosen[-1]
            continue
        if lookahead and best_j < m - 1 and i >= on_track_until:
            # The farthest leg may leave its item where the next leg reaches little (at the edge
            # of its band): among it, it with its item higher, and two shorter legs, take the one
            # whose next leg reaches farthest (ties to the earlier candidate).
            span = best_j - i
            options = [best, test(i, best_j, z_i, 0.5), test(i, best_j, z_i, 1.0)]
            ends = [best_j, best_j, best_j]
            for j in sorted({best_j - span // 8, best_j - span // 4} - {best_j, i}, reverse=True):
                options.append(test(i, j, z_i))
                ends.append(j)
            score = [reach(j, r)[0] if r is not None else -1 for j, r in zip(ends, options, strict=True)]
            k = int(np.argmax(score))
            pick = options[k]
            if pick is not None:  # always: the farthest leg scores at least its end, a failed option -1
                best_j, best = ends[k], pick
        chosen.append(best_j)
        zs.append(best)
        i = best_j
    legs = [tests.figures(chosen[k], chosen[k + 1], zs[k], zs[k + 1]) for k in range(len(chosen) - 1)]
    h_dev = max((leg[0] for leg in legs), default=0.0)
    v_dev = max((leg[1] for leg in legs), default=0.0)
    under_items = np.asarray(terrain.height_m(pts[:2, chosen[:-1]]), dtype=float)  # one call (pointwise)
    item_clear = [float(z - h) for z, h in zip(zs[:-1], under_items, strict=True)]
    min_clear = min([leg[2] for leg in legs] + item_clear, default=math.inf)
    idx = station[np.array(chosen)]
    out = np.vstack((pts[:2, chosen], np.array(zs)))
    idx.setflags(write=False)
    out.setflags(write=False)
    return Simplification(indices=idx, xyz_m=out, max_horizontal_deviation_m=h_dev, max_vertical_deviation_m=v_dev,
                          min_leg_clearance_m=min_clear, check_step_m=step)


def _item(seq: int, frame: int, command: int, *, lat: float = 0.0, lon: float = 0.0, z: float = 0.0,
          params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0), current: int = 0) -> MissionItem:
    return MissionItem(seq=seq, frame=int(frame), command=int(command), current=current, autocontinue=1,
                       param1=params[0], param2=params[1], param3=params[2], param4=params[3],
                       lat_deg=lat, lon_deg=lon, z_m=z)


def build_mission(
    trajectory: TrajectoryLike, terrain: Terrain, frame: LocalFrame, *, altitude: AltitudePolicy,
    options: MissionOptions, clearance_m: float | None = None, small_descent_m: float | None = None,
) -> BuiltMission:
    """The mission for ``trajectory``: home, takeoff, DO_CHANGE_SPEED, waypoints, end action.

    ``altitude`` gives the frame (AMSL 0, relative 3, terrain 10) and the home altitude
    (default: the terrain at the start); ``options`` the flavour, tolerance, capacity, takeoff
    altitude (m above home) and end action; ``clearance_m`` defaults to ``altitude.clearance_m``;
    ``small_descent_m``: see :func:`simplify_trajectory`.
    ArduPilot missions start with the home item (seq 0, current); PX4 has no home item and no
    terrain frame (altitudes are converted to AMSL, and a note says so).  The legs stay below
    ``altitude.ceiling_m`` and, when the trajectory has ``climb_gradient_limit`` and
    ``descent_gradient_limit``, within them (:func:`simplify_trajectory`).  Raises
    :class:`~gcsplan.errors.InfeasibleError` (a :class:`PlanningError`) when the mission needs more items
    than ``options.max_items``, naming the fewest any mission of these options has when that is more.
    """
    xyz = np.asarray(trajectory.xyz_m, dtype=float)
    clearance = altitude.clearance_m if clearance_m is None else float(clearance_m)
    simp = simplify_trajectory(
        xyz, terrain, clearance_m=clearance, tolerance_m=options.tolerance_m,
        max_climb_gradient=getattr(trajectory, "climb_gradient_limit", None),
        max_descent_gradient=getattr(trajectory, "descent_gradient_limit", None),
        ceiling_m=altitude.ceiling_m, small_descent_m=small_descent_m,
    )
    notes: list[str] = []
    alt_frame = AltitudeFrame(altitude.frame)
    if options.autopilot is Autopilot.PX4 and alt_frame is AltitudeFrame.TERRAIN:
        notes.append("PX4 has no terrain frame (MAV_FRAME 10): altitudes converted to AMSL (frame 0)")
        alt_frame = AltitudeFrame.AMSL
    if alt_frame is AltitudeFrame.TERRAIN:
        notes.append(
            "terrain frame: the autopilot flies above its own terrain data, which may differ from this"
            f" scenario's ({terrain.describe()}); the planned clearance assumes they agree"
        )
    mav_frame = frame_for_altitude(alt_frame)
    start_xy = xyz[:2, 0]
    ground_start = float(terrain.height_m(start_xy))
    home_amsl = ground_start if altitude.home_amsl_m is None else float(altitude.home_amsl_m)
    home_lat, home_lon = (float(v) for v in frame.enu_to_geodetic(start_xy[0], start_xy[1]))
    lat, lon = frame.enu_to_geodetic(simp.xyz_m[0], simp.xyz_m[1])
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    z_amsl = simp.xyz_m[2]
    ground = terrain.height_m(simp.xyz_m[:2])

    def to_frame(z: NDArray | float, ground_m: NDArray | float):
        if alt_frame is AltitudeFrame.AMSL:
            return z
        if alt_frame is AltitudeFrame.RELATIVE:
            return z - home_amsl
        return z - ground_m

    takeoff_amsl = home_amsl + options.takeoff_alt_m
    items: list[MissionItem] = []
    times: list[float] = []
    dists: list[float] = []
    ardupilot = options.autopilot is Autopilot.ARDUPILOT
    if ardupilot:
        items.append(_item(0, MavFrame.GLOBAL, MavCmd.NAV_WAYPOINT, lat=home_lat, lon=home_lon, z=home_amsl, current=1))
        times.append(math.nan)
        dists.append(math.nan)
    seq = len(items)
    # param1: a plane's minimum climb-out pitch (degrees; ArduPlane), 0 for a multirotor.
    items.append(_item(seq, mav_frame, MavCmd.NAV_TAKEOFF, lat=home_lat, lon=home_lon,
                       z=float(to_frame(takeoff_amsl, ground_start)), current=0 if ardupilot else 1,
                       params=(float(options.takeoff_pitch_deg), 0.0, 0.0, 0.0)))
    times.append(math.nan)
    dists.append(math.nan)
    # Speed type 1 (ground speed): the risk is accumulated over ground time.
    items.append(_item(seq + 1, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED,
                       params=(1.0, float(trajectory.speed_m_s), -1.0, 0.0)))
    times.append(math.nan)
    dists.append(math.nan)
    z_items = to_frame(z_amsl, ground)
    t_s = np.asarray(trajectory.t_s, dtype=float)
    d_m = np.asarray(trajectory.distance_m, dtype=float)
    for k, idx in enumerate(simp.indices):
        items.append(_item(len(items), mav_frame, MavCmd.NAV_WAYPOINT, lat=float(lat[k]), lon=float(lon[k]),
                           z=float(z_items[k])))
        times.append(float(t_s[idx]))
        dists.append(float(d_m[idx]))
    end = EndAction(options.end)
    if end is EndAction.RTL:
        items.append(_item(len(items), MavFrame.MISSION, MavCmd.NAV_RETURN_TO_LAUNCH))
        times.append(math.nan)
        dists.append(math.nan)
    elif end is EndAction.LAND:
        items.append(_item(len(items), mav_frame, MavCmd.NAV_LAND, lat=float(lat[-1]), lon=float(lon[-1]),
                           z=float(to_frame(ground[-1], ground[-1]))))
        times.append(float(t_s[-1]))
        dists.append(float(d_m[-1]))
    else:
        items.append(_item(len(items), mav_frame, MavCmd.NAV_LOITER_UNLIM, lat=float(lat[-1]), lon=float(lon[-1]),
                           z=float(z_items[-1])))
        times.append(float(t_s[-1]))
        dists.append(float(d_m[-1]))
    # A capacity the user set that the mission cannot meet is bad input (InfeasibleError, exit 2).
    fewest = options.minimum_items
    if options.max_items < fewest:
        raise InfeasibleError(
            f"mission.max_items: must be >= {fewest} for this mission (home on ArduPilot, takeoff, speed change,"
            f" a waypoint at the start and at the goal, the end action), got {options.max_items}"
        )
    if len(items) > options.max_items:
        raise InfeasibleError(
            f"mission.max_items: the mission needs {len(items)} items at mission.tolerance_m = {options.tolerance_m:g} m,"
            f" more than the capacity of {options.max_items}; allow a larger mission.tolerance_m or mission.max_items"
        )
    mission = Mission(
        items=tuple(items), autopilot=options.autopilot, home_lat_deg=home_lat, home_lon_deg=home_lon,
        home_amsl_m=home_amsl, cruise_speed_m_s=float(trajectory.speed_m_s), planned_time_s=tuple(times),
        planned_distance_m=tuple(dists), notes=tuple(notes),
    )
    return BuiltMission(mission=mission, simplification=simp, altitude_frame=alt_frame)


def mission_from_scenario(trajectory: TrajectoryLike, scenario, *,
                          small_descent_m: float | None = None) -> BuiltMission:
    """:func:`build_mission` with the scenario's terrain, frame, altitude policy and mission options."""
    return build_mission(trajectory, scenario.terrain, scenario.frame, altitude=scenario.altitude,
                         options=scenario.mission, small_descent_m=small_descent_m)
