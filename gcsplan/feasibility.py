"""The fastest speed at which a 2D path is flyable over the terrain, and the limits that would make it so.

The 3D stage (:mod:`gcsplan.trajectory`) flies a 2D path at a constant speed ``V`` with the
vertical limits as gradients ``max_climb_m_s / V`` and ``max_descent_m_s / V``: a slower vehicle
climbs and descends more steeply per metre flown.  So for a fixed path the set of speeds whose
lowest admissible profile stays under the ceiling is an interval ``(0, V*]`` (the envelope of
:func:`~gcsplan.trajectory.check_profile` only drops as the gradients grow), and the risk
``J = ∫ f dl / V`` of that path is least at the fastest of them.  :func:`fastest_flyable_speed`
finds ``V*`` within an admissible speed range by bisection on the exact envelope (linear in the
number of stations, independent of the smoothing), and names the stretch that holds it down.

When no admissible speed makes a path flyable, :func:`limit_changes` computes, for each single
limit, the smallest change that makes it flyable at a given speed: the ceiling raised or the
clearance lowered by the largest excess of the envelope over the ceiling (a uniform shift of
either moves the whole envelope-to-ceiling gap by the same amount), the climb or descent rate
raised by bisection, the lowest speed lowered to the fastest flyable speed below it.  Each
change is checked on the envelope before it is reported.

Units: metres, seconds, m/s; gradients dimensionless.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from .trajectory import AltitudeShortfall, PathStations, ProfileCheck, check_profile

__all__ = ["AltitudeLimits", "SpeedSearch", "LimitChange", "fastest_flyable_speed", "limit_changes"]

# The smoothed profile flown is a little longer or shorter than the envelope: a slower speed is
# suggested only when the envelope's time and length keep this much room under the limits.
_TIME_MARGIN = 1.01


@dataclass(frozen=True, slots=True, kw_only=True)
class AltitudeLimits:
    """The vertical limits of a flight: heights above terrain (m) and vertical rates (m/s)."""

    clearance_m: float
    ceiling_m: float
    max_climb_m_s: float
    max_descent_m_s: float

    def check(self, stations: PathStations, speed_m_s: float) -> ProfileCheck:
        """:func:`~gcsplan.trajectory.check_profile` of ``stations`` at ``speed_m_s`` with these limits."""
        return check_profile(stations, speed_m_s=speed_m_s, clearance_m=self.clearance_m, ceiling_m=self.ceiling_m,
                             max_climb_m_s=self.max_climb_m_s, max_descent_m_s=self.max_descent_m_s)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SpeedSearch:
    """The outcome of :func:`fastest_flyable_speed` on one path.

    ``speed_m_s`` the fastest flyable speed in the searched range (m/s), None when even its
    lowest speed is not flyable; ``check`` the envelope at that speed (at the lowest speed when
    None); ``limiting`` the shortfall just above ``speed_m_s`` (the stretch that holds the speed
    down), None when the top of the range is flyable; ``range_m_s`` the searched ``(low, high)``;
    ``evaluations`` the envelopes computed.
    """

    speed_m_s: float | None
    check: ProfileCheck
    limiting: AltitudeShortfall | None
    range_m_s: tuple[float, float]
    evaluations: int

    @property
    def flyable(self) -> bool:
        """True when some speed of the range is flyable."""
        return self.speed_m_s is not None


def fastest_flyable_speed(
    stations: PathStations, limits: AltitudeLimits, low_m_s: float, high_m_s: float, *, tolerance_m_s: float = 0.01,
) -> SpeedSearch:
    """The fastest speed in ``[low_m_s, high_m_s]`` whose envelope stays under the ceiling (module docstring).

    ``high_m_s`` is tried first (nothing more is computed when it is flyable), then
    ``low_m_s``, then bisection until the flyable and the unflyable speeds are at most
    ``tolerance_m_s`` apart; the flyable end is returned.  Raises ``ValueError`` unless
    ``0 < low_m_s <= high_m_s`` and ``tolerance_m_s > 0``.
    """
    lo, hi = float(low_m_s), float(high_m_s)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"feasibility: speed range: expected finite 0 < low <= high, got ({low_m_s!r}, {high_m_s!r})")
    if not (math.isfinite(tolerance_m_s) and tolerance_m_s > 0.0):
        raise ValueError(f"feasibility: tolerance_m_s: must be > 0, got {tolerance_m_s!r}")
    top = limits.check(stations, hi)
    if top.ok:
        return SpeedSearch(speed_m_s=hi, check=top, limiting=None, range_m_s=(lo, hi), evaluations=1)
    bottom = limits.check(stations, lo) if lo < hi else top
    if not bottom.ok:
        return SpeedSearch(speed_m_s=None, check=bottom, limiting=bottom.shortfall, range_m_s=(lo, hi),
                           evaluations=2 if lo < hi else 1)
    good, bad, good_check, bad_check, count = lo, hi, bottom, top, 2
    while bad - good > tolerance_m_s:
        mid = 0.5 * (good + bad)
        c = limits.check(stations, mid)
        count += 1
        if c.ok:
            good, good_check = mid, c
        else:
            bad, bad_check = mid, c
    return SpeedSearch(speed_m_s=good, check=good_check, limiting=bad_check.shortfall, range_m_s=(lo, hi),
                       evaluations=count)


@dataclass(frozen=True, slots=True, kw_only=True)
class LimitChange:
    """One scenario limit changed alone: ``key`` (e.g. ``altitude.ceiling_m``) ``relation`` (``>=`` or
    ``<=``) ``value`` (in the key's unit: metres, m/s, seconds)."""

    key: str
    relation: str
    value: float

    def __str__(self) -> str:
        return f"{self.key} {self.relation} {self.value:.1f}"


def _up(value: float) -> float:
    """``value`` rounded up to the next decimetre (or tenth), strictly above it."""
    return math.floor(value * 10.0 + 1e-9) / 10.0 + 0.1


def _down(value: float) -> float:
    """``value`` rounded down to the decimetre (or tenth) strictly below it."""
    return math.ceil(value * 10.0 - 1e-9) / 10.0 - 0.1


def _verified(stations: PathStations, speed_m_s: float, step: float, value: float,
              apply: Callable[[float], AltitudeLimits | None], tries: int = 20) -> float | None:
    """``value``, moved by ``step`` until the limits ``apply(value)`` make the path flyable (at most
    ``tries`` steps; ``apply`` returns None for a value out of range), or None."""
    for _ in range(tries):
        changed = apply(value)
        if changed is None:
            return None
        if changed.check(stations, speed_m_s).ok:
            return round(value, 1)
        value += step
    return None


def _rate_needed(stations: PathStations, limits: AltitudeLimits, speed_m_s: float, name: str) -> float | None:
    """The smallest ``max_climb_m_s`` or ``max_descent_m_s`` (``name``) flyable at ``speed_m_s``, or None."""
    current = getattr(limits, name)
    top = max(current, 1.0) * 64.0
    if not replace(limits, **{name: top}).check(stations, speed_m_s).ok:
        return None
    lo, hi = current, top
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        if replace(limits, **{name: mid}).check(stations, speed_m_s).ok:
            hi = mid
        else:
            lo = mid
    return _verified(stations, speed_m_s, 0.1, _up(hi) if _up(hi) > current else current + 0.1,
                     lambda v: replace(limits, **{name: v}))


def limit_changes(
    stations: PathStations, limits: AltitudeLimits, speed_m_s: float, *, min_speed_m_s: float,
    max_time_s: float, max_length_m: float,
) -> tuple[LimitChange, ...]:
    """For each single limit, the smallest change that makes the path of ``stations`` flyable.

    ``speed_m_s`` is the speed the path would then be flown at (the slowest admissible, whose
    gradients are the steepest); ``min_speed_m_s`` the scenario's lowest speed, ``max_time_s``
    its longest flight time (s, may be ``inf``) and ``max_length_m`` the longest 3D length (m,
    may be ``inf``), which a slower speed must still meet.  Returns the changes, each verified
    on the envelope: ``altitude.ceiling_m >=``, ``altitude.clearance_m <=`` (when a clearance
    of at least 0 suffices), ``vehicle.max_climb_m_s >=`` and ``vehicle.max_descent_m_s >=``
    (when a rate suffices), ``vehicle.speed_m_s[0] <=`` (when a slower speed suffices and
    still meets the time and length limits), ``vehicle.flight_time_s[1] >=`` (when an admissible
    slower speed suffices but takes longer than ``max_time_s``).  Empty when the path is flyable already.
    """
    here = limits.check(stations, speed_m_s)
    if here.ok:
        return ()
    out: list[LimitChange] = []
    excess = here.max_excess_m
    ceiling = _verified(stations, speed_m_s, 0.1, _up(limits.ceiling_m + excess),
                        lambda v: replace(limits, ceiling_m=v))
    if ceiling is not None:
        out.append(LimitChange(key="altitude.ceiling_m", relation=">=", value=ceiling))
    lowest = _down(limits.clearance_m - excess)
    if lowest >= 0.0:
        clearance = _verified(stations, speed_m_s, -0.1, lowest,
                              lambda v: replace(limits, clearance_m=v) if v >= 0.0 else None)
        if clearance is not None:
            out.append(LimitChange(key="altitude.clearance_m", relation="<=", value=clearance))
    for name in ("max_climb_m_s", "max_descent_m_s"):
        rate = _rate_needed(stations, limits, speed_m_s, name)
        if rate is not None:
            out.append(LimitChange(key=f"vehicle.{name}", relation=">=", value=rate))
    floor = 0.1
    if speed_m_s > floor:
        slower = fastest_flyable_speed(stations, limits, floor, speed_m_s)
        if slower.speed_m_s is not None:
            v = math.floor(slower.speed_m_s * 10.0 + 1e-9) / 10.0
            check = limits.check(stations, v) if v >= floor else None
            if check is not None and check.ok and _TIME_MARGIN * check.length_3d_m <= max_length_m:
                time_s = _TIME_MARGIN * check.length_3d_m / v
                if v < min_speed_m_s and time_s <= max_time_s:
                    out.append(LimitChange(key="vehicle.speed_m_s[0]", relation="<=", value=v))
                elif v >= min_speed_m_s and time_s > max_time_s:
                    # An admissible speed flies it, only slower than the longest flight time allows.
                    out.append(LimitChange(key="vehicle.flight_time_s[1]", relation=">=", value=math.ceil(time_s * 10.0) / 10.0))
    return tuple(out)
