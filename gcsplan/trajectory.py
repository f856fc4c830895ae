"""The 3D trajectory over terrain: altitude profile, smooth curve, constant-speed timing (section IV).

The planner's 2D path (``(2, n)`` metres of the local frame) is lifted into a
time-parameterised 3D trajectory in five small steps, each a pure function:

1. Stations: the 2D path exactly as given, each segment subdivided evenly so
   that the curve has at least ``TrajectoryOptions.min_samples`` samples (and
   no step longer than ``max_step_m``).  Terrain heights at the stations come
   from the :class:`~gcsplan.terrain.Terrain` (the seed's IV.A: barycentric
   weights in the Delaunay triangle of each point, or the grid interpolator).
2. The exact altitude envelope (:func:`altitude_profile`): the lowest profile
   ``z(s)`` (metres AMSL over the horizontal distance ``s`` along the path) with
   ``z >= terrain + clearance``, climb gradient ``dz/ds <= max_climb_m_s / V`` and
   descent gradient ``-dz/ds <= max_descent_m_s / V`` at the chosen speed ``V``,
   computed by a linear-time two-pass envelope; then checked against the ceiling
   ``terrain + ceiling`` (the seed's h̃ in IV.B), which raises
   :class:`~gcsplan.errors.InfeasibleError` naming where and by how much.
   Because ``ds`` is the horizontal distance, the vertical rate
   ``V sin(γ) = V g / sqrt(1 + g^2)`` at gradient ``g`` stays below ``V g``, so the
   vehicle's climb and descent rates hold.  :func:`lift_path` holds the limits
   along the whole polyline, not only at the stations: the terrain between two
   stations can bulge above the chord of their heights (or sag below it), so the
   clearance at each station is raised by the largest bulge of its two adjacent
   segments and the ceiling lowered by the largest sag (:func:`between_stations`);
   and it takes the gradient limits a hair inside the vehicle's (relative
   :data:`GRADIENT_MARGIN`), so that a straight leg between two stations stays
   within them even when its ends are rounded (a mission file's 1e-10 degree).
3. The smooth curve (:func:`smooth_profile`): a smoothing spline of ``z(s)``
   (default) or the seed's polynomial approximation (IV.C) of ``z(s)``, fitted
   to the envelope and then corrected on every station: raised by a smooth
   bump wherever it cuts into the envelope (it rounds every ridge top from
   below), replaced by the lowest slope-feasible profile above it where it is
   too steep, clipped to the ceiling where it breaks it, and, failing all that,
   dropped for the exact envelope.  The horizontal path is never smoothed (its
   risk is what the planner optimised); the seed also fits ``x(s)`` and
   ``y(s)`` by polynomials.
4. Re-timing at constant speed (:func:`constant_speed_times`, eq. (24)): the 3D
   curve is parameterised by its arc length ``l`` and ``t = l / V``, so
   ``T = L / V`` with ``L`` the 3D length.
5. Figures: the risk ``J = ∫ f dt`` along the trajectory (:func:`risk_along`),
   and the dynamics of the speed choice along the horizontal path (turn rate
   ``V κ``, lateral acceleration ``V^2 κ``, bank angle ``atan(V^2 κ / g)`` of a
   coordinated turn, with ``κ`` the horizontal curvature, :func:`path_curvature`).
   These are the level-flight values at ``V``; climbing or descending, the
   horizontal speed ``V cos(γ)`` is lower, so they bound the true ones.

:func:`lift_path` chains them into a :class:`Trajectory`;
:func:`trajectory_from_plan` takes the limits from a scenario.
:func:`trajectory_csv` and :func:`trajectory_summary` are the pure codecs of the
trajectory file and of the summary figures.

Units: lengths metres (x east, y north in the local frame, z AMSL), times
seconds, speeds m/s, gradients dimensionless (metres per horizontal metre),
curvature 1/m, angles degrees where the name says ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.polynomial import Chebyshev
from numpy.typing import ArrayLike, NDArray

from .errors import InfeasibleError
from .geo import LocalFrame
from .terrain import Terrain
from .threats import ThreatField

if TYPE_CHECKING:
    from .planner.solve import PathPlan
    from .scenario import Scenario

__all__ = [
    "ProfileSmoothing",
    "TrajectoryOptions",
    "Trajectory",
    "STANDARD_GRAVITY_M_S2",
    "altitude_profile",
    "lowest_profile",
    "between_stations",
    "smooth_profile",
    "constant_speed_times",
    "path_curvature",
    "risk_along",
    "lift_path",
    "ShortfallKind",
    "AltitudeShortfall",
    "ProfileCheck",
    "PathStations",
    "path_stations",
    "check_profile",
    "lift_stations",
    "trajectory_from_plan",
    "trajectory_csv",
    "trajectory_summary",
    "TRAJECTORY_CSV_HEADER",
    "GRADIENT_MARGIN",
]

STANDARD_GRAVITY_M_S2 = 9.80665
"""Standard gravity g (m/s^2) used for the bank angle ``atan(V^2 κ / g)``."""

TRAJECTORY_CSV_HEADER = "t_s,x_m,y_m,z_amsl_m,lat_deg,lon_deg,terrain_m,speed_m_s"
"""The header line of :func:`trajectory_csv`."""

GRADIENT_MARGIN = 1e-4
"""Relative margin :func:`lift_path` keeps inside the gradient limits: slopes at most ``(1 - 1e-4) c``.
A leg between stations ``L`` metres apart then has ``1e-4 c L`` metres of climb to spare, which
covers the ~1.4e-5 m a mission file's rounding (1e-10 degree) can take off its length when
``L >= 0.15 m``."""

# Rounding allowance (m) of the envelope's sums when testing it against the ceiling.
_ROUNDING_M = 1e-6

# Spacing (m) of the terrain samples between stations in :func:`between_stations`.
_BETWEEN_STEP_M = 0.5


class ProfileSmoothing(StrEnum):
    """How the altitude profile is smoothed: a smoothing spline, the seed's polynomial (IV.C), or not at all."""

    SPLINE = "spline"
    POLYNOMIAL = "polynomial"
    NONE = "none"


