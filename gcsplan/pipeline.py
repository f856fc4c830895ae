"""The whole planning pipeline on a loaded scenario: 2D path, 3D trajectory, mission (no I/O).

:func:`plan_mission` chains :func:`gcsplan.plan_path`, :func:`gcsplan.trajectory_from_plan`
and :func:`gcsplan.mission.build.mission_from_scenario`.  One coupling the separate stages do
not see: the planner bounds the 2D length, but the vehicle flies the 3D trajectory, which is
longer (climbs and descents).  When the 3D length exceeds ``route.max_length`` or the 3D flight
time exceeds ``T2``, the 2D bound is tightened by the ratio of the 2D to the 3D length and the
path planned again (at most a few times, each recorded in ``notes``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable, Optional

from .mission.build import BuiltMission, mission_from_scenario
from .planner import ActiveBound, PathPlan, PlannerOptions, PlanningProblem, plan_path, problem_from_scenario
from .scenario import Scenario
from .trajectory import Trajectory, TrajectoryOptions, trajectory_from_plan

__all__ = ["MissionPlan", "plan_mission"]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MissionPlan:
    """Everything one scenario produced: the 2D plan, the trajectory, the mission.

    ``problem`` is the 2D problem the chosen plan solved (its length bound may be tighter
    than the scenario's, see the module docstring); ``notes`` what was adjusted and why;
    ``timings_s`` the wall time of each stage, seconds; ``active_bound`` the scenario limit
    that decides the length (``plan.active_bound`` in the scenario's terms: a bound tightened
    for the 3D length is reported as the limit it stands for).
    """

    scenario: Scenario
    problem: PlanningProblem
    plan: PathPlan
    trajectory: Trajectory
    built: BuiltMission
    notes: tuple[str, ...]
    timings_s: tuple[tuple[str, float], ...]
    active_bound: str


def _length_limit_3d(scenario: Scenario, speed_m_s: float) -> float:
    """The longest 3D trajectory the scenario allows at ``speed_m_s``: ``min(max_length, V T2)``, metres."""
    limit = math.inf if scenario.max_length_m is None else scenario.max_length_m
    return min(limit, speed_m_s * scenario.vehicle.flight_time_max_s)


def plan_mission(
    scenario: Scenario, *, planner_options: PlannerOptions = PlannerOptions(),
    trajectory_options: TrajectoryOptions = TrajectoryOptions(),
    progress: Optional[Callable[[int, int], None]] = None, max_replans: int = 3,
) -> MissionPlan:
    """Plan ``scenario`` end to end (module docstring).  Raises what the stages raise."""
    timings: list[tuple[str, float]] = []
    notes: list[str] = []
    problem = problem_from_scenario(scenario)

    def timed(name: str, fn, *args, **kw):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        timings.append((name, time.perf_counter() - t0))
        return out

    plan = timed("plan", plan_path, problem, planner_options, progress)
    traj = timed("trajectory", trajectory_from_plan, plan, scenario, options=trajectory_options)
    for _ in range(max_replans):
        limit = _length_limit_3d(scenario, plan.speed_m_s)
        if traj.length_3d_m <= limit * (1.0 + 1e-6):
            break
        # The 3D/2D length ratio barely changes with the bound: one step usually suffices.
        bound = limit * plan.path_length_m / traj.length_3d_m * (1.0 - 1e-5)
        notes.append(
            f"the 3D trajectory ({traj.length_3d_m:.6g} m, {traj.flight_time_s:.6g} s) exceeded the length or time"
            f" limit; 2D length bound tightened to {bound:.6g} m and the path planned again"
        )
        problem = replace(problem, max_length_m=bound)
        plan = timed("plan", plan_path, problem, planner_options, progress)
        traj = timed("trajectory", trajectory_from_plan, plan, scenario, options=trajectory_options)
    built = timed("mission", mission_from_scenario, traj, scenario)
    bound = plan.active_bound
    if notes and bound == ActiveBound.MAX_LENGTH:
        by_time = plan.speed_m_s * scenario.vehicle.flight_time_max_s
        user = math.inf if scenario.max_length_m is None else scenario.max_length_m
        bound = ActiveBound.SPEED_TIME if by_time < user else ActiveBound.MAX_LENGTH
    return MissionPlan(scenario=scenario, problem=problem, plan=plan, trajectory=traj, built=built,
                       notes=tuple(notes), timings_s=tuple(timings), active_bound=bound)
