"""The clearance a mission keeps as the autopilot flies it, and a mission that keeps the requested one.

A mission's legs can keep the requested clearance while the aircraft does not: the autopilot
climbs late, behind its target (:mod:`gcsplan.altitude_response`), and flies a small descent at
the start of its leg.  :func:`predict_flown_clearance` predicts the clearance along a mission's
legs with that model; :func:`keep_flown_clearance` raises the trajectory's altitude floor where
the prediction falls short (the floor's climb limits then start the climb earlier, in front of
the rising terrain), rebuilds the mission and predicts again, until the predicted flight keeps
the requested clearance plus the model's measured error (:data:`PREDICTION_MARGIN_M`).

Only the part of the flight past the first waypoint after the takeoff is held to it (the takeoff
climb and the turn onto the route are the takeoff check's business,
:mod:`gcsplan.mission.takeoff`); the prediction starts there (:func:`start_altitude_m`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .altitude_response import AltitudeResponse, PredictedAltitudes, predict_altitudes
from .errors import InfeasibleError, PlanningError
from .mission.items import MavCmd, MavFrame, Mission, canonical_frame

if TYPE_CHECKING:
    from .mission.build import BuiltMission
    from .pipeline import MissionPlan
    from .scenario import Scenario
    from .trajectory import PathStations, Trajectory, TrajectoryOptions

__all__ = [
    "FLOWN_SLACK_M",
    "PREDICTION_MARGIN_M",
    "FlownClearance",
    "mission_route",
    "route_with_seqs",
    "start_altitude_m",
    "predict_flown_clearance",
    "predicted_along_track",
    "keep_flown_clearance",
    "flown_clearance_applies",
    "hold_flown_clearance",
    "takeoff_note",
]

#: Metres the flown altitude fell below the model's prediction at worst, on the demo mission flown in
#: ArduPlane V4.7.0-dev SITL (``bench/bench_response.py`` measures it again), rounded up to 0.5 m.
PREDICTION_MARGIN_M = 2.5

_SAMPLE_M = 10.0  # terrain samples along the legs, metres apart at most
# A raise of the floor by d at a station raises the predicted flight there by less than d (the lag
# averages over the climb before it): each round raises by this multiple of the deficit.
_OVERSHOOT = 1.5
_SLACK_M = 0.25  # a predicted flight this close under the goal is taken as meeting it
FLOWN_SLACK_M = _SLACK_M
# The climb from a low takeoff ends when the flight is this close under its target: not more than
# the slack, or a flight that caught up with a target at the goal would count as under it, a
# shortfall no raise can mend (raising the target moves the catch-up, not the gap).
_CAUGHT_UP_M = _SLACK_M
# A round whose raise lifts the predicted minimum by less than this (metres) makes no progress.
_PROGRESS_M = 0.01


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FlownClearance:
    """The predicted flight of a mission over the terrain (arrays ``(n,)`` along the legs).

    ``distance_m`` from the first waypoint after the takeoff; ``terrain_m`` under the legs;
    ``flown_m`` the predicted altitude, ``clearance_m`` their difference (metres; +inf over the
    climb from a takeoff that ends under the clearance, until the flight catches up with its target);
    ``requested_m`` the scenario's clearance; ``minimum_m`` and ``minimum_at_m`` the lowest
    predicted clearance and where; ``fraction_below`` the fraction of the distance predicted
    below ``requested_m``; ``prediction`` the model's full output.
    """

    distance_m: NDArray[np.float64]
    terrain_m: NDArray[np.float64]
    flown_m: NDArray[np.float64]
    clearance_m: NDArray[np.float64]
    requested_m: float
    minimum_m: float
    minimum_at_m: float
    fraction_below: float
    prediction: PredictedAltitudes

    def summary(self) -> dict[str, float]:
        """The figures for summary.json (metres; a fraction)."""
        return {"predicted_min_clearance_m": round(self.minimum_m, 3),
                "predicted_min_clearance_at_m": round(self.minimum_at_m, 3),
                "predicted_fraction_below_requested": round(self.fraction_below, 4)}


def mission_route(mission: Mission, scenario: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The mission's route past its takeoff: ``(xy_m (2, m), amsl_m (m,), takeoff_amsl_m)``.

    The NAV_WAYPOINT positions from the first one after the NAV_TAKEOFF (or the first one),
    metres east/north in ``scenario.frame`` and metres AMSL (relative and terrain frames
    converted); ``takeoff_amsl_m`` the takeoff's altitude AMSL, NaN without a takeoff.
    Raises ``ValueError`` for a mission with fewer than two such waypoints.
    """
    _, xy, z, takeoff = route_with_seqs(mission, scenario)
    return xy, z, takeoff


