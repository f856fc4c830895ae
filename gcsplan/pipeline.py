"""The whole planning pipeline on a loaded scenario: 2D path, speed, 3D trajectory, mission (no I/O).

:func:`plan_mission` chains :func:`gcsplan.plan_path`, the speed choice, the lift
(:mod:`gcsplan.trajectory`) and :func:`gcsplan.mission.build.mission_from_scenario`, and couples
what the separate stages do not see:

1. **Home and takeoff.**  Before any planning, the home altitude and the takeoff climb-out are
   judged over the terrain around the start (:func:`check_home_and_takeoff`,
   :func:`gcsplan.mission.takeoff.check_takeoff`): an underground home or a climb-out into the
   terrain is an :class:`~gcsplan.errors.InfeasibleError` naming ``altitude.home_amsl_m`` or
   ``mission.takeoff_alt_m``.
2. **The speed.**  The planner picks the fastest admissible speed (Proposition 1: the risk of a
   fixed path is ``∫ f dl / V``), but the vertical limits are gradients ``max_climb_m_s / V`` and
   ``max_descent_m_s / V``, so a path unflyable at that speed may be flyable slower.  The speed
   flown is the fastest flyable admissible speed of the chosen path
   (:func:`gcsplan.feasibility.fastest_flyable_speed`, bisection to 0.01 m/s), which also
   minimises the 3D risk of that path; :class:`SpeedChoice` records which limit held it down and
   where.  When only a speed below ``Ṽ / T2`` flies the path (its length needs more time than
   ``T2`` allows at that speed), the 2D path is planned again with the speed range capped there,
   so its length bound ``V T2`` shrinks with it.
3. **The 3D length.**  The planner bounds the 2D length, but the vehicle flies the 3D trajectory,
   which is longer (climbs and descents).  When the 3D length exceeds ``route.max_length`` or
   ``V T2``, the 2D bound is tightened by the ratio of the 2D to the 3D length and the path
   planned again (at most ``max_replans`` times).
4. **Another path.**  When no admissible speed makes the chosen path flyable, the planner's other
   homotopy classes are tried in order of risk; then the path is planned again with each
   unflyable stretch made costly: a gaussian threat centred on the terrain that forces the
   profile above the ceiling, as wide as the stretch and as strong as the whole path's risk
   (times 4 each round, at most ``max_detours`` rounds).  The chosen path's figures are then
   those of the scenario's own field (:meth:`~gcsplan.planner.PathPlan.rated_on`).
5. **Nothing flies.**  The error names the risk-optimal path's first unflyable stretch (distance
   along the path and position) and the smallest change of each single limit that makes that
   path flyable (:func:`gcsplan.feasibility.limit_changes`), each verified by planning the
   scenario again with it (a path re-planned for the new limit can differ: then the value that
   re-plan asks for is taken, at most three rounds; a change that never plans is left out).

6. **The altitudes as flown.**  With a model of the autopilot's altitude control
   (``altitude_response``, :mod:`gcsplan.altitude_response`), every trajectory is lifted at the
   clearance plus the model's measured error and raised where the autopilot is predicted to fly
   under it (it climbs behind its target; it flies a small descent at the start of its leg), so
   the climbs start earlier (:func:`gcsplan.flown_clearance.keep_flown_clearance`); its mission is
   the one that prediction was made on.  The raised trajectory is what steps 3 and 5 judge.

7. **Sites judged where flown.**  A line-of-sight site judges visibility at one height above
   the terrain (:class:`~gcsplan.site_threat.SiteThreat`); where the trajectory cannot follow
   the terrain down, the path may be planned into shadows it flies above.  For the sites marked
   ``judged_where_flown`` (``target_height_m = "flown"``) the path is planned again with each
   judged at the mean height the last trajectory flew above the terrain in its range
   (:func:`gcsplan.site_threat.height_flown_m`), at most :data:`_JUDGING_ROUNDS` times and until
   the heights repeat within :data:`_JUDGING_TOLERANCE_M`; the flight whose risk judged at the
   altitude flown (``risk_3d``) is least is kept, with its field in ``MissionPlan.scenario``.

Every fallback is recorded in ``MissionPlan.notes``.  The extra work is paid only when the
first trajectory is infeasible (and, step 7, when a site asks for it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from .altitude_response import AltitudeResponse
from .errors import GcsplanError, InfeasibleError, PlanningError
from .feasibility import AltitudeLimits, LimitChange, SpeedSearch, fastest_flyable_speed, limit_changes
from .flown_clearance import FLOWN_SLACK_M, PREDICTION_MARGIN_M, FlownClearance, keep_flown_clearance, takeoff_note
from .mission.build import BuiltMission, mission_from_scenario
from .mission.takeoff import TakeoffCheck, check_takeoff
from .planner import ActiveBound, PathPlan, PlannerOptions, PlanningProblem, plan_path, problem_from_scenario
from .planner.problem import admissible_speed_range
from .scenario import Scenario
from .threats import GaussianThreat, ThreatField
from .trajectory import (
    AltitudeShortfall,
    PathStations,
    Trajectory,
    TrajectoryOptions,
    lift_stations,
    path_stations,
)

__all__ = ["MissionPlan", "SpeedChoice", "plan_mission", "check_home_and_takeoff"]

# Each detour round multiplies the strength of the unflyable stretches' penalties by this.
_DETOUR_GROWTH = 4.0
# Step 7: re-plans with the sites judged where the last trajectory flew, and how close (metres) two
# judging heights of every site must be to count as the same.
_JUDGING_ROUNDS = 3
_JUDGING_TOLERANCE_M = 10.0


@dataclass(frozen=True, slots=True, kw_only=True)
class SpeedChoice:
    """How the speed flown was chosen for the chosen path.

    ``speed_m_s`` the speed (m/s); ``feasible_range_m_s`` the admissible speeds at which the path
    is flyable, ``(slowest admissible, fastest flyable)``; ``limited_by`` what holds the speed
    down: ``"max_speed"`` (the top of ``vehicle.speed_m_s``), ``"min_flight_time"`` (``Ṽ / T1``),
    or the terrain: ``"climb"`` / ``"descent"`` (the stretch just above the speed needs a
    steeper climb or descent) or ``"band"`` (ceiling below clearance); ``"autopilot"``: faster,
    the autopilot's altitude lag takes it under the clearance (step 6); ``limited_at_m`` the
    horizontal distance along the path (m) of that stretch's worst point, None when it is not
    the terrain; ``evaluations`` the envelopes the search computed.
    """

    speed_m_s: float
    feasible_range_m_s: tuple[float, float]
    limited_by: str
    limited_at_m: float | None
    evaluations: int

    @property
    def description(self) -> str:
        """E.g. ``"descent at 12.6 km"`` or ``"max_speed"``."""
        if self.limited_at_m is None:
            return self.limited_by
        return f"{self.limited_by} at {self.limited_at_m / 1000.0:.1f} km"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MissionPlan:
    """Everything one scenario produced: the 2D plan, the speed, the trajectory, the mission.

    ``problem`` is the 2D problem the chosen plan solved (its length bound or speed range may be
    tighter than the scenario's, see the module docstring); ``plan`` the chosen path at the speed
    flown; ``speed`` how that speed was chosen; ``takeoff`` the home and climb-out check;
    ``notes`` what was adjusted and why; ``timings_s`` the wall time of each stage, seconds;
    ``active_bound`` the scenario limit that decides the length (``plan.active_bound`` in the
    scenario's terms: a bound tightened for the 3D length is reported as the limit it stands for);
    ``flown`` the clearance the autopilot is predicted to keep flying the mission (step 6 of the
    module docstring), None when no model of the autopilot was used.
    """

    scenario: Scenario
    problem: PlanningProblem
    plan: PathPlan
    speed: SpeedChoice
    takeoff: TakeoffCheck
    trajectory: Trajectory
    built: BuiltMission
    notes: tuple[str, ...]
    timings_s: tuple[tuple[str, float], ...]
    active_bound: str
    flown: FlownClearance | None = None


# How far below the 3D length limit (relative) a re-plan for the 3D length aims.  The 2D bound is
# scaled by the 3D/2D length ratio of the path that was too long, and the re-planned path's ratio
# differs a little: measured on the demo, the site demo and the ridge-valley example, its 3D length
# came out 1.2-1.5e-5 above the aim.  With an aim 1e-5 below the limit each re-planned once more
# (the demo's step 6 round: ~0.4 s; the site demo's: ~1.4 s); 5e-5 leaves room for three times
# that spread, at a path 5e-5 shorter than the time budget allows.
_REPLAN_MARGIN = 5e-5


def _length_limit_3d(scenario: Scenario, speed_m_s: float) -> float:
    """The longest 3D trajectory the scenario allows at ``speed_m_s``: ``min(max_length, V T2)``, metres."""
    limit = math.inf if scenario.max_length_m is None else scenario.max_length_m
    return min(limit, speed_m_s * scenario.vehicle.flight_time_max_s)


def _too_long_in_3d(scenario: Scenario, trajectory: Trajectory, speed_m_s: float, limit_m: float, bound_m: float,
                    chord_m: float) -> str:
    """The message for a 3D trajectory over the scenario's length or time limit that no shorter path fixes.

    ``limit_m`` is :func:`_length_limit_3d` at ``speed_m_s``; ``bound_m`` the 2D length the re-plan
    needed, below ``chord_m`` (|AB|) or another limit.  Names the key the limit comes from.
    """
    by_time = speed_m_s * scenario.vehicle.flight_time_max_s
    if scenario.max_length_m is not None and scenario.max_length_m <= by_time:
        key, what = "route.max_length", f"the maximum length {scenario.max_length_m:.6g} m"
    else:
        key = "vehicle.flight_time_s"
        what = f"V*T2 = {speed_m_s:.4g} m/s * {scenario.vehicle.flight_time_max_s:.6g} s = {by_time:.6g} m"
    return (f"{key}: the 3D trajectory ({trajectory.length_3d_m:.6g} m, its climbs and descents included) exceeds"
            f" {what}, and a 2D path short enough for it ({bound_m:.6g} m) would be shorter than the straight"
            f" distance |AB| = {chord_m:.6g} m or the shortest admissible length")


def _limits(scenario: Scenario) -> AltitudeLimits:
    return AltitudeLimits(clearance_m=scenario.altitude.clearance_m, ceiling_m=scenario.altitude.ceiling_m,
                          max_climb_m_s=scenario.vehicle.max_climb_m_s,
                          max_descent_m_s=scenario.vehicle.max_descent_m_s)


def _where(scenario: Scenario, stations: PathStations, index: int) -> str:
    x, y = (float(v) for v in stations.xy_m[:, index])
    lat, lon = (float(v) for v in scenario.frame.enu_to_geodetic(x, y))
    return f"({lat:.5f}, {lon:.5f})"


def check_home_and_takeoff(scenario: Scenario) -> TakeoffCheck:
    """The home and takeoff climb-out of ``scenario``, raising when unsafe.

    The home altitude is ``altitude.home_amsl_m`` (default: the terrain at the start).  The
    takeoff is flown before the mission's speed command, at a speed the plan does not set: the
    climb-out is judged at the steepest gradient the vehicle can fly,
    ``vehicle.max_climb_m_s / V1`` with ``V1`` the lowest of ``vehicle.speed_m_s``; a multirotor
    (``vehicle.type``) climbs vertically, so only its home is judged.  Raises
    :class:`~gcsplan.errors.InfeasibleError` naming ``altitude.home_amsl_m`` (an underground
    home) or ``mission.takeoff_alt_m`` (a climb-out into the terrain, with the takeoff
    altitude or climb rate that would clear it).
    """
    start = np.asarray(scenario.start_xy_m, dtype=float)
    ground = float(scenario.terrain.height_m(start))
    home = ground if scenario.altitude.home_amsl_m is None else float(scenario.altitude.home_amsl_m)
    speed_m_s = scenario.vehicle.speed_min_m_s
    gradient = scenario.vehicle.max_climb_m_s / speed_m_s
    climb_out = gradient if scenario.vehicle.kind.takes_off_like_a_plane else None  # a multirotor climbs vertically
    check = check_takeoff(scenario.terrain, start, home_amsl_m=home, takeoff_alt_m=scenario.mission.takeoff_alt_m,
                          climb_gradient=climb_out)
    if not check.home_ok:
        raise InfeasibleError(f"altitude.home_amsl_m: {check.home_reason}")
    if not check.climb_ok:
        x, y = check.worst_xy_m
        lat, lon = (float(v) for v in scenario.frame.enu_to_geodetic(x, y))
        raise InfeasibleError(f"mission.takeoff_alt_m: {check.climb_reason(f'({lat:.5f}, {lon:.5f})', gradient, speed_m_s)}")
    return check


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _Flight:
    plan: PathPlan
    problem: PlanningProblem
    stations: PathStations
    trajectory: Trajectory
    speed: SpeedChoice


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _Unflyable:
    plan: PathPlan
    stations: PathStations
    search: SpeedSearch

    @property
    def shortfall(self) -> AltitudeShortfall:
        """The first unflyable stretch at the slowest speed searched (an unflyable search always has one)."""
        found = self.search.check.shortfall
        if found is None:
            raise RuntimeError("pipeline: an unflyable path without a shortfall")
        return found


class _Run:
    """The state of one :func:`plan_mission` call: timings, notes, options."""

    def __init__(self, scenario: Scenario, planner_options: PlannerOptions, trajectory_options: TrajectoryOptions,
                 progress: Callable[[int, int], None] | None, max_replans: int,
                 response: AltitudeResponse | None = None):
        self.scenario = scenario
        self.response = response
        # Trajectories whose altitudes were placed for the autopilot (step 6), by id: the trajectory
        # (kept alive with its entry), its mission, the prediction and the notes of that step.
        self.held: dict[int, tuple[Trajectory, BuiltMission, FlownClearance, list[str]]] = {}
        self.planner_options = planner_options
        self.trajectory_options = trajectory_options
        self.progress = progress
        self.max_replans = max_replans
        self.limits = _limits(scenario)
        self.timings: list[tuple[str, float]] = []
        self.notes: list[str] = []
        self.tightened = False  # a 2D length bound was tightened for the 3D length

    def timed(self, name: str, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        self.timings.append((name, time.perf_counter() - t0))
        return out

    def plan(self, problem: PlanningProblem, penalties: tuple[GaussianThreat, ...] = (),
             warm: PathPlan | None = None) -> PathPlan:
        """The 2D plan of ``problem``, on its field plus ``penalties`` when there are any.

        ``warm``: the plan of ``problem`` with a looser length bound, continued to the new one
        when :func:`~gcsplan.planner.plan_path` finds that it applies (no penalties only).
        """
        if not penalties:
            return self.timed("plan", plan_path, problem, self.planner_options, self.progress, warm=warm)
        costly = replace(problem, threats=ThreatField(problem.threats.sources + penalties))
        return self.timed("plan", plan_path, costly, self.planner_options, self.progress).rated_on(problem)

    def stations(self, plan: PathPlan) -> PathStations:
        return self.timed("trajectory", path_stations, plan.path_m, self.scenario.terrain,
                          options=self.trajectory_options)

    def lift(self, stations: PathStations, speed_m_s: float) -> Trajectory:
        """The trajectory of ``stations`` at ``speed_m_s``; with a model of the autopilot, its altitudes
        placed so that the predicted flight keeps the clearance (step 6)."""
        traj = self._lift(stations, speed_m_s, self.scenario)
        if self.response is None:
            return traj
        # Its lifts and builds are timed as "trajectory" and "mission"; the rest (the predictions) as step 6's.
        t0, before = time.perf_counter(), len(self.timings)
        held = self._hold(stations, speed_m_s, traj)
        inner = sum(t for _, t in self.timings[before:])
        self.timings.append(("flown clearance", max(0.0, time.perf_counter() - t0 - inner)))
        return held

    def _lift(self, stations: PathStations, speed_m_s: float, sc: Scenario) -> Trajectory:
        return self.timed(
            "trajectory", lift_stations, stations, speed_m_s=speed_m_s, clearance_m=sc.altitude.clearance_m,
            ceiling_m=sc.altitude.ceiling_m, max_climb_m_s=sc.vehicle.max_climb_m_s,
            max_descent_m_s=sc.vehicle.max_descent_m_s, threats=sc.threats, max_bank_deg=sc.vehicle.max_bank_deg,
            options=self.trajectory_options,
        )

    def _hold(self, stations: PathStations, speed_m_s: float, bare: Trajectory) -> Trajectory:
        """Step 6 on one trajectory: lifted at the clearance plus the model's margin (the bare
        clearance when the ceiling leaves no room), raised where the predicted flight falls short."""
        sc, response = self.scenario, self.response
        assert response is not None
        for margin in (PREDICTION_MARGIN_M, 0.0):
            if sc.altitude.clearance_m + margin >= sc.altitude.ceiling_m:
                continue  # no band left between the raised clearance and the ceiling
            lifted = replace(sc, altitude=replace(sc.altitude, clearance_m=sc.altitude.clearance_m + margin))
            try:
                first = self._lift(stations, speed_m_s, lifted) if margin else bare
                built = self.timed("mission", mission_from_scenario, first, lifted,
                                   small_descent_m=response.glide_slope_min_m)
            except (InfeasibleError, PlanningError):
                continue

            def lift(st: PathStations, sc_: Scenario = lifted) -> Trajectory:
                return self._lift(st, speed_m_s, sc_)

            def build(t: Trajectory, sc_: Scenario = lifted) -> BuiltMission:
                return self.timed("mission", mission_from_scenario, t, sc_, small_descent_m=response.glide_slope_min_m)

            traj, built, predicted, notes = keep_flown_clearance(
                stations, lift, build, sc, response, speed_m_s, first=(first, built), margin_m=margin)
            note = takeoff_note(built.mission, sc)
            if note is not None:
                notes.append(note)
            if margin == 0.0 and PREDICTION_MARGIN_M > 0.0:
                notes.insert(0, f"no room under the ceiling for the autopilot model's {PREDICTION_MARGIN_M:g} m margin:"
                                " the predicted flight is held to the bare clearance")
            self.held[id(traj)] = (traj, built, predicted, notes)
            return traj
        return bare

    def short_of_clearance(self, traj: Trajectory) -> FlownClearance | None:
        """The prediction of ``traj``'s flight when step 6 could not make it keep the clearance, else None."""
        held = self.held.get(id(traj))
        if held is None or held[0] is not traj:
            return None
        predicted = held[2]
        return predicted if predicted.minimum_m < predicted.requested_m - FLOWN_SLACK_M else None

    def slower_for_autopilot(self, stations: PathStations, speed_m_s: float, low_m_s: float,
                             traj: Trajectory) -> tuple[float, Trajectory, float] | None:
        """A slower admissible speed whose placed trajectory keeps the clearance as flown, when ``traj``'s
        does not: ``(speed, trajectory, where the faster one fell short)``, or None.  Slower, the climb
        limits are steeper gradients and the autopilot's lag a shorter distance (steps of
        :data:`_BUILD_STEPS`)."""
        short = self.short_of_clearance(traj)
        if short is None:
            return None
        for step in _BUILD_STEPS:
            v = speed_m_s * (1.0 - step)
            if v < low_m_s:
                break
            try:
                again = self.lift(stations, v)
            except (InfeasibleError, PlanningError):
                continue
            if self.short_of_clearance(again) is None:  # the 3D length is judged by the caller (step 3)
                self.notes.append(f"flown at {v:.4g} m/s instead of {speed_m_s:.4g} m/s: at the faster speed the autopilot "
                                  f"is predicted to fly as low as {short.minimum_m:.1f} m above the terrain "
                                  f"({short.minimum_at_m:.0f} m along the route) and the climbs cannot start earlier")
                return v, again, short.minimum_at_m
        return None

    def mission(self, traj: Trajectory) -> BuiltMission:
        """The mission of ``traj``: the one step 6 built for it, else built here."""
        held = self.held.get(id(traj))
        if held is not None and held[0] is traj:
            return held[1]
        return self.timed("mission", mission_from_scenario, traj, self.scenario)

    def search(self, stations: PathStations, low: float, high: float) -> SpeedSearch:
        return self.timed("speed", fastest_flyable_speed, stations, self.limits, low, high)

    def fly(self, plan: PathPlan, penalties: tuple[GaussianThreat, ...] = ()) -> _Flight | _Unflyable:
        """The fastest flyable flight of ``plan`` (re-planned for the speed and the 3D length), or why none flies."""
        sc = self.scenario
        v1, v2 = sc.vehicle.speed_min_m_s, sc.vehicle.speed_max_m_s
        problem = plan.problem
        held: AltitudeShortfall | None = None  # the stretch that capped the speed range of a re-plan
        for attempt in range(self.max_replans + 1):
            stations = self.stations(plan)
            low = admissible_speed_range(problem, plan.path_length_m)[0]
            found = self.search(stations, low, plan.speed_m_s)
            if found.speed_m_s is None:  # not flyable
                slower = self.search(stations, v1, low) if low > v1 * (1.0 + 1e-9) else None
                if slower is None or slower.speed_m_s is None or attempt == self.max_replans:
                    return _Unflyable(plan=plan, stations=stations, search=found)
                cap = slower.speed_m_s
                held = slower.limiting
                self.notes.append(
                    f"the path ({plan.path_length_m:.6g} m) is flyable only at {cap:.4g} m/s or slower, where it"
                    f" takes longer than {sc.vehicle.flight_time_max_s:.6g} s; planned again for speeds up to"
                    f" {cap:.4g} m/s (a length bound of {cap * sc.vehicle.flight_time_max_s:.6g} m)"
                )
                problem = replace(problem, speed_range_m_s=(v1, cap))
                try:
                    plan = self.plan(problem, penalties)
                except InfeasibleError as exc:
                    raise InfeasibleError(
                        f"vehicle.flight_time_s: the path ({plan.path_length_m:.6g} m) is flyable only at {cap:.4g} m/s"
                        f" or slower (the terrain), where it takes at least {plan.path_length_m / cap:.6g} s, and no"
                        f" path within the limits flies at that speed: {exc}") from None
                continue
            speed = float(found.speed_m_s)
            traj = self.lift(stations, speed)
            choice = _speed_choice(found, v2, problem.speed_range_m_s[1], held)
            for_autopilot = self.slower_for_autopilot(stations, speed, low, traj)
            if for_autopilot is not None:
                speed, traj, at_m = for_autopilot
                choice = replace(choice, speed_m_s=speed, limited_by="autopilot", limited_at_m=at_m)
            flown = plan.at_speed(speed) if speed < plan.speed_m_s else plan
            limit = _length_limit_3d(sc, speed)
            if traj.length_3d_m <= limit * (1.0 + 1e-6) or attempt == self.max_replans:
                return _Flight(plan=flown, problem=problem, stations=stations, trajectory=traj, speed=choice)
            # The 3D/2D length ratio barely changes with the bound: one step usually suffices.
            bound = limit * plan.path_length_m / traj.length_3d_m * (1.0 - _REPLAN_MARGIN)
            self.notes.append(
                f"the 3D trajectory ({traj.length_3d_m:.6g} m, {traj.flight_time_s:.6g} s) exceeded the length or time"
                f" limit; 2D length bound tightened to {bound:.6g} m and the path planned again"
            )
            self.tightened = True
            problem = replace(problem, max_length_m=bound)
            if speed < problem.speed_range_m_s[1] * (1.0 - 1e-12):
                # Flown slower than the range allows: the re-plan keeps the speed (and the reason) it found.
                problem = replace(problem, speed_range_m_s=(v1, speed))
                held = found.limiting or held
            try:
                plan = self.plan(problem, penalties, warm=plan)
            except InfeasibleError:
                raise InfeasibleError(_too_long_in_3d(sc, traj, speed, limit, bound, problem.chord_m)) from None
        raise AssertionError("unreachable")  # pragma: no cover - the loop returns on its last attempt


def _speed_choice(found: SpeedSearch, v2: float, cap: float, held: AltitudeShortfall | None) -> SpeedChoice:
    """What holds the speed found down: the stretch just above it, the speed range (``v2`` the
    scenario's top speed, ``cap`` the top of the range the path was planned for, lowered to
    ``held``'s speed by an earlier search), or the minimum flight time."""
    speed = float(found.speed_m_s)  # type: ignore[arg-type]
    low = found.range_m_s[0]
    limiting = found.limiting
    if limiting is None and held is not None and speed >= cap * (1.0 - 1e-12) and cap < v2 * (1.0 - 1e-12):
        limiting = held
    if limiting is not None:
        by, at = str(limiting.kind), limiting.distance_m
    elif speed >= v2 * (1.0 - 1e-12):
        by, at = "max_speed", None
    else:
        by, at = "min_flight_time", None
    return SpeedChoice(speed_m_s=speed, feasible_range_m_s=(low, speed), limited_by=by, limited_at_m=at,
                       evaluations=found.evaluations)


def _penalty(fail: _Unflyable, strength: float, chord_m: float) -> GaussianThreat:
    """A gaussian threat over the terrain that makes ``fail``'s unflyable stretch unflyable: centred on the
    station whose terrain forces the profile above the ceiling, as wide as the stretch (at least 3 % of
    ``|AB|``), with a line integral across it of ``strength`` (hazard·m)."""
    sf = fail.shortfall
    width = max(abs(sf.distance_m - sf.source_distance_m), 0.03 * chord_m)
    beta = 1.0 / (2.0 * width * width)
    alpha = strength / (width * math.sqrt(2.0 * math.pi))
    x, y = (float(v) for v in fail.stations.xy_m[:, sf.source_index])
    return GaussianThreat(x_m=x, y_m=y, alpha=alpha, beta=beta, gamma=beta)


class _NothingFlies(InfeasibleError):
    """No flyable trajectory (internal carrier): the one-line reason and the changes it suggests."""

    def __init__(self, reason: str, changes: tuple[LimitChange, ...]):
        self.reason = reason
        self.changes = changes
        super().__init__(_nothing_flies_message(reason, changes))


def _nothing_flies_message(reason: str, changes: tuple[LimitChange, ...]) -> str:
    if changes:
        return f"{reason}; any one of these makes it flyable: " + ", ".join(str(c) for c in changes)
    return f"{reason}; no change of a single limit makes it flyable"


# Where each suggested change goes in a scenario: (part, field).
_CHANGE_FIELDS = {
    "altitude.ceiling_m": ("altitude", "ceiling_m"),
    "altitude.clearance_m": ("altitude", "clearance_m"),
    "vehicle.max_climb_m_s": ("vehicle", "max_climb_m_s"),
    "vehicle.max_descent_m_s": ("vehicle", "max_descent_m_s"),
    "vehicle.speed_m_s[0]": ("vehicle", "speed_min_m_s"),
    "vehicle.flight_time_s[1]": ("vehicle", "flight_time_max_s"),
}

# Rounds of planning again with a suggested change, each taking the value the re-plan asks for.
_CHANGE_ROUNDS = 3


def _with_change(scenario: Scenario, key: str, value: float) -> Scenario | None:
    """``scenario`` with one limit changed, or None when the value is not a valid limit there."""
    part, name = _CHANGE_FIELDS[key]
    try:
        return replace(scenario, **{part: replace(getattr(scenario, part), **{name: value})})
    except ValueError:
        return None


def _verified_changes(run: _Run, changes: tuple[LimitChange, ...]) -> tuple[LimitChange, ...]:
    """The changes that, applied alone, make the scenario plan: each is planned again with it, and
    when the re-plan meets another unflyable stretch the value it asks for is taken instead (a
    path re-planned for the new limit can differ from the one the change was computed on); a
    change that still fails after :data:`_CHANGE_ROUNDS` rounds is left out."""
    out = []
    for change in changes:
        value = change.value
        for _ in range(_CHANGE_ROUNDS):
            changed = _with_change(run.scenario, change.key, value)
            if changed is None:
                break
            try:
                plan_mission(changed, planner_options=run.planner_options, trajectory_options=run.trajectory_options,
                             max_replans=run.max_replans, altitude_response=run.response, _suggest=False)
            except _NothingFlies as exc:
                again = [c.value for c in exc.changes if c.key == change.key]
                if not again:
                    break
                step = 0.1 if change.relation == ">=" else -0.1
                value = max(again[0], value + step) if step > 0 else min(again[0], value + step)
                continue
            except GcsplanError:
                break
            out.append(replace(change, value=round(value, 1)))
            break
    return tuple(out)


def _nothing_flies(run: _Run, first: _Unflyable, tried: int, rounds: int, suggest: bool) -> _NothingFlies:
    """The error when no path flies: where the risk-optimal path fails, what was tried, what would fix it."""
    sc = run.scenario
    sf = first.shortfall
    speed = first.search.range_m_s[0]
    changes: tuple[LimitChange, ...] = limit_changes(
        first.stations, run.limits, speed, min_speed_m_s=sc.vehicle.speed_min_m_s,
        max_time_s=sc.vehicle.flight_time_max_s, max_length_m=math.inf if sc.max_length_m is None else sc.max_length_m,
    )
    if suggest:
        changes = _verified_changes(run, changes)
    paths = f"{tried} other path{'' if tried == 1 else 's'}"
    replans = f"{rounds} re-plan{'' if rounds == 1 else 's'} around the unflyable stretches"
    reason = (f"{sf.message} {_where(sc, first.stations, sf.index)}, even at the slowest admissible speed"
              f" {speed:.4g} m/s; {paths} and {replans} found nothing flyable")
    return _NothingFlies(reason, changes)


# Speed steps (relative) tried below the fastest flyable speed when the mission cannot be built there.
_BUILD_STEPS = (0.02, 0.04, 0.07, 0.10, 0.15)


def _build(run: _Run, flight: _Flight, penalties: tuple[GaussianThreat, ...] = (),
           depth: int = 1) -> tuple[_Flight, BuiltMission]:
    """The mission of ``flight``; when its legs cannot hold the limits (a profile flown right at the
    ceiling band's edge), the same path a little slower, where the profile has room; when that is
    too long in 3D, the path planned again for that slower speed (``depth`` times at most)."""
    sc = run.scenario
    try:
        return flight, run.mission(flight.trajectory)
    except PlanningError as exc:
        first = exc
    low = flight.speed.feasible_range_m_s[0]
    for step in _BUILD_STEPS:
        v = flight.speed.speed_m_s * (1.0 - step)
        if v < low:
            break
        traj = run.lift(flight.stations, v)
        note = (f"the mission's legs could not hold the limits at {flight.speed.speed_m_s:.4g} m/s ({first});"
                f" flown at {v:.4g} m/s instead")
        if traj.length_3d_m > _length_limit_3d(sc, v) * (1.0 + 1e-6):
            if depth <= 0:
                continue
            # Slower, the profile climbs and descends more steeply: a longer 3D path, so plan for it.
            problem = replace(flight.problem, speed_range_m_s=(sc.vehicle.speed_min_m_s, v))
            again = run.fly(run.plan(problem, penalties), penalties)
            if not isinstance(again, _Flight):
                continue
            try:
                out = _build(run, again, penalties, depth - 1)
            except PlanningError:
                continue
            run.notes.append(note + " (the path planned again for it)")
            if out[0].speed.limited_at_m is None:  # capped for the same stretch
                held = replace(out[0].speed, limited_by=flight.speed.limited_by, limited_at_m=flight.speed.limited_at_m)
                out = (replace(out[0], speed=held), out[1])
            return out
        try:
            built = run.mission(traj)
        except PlanningError:
            continue
        run.notes.append(note)
        speed = replace(flight.speed, speed_m_s=v)
        return replace(flight, plan=flight.plan.at_speed(v), trajectory=traj, speed=speed), built
    raise first


def _heights_text(heights: tuple[float, ...]) -> str:
    return "/".join(f"{h:.0f}" for h in heights) + " m"


def _judged_where_flown(run: _Run, problem: PlanningProblem, first: _Flight, before: tuple[list[str], bool]) -> _Flight:
    """Step 7 (module docstring): ``first`` planned again with its sites judged where it flew; the least ``risk_3d`` kept.

    ``before``: the run's notes and ``tightened`` flag before ``first`` was flown.  Each flight's
    notes (its re-plans for the 3D length) are kept only when that flight is.
    """
    from .site_threat import SiteThreat, height_flown_m

    flagged = [k for k, s in enumerate(problem.threats.sources) if isinstance(s, SiteThreat) and s.judged_where_flown]
    base_notes, base_tightened = before
    kept, kept_notes, kept_tightened = first, list(run.notes), run.tightened

    def heights_of(field: ThreatField) -> tuple[float, ...]:
        return tuple(float(cast(SiteThreat, field.sources[k]).target_height_m) for k in flagged)

    field = problem.threats
    tried = [heights_of(field)]
    report = [f"{first.trajectory.risk_3d:.4g} with the sites judged {_heights_text(tried[0])} above the terrain"]
    current = first
    for _ in range(_JUDGING_ROUNDS):
        traj = current.trajectory
        heights = []
        for k in flagged:
            site = cast(SiteThreat, field.sources[k])
            flown = height_flown_m(site, traj.xyz_m, traj.t_s)
            heights.append(site.target_height_m if flown is None else float(max(0.0, round(flown))))
        if any(all(abs(a - b) <= _JUDGING_TOLERANCE_M for a, b in zip(heights, seen, strict=True)) for seen in tried):
            break
        tried.append(tuple(heights))
        sources = list(field.sources)
        for k, h in zip(flagged, heights, strict=True):
            sources[k] = cast(SiteThreat, sources[k]).with_target_height(h)
        field = replace(field, sources=tuple(sources))  # its far-field options kept
        run.notes[:], run.tightened = list(base_notes), base_tightened
        try:
            outcome = run.fly(run.plan(replace(problem, threats=field)))
        except (InfeasibleError, PlanningError) as exc:
            report.append(f"no flight at {_heights_text(tried[-1])} ({exc})")
            break
        if not isinstance(outcome, _Flight):
            report.append(f"unflyable at {_heights_text(tried[-1])}")
            break
        report.append(f"{outcome.trajectory.risk_3d:.4g} at {_heights_text(tried[-1])}")
        if outcome.trajectory.risk_3d < kept.trajectory.risk_3d:
            kept, kept_notes, kept_tightened = outcome, list(run.notes), run.tightened
        current = outcome
    run.notes[:], run.tightened = kept_notes, kept_tightened
    chosen = heights_of(kept.problem.threats)
    run.notes.append('sites judged where flown (target_height_m = "flown"): risk_3d ' + ", ".join(report)
                     + f"; kept {_heights_text(chosen)}")
    return kept


# A site judged at height h above the terrain whose flight passes it higher than max(_TOO_LOW_FACTOR h,
# h + _TOO_LOW_MARGIN_M) on average gets a note suggesting target_height_m = "flown".
_TOO_LOW_FACTOR = 2.0
_TOO_LOW_MARGIN_M = 50.0


def _judged_too_low(scenario: Scenario, traj: Trajectory) -> list[str]:
    """A note naming the sites (not judged where flown) that the flight passes far above their judging height."""
    if not scenario.threats.sites:
        return []  # and no import of the sites' modules (a plan imports only what it uses)
    from .site_threat import height_flown_m, visible_time_s

    low = []
    for k, site in enumerate(scenario.threats.sites):
        if site.judged_where_flown:
            continue
        flown = height_flown_m(site, traj.xyz_m, traj.t_s)
        h = site.target_height_m
        if flown is not None and flown > max(_TOO_LOW_FACTOR * h, h + _TOO_LOW_MARGIN_M):
            low.append((k, h, flown, visible_time_s(site, traj.xyz_m, traj.t_s)))
    if not low:
        return []
    one = len(low) == 1
    names = ", ".join(str(k) for k, *_ in low)
    return [(f"line-of-sight site{'' if one else 's'} {names} {'was' if one else 'were'} judged"
            f" {_heights_text(tuple(h for _k, h, _f, _s in low))} above the terrain, but the flight passes"
            f" {'it' if one else 'them'} {_heights_text(tuple(f for _k, _h, f, _s in low))} above it on average"
            f" (seen {'/'.join(f'{v:.0f}' for *_, v in low)} s at the altitude flown): target_height_m = \"flown\""
            " plans with the sites judged where flown")]


def plan_mission(
    scenario: Scenario, *, planner_options: PlannerOptions = PlannerOptions(),
    trajectory_options: TrajectoryOptions = TrajectoryOptions(),
    progress: Callable[[int, int], None] | None = None, max_replans: int = 3, max_detours: int = 3,
    altitude_response: AltitudeResponse | None = None,
    _suggest: bool = True,
) -> MissionPlan:
    """Plan ``scenario`` end to end (module docstring).  Raises what the stages raise.

    ``max_replans`` bounds the re-plans for the speed and the 3D length of one path,
    ``max_detours`` the rounds of re-planning around unflyable stretches.
    ``altitude_response``: the model of the autopilot's altitude control that step 6 places the
    altitudes for (e.g. :func:`gcsplan.altitude_response.arduplane_response`); None skips step 6.
    """
    run = _Run(scenario, planner_options, trajectory_options, progress, max_replans, altitude_response)
    problem = problem_from_scenario(scenario)
    takeoff = run.timed("takeoff", check_home_and_takeoff, scenario)
    best = run.plan(problem)
    before = (list(run.notes), run.tightened)
    outcome = run.fly(best)
    if isinstance(outcome, _Flight) and any(site.judged_where_flown for site in problem.threats.sites):
        outcome = _judged_where_flown(run, problem, outcome, before)
    penalties: tuple[GaussianThreat, ...] = ()
    if isinstance(outcome, _Unflyable):
        first = outcome
        why = first.shortfall.message.removeprefix("trajectory: altitude: ")
        tried = 0
        for cand in sorted(best.candidates, key=lambda c: c.line_integral):
            if cand.index == best.chosen:
                continue
            tried += 1
            other = run.fly(best.with_candidate(cand.index))
            if isinstance(other, _Flight):
                run.notes.append(
                    f"the risk-optimal path is unflyable at every admissible speed ({why}); flying homotopy class"
                    f" {cand.index} instead (line integral {cand.line_integral:.6g}, best {best.line_integral:.6g})"
                )
                outcome = other
                break
        rounds = 0
        last: _Flight | _Unflyable = outcome
        strength = max(best.line_integral, 1e-12)
        while isinstance(outcome, _Unflyable) and isinstance(last, _Unflyable) and rounds < max_detours:
            rounds += 1
            penalties = penalties + (_penalty(last, strength, problem.chord_m),)
            strength *= _DETOUR_GROWTH
            last = run.fly(run.plan(problem, penalties), penalties)
            if isinstance(last, _Flight):
                run.notes.append(
                    f"the risk-optimal path is unflyable at every admissible speed ({why}); planned again with"
                    f" {len(penalties)} unflyable stretch{'es' if len(penalties) != 1 else ''} made costly"
                    f" (line integral {last.plan.line_integral:.6g}, best {best.line_integral:.6g});"
                    " the sweep table is not kept"
                )
                outcome = last
        if isinstance(outcome, _Unflyable):
            raise _nothing_flies(run, first, tried, rounds, _suggest)
    flight = outcome
    if flight.speed.limited_at_m is not None:
        run.notes.append(
            f"speed {flight.speed.speed_m_s:.4g} m/s, the fastest flyable (limited by {flight.speed.description});"
            f" the planner's fastest admissible speed was {best.speed_m_s:.4g} m/s"
        )
    flight, built = _build(run, flight, penalties)  # a slower re-plan keeps the costly stretches
    plan = flight.plan
    bound = plan.active_bound
    if run.tightened and bound == ActiveBound.MAX_LENGTH:
        by_time = plan.speed_m_s * scenario.vehicle.flight_time_max_s
        user = math.inf if scenario.max_length_m is None else scenario.max_length_m
        bound = ActiveBound.SPEED_TIME if by_time < user else ActiveBound.MAX_LENGTH
    held = run.held.get(id(flight.trajectory))
    flown = None
    if held is not None and held[0] is flight.trajectory:
        run.notes.extend(held[3])
        flown = held[2]
    if flight.problem.threats is not problem.threats:
        # Step 7 judged the sites elsewhere: the scenario as planned (its sites at those heights).
        scenario = replace(scenario, threats=flight.problem.threats)
    run.notes.extend(_judged_too_low(scenario, flight.trajectory))
    return MissionPlan(scenario=scenario, problem=flight.problem, plan=plan, speed=flight.speed, takeoff=takeoff,
                       trajectory=flight.trajectory, built=built, notes=tuple(run.notes),
                       timings_s=tuple(run.timings), active_bound=bound, flown=flown)