@dataclass(frozen=True, slots=True, kw_only=True)
class TrajectoryOptions:
    """Numerical settings of :func:`lift_path`.

    ``smoothing``: a :class:`ProfileSmoothing`; the final profile is the exact
    envelope (``"none"``, or after a fall-back) or a smooth curve corrected to
    the limits (:func:`smooth_profile`).  ``smoothing_length_m``: the spline's
    smoothing length ``ℓ`` (metres of horizontal distance; penalty
    ``λ = ℓ^4 / h`` for fit points ``h`` metres apart), None for 1 % of the
    horizontal path length; the correction's bumps are ``ℓ / 4`` wide.
    ``polynomial_degree``: degree of the seed's polynomial ``z(s)`` (a Chebyshev
    series, least squares).  ``min_samples``: the fewest stations of the final
    curve (segments of the path are subdivided evenly); ``max_step_m``: the
    longest horizontal step between stations, None for no limit.
    ``fit_samples``: the most points the smooth fit is computed on (each the
    highest envelope point of a run of stations).
    """

    smoothing: ProfileSmoothing = ProfileSmoothing.SPLINE
    smoothing_length_m: float | None = None
    polynomial_degree: int = 15
    min_samples: int = 4001
    max_step_m: float | None = None
    fit_samples: int = 2001

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "smoothing", ProfileSmoothing(self.smoothing))
        except ValueError:
            raise ValueError(
                f"TrajectoryOptions: smoothing: expected 'spline', 'polynomial' or 'none', got {self.smoothing!r}"
            ) from None
        for name in ("smoothing_length_m", "max_step_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"TrajectoryOptions: {name}: must be > 0 or None, got {value!r}")
        for name, minimum in (("polynomial_degree", 1), ("min_samples", 2), ("fit_samples", 4)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"TrajectoryOptions: {name}: must be an integer >= {minimum}, got {value!r}")


def _readonly(a: NDArray) -> NDArray:
    a = np.array(a, dtype=float, order="C", copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Trajectory:
    """A constant-speed 3D trajectory over terrain, sampled at ``n`` stations.

    Arrays (read-only): ``t_s`` (n,) seconds from 0 to ``flight_time_s``;
    ``xyz_m`` (3, n): x east, y north (local frame, metres), z metres AMSL;
    ``terrain_m`` (n,) terrain heights (m AMSL) under the stations;
    ``distance_m`` (n,) 3D arc length from the start (m);
    ``horizontal_distance_m`` (n,) distance along the 2D path (m);
    ``envelope_m`` (n,) the exact lowest admissible profile (m AMSL, :func:`altitude_profile`
    with the limits :func:`lift_path` holds between stations);
    ``curvature_per_m`` (n,) signed curvature of the horizontal path (1/m, left turns positive).
    The trajectory is the polyline through the stations flown at ``speed_m_s``
    (``|dr/dt| = V`` on every segment, eq. (24)).

    Scalars: ``speed_m_s`` V; ``clearance_m``, ``ceiling_m`` the limits above
    terrain (m); ``climb_gradient_limit``, ``descent_gradient_limit`` the slope
    limits ``max_climb_m_s / V``, ``max_descent_m_s / V`` (the vehicle's; the
    profile keeps :data:`GRADIENT_MARGIN` inside them); ``risk_3d`` the risk
    ``J = ∫ f dt`` (dimensionless); ``bank_limit_deg`` the vehicle's bank limit
    or None; ``profile_method`` the profile actually flown (``"none"`` when the
    exact envelope was used, requested or as a fall-back); ``corrected_samples``
    how many stations of the smooth fit were raised or lowered by the correction.
    """

    t_s: NDArray[np.float64]
    xyz_m: NDArray[np.float64]
    terrain_m: NDArray[np.float64]
    distance_m: NDArray[np.float64]
    horizontal_distance_m: NDArray[np.float64]
    envelope_m: NDArray[np.float64]
    curvature_per_m: NDArray[np.float64]
    speed_m_s: float
    clearance_m: float
    ceiling_m: float
    climb_gradient_limit: float
    descent_gradient_limit: float
    risk_3d: float
    bank_limit_deg: float | None = None
    profile_method: ProfileSmoothing = ProfileSmoothing.NONE
    corrected_samples: int = 0

    def __post_init__(self) -> None:
        xyz = np.asarray(self.xyz_m, dtype=float)
        if xyz.ndim != 2 or xyz.shape[0] != 3 or xyz.shape[1] < 2:
            raise ValueError(f"Trajectory: xyz_m: expected shape (3, n) with n >= 2, got {xyz.shape}")
        n = xyz.shape[1]
        object.__setattr__(self, "xyz_m", _readonly(xyz))
        for name in ("t_s", "terrain_m", "distance_m", "horizontal_distance_m", "envelope_m", "curvature_per_m"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f"Trajectory: {name}: expected shape ({n},), got {a.shape}")
            object.__setattr__(self, name, _readonly(a))
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0.0):
            raise ValueError(f"Trajectory: speed_m_s: must be > 0, got {self.speed_m_s!r}")
        object.__setattr__(self, "profile_method", ProfileSmoothing(self.profile_method))

    # -- lengths and times
    @property
    def length_3d_m(self) -> float:
        """The 3D length ``L`` (m)."""
        return float(self.distance_m[-1])

    @property
    def length_2d_m(self) -> float:
        """The horizontal length of the path (m)."""
        return float(self.horizontal_distance_m[-1])

    @property
    def flight_time_s(self) -> float:
        """``T = L / V`` (s)."""
        return float(self.t_s[-1])

    # -- altitudes
    @property
    def clearance_above_terrain_m(self) -> NDArray[np.float64]:
        """``z - terrain`` (m) at every station, (n,)."""
        return self.xyz_m[2] - self.terrain_m

    @property
    def min_clearance_m(self) -> float:
        """The least height above terrain over the stations (m)."""
        return float(self.clearance_above_terrain_m.min())

    @property
    def max_clearance_m(self) -> float:
        """The greatest height above terrain over the stations (m)."""
        return float(self.clearance_above_terrain_m.max())

    def _gradients(self) -> NDArray[np.float64]:
        return np.diff(self.xyz_m[2]) / np.diff(self.horizontal_distance_m)

    @property
    def max_climb_gradient(self) -> float:
        """The steepest climb ``Δz / Δs`` between stations (0 if the profile never climbs)."""
        return max(0.0, float(self._gradients().max()))

    @property
    def max_descent_gradient(self) -> float:
        """The steepest descent ``-Δz / Δs`` between stations, as a positive number (0 if it never descends)."""
        return max(0.0, float(-self._gradients().min()))

    def _vertical_speeds(self) -> NDArray[np.float64]:
        return np.diff(self.xyz_m[2]) / np.diff(self.t_s)

    @property
    def max_climb_rate_m_s(self) -> float:
        """The greatest vertical speed upwards (m/s)."""
        return max(0.0, float(self._vertical_speeds().max()))

    @property
    def max_descent_rate_m_s(self) -> float:
        """The greatest vertical speed downwards, positive (m/s)."""
        return max(0.0, float(-self._vertical_speeds().min()))

    # -- dynamics of the speed choice
    @property
    def max_curvature_per_m(self) -> float:
        """The greatest ``|κ|`` of the horizontal path (1/m)."""
        return float(np.abs(self.curvature_per_m).max())

    @property
    def max_turn_rate_deg_s(self) -> float:
        """The greatest turn rate ``V |κ|`` (deg/s)."""
        return math.degrees(self.speed_m_s * self.max_curvature_per_m)

    @property
    def max_lateral_accel_m_s2(self) -> float:
        """The greatest lateral acceleration ``V^2 |κ|`` (m/s^2)."""
        return self.speed_m_s**2 * self.max_curvature_per_m

    @property
    def bank_deg(self) -> NDArray[np.float64]:
        """The coordinated-turn bank angle ``atan(V^2 κ / g)`` (degrees, signed like ``κ``), (n,)."""
        return np.degrees(np.arctan(self.speed_m_s**2 * self.curvature_per_m / STANDARD_GRAVITY_M_S2))

    @property
    def max_bank_deg(self) -> float:
        """The greatest ``|bank angle|`` (degrees)."""
        return math.degrees(math.atan(self.max_lateral_accel_m_s2 / STANDARD_GRAVITY_M_S2))

    @property
    def max_bank_distance_m(self) -> float:
        """The 3D distance from the start (m) at which ``|bank angle|`` is greatest."""
        return float(self.distance_m[int(np.argmax(np.abs(self.curvature_per_m)))])

    @property
    def bank_limit_exceeded(self) -> bool:
        """True when a bank limit is given and the path needs a steeper bank somewhere."""
        return self.bank_limit_deg is not None and self.max_bank_deg > self.bank_limit_deg

    def geodetic(self, frame: LocalFrame) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """WGS84 ``(lat_deg, lon_deg)`` of the stations in ``frame``, each (n,)."""
        return frame.enu_to_geodetic(self.xyz_m[0], self.xyz_m[1])


# --------------------------------------------------------------------------- the exact envelope


def _check_gradient(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"trajectory: {name}: must be finite and > 0, got {value!r}")
    return value


def _stations(distance_m: ArrayLike, name: str = "distance_m") -> NDArray[np.float64]:
    s = np.asarray(distance_m, dtype=float)
    if s.ndim != 1 or s.size < 1:
        raise ValueError(f"trajectory: {name}: expected shape (n,) with n >= 1, got {s.shape}")
    if not np.isfinite(s).all():
        i = int(np.flatnonzero(~np.isfinite(s))[0])
        raise ValueError(f"trajectory: {name}[{i}]: must be finite, got {float(s[i])!r}")
    ds = np.diff(s)
    if (ds < 0).any():
        i = int(np.flatnonzero(ds < 0)[0])
        raise ValueError(
            f"trajectory: {name}: must be non-decreasing, got {float(s[i])!r} then {float(s[i + 1])!r} at index {i}"
        )
    return s


def _running_source(values: NDArray[np.float64]) -> NDArray[np.intp]:
    """For each ``i`` the last index ``j <= i`` where ``values[:i + 1]`` (n,) has its maximum."""
    top = np.maximum.accumulate(values)
    idx = np.where(values >= top, np.arange(values.size), 0)
    return np.maximum.accumulate(idx)


def _envelope(s: NDArray, lower: NDArray, c: float, d: float) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """:func:`lowest_profile` on validated input, and the station (n,) whose tent sets each value."""
    s = s - s[0]  # small sums keep the rounding small
    j = _running_source(lower + d * s)  # forward pass: descent-limited
    forward = lower[j] - d * (s - s[j])
    k = s.size - 1 - _running_source((forward - c * s)[::-1])[::-1]  # backward pass: climb-limited
    z = forward[k] - c * (s[k] - s)
    # Written as the source's floor minus its allowance, a station that is its own source is
    # exactly on its floor (a level terrain gives a level profile to the last bit).
    return np.maximum(z, lower), j[k]


def lowest_profile(
    distance_m: ArrayLike, lower_m: ArrayLike, *, max_climb_gradient: float, max_descent_gradient: float
) -> NDArray[np.float64]:
    """The lowest ``z`` (n,) with ``z >= lower_m`` and slope limits between consecutive stations.

    ``distance_m`` (n,) non-decreasing horizontal distances (m), ``lower_m`` (n,)
    the floor (m).  The constraints are ``z[i+1] - z[i] <= c Δs`` and
    ``z[i] - z[i+1] <= d Δs`` with ``c = max_climb_gradient``,
    ``d = max_descent_gradient``.  The answer is
    ``z[i] = max_j (lower[j] - c (s[j] - s[i]) if j >= i else lower[j] - d (s[i] - s[j]))``,
    the upper hull of one tent per station (each tent meets the limits, so
    does their maximum, and every admissible profile lies above every tent),
    found in two linear passes: a forward running maximum of ``lower + d s``
    (descent-limited), then a backward running maximum of ``that - c s``
    (climb-limited).
    """
    s = _stations(distance_m)
    lower = np.asarray(lower_m, dtype=float)
    if lower.shape != s.shape:
        raise ValueError(f"trajectory: lower_m: expected shape {s.shape}, got {lower.shape}")
    if not np.isfinite(lower).all():
        i = int(np.flatnonzero(~np.isfinite(lower))[0])
        raise ValueError(f"trajectory: lower_m[{i}]: must be finite, got {float(lower[i])!r}")
    c = _check_gradient("max_climb_gradient", max_climb_gradient)
    d = _check_gradient("max_descent_gradient", max_descent_gradient)
    return _envelope(s, lower, c, d)[0]


class ShortfallKind(StrEnum):
    """Why an altitude profile cannot meet its ceiling somewhere.

    ``climb``: a ridge ahead too steep to climb (the climb gradient holds the profile up before
    it); ``descent``: terrain behind too high to descend from (the descent gradient holds it up
    after it); ``band``: the ceiling lies below the clearance at a station.
    """

    CLIMB = "climb"
    DESCENT = "descent"
    BAND = "band"


@dataclass(frozen=True, slots=True, kw_only=True)
class AltitudeShortfall:
    """Where and by how much the lowest admissible profile breaks the ceiling (one stretch of it).

    ``kind`` a :class:`ShortfallKind`; ``index`` the station of the worst point of the first
    stretch where the profile must rise above the ceiling, at ``distance_m`` along the path
    (horizontal metres); ``source_index`` / ``source_distance_m`` the station whose terrain forces
    it (the ridge ahead or the terrain behind; ``index`` itself for ``band``); ``needed_amsl_m``
    the profile's altitude there and ``ceiling_amsl_m`` the ceiling (m AMSL), so ``excess_m`` is
    their difference (> 0); ``terrain_m`` and ``ceiling_m`` the terrain (m AMSL) and the ceiling
    above it (m) at the station, ``clearance_m`` the clearance asked there (m); ``gradient`` the
    limiting climb or descent gradient (0 for ``band``).
    """

    kind: ShortfallKind
    index: int
    distance_m: float
    source_index: int
    source_distance_m: float
    needed_amsl_m: float
    ceiling_amsl_m: float
    excess_m: float
    terrain_m: float
    ceiling_m: float
    clearance_m: float
    gradient: float

    @property
    def message(self) -> str:
        """The one-line reason, ``trajectory: altitude: ...`` (what :func:`altitude_profile` raises)."""
        if self.kind is ShortfallKind.BAND:
            return (
                f"trajectory: altitude: ceiling below clearance at {self.distance_m:.1f} m along the path:"
                f" needs {self.needed_amsl_m:.1f} m AMSL (clearance {self.clearance_m:.1f} m over terrain"
                f" {self.terrain_m:.1f} m), {self.excess_m:.1f} m above the ceiling {self.ceiling_amsl_m:.1f} m AMSL"
                f" (ceiling {self.ceiling_m:.1f} m)"
            )
        if self.kind is ShortfallKind.CLIMB:
            cause = f"ridge too steep to climb before {self.source_distance_m:.1f} m (climb gradient {self.gradient:.4g})"
        else:
            cause = f"terrain too high to descend from after {self.source_distance_m:.1f} m (descent gradient {self.gradient:.4g})"
        return (
            f"trajectory: altitude: {cause}: needs {self.needed_amsl_m:.1f} m AMSL at {self.distance_m:.1f} m along"
            f" the path, {self.excess_m:.1f} m above the ceiling {self.ceiling_amsl_m:.1f} m AMSL"
            f" (terrain {self.terrain_m:.1f} m + ceiling {self.ceiling_m:.1f} m)"
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ProfileCheck:
    """The lowest admissible profile of a path and whether it stays under the ceiling.

    ``envelope_m`` (n,) the lowest profile (m AMSL) meeting the clearance and gradient limits
    (it may break the ceiling); ``max_excess_m`` the largest ``envelope - ceiling`` over every
    station (m; negative: the least room under the ceiling), so raising the ceiling or lowering
    the clearance by more than it makes the profile admissible; ``shortfall`` the first stretch
    that breaks the ceiling, or None when the profile is admissible; ``length_3d_m`` the 3D
    length of the envelope's polyline (m).
    """

    envelope_m: NDArray[np.float64]
    max_excess_m: float
    shortfall: AltitudeShortfall | None
    length_3d_m: float

    @property
    def ok(self) -> bool:
        """True when the envelope meets every limit."""
        return self.shortfall is None


def _check_envelope(
    s: NDArray, terrain: NDArray, clearance: NDArray, ceiling: NDArray, c: float, d: float,
    c_named: float, d_named: float,
) -> ProfileCheck:
    """The envelope of validated arrays (n,) at gradients ``c``, ``d`` and its first shortfall.

    ``c_named`` and ``d_named`` are the gradients the messages name (the limits without margin).
    """
    n = s.size
    lower = terrain + clearance
    upper = terrain + ceiling
    inverted = ceiling < clearance
    z, source = _envelope(s, lower, c, d)
    excess = z - upper
    max_excess = float(excess.max())
    length = float(np.hypot(np.diff(s), np.diff(z)).sum())
    shortfall = None
    if inverted.any():
        i = int(np.flatnonzero(inverted)[0])
        shortfall = AltitudeShortfall(
            kind=ShortfallKind.BAND, index=i, distance_m=float(s[i]), source_index=i, source_distance_m=float(s[i]),
            needed_amsl_m=float(lower[i]), ceiling_amsl_m=float(upper[i]), excess_m=float(lower[i] - upper[i]),
            terrain_m=float(terrain[i]), ceiling_m=float(ceiling[i]), clearance_m=float(clearance[i]), gradient=0.0,
        )
    else:
        over = excess > _ROUNDING_M
        if over.any():
            first = int(np.flatnonzero(over)[0])
            stop = first + int(np.argmin(over[first:])) if not over[first:].all() else n
            i = first + int(np.argmax(excess[first:stop]))
            j = int(source[i])
            kind = ShortfallKind.CLIMB if j > i else ShortfallKind.DESCENT
            shortfall = AltitudeShortfall(
                kind=kind, index=i, distance_m=float(s[i]), source_index=j, source_distance_m=float(s[j]),
                needed_amsl_m=float(z[i]), ceiling_amsl_m=float(upper[i]), excess_m=float(excess[i]),
                terrain_m=float(terrain[i]), ceiling_m=float(ceiling[i]), clearance_m=float(clearance[i]),
                gradient=c_named if kind is ShortfallKind.CLIMB else d_named,
            )
    return ProfileCheck(envelope_m=_readonly(z), max_excess_m=max_excess, shortfall=shortfall, length_3d_m=length)


def altitude_profile(
    distance_m: ArrayLike,
    terrain_m: ArrayLike,
    *,
    clearance_m: ArrayLike,
    ceiling_m: ArrayLike,
    max_climb_gradient: float,
    max_descent_gradient: float,
    gradient_margin: float = 0.0,
) -> NDArray[np.float64]:
    """The lowest admissible altitude profile ``z`` (n,) metres AMSL along a path.

    ``distance_m`` (n,) non-decreasing horizontal distance along the path (m);
    ``terrain_m`` (n,) terrain heights there (m AMSL); ``clearance_m`` and
    ``ceiling_m`` heights above terrain (m), scalars or (n,); gradients
    dimensionless (``max_climb_m_s / V``, ``max_descent_m_s / V``).  ``z`` is the
    lowest profile with ``z >= terrain + clearance`` and the slope limits
    (:func:`lowest_profile`), the seed's "heights above the relief" of IV.B
    computed exactly; with ``gradient_margin`` ``μ`` in [0, 1) the slopes are held
    to ``(1 - μ)`` times the limits (messages still name the limits).

    Raises :class:`~gcsplan.errors.InfeasibleError` when the profile must rise
    above ``terrain + ceiling`` somewhere, naming the worst point of the first
    stretch where it does, how far above the ceiling it must be and the station
    that forces it: a ridge ahead too steep to climb, or terrain behind too high
    to descend from; or when the ceiling lies below the clearance at a station.
    Misuse (shapes, non-finite values) raises ``ValueError``.
    """
    s = _stations(distance_m)
    n = s.size
    terrain = np.asarray(terrain_m, dtype=float)
    if terrain.shape != (n,):
        raise ValueError(f"trajectory: terrain_m: expected shape ({n},), got {terrain.shape}")
    if not np.isfinite(terrain).all():
        i = int(np.flatnonzero(~np.isfinite(terrain))[0])
        raise ValueError(f"trajectory: terrain_m[{i}]: must be finite, got {float(terrain[i])!r}")
    limits = []
    for name, value in (("clearance_m", clearance_m), ("ceiling_m", ceiling_m)):
        a = np.asarray(value, dtype=float)
        try:
            a = np.broadcast_to(a, (n,))
        except ValueError:
            raise ValueError(f"trajectory: {name}: expected a number or shape ({n},), got shape {a.shape}") from None
        if not np.isfinite(a).all():
            raise ValueError(f"trajectory: {name}: must be finite")
        limits.append(a)
    clearance, ceiling = limits
    c = _check_gradient("max_climb_gradient", max_climb_gradient)
    d = _check_gradient("max_descent_gradient", max_descent_gradient)
    margin = float(gradient_margin)
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"trajectory: gradient_margin: must be >= 0 and < 1, got {gradient_margin!r}")
    check = _check_envelope(s, terrain, clearance, ceiling, c * (1.0 - margin), d * (1.0 - margin), c, d)
    if check.shortfall is not None:
        raise InfeasibleError(check.shortfall.message)
    return check.envelope_m


def between_stations(
    xy_m: ArrayLike, terrain_m: ArrayLike, terrain: Terrain, *, step_m: float = _BETWEEN_STEP_M
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """How far the terrain rises above, and falls below, the chord of the station heights between stations.

    ``xy_m`` (2, n) the stations (m), ``terrain_m`` (n,) the terrain under them (m AMSL),
    ``step_m`` the spacing of the samples inside each segment (an even number of pieces, so
    each segment's midpoint is one).  With ``r(u) = h(u) - chord(u)`` the terrain above the
    straight line between the station heights, each segment's bulge is
    ``max(0, max r + max |Δr| / 2)`` over its samples, and its sag the same of ``-r``:
    ``|Δr| / 2`` allows for what the terrain does between samples (a kink at a grid cell's
    edge).  Returns ``(bulge (n,), sag (n,))`` metres, each station taking the larger of its
    two adjacent segments'.  A polyline whose stations are ``bulge`` above ``terrain +
    clearance`` keeps the clearance between them too (each chord lies above the terrain's
    chord raised by the bulge); likewise the ceiling with ``sag``.  Zero on a terrain that is
    linear between stations.
    """
    xy = np.asarray(xy_m, dtype=float)
    h = np.asarray(terrain_m, dtype=float)
    n = h.size
    if xy.shape != (2, n) or n < 2:
        raise ValueError(f"trajectory: xy_m, terrain_m: expected shapes (2, n), (n,) with n >= 2, got {xy.shape}, {h.shape}")
    seg = np.hypot(*np.diff(xy, axis=1))
    pieces = 2 * np.maximum(1, np.ceil(seg / (2.0 * step_m))).astype(np.intp)
    owner = np.repeat(np.arange(n - 1), pieces - 1)
    start = np.concatenate(([0], np.cumsum(pieces - 1)[:-1]))
    f = (np.arange(owner.size) - start[owner] + 1) / pieces[owner]
    pts = xy[:, owner] + f * (xy[:, owner + 1] - xy[:, owner])
    # h_a + f (h_b - h_a) is exact where h_a == h_b: a level terrain has no bulge at all.
    r = np.asarray(terrain.height_m(pts), dtype=float) - (h[owner] + f * (h[owner + 1] - h[owner]))
    # One run [0, r..., 0] per segment (its ends are on the chord), end to end.
    first = np.concatenate(([0], np.cumsum(pieces + 1)[:-1]))
    full = np.zeros(int((pieces + 1).sum()))
    full[first[owner] + np.arange(owner.size) - start[owner] + 1] = r
    step = np.abs(np.diff(full))
    step[first[1:] - 1] = 0.0  # from one run's last sample to the next run's first
    rise = np.maximum.reduceat(step, first)
    bulge_seg = np.maximum(0.0, np.maximum.reduceat(full, first) + 0.5 * rise)
    sag_seg = np.maximum(0.0, np.maximum.reduceat(-full, first) + 0.5 * rise)

    def per_station(v: NDArray) -> NDArray[np.float64]:
        return np.maximum(np.concatenate((v[:1], v)), np.concatenate((v, v[-1:])))

    bulge, sag = per_station(bulge_seg), per_station(sag_seg)
    return bulge, sag


# --------------------------------------------------------------------------- the smooth curve


def _fit_points(lower: NDArray, m: int) -> NDArray[np.intp]:
    """Indices (m,) of the highest station of ``lower`` (n,) in each of ``m`` contiguous runs of stations."""
    n = lower.size
    if m >= n:
        return np.arange(n)
    edges = np.linspace(0, n, m + 1).astype(np.intp)
    counts = np.diff(edges)
    width = int(counts.max())
    # Pad each run to the same width with -inf, then one argmax per row.
    offsets = np.arange(width)[None, :]
    idx = np.minimum(edges[:-1, None] + offsets, n - 1)
    vals = np.where(offsets < counts[:, None], lower[idx], -np.inf)
    return edges[:-1] + np.argmax(vals, axis=1)


def _fit(
    method: ProfileSmoothing, s: NDArray, data: NDArray, smoothing_length_m: float, degree: int, s_eval: NDArray
) -> NDArray[np.float64]:
    """The smooth fit of ``data`` (m,) at ``s`` (m,) metres, evaluated at ``s_eval`` (n,)."""
    if method is ProfileSmoothing.SPLINE:
        h = (s[-1] - s[0]) / (s.size - 1)
        return _smoothing_spline(s, data, smoothing_length_m**4 / h, s_eval)
    deg = min(degree, s.size - 1)
    return Chebyshev.fit(s, data, deg, domain=[s[0], s[-1]])(s_eval)


def _smoothing_spline(
    x: NDArray[np.float64], y: NDArray[np.float64], lam: float, x_eval: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The cubic smoothing spline of ``y`` (n,) at knots ``x`` (n,, strictly increasing, n >= 3),
    evaluated at ``x_eval`` (k,): the ``g`` minimising ``sum (y_i - g(x_i))^2 + lam * integral g''^2``
    (``lam`` in units of ``x^3``; what ``scipy.interpolate.make_smoothing_spline(x, y, lam=lam)``
    fits; tests/test_trajectory_spline.py compares them), beyond the end knots the end pieces'
    cubics.

    Reinsch's form (Green & Silverman, *Nonparametric regression and generalized linear models*,
    ch. 2): with ``h_i = x_{i+1} - x_i``, ``Q`` (n, n-2) the second divided differences and ``R``
    (n-2, n-2) the tridiagonal ``(h_{i-1} + h_i) / 3``, ``h_i / 6``, the second derivatives at the
    inner knots solve ``(R + lam Q^T Q) gamma = Q^T y`` (banded, positive definite) and the values
    at the knots are ``g = y - lam Q gamma``.  O(n), no Python loop over the knots.
    """
    from scipy.linalg import solveh_banded  # loaded by the planner already (its banded LAPACK)

    n = x.size
    h = np.diff(x)
    inv = 1.0 / h
    # Column j of Q (inner knot j + 1): q0[j], q1[j], q2[j] in rows j, j + 1, j + 2.
    q0, q1, q2 = inv[:-1], -(inv[:-1] + inv[1:]), inv[1:]
    bands = np.zeros((3, n - 2))  # upper form: bands[2] the diagonal, bands[1, 1:] and bands[0, 2:] above it
    bands[2] = (h[:-1] + h[1:]) / 3.0 + lam * (q0 * q0 + q1 * q1 + q2 * q2)
    bands[1, 1:] = h[1:-1] / 6.0 + lam * (q1[:-1] * q0[1:] + q2[:-1] * q1[1:])
    bands[0, 2:] = lam * (q2[:-2] * q0[2:])
    gamma = solveh_banded(bands, q0 * y[:-2] + q1 * y[1:-1] + q2 * y[2:])
    q_gamma = np.zeros(n)
    q_gamma[:-2] += q0 * gamma
    q_gamma[1:-1] += q1 * gamma
    q_gamma[2:] += q2 * gamma
    g = y - lam * q_gamma
    second = np.concatenate(([0.0], gamma, [0.0]))
    i = np.clip(np.searchsorted(x, x_eval, side="right") - 1, 0, n - 2)
    a, b, hi = x_eval - x[i], x[i + 1] - x_eval, h[i]
    return (a * g[i + 1] + b * g[i]) / hi - a * b / 6.0 * ((1.0 + a / hi) * second[i + 1] + (1.0 + b / hi) * second[i])


def _running_max(x: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    """The maximum of ``x`` (n,) over each window of ``size`` stations centred on a station (the
    ends extended by their own values): ``scipy.ndimage.maximum_filter1d(x, size, mode="nearest")``,
    by doubling windows (a maximum is exact, so the same numbers)."""
    before = size // 2
    pad = np.concatenate((np.full(before, x[0]), x, np.full(size - before - 1, x[-1])))
    width, m = 1, pad
    while 2 * width <= size:  # m[i] = max(pad[i : i + width])
        m = np.maximum(m[:-width], m[width:])
        width *= 2
    return np.maximum(m[: x.size], m[size - width : size - width + x.size])


def _running_mean(x: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    """The mean of ``x`` (n,) over each window of ``size`` stations centred on a station (the ends
    extended by their own values), with the arithmetic of ``scipy.ndimage.uniform_filter1d(x, size,
    mode="nearest")``: the first window summed in order, then a running sum that adds the entering
    value less the leaving one, each divided by ``size`` (``cumsum`` accumulates in order), so the
    same numbers bit for bit (tests/test_trajectory_filters.py compares them)."""
    before = size // 2
    pad = np.concatenate((np.full(before, x[0]), x, np.full(size - before - 1, x[-1])))
    first = np.cumsum(pad[:size])[-1:]
    steps = pad[size : size + x.size - 1] - pad[: x.size - 1]
    return np.cumsum(np.concatenate((first, steps))) / float(size)


def _cover(deficit: NDArray[np.float64], w: int) -> NDArray[np.float64]:
    """A smooth bump (n,) at least ``deficit`` (n,, >= 0) everywhere: a max filter of radius ``2 w``
    stations, then two moving averages of radius ``w`` (each average of the dilated deficit over
    ``|u| <= w`` is at least the deficit's maximum within ``w``, and so on)."""
    bump = _running_max(deficit, 4 * w + 1)
    bump = _running_mean(bump, 2 * w + 1)
    return _running_mean(bump, 2 * w + 1)


def smooth_profile(
    distance_m: ArrayLike,
    envelope_m: ArrayLike,
    upper_m: ArrayLike,
    *,
    max_climb_gradient: float,
    max_descent_gradient: float,
    options: TrajectoryOptions = TrajectoryOptions(),
) -> tuple[NDArray[np.float64], ProfileSmoothing, int]:
    """A smooth profile above the exact envelope, corrected to the limits at every station.

    ``distance_m`` (n,) strictly increasing horizontal distances (m);
    ``envelope_m`` (n,) the lowest admissible profile (m AMSL, from
    :func:`altitude_profile`, so it meets every limit); ``upper_m`` (n,) the
    ceiling ``terrain + ceiling`` (m AMSL).  Steps:

    1. The fit (``options.smoothing``: a smoothing spline, or the seed's
       polynomial of IV.C) of the envelope, computed on at most
       ``options.fit_samples`` points (the highest station of each run).
    2. Where the fit cuts into the envelope (it rounds every ridge top from
       below) it is raised by a smooth bump ``ℓ / 4`` wide that covers the cut.
    3. Where the fit is steeper than the limits, the lowest slope-feasible
       profile above it (:func:`lowest_profile`) takes over.
    4. Where that breaks the ceiling it is clipped to the ceiling and corrected
       again (three times at most); failing that the envelope itself is used.

    The result satisfies ``envelope <= z``, ``z <= upper`` and the slope limits
    at every station.  Returns ``(z (n,), method, corrected)``: the profile
    (m AMSL), the method actually used (``ProfileSmoothing.NONE`` for the
    envelope) and how many stations steps 2-4 moved by more than 1 mm.
    """
    s = _stations(distance_m)
    env = np.asarray(envelope_m, dtype=float)
    upper = np.asarray(upper_m, dtype=float)
    if env.shape != s.shape or upper.shape != s.shape:
        raise ValueError(f"trajectory: envelope_m, upper_m: expected shape {s.shape}, got {env.shape}, {upper.shape}")
    c = _check_gradient("max_climb_gradient", max_climb_gradient)
    d = _check_gradient("max_descent_gradient", max_descent_gradient)
    method = options.smoothing
    if method is ProfileSmoothing.NONE or s.size < 4:
        return env.copy(), ProfileSmoothing.NONE, 0
    if not (np.diff(s) > 0).all():
        raise ValueError("trajectory: distance_m: must be strictly increasing to fit a smooth profile")
    length = s[-1] - s[0]
    ell = options.smoothing_length_m if options.smoothing_length_m is not None else 0.01 * length
    # Heights above the envelope's lowest point: a level envelope gives a level fit to the last bit.
    base = float(env.min())
    rel = env - base
    k = _fit_points(rel, options.fit_samples)
    fit = _fit(method, s[k], rel[k], ell, options.polynomial_degree, s)
    deficit = rel - fit
    raised = fit
    if deficit.max() > 0.0:
        w = max(1, round(float(0.25 * ell / (length / (s.size - 1)))))  # float: numpy 1.x rounds a float64 to a float64
        raised = fit + _cover(np.maximum(deficit, 0.0), w)
    low = {"max_climb_gradient": c, "max_descent_gradient": d}
    z = lowest_profile(s, np.maximum(raised, rel), **low) + base
    for _ in range(3):
        if (z <= upper + _ROUNDING_M).all():
            return z, method, int(np.count_nonzero(np.abs(z - (fit + base)) > 1e-3))
        z = lowest_profile(s, np.maximum(np.minimum(z, upper), env), **low)
    return env.copy(), ProfileSmoothing.NONE, 0


# --------------------------------------------------------------------------- timing, risk, curvature


def constant_speed_times(xyz_m: ArrayLike, speed_m_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Times (n,) seconds and 3D arc lengths (n,) metres of the polyline ``xyz_m`` (3, n) flown at ``speed_m_s``.

    The seed's eq. (24) re-times a curve ``r(μ)`` to constant speed with
    ``dμ/dt = V / |r'(μ)|``; for the polyline through the stations this
    integrates exactly to ``t = l / V`` with ``l`` the arc length, so
    ``|Δr / Δt| = V`` on every segment and ``T = L / V``.
    """
    xyz = np.asarray(xyz_m, dtype=float)
    if xyz.ndim != 2 or xyz.shape[0] != 3 or xyz.shape[1] < 2:
        raise ValueError(f"trajectory: xyz_m: expected shape (3, n) with n >= 2, got {xyz.shape}")
    v = float(speed_m_s)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"trajectory: speed_m_s: must be finite and > 0, got {speed_m_s!r}")
    step = np.sqrt(np.einsum("ij,ij->j", d := np.diff(xyz, axis=1), d))
    length = np.concatenate(([0.0], np.cumsum(step)))
    return length / v, length


def risk_along(threats: ThreatField, xyz_m: ArrayLike, speed_m_s: float) -> float:
    """The risk ``J = ∫ f dt`` (dimensionless) of flying the polyline ``xyz_m`` (3, n) metres at ``speed_m_s``.

    ``dt = dl / V`` with ``dl`` the 3D arc length.  The radial sources' ``f`` (per second)
    depends on ``x, y`` only: Simpson's rule on each segment (ends and midpoint).  A site with
    line of sight (:class:`~gcsplan.site_threat.SiteThreat`) is judged at the altitude flown, not
    at the height its planning field assumes: its law where the sensor sees the point, 0 where
    the terrain hides it (:func:`~gcsplan.site_threat.risk_3d_along`, the midpoint rule on pieces
    of its grid step, since that visibility switches on and off).
    """
    xyz = np.asarray(xyz_m, dtype=float)
    t, length = constant_speed_times(xyz, speed_m_s)
    sites = threats.sites
    radial = threats
    total = 0.0
    if sites:
        from .site_threat import SiteThreat, risk_3d_along

        radial = ThreatField(tuple(s for s in threats.sources if not isinstance(s, SiteThreat)))
        total = sum(risk_3d_along(site, xyz, t) for site in sites)
    if len(radial):
        xy = xyz[:2]
        f_nodes = radial.value(xy)
        f_mid = radial.value(0.5 * (xy[:, :-1] + xy[:, 1:]))
        per_segment = (f_nodes[:-1] + 4.0 * f_mid + f_nodes[1:]) / 6.0
        total += float(np.dot(per_segment, np.diff(length)) / float(speed_m_s))
    return float(total)


def path_curvature(xy_m: ArrayLike) -> NDArray[np.float64]:
    """Signed curvature (n,) in 1/m of the horizontal path ``xy_m`` (2, n) metres, left turns positive.

    At each interior vertex the curvature of the circle through it and its two
    neighbours (Menger curvature ``4 A / (a b c)``), exact on a sampled circle;
    the end vertices take their neighbour's value.  Consecutive vertices must
    differ.
    """
    xy = np.asarray(xy_m, dtype=float)
    if xy.ndim != 2 or xy.shape[0] != 2 or xy.shape[1] < 2:
        raise ValueError(f"trajectory: xy_m: expected shape (2, n) with n >= 2, got {xy.shape}")
    n = xy.shape[1]
    kappa = np.zeros(n)
    if n < 3:
        return kappa
    a = xy[:, 1:-1] - xy[:, :-2]
    b = xy[:, 2:] - xy[:, 1:-1]
    cross = a[0] * b[1] - a[1] * b[0]
    la = np.hypot(a[0], a[1])
    lb = np.hypot(b[0], b[1])
    lc = np.hypot(a[0] + b[0], a[1] + b[1])
    denom = la * lb * lc
    kappa[1:-1] = np.divide(2.0 * cross, denom, out=np.zeros(n - 2), where=denom > 0)
    kappa[0], kappa[-1] = kappa[1], kappa[-2]
    return kappa


# --------------------------------------------------------------------------- the lift


def _densify(xy: NDArray, min_samples: int, max_step_m: float | None) -> tuple[NDArray, NDArray, NDArray]:
    """Stations on the polyline ``xy`` (2, m): ``(xy (2, n), s (n,), s_vertices (m,))`` metres."""
    seg = np.hypot(*np.diff(xy, axis=1))
    s_vertices = np.concatenate(([0.0], np.cumsum(seg)))
    step = s_vertices[-1] / (min_samples - 1)
    if max_step_m is not None:
        step = min(step, max_step_m)
    pieces = np.maximum(1, np.ceil(seg / step * (1.0 - 1e-12)).astype(np.intp))
    owner = np.repeat(np.arange(seg.size), pieces)
    first = np.concatenate(([0], np.cumsum(pieces)[:-1]))
    frac = (np.arange(owner.size) - first[owner]) / pieces[owner]
    dense = xy[:, owner] + frac * (xy[:, owner + 1] - xy[:, owner])
    dense = np.concatenate((dense, xy[:, -1:]), axis=1)
    s = np.concatenate((s_vertices[owner] + frac * seg[owner], s_vertices[-1:]))
    return dense, s, s_vertices


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PathStations:
    """A 2D path's stations and what the terrain does under them: everything of the lift that
    does not depend on the speed (:func:`path_stations`).

    ``vertices_m`` (2, m) the path's distinct vertices; ``vertex_distance_m`` (m,) their distance
    along it; ``xy_m`` (2, n) the stations; ``distance_m`` (n,) horizontal distance along the path
    (m); ``terrain_m`` (n,) terrain heights (m AMSL); ``bulge_m`` and ``sag_m`` (n,) how far the
    terrain rises above / falls below the chord between stations (:func:`between_stations`).
    Read-only arrays.
    """

    vertices_m: NDArray[np.float64]
    vertex_distance_m: NDArray[np.float64]
    xy_m: NDArray[np.float64]
    distance_m: NDArray[np.float64]
    terrain_m: NDArray[np.float64]
    bulge_m: NDArray[np.float64]
    sag_m: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("vertices_m", "vertex_distance_m", "xy_m", "distance_m", "terrain_m", "bulge_m", "sag_m"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def length_2d_m(self) -> float:
        """The horizontal length of the path (m)."""
        return float(self.distance_m[-1])

    def with_extra_clearance(self, extra_m: ArrayLike) -> PathStations:
        """These stations with the altitude floor raised by ``extra_m`` (metres, ``(n,)`` or scalar, >= 0).

        The floor a lift keeps is terrain + clearance + ``bulge_m``; the extra height is added to
        the bulge, so the lift's envelope, checks and smoothing keep it like terrain between
        stations (:mod:`gcsplan.flown_clearance` uses it to start climbs earlier).
        """
        extra = np.broadcast_to(np.asarray(extra_m, dtype=float), self.bulge_m.shape)
        if not (np.isfinite(extra).all() and (extra >= 0).all()):
            raise ValueError("trajectory: extra_m: must be finite and >= 0")
        return replace(self, bulge_m=self.bulge_m + extra)


def path_stations(path_m: ArrayLike, terrain: Terrain, *, options: TrajectoryOptions = TrajectoryOptions()) -> PathStations:
    """The stations of the 2D path ``path_m`` (2, n) metres over ``terrain`` (step 1 of the module docstring).

    Repeated points are dropped; each segment is subdivided evenly (``options.min_samples``,
    ``options.max_step_m``).  Raises ``ValueError`` for a malformed path and
    :class:`~gcsplan.errors.OutOfTerrainError` when it leaves the terrain data.
    """
    xy = np.asarray(path_m, dtype=float)
    if xy.ndim != 2 or xy.shape[0] != 2 or xy.shape[1] < 2:
        raise ValueError(f"trajectory: path_m: expected shape (2, n) with n >= 2, got {xy.shape}")
    if not np.isfinite(xy).all():
        i = int(np.flatnonzero(~np.isfinite(xy).all(axis=0))[0])
        raise ValueError(f"trajectory: path_m[:, {i}]: must be finite, got ({xy[0, i]!r}, {xy[1, i]!r})")
    # Repeated points carry no direction; keep the first of each run.
    keep = np.concatenate(([True], (np.diff(xy, axis=1) != 0).any(axis=0)))
    xy = xy[:, keep]
    if xy.shape[1] < 2:
        raise ValueError("trajectory: path_m: every point coincides with the first")
    dense_xy, s, s_vertices = _densify(xy, options.min_samples, options.max_step_m)
    terrain_m = np.asarray(terrain.height_m(dense_xy), dtype=float)
    bulge, sag = between_stations(dense_xy, terrain_m, terrain)
    return PathStations(vertices_m=xy, vertex_distance_m=s_vertices, xy_m=dense_xy, distance_m=s,
                        terrain_m=terrain_m, bulge_m=bulge, sag_m=sag)


def _check_limits(speed_m_s: float, max_climb_m_s: float, max_descent_m_s: float,
                  clearance_m: float, ceiling_m: float, max_bank_deg: float | None = None) -> float:
    """The speed ``speed_m_s`` as a float once every limit of a lift is checked (``ValueError`` for misuse)."""
    if max_bank_deg is not None and not (0.0 < max_bank_deg < 90.0):
        raise ValueError(f"trajectory: max_bank_deg: must be > 0 and < 90, got {max_bank_deg!r}")
    v = float(speed_m_s)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"trajectory: speed_m_s: must be finite and > 0, got {speed_m_s!r}")
    for name, value in (("max_climb_m_s", max_climb_m_s), ("max_descent_m_s", max_descent_m_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"trajectory: {name}: must be finite and > 0, got {value!r}")
    for name, value in (("clearance_m", clearance_m), ("ceiling_m", ceiling_m)):
        if not math.isfinite(value):
            raise ValueError(f"trajectory: {name}: must be finite, got {value!r}")
    return v


def check_profile(
    stations: PathStations, *, speed_m_s: float, clearance_m: float, ceiling_m: float,
    max_climb_m_s: float, max_descent_m_s: float,
) -> ProfileCheck:
    """Whether the path of ``stations`` can be flown at ``speed_m_s`` within the altitude limits.

    The exact envelope :func:`lift_path` would fly (clearance raised by the bulge, ceiling lowered
    by the sag, gradients ``max_climb_m_s / V`` and ``max_descent_m_s / V`` kept
    :data:`GRADIENT_MARGIN` inside), reported as data instead of raised: a
    :class:`ProfileCheck`.  Linear in the number of stations; at a lower speed the gradients are
    steeper, so the check passes at every speed below one where it passes.
    """
    v = _check_limits(speed_m_s, max_climb_m_s, max_descent_m_s, clearance_m, ceiling_m)
    c, d = max_climb_m_s / v, max_descent_m_s / v
    st = stations
    return _check_envelope(st.distance_m, st.terrain_m, clearance_m + st.bulge_m, ceiling_m - st.sag_m,
                           c * (1.0 - GRADIENT_MARGIN), d * (1.0 - GRADIENT_MARGIN), c, d)


def lift_stations(
    stations: PathStations,
    *,
    speed_m_s: float,
    clearance_m: float,
    ceiling_m: float,
    max_climb_m_s: float,
    max_descent_m_s: float,
    threats: ThreatField,
    max_bank_deg: float | None = None,
    options: TrajectoryOptions = TrajectoryOptions(),
) -> Trajectory:
    """:func:`lift_path` on stations already computed by :func:`path_stations` (same arguments)."""
    v = _check_limits(speed_m_s, max_climb_m_s, max_descent_m_s, clearance_m, ceiling_m, max_bank_deg)
    check = check_profile(stations, speed_m_s=v, clearance_m=clearance_m, ceiling_m=ceiling_m,
                          max_climb_m_s=max_climb_m_s, max_descent_m_s=max_descent_m_s)
    if check.shortfall is not None:
        raise InfeasibleError(check.shortfall.message)
    c, d = max_climb_m_s / v, max_descent_m_s / v
    st = stations
    s, terrain_m = st.distance_m, st.terrain_m
    envelope = check.envelope_m
    inside = {"max_climb_gradient": c * (1.0 - GRADIENT_MARGIN), "max_descent_gradient": d * (1.0 - GRADIENT_MARGIN)}
    z, method, corrected = smooth_profile(s, envelope, terrain_m + ceiling_m - st.sag_m, options=options, **inside)
    xyz = np.vstack((st.xy_m, z))
    t, length = constant_speed_times(xyz, v)
    kappa = np.interp(s, st.vertex_distance_m, path_curvature(st.vertices_m))
    return Trajectory(
        t_s=t,
        xyz_m=xyz,
        terrain_m=terrain_m,
        distance_m=length,
        horizontal_distance_m=s,
        envelope_m=envelope,
        curvature_per_m=kappa,
        speed_m_s=v,
        clearance_m=float(clearance_m),
        ceiling_m=float(ceiling_m),
        climb_gradient_limit=c,
        descent_gradient_limit=d,
        risk_3d=risk_along(threats, xyz, v),
        bank_limit_deg=max_bank_deg,
        profile_method=method,
        corrected_samples=corrected,
    )


def lift_path(
    path_m: ArrayLike,
    terrain: Terrain,
    *,
    speed_m_s: float,
    clearance_m: float,
    ceiling_m: float,
    max_climb_m_s: float,
    max_descent_m_s: float,
    threats: ThreatField,
    max_bank_deg: float | None = None,
    options: TrajectoryOptions = TrajectoryOptions(),
) -> Trajectory:
    """Lift the 2D path ``path_m`` (2, n) metres into a constant-speed 3D trajectory over ``terrain``.

    ``speed_m_s`` V; ``clearance_m`` and ``ceiling_m`` heights above terrain
    (m); ``max_climb_m_s``, ``max_descent_m_s`` vertical rates (m/s), giving the
    gradient limits ``max_climb_m_s / V`` and ``max_descent_m_s / V``;
    ``threats`` the field whose risk ``∫ f dt`` is reported; ``max_bank_deg``
    the vehicle's bank limit (degrees) the dynamics are flagged against, or
    None.  Steps: stations on the path (:func:`path_stations`), terrain
    heights and what the terrain does between stations (:func:`between_stations`),
    the exact envelope (:func:`check_profile`, :func:`altitude_profile`) with the clearance raised by the
    bulge and the ceiling lowered by the sag at each station and the gradients
    :data:`GRADIENT_MARGIN` inside the limits, the smooth corrected profile
    (:func:`smooth_profile`), re-timing (:func:`constant_speed_times`, eq. (24)),
    risk and curvature.  The flown polyline then keeps the clearance and ceiling
    along every segment (at the samples of :func:`between_stations`), not only at
    the stations.

    Raises :class:`~gcsplan.errors.InfeasibleError` when the altitude limits
    cannot be met, :class:`~gcsplan.errors.OutOfTerrainError` when the path
    leaves the terrain data, ``ValueError`` for misuse.
    """
    v = _check_limits(speed_m_s, max_climb_m_s, max_descent_m_s, clearance_m, ceiling_m, max_bank_deg)
    stations = path_stations(path_m, terrain, options=options)
    return lift_stations(stations, speed_m_s=v, clearance_m=clearance_m, ceiling_m=ceiling_m,
                         max_climb_m_s=max_climb_m_s, max_descent_m_s=max_descent_m_s, threats=threats,
                         max_bank_deg=max_bank_deg, options=options)


def trajectory_from_plan(
    plan: PathPlan, scenario: Scenario, *, options: TrajectoryOptions = TrajectoryOptions()
) -> Trajectory:
    """:func:`lift_path` of ``plan.path_m`` at ``plan.speed_m_s`` with the scenario's terrain, altitude and vehicle limits."""
    return lift_path(
        plan.path_m,
        scenario.terrain,
        speed_m_s=plan.speed_m_s,
        clearance_m=scenario.altitude.clearance_m,
        ceiling_m=scenario.altitude.ceiling_m,
        max_climb_m_s=scenario.vehicle.max_climb_m_s,
        max_descent_m_s=scenario.vehicle.max_descent_m_s,
        threats=scenario.threats,
        max_bank_deg=scenario.vehicle.max_bank_deg,
        options=options,
    )


# --------------------------------------------------------------------------- codecs


def trajectory_csv(traj: Trajectory, frame: LocalFrame) -> str:
    """The trajectory as CSV text: :data:`TRAJECTORY_CSV_HEADER`, then one line per station.

    Columns: time (s), x, y (local metres), z (m AMSL), WGS84 latitude and
    longitude (degrees, 9 decimals, about 0.1 mm), terrain height (m AMSL),
    speed (m/s).  Times, lengths and speed have 6 decimals.  Lines end with
    ``\\n``.
    """
    lat, lon = traj.geodetic(frame)
    n = traj.t_s.size
    table = np.column_stack(
        (traj.t_s, traj.xyz_m[0], traj.xyz_m[1], traj.xyz_m[2], lat, lon, traj.terrain_m, np.full(n, traj.speed_m_s))
    )
    if not np.isfinite(table).all():
        i, j = (int(v) for v in np.argwhere(~np.isfinite(table))[0])
        name = TRAJECTORY_CSV_HEADER.split(",")[j]
        raise ValueError(f"trajectory.csv: row {i}: {name}: must be finite, got {table[i, j]!r}")
    # One %-format over the whole table (what np.savetxt does row by row, ~4x slower).
    row = ",".join(["%.6f"] * 4 + ["%.9f"] * 2 + ["%.6f"] * 2) + "\n"
    return TRAJECTORY_CSV_HEADER + "\n" + (row * n) % tuple(table.ravel().tolist())


def trajectory_summary(traj: Trajectory) -> dict[str, float | int | bool | str | None]:
    """The trajectory's figures for ``summary.json`` (plain JSON values; units in the key names).

    Keys: ``min_clearance_m``, ``max_clearance_m``, ``max_climb_gradient``,
    ``max_descent_gradient``, ``length_3d_m``, ``flight_time_s``, ``risk_3d``,
    ``max_climb_rate_m_s``, ``max_descent_rate_m_s``, ``max_turn_rate_deg_s``,
    ``max_lateral_accel_m_s2``, ``max_bank_deg``, ``bank_limit_deg`` (None when
    not given), ``bank_limit_exceeded``, ``profile_method``, ``samples``.
    """
    return {
        "min_clearance_m": traj.min_clearance_m,
        "max_clearance_m": traj.max_clearance_m,
        "max_climb_gradient": traj.max_climb_gradient,
        "max_descent_gradient": traj.max_descent_gradient,
        "length_3d_m": traj.length_3d_m,
        "flight_time_s": traj.flight_time_s,
        "risk_3d": traj.risk_3d,
        "max_climb_rate_m_s": traj.max_climb_rate_m_s,
        "max_descent_rate_m_s": traj.max_descent_rate_m_s,
        "max_turn_rate_deg_s": traj.max_turn_rate_deg_s,
        "max_lateral_accel_m_s2": traj.max_lateral_accel_m_s2,
        "max_bank_deg": traj.max_bank_deg,
        "bank_limit_deg": traj.bank_limit_deg,
        "bank_limit_exceeded": traj.bank_limit_exceeded,
        "profile_method": traj.profile_method.value,
        "samples": int(traj.t_s.size),
    }