def route_with_seqs(mission: Mission, scenario: Scenario
                    ) -> tuple[tuple[int, ...], NDArray[np.float64], NDArray[np.float64], float]:
    """:func:`mission_route` with the mission seq of each route position first: ``(seqs, xy_m, amsl_m, takeoff)``."""
    home = mission.home_amsl_m
    seqs: list[int] = []
    lat: list[float] = []
    lon: list[float] = []
    alt: list[float] = []
    terrain_rows: list[int] = []
    takeoff = math.nan
    items = mission.items[1:] if mission.has_home_item else mission.items
    for item in items:
        frame = canonical_frame(item.frame)
        base = home if frame == MavFrame.GLOBAL_RELATIVE_ALT else 0.0
        if item.command == MavCmd.NAV_TAKEOFF:
            takeoff = item.z_m + base
            continue
        if item.command != MavCmd.NAV_WAYPOINT:
            continue
        if frame == MavFrame.GLOBAL_TERRAIN_ALT:
            terrain_rows.append(len(alt))
        seqs.append(item.seq)
        lat.append(item.lat_deg)
        lon.append(item.lon_deg)
        alt.append(item.z_m + base)
    if len(alt) < 2:
        raise ValueError("flown clearance: the mission has fewer than two waypoints")
    x, y = scenario.frame.geodetic_to_enu(np.array(lat), np.array(lon))
    xy = np.vstack((np.asarray(x, dtype=float), np.asarray(y, dtype=float)))
    z = np.array(alt, dtype=float)
    if terrain_rows:
        rows = np.array(terrain_rows)
        z[rows] += np.asarray(scenario.terrain.height_m(xy[:, rows]), dtype=float)
    return tuple(seqs), xy, z, float(takeoff)


def start_altitude_m(xy: NDArray[np.float64], z: NDArray[np.float64], takeoff_amsl_m: float,
                     scenario: Scenario) -> float:
    """Where the prediction starts at the first waypoint (metres AMSL).

    Its altitude, when the takeoff ends at or above the clearance there (the turn onto the route
    climbs towards it); else the takeoff's altitude: the aircraft may reach the first waypoint no
    higher (:func:`takeoff_note` says so).
    """
    start = float(z[0])
    if math.isfinite(takeoff_amsl_m) and takeoff_amsl_m < start:
        ground = float(np.asarray(scenario.terrain.height_m(xy[:, :1]), dtype=float).reshape(-1)[0])
        if takeoff_amsl_m < ground + float(scenario.altitude.clearance_m) - _SLACK_M:
            start = takeoff_amsl_m
    return start


def predict_flown_clearance(mission: Mission, scenario: Scenario, response: AltitudeResponse,
                            speed_m_s: float) -> FlownClearance:
    """The clearance the autopilot of ``response`` is predicted to keep flying ``mission`` at ``speed_m_s``.

    Along the legs from the first waypoint after the takeoff (module docstring), over
    ``scenario``'s terrain, against ``scenario.altitude.clearance_m``.
    """
    xy, z, takeoff = mission_route(mission, scenario)
    start = start_altitude_m(xy, z, takeoff, scenario)
    prediction = predict_altitudes(xy, z, speed_m_s, response, home_amsl_m=mission.home_amsl_m, start_amsl_m=start)
    seg = np.hypot(*np.diff(xy, axis=1))
    ends = np.concatenate(([0.0], np.cumsum(seg)))
    total = float(ends[-1])
    n = max(2, math.ceil(total / _SAMPLE_M) + 1)
    s = np.linspace(0.0, total, n)
    points = np.vstack((np.interp(s, ends, xy[0]), np.interp(s, ends, xy[1])))
    terrain = np.asarray(scenario.terrain.height_m(points), dtype=float)
    flown = prediction.flown_at(s)
    clearance = flown - terrain
    requested = float(scenario.altitude.clearance_m)
    if start < float(z[0]):
        # Started at the takeoff's altitude, under the clearance: the climb from it to the clearance is
        # the takeoff's (takeoff_note says so), not a shortfall a higher plan would mend.
        # It ends where the flight has caught up with the autopilot's target.
        target = np.interp(s, prediction.distance_m, prediction.target_m)
        up = np.flatnonzero(flown >= target - _CAUGHT_UP_M)
        clearance = clearance.copy()
        clearance[: int(up[0]) if up.size else n] = np.inf
    i = int(np.argmin(clearance))
    below = clearance < requested
    fraction = float(below[1:].sum() + below[:-1].sum()) / (2.0 * (n - 1))
    return FlownClearance(distance_m=s, terrain_m=terrain, flown_m=flown, clearance_m=clearance,
                          requested_m=requested, minimum_m=float(clearance[i]), minimum_at_m=float(s[i]),
                          fraction_below=fraction, prediction=prediction)


