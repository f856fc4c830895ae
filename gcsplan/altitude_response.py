"""How a fixed-wing autopilot flies the altitudes of a mission: a model of ArduPlane's AUTO mode.

A mission says where the waypoints are; the altitude the aircraft is at between them is the
autopilot's business.  This module predicts it, so that a plan can be checked (and corrected,
:mod:`gcsplan.flown_clearance`) against what is flown rather than against straight legs.

The model, each part observable in ArduPlane SITL (``NAV_CONTROLLER_OUTPUT.alt_error`` gives the
target; ``bench/bench_response.py`` flies test missions and prints how well the model predicts
the flown altitude):

1. **The altitude target along a leg** (ArduPlane's glide slope): flying from waypoint ``i - 1``
   (altitude ``A[i-1]``) to ``i``, the target is ``A[i] - (A[i] - A[i-1]) * (1 - p)``, where
   ``p`` is the aircraft's progress along the leg (its projection on the leg, 0 at the start,
   1 at the end), held between the two altitudes: a straight line in altitude over the leg.
   Except when the change ``|A[i] - A[i-1]|`` is under ``ALT_SLOPE_MIN`` (``GLIDE_SLOPE_MIN``
   before ArduPlane 4.7; 15 m by default):
   then the target is ``A[i]`` from the moment the leg starts, so a small descent is flown at
   the start of its leg, not along it; and a climb while the aircraft is at most 20 m above
   home is also flown at once.
2. **Leg switching**: the next leg starts when the aircraft is within the waypoint's
   acceptance distance, ``WP_RADIUS`` scaled by the turn angle over 90 degrees for turns under
   90 degrees (the full radius for sharper ones).
3. **The height demand** (TECS): the target, rate-limited to ``TECS_CLMB_MAX`` up and
   ``TECS_SINK_MAX`` down, through a first-order lag of time constant ``TECS_HDEM_TCONST``
   (3 s by default).  On a steady climb at rate ``r`` the demand trails the target by
   ``r * TECS_HDEM_TCONST`` metres: 12 m at 4 m/s.
4. **The flown altitude** follows the demand after ``tracking_lag_s`` more (the energy
   controller; measured, see :data:`MEASURED_TRACKING_LAG_S`).

Not modelled: wind (ground speed is taken as the commanded speed), the corner the aircraft
cuts inside a turn (altitudes are along the planned legs), ``GLIDE_SLOPE_THR`` (the glide slope
rebuilt when the aircraft is far above it while climbing, which a lagging climb never is),
throttle or pitch saturation (a climb the aircraft cannot hold: keep the plan's climb rate
under what it can), landing and terrain-following (frame 10) targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .autopilot_limits import AutopilotLimits

__all__ = [
    "MEASURED_TRACKING_LAG_S",
    "AltitudeResponse",
    "PredictedAltitudes",
    "arduplane_response",
    "predict_altitudes",
]

#: Seconds the flown altitude trails TECS's height demand, fitted on the demo mission flown in
#: ArduPlane V4.7.0-dev SITL with plane.parm (``bench/bench_response.py --fit`` measures it again).
MEASURED_TRACKING_LAG_S = 0.5

_CLIMB_AT_ONCE_BELOW_M = 20.0  # ArduPlane flies a climb at once (no glide slope) at most this high above home


@dataclass(frozen=True, slots=True, kw_only=True)
class AltitudeResponse:
    """The parameters of the altitude model (module docstring), SI units.

    ``climb_max_m_s``/``sink_max_m_s``: TECS_CLMB_MAX / TECS_SINK_MAX; ``demand_time_constant_s``:
    TECS_HDEM_TCONST; ``glide_slope_min_m``: GLIDE_SLOPE_MIN (0 or less: every leg is a glide
    slope... as ArduPlane: 0 disables the glide slope, every target is at once);
    ``waypoint_radius_m``: WP_RADIUS; ``tracking_lag_s``: the flown altitude's delay behind the
    demand.
    """

    climb_max_m_s: float
    sink_max_m_s: float
    demand_time_constant_s: float
    glide_slope_min_m: float
    waypoint_radius_m: float
    tracking_lag_s: float = MEASURED_TRACKING_LAG_S

    def __post_init__(self) -> None:
        for name in ("climb_max_m_s", "sink_max_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"altitude response: {name}: must be a finite number > 0, got {v!r}")
        for name in ("demand_time_constant_s", "waypoint_radius_m", "tracking_lag_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"altitude response: {name}: must be a finite number >= 0, got {v!r}")
        if not math.isfinite(self.glide_slope_min_m):
            raise ValueError(f"altitude response: glide_slope_min_m: must be finite, got {self.glide_slope_min_m!r}")

    @property
    def ramp_lag_s(self) -> float:
        """Seconds the flown altitude trails a steady climb or descent of its target."""
        return self.demand_time_constant_s + self.tracking_lag_s


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PredictedAltitudes:
    """The predicted flight, one column per time step (``n``): all ``(n,)`` arrays.

    ``time_s`` from the start of the first leg; ``distance_m`` along the legs; ``leg`` the index
    of the waypoint flown to (leg ``k`` runs from position ``k - 1`` to ``k``); ``target_m``,
    ``demand_m``, ``flown_m``: the autopilot's target, TECS's height demand and the predicted
    altitude, metres in the altitudes' datum (AMSL).
    """

    time_s: NDArray[np.float64]
    distance_m: NDArray[np.float64]
    leg: NDArray[np.intp]
    target_m: NDArray[np.float64]
    demand_m: NDArray[np.float64]
    flown_m: NDArray[np.float64]

    def flown_at(self, distance_m: ArrayLike) -> NDArray[np.float64]:
        """The predicted altitude (metres) at distances along the legs (metres), interpolated."""
        return np.interp(np.asarray(distance_m, dtype=float), self.distance_m, self.flown_m)


def _acceptance_m(xy: NDArray[np.float64], radius_m: float) -> NDArray[np.float64]:
    """Per position: the distance before it at which the next leg starts (the last: 0)."""
    m = xy.shape[1]
    out = np.zeros(m)
    for k in range(1, m - 1):
        a, b = xy[:, k] - xy[:, k - 1], xy[:, k + 1] - xy[:, k]
        na, nb = float(np.hypot(*a)), float(np.hypot(*b))
        if na == 0.0 or nb == 0.0:
            continue
        angle = math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b) / (na * nb)))))
        out[k] = radius_m * min(angle, 90.0) / 90.0
    return out


def predict_altitudes(xy_m: ArrayLike, amsl_m: ArrayLike, speed_m_s: float, response: AltitudeResponse, *,
                      home_amsl_m: float, start_amsl_m: float | None = None,
                      dt_s: float = 0.1) -> PredictedAltitudes:
    """Predict the altitude flown along the legs through ``xy_m`` (``(2, m)``, metres) at ``amsl_m`` (``(m,)``).

    The flight starts at position 0 at ``start_amsl_m`` (default ``amsl_m[0]``), in level flight,
    and flies the legs at ``speed_m_s`` (ground speed, m/s) in steps of ``dt_s`` seconds (TECS
    runs at 10 Hz) until the last position.  ``home_amsl_m``: the home altitude (the 20 m rule of
    the module docstring).  Pure: no I/O.
    """
    xy = np.asarray(xy_m, dtype=float)
    alt = np.asarray(amsl_m, dtype=float).reshape(-1)
    if xy.ndim != 2 or xy.shape[0] != 2 or xy.shape[1] != alt.size or alt.size < 2:
        raise ValueError(f"predict_altitudes: expected xy_m (2, m) and amsl_m (m,) with m >= 2, got "
                         f"{xy.shape} and {alt.shape}")
    if not (math.isfinite(speed_m_s) and speed_m_s > 0) or not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"predict_altitudes: speed_m_s and dt_s must be > 0, got {speed_m_s!r}, {dt_s!r}")
    seg = np.hypot(*np.diff(xy, axis=1))
    ends = np.concatenate(([0.0], np.cumsum(seg)))
    accept = _acceptance_m(xy, response.waypoint_radius_m)
    total = float(ends[-1])
    n = math.ceil(total / (speed_m_s * dt_s)) + 1
    step = speed_m_s * dt_s
    s_all = np.minimum(np.arange(n) * step, total)
    legs = np.empty(n, dtype=np.intp)
    target = np.empty(n)
    demand = np.empty(n)
    h0 = float(alt[0] if start_amsl_m is None else start_amsl_m)
    dem = adj = h0
    flown_at_start = h0
    up, down = response.climb_max_m_s * dt_s, response.sink_max_m_s * dt_s
    tau = response.demand_time_constant_s
    alpha = dt_s / (tau + dt_s) if tau > 0 else 1.0
    k = 1
    glide = True
    for j in range(n):
        s = float(s_all[j])
        new_leg = j == 0
        while k < alt.size - 1 and ends[k] - s <= accept[k]:
            k += 1
            new_leg = True
        if new_leg:
            change = float(alt[k] - alt[k - 1])
            climbing_low = change > 0 and flown_at_start - home_amsl_m <= _CLIMB_AT_ONCE_BELOW_M
            glide = response.glide_slope_min_m > 0 and abs(change) >= response.glide_slope_min_m and not climbing_low
        if glide and seg[k - 1] > 0:
            p = min(1.0, max(0.0, (s - ends[k - 1]) / seg[k - 1]))
            tgt = float(alt[k] - (alt[k] - alt[k - 1]) * (1.0 - p))
        else:
            tgt = float(alt[k])
        dem = min(dem + up, max(dem - down, tgt))
        adj = adj + alpha * (dem - adj)
        legs[j], target[j], demand[j] = k, tgt, adj
        flown_at_start = adj  # the 20 m rule looks at the aircraft's altitude as the next leg starts
    time_s = np.arange(n, dtype=np.float64) * dt_s
    lag = response.tracking_lag_s
    flown = np.interp(time_s - lag, time_s, demand, left=h0) if lag > 0 else demand.copy()
    return PredictedAltitudes(time_s=time_s, distance_m=s_all, leg=legs, target_m=target, demand_m=demand,
                              flown_m=flown)


def arduplane_response(limits: AutopilotLimits | None = None, *,
                       tracking_lag_s: float = MEASURED_TRACKING_LAG_S) -> AltitudeResponse:
    """The model for an ArduPlane with ``limits`` (default: ArduPlane's firmware defaults).

    ``limits`` from :func:`gcsplan.autopilot_limits.limits_from_parm_file` (a parameter file) or
    :func:`gcsplan.autopilot_limits.fetch_autopilot_limits` (the vehicle): TECS_CLMB_MAX,
    TECS_SINK_MAX, TECS_HDEM_TCONST, ALT_SLOPE_MIN (GLIDE_SLOPE_MIN before ArduPlane 4.7) and
    WP_RADIUS.
    """
    from .autopilot_limits import ARDUPLANE_DEFAULTS, limits_from_parameters

    lim = limits if limits is not None else limits_from_parameters(ARDUPLANE_DEFAULTS, "ArduPlane defaults")
    return AltitudeResponse(climb_max_m_s=lim.climb_max_m_s, sink_max_m_s=lim.sink_max_m_s,
                            demand_time_constant_s=lim.height_demand_time_constant_s,
                            glide_slope_min_m=lim.glide_slope_min_m, waypoint_radius_m=lim.wp_radius_m,
                            tracking_lag_s=tracking_lag_s)