def _station_deficit(stations: PathStations, flown: FlownClearance, route_xy: NDArray[np.float64],
                     need_m: float) -> NDArray[np.float64]:
    """Per station: how much higher the predicted flight must be near it (metres, >= 0).

    The deficit along the legs is carried to the stations by distance, scaled from the legs'
    length to the path's (the legs follow the path within the mission's tolerance).
    """
    deficit = np.maximum(need_m - flown.clearance_m, 0.0)
    scale = stations.length_2d_m / max(float(flown.distance_m[-1]), 1e-9)
    # The route starts at the first waypoint after the takeoff: where that is on the path.
    offset = float(np.hypot(*(route_xy[:, 0] - stations.xy_m[:, 0])))
    s_on_path = offset + flown.distance_m * scale
    out = np.zeros(stations.distance_m.size)
    if not (deficit > 0).any():
        return out
    # A station takes the largest deficit of the leg samples within half a sample spacing of it.
    idx = np.clip(np.searchsorted(stations.distance_m, s_on_path), 0, out.size - 1)
    np.maximum.at(out, idx, deficit)
    return out


def keep_flown_clearance(
    stations: PathStations,
    lift: Callable[[PathStations], Trajectory],
    build: Callable[[Trajectory], BuiltMission],
    scenario: Scenario,
    response: AltitudeResponse,
    speed_m_s: float,
    *,
    first: tuple[Trajectory, BuiltMission] | None = None,
    margin_m: float = PREDICTION_MARGIN_M,
    max_rounds: int = 8,
) -> tuple[Trajectory, BuiltMission, FlownClearance, list[str]]:
    """A trajectory and mission whose predicted flight keeps ``clearance_m + margin_m`` past the takeoff.

    ``lift(stations)`` lifts stations into a trajectory at ``speed_m_s`` (e.g.
    :func:`gcsplan.trajectory.lift_stations` with the scenario's limits); ``build(trajectory)``
    makes its mission (e.g. :func:`gcsplan.mission.build.mission_from_scenario`); ``first``: the
    pair already made from ``stations`` unraised (made here when None).  ``lift`` and ``build`` should
    keep ``clearance_m + margin_m`` themselves (a level leg is flown at its altitude, so legs
    built at the bare clearance leave no room for the margin).  Each round raises the
    stations' floor by the predicted deficit (through :meth:`PathStations.with_extra_clearance`),
    lifts and builds again, at most ``max_rounds`` times.  When a raised floor cannot be lifted
    (the ceiling) or built, or does not lift the predicted flight's lowest point by 1 cm, the
    last good pair is kept and a note says what the flight is predicted to keep.  Returns
    ``(trajectory, built, predicted, notes)``.
    """
    traj, built = first if first is not None else (lambda t: (t, build(t)))(lift(stations))
    need = float(scenario.altitude.clearance_m) + float(margin_m)
    predicted = predict_flown_clearance(built.mission, scenario, response, speed_m_s)
    notes: list[str] = []
    extra = np.zeros(stations.distance_m.size)
    rounds = 0
    while predicted.minimum_m < need - _SLACK_M and rounds < max_rounds:
        route_xy = mission_route(built.mission, scenario)[0]
        add = _station_deficit(stations, predicted, route_xy, need)
        if not (add > 0).any():
            break
        trial = extra + _OVERSHOOT * add
        try:
            t2 = lift(stations.with_extra_clearance(trial))
            b2 = build(t2)
        except (InfeasibleError, PlanningError) as exc:
            notes.append(f"the autopilot is predicted to fly as low as {predicted.minimum_m:.1f} m above the terrain "
                         f"({predicted.minimum_at_m:.0f} m along the route), under the requested "
                         f"{predicted.requested_m:g} m; raising the plan there does not fit ({exc})")
            break
        p2 = predict_flown_clearance(b2.mission, scenario, response, speed_m_s)
        if p2.minimum_m < predicted.minimum_m + _PROGRESS_M:
            # Raising the floor did not lift the flight where it is lowest: keep the lower plan.
            notes.append(f"the autopilot is predicted to fly as low as {predicted.minimum_m:.1f} m above the terrain "
                         f"({predicted.minimum_at_m:.0f} m along the route; asked: {predicted.requested_m:g} m plus "
                         f"the model's {margin_m:g} m margin): raising the plan there does not lift the predicted "
                         f"flight (after {rounds} round(s) that did)")
            break
        traj, built, predicted, extra = t2, b2, p2, trial
        rounds += 1
    if rounds and predicted.minimum_m >= need - _SLACK_M:
        notes.append(f"climbs placed earlier for the autopilot's lag ({response.ramp_lag_s:.1f} s): the altitude floor "
                     f"raised by up to {float(extra.max()):.1f} m in {rounds} round(s); predicted flown clearance "
                     f">= {predicted.minimum_m:.1f} m")
    elif predicted.minimum_m < need - _SLACK_M and not notes:
        notes.append(f"the autopilot is predicted to fly as low as {predicted.minimum_m:.1f} m above the terrain "
                     f"({predicted.minimum_at_m:.0f} m along the route; asked: {predicted.requested_m:g} m plus the "
                     f"model's {margin_m:g} m margin) after {rounds} round(s) of raising the plan")
    return traj, built, predicted, notes


def flown_clearance_applies(scenario: Scenario) -> bool:
    """Whether the model fits the scenario's vehicle: a fixed wing flown by ArduPilot (ArduPlane)."""
    from .scenario import Autopilot, VehicleType

    return scenario.mission.autopilot == Autopilot.ARDUPILOT and scenario.vehicle.kind == VehicleType.FIXED_WING


def hold_flown_clearance(plan: MissionPlan, response: AltitudeResponse, *,
                         trajectory_options: TrajectoryOptions | None = None,
                         margin_m: float = PREDICTION_MARGIN_M, max_rounds: int = 8) -> MissionPlan:
    """``plan`` with its altitudes placed so that the autopilot's predicted flight keeps the clearance.

    The path and speed stay; the trajectory is lifted again at ``altitude.clearance_m + margin_m``
    (falling back to the bare clearance when the ceiling leaves no room for the margin) and
    raised by :func:`keep_flown_clearance` where the prediction falls short; the mission is built
    again from it.  A raise that would take the trajectory over the scenario's length or
    flight-time limit, the ceiling, or the mission builder's limits is not made, and a note says
    what the flight is then predicted to keep.  The notes of this step are appended to
    ``plan.notes``.  A plan whose vehicle the model does not fit
    (:func:`flown_clearance_applies`) is returned unchanged.
    """
    from dataclasses import replace as _replace

    from .mission.build import mission_from_scenario
    from .trajectory import TrajectoryOptions as _Options
    from .trajectory import lift_stations, path_stations

    sc = plan.scenario
    if not flown_clearance_applies(sc):
        return plan
    options = trajectory_options if trajectory_options is not None else _Options()
    speed = plan.trajectory.speed_m_s
    limit_3d = min(math.inf if sc.max_length_m is None else sc.max_length_m, speed * sc.vehicle.flight_time_max_s)
    stations = path_stations(plan.plan.path_m, sc.terrain, options=options)

    def at(margin: float) -> tuple[Callable[[PathStations], Trajectory], Callable[[Trajectory], BuiltMission]]:
        lifted = _replace(sc, altitude=_replace(sc.altitude, clearance_m=sc.altitude.clearance_m + margin))

        def lift(st: PathStations) -> Trajectory:
            traj = lift_stations(st, speed_m_s=speed, clearance_m=lifted.altitude.clearance_m,
                                 ceiling_m=sc.altitude.ceiling_m, max_climb_m_s=sc.vehicle.max_climb_m_s,
                                 max_descent_m_s=sc.vehicle.max_descent_m_s, threats=sc.threats,
                                 max_bank_deg=sc.vehicle.max_bank_deg, options=options)
            if traj.length_3d_m > limit_3d * (1.0 + 1e-9):
                raise InfeasibleError(f"the raised trajectory ({traj.length_3d_m:.6g} m) is longer than the "
                                      f"scenario allows ({limit_3d:.6g} m)")
            return traj

        return lift, lambda t: mission_from_scenario(t, lifted)

    notes: list[str] = []
    first: tuple[Trajectory, BuiltMission] | None = None
    for margin in (float(margin_m), 0.0):
        lift, build = at(margin)
        try:
            t0 = lift(stations)
            first = (t0, build(t0))
        except (InfeasibleError, PlanningError):
            continue
        break
    if first is None:  # not even the bare clearance lifts again: keep the plan as it was
        predicted = predict_flown_clearance(plan.built.mission, sc, response, speed)
        notes.append(f"the autopilot is predicted to fly as low as {predicted.minimum_m:.1f} m above the terrain "
                     f"({predicted.minimum_at_m:.0f} m along the route), under the requested {predicted.requested_m:g} m")
        return _replace(plan, notes=plan.notes + tuple(notes))
    if margin == 0.0 and margin_m > 0.0:
        notes.append(f"no room under the ceiling for the model's {margin_m:g} m margin: the flight is held to the bare "
                     f"clearance")
    traj, built, predicted, more = keep_flown_clearance(stations, lift, build, sc, response, speed, first=first,
                                                        margin_m=margin, max_rounds=max_rounds)
    notes.extend(more)
    return _replace(plan, trajectory=traj, built=built, notes=plan.notes + tuple(notes))


def takeoff_note(mission: Mission, scenario: Scenario) -> str | None:
    """A note when the takeoff ends under the clearance the first waypoint needs, else None.

    A fixed wing reaches the route's first waypoint from the top of its takeoff climb (it turns
    back to it when it is at home); a takeoff altitude under the terrain there plus the clearance
    means it flies that stretch below the requested clearance.  Names the takeoff altitude that
    avoids it (metres above home).
    """
    xy, _, takeoff = mission_route(mission, scenario)
    if not math.isfinite(takeoff):
        return None
    ground = float(np.asarray(scenario.terrain.height_m(xy[:, :1]), dtype=float).reshape(-1)[0])
    need = ground + float(scenario.altitude.clearance_m)
    if takeoff >= need - _SLACK_M:
        return None
    home = mission.home_amsl_m
    needed = math.ceil((need - home) * 10.0 - 1e-9) / 10.0
    return (f"mission.takeoff_alt_m: the takeoff ends {takeoff - home:.4g} m above home, under the "
            f"{scenario.altitude.clearance_m:g} m clearance at the first waypoint ({needed:.1f} m above home): "
            f"the aircraft flies from the takeoff to it below the requested clearance; takeoff_alt_m >= "
            f"{needed:.1f} avoids it")


def predicted_along_track(mission: Mission, scenario: Scenario, response: AltitudeResponse, speed_m_s: float,
                          xy_m: NDArray[np.float64], target_seq: NDArray[np.int64], *,
                          start_amsl_m: float | None = None) -> NDArray[np.float64]:
    """The predicted altitude (metres AMSL) at flown positions ``xy_m`` ``(2, n)`` flying to ``target_seq`` ``(n,)``.

    Each sample is projected on the route leg it was flying (the one ending at ``target_seq``) and
    given the prediction's altitude at that distance along the route; samples before the route
    (the takeoff) or off it get NaN.  ``start_amsl_m``: the altitude at the first waypoint the
    prediction starts from (a flight's own, to compare a flight with the model; default the
    planner's pessimistic start, :func:`start_altitude_m`).
    """
    seqs, xy, z, takeoff = route_with_seqs(mission, scenario)
    start = start_altitude_m(xy, z, takeoff, scenario) if start_amsl_m is None else float(start_amsl_m)
    prediction = predict_altitudes(xy, z, speed_m_s, response, home_amsl_m=mission.home_amsl_m, start_amsl_m=start)
    seg = np.hypot(*np.diff(xy, axis=1))
    ends = np.concatenate(([0.0], np.cumsum(seg)))
    index = {s: k for k, s in enumerate(seqs)}
    out = np.full(xy_m.shape[1], np.nan)
    for j in range(xy_m.shape[1]):
        k = index.get(int(target_seq[j]), 0)
        if k < 1:
            continue
        a, d = xy[:, k - 1], xy[:, k] - xy[:, k - 1]
        length = float(seg[k - 1])
        u = 0.0 if length == 0.0 else min(max(float((xy_m[:, j] - a) @ d) / length, 0.0), length)
        out[j] = float(prediction.flown_at(ends[k - 1] + u))
    return out
