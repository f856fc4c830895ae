"""Plain-data summaries of a plan for ``summary.json`` and the terminal (no I/O here).

Every figure comes from the plan object; lengths are metres, times seconds, speeds m/s,
whatever the scenario's ``units``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from .planner.solve import PathPlan

if TYPE_CHECKING:
    from .pipeline import MissionPlan

__all__ = ["plan_summary", "mission_summary", "sweep_table", "mission_human_summary"]


def _num(value: float) -> float | None:
    """JSON has no NaN or infinity: those become null."""
    return float(value) if math.isfinite(value) else None


def plan_summary(plan: PathPlan, *, scenario_name: str = "", version: str = "") -> dict[str, Any]:
    """The ``summary.json`` mapping of a 2D plan (fields documented in the README)."""
    lo, hi = plan.length_range_m
    return {
        "gcsplan_version": version,
        "scenario": scenario_name,
        "line_integral": plan.line_integral,
        "j_aux": plan.j_aux,
        "path_length_m": plan.path_length_m,
        "terminal_miss_m": plan.terminal_miss_m,
        "length_multiplier_per_s": _num(plan.multiplier_per_s),
        "speed_m_s": plan.speed_m_s,
        "flight_time_s": plan.flight_time_s,
        "risk": plan.risk,
        "success_probability": plan.success_probability,
        "admissible_length_m": [_num(lo), _num(hi)],
        "sweep_computed": plan.options.sweep_points > 0,
        "active_bound": plan.active_bound,
        "risk_by_speed": [
            {"speed_m_s": r.speed_m_s, "flight_time_s": r.flight_time_s, "risk": r.risk,
             "success_probability": r.success_probability}
            for r in plan.speed_risks
        ],
        "sweep": [
            {"specified_speed": s.specified_speed_m, "j_aux": _num(s.j_aux), "product": _num(s.product),
             "terminal_miss_m": _num(s.terminal_miss_m), "converged": s.converged, "candidate": s.candidate,
             "reason": s.reason}
            for s in plan.sweep
        ],
        "candidates": [
            {"line_integral": c.line_integral, "path_length_m": c.path_length_m, "signature": list(c.signature),
             "chosen": c.index == plan.chosen}
            for c in plan.candidates
        ],
        "path_xy_m": plan.path_m.T.tolist(),
    }


def sweep_table(plan: PathPlan) -> str:
    """The sweep as a text table (the seed's Fig. 2): one row per BVP solve, the minimum marked."""
    best = min((s for s in plan.sweep if s.converged), key=lambda s: s.product, default=None)
    rows = [f"{'Ṽ (m)':>12} {'class':>5} {'J_aux':>10} {'Ṽ·J_aux':>10} {'miss (m)':>9}  status"]
    for s in plan.sweep:
        status = "converged" if s.converged else f"failed: {s.reason}"
        mark = "  <- minimum" if s is best else ""
        rows.append(
            f"{s.specified_speed_m:12.6g} {s.candidate:5d} {s.j_aux:10.5g} {s.product:10.5g} {s.terminal_miss_m:9.2g}  {status}{mark}"
        )
    if not plan.sweep:
        # Only two plans have no BVP solve at all: the straight segment (a zero field, or nothing
        # converged but the segment), and classes all held by the planning area (polished).
        straight = plan.active_bound == "straight" or plan.line_integral == 0.0
        why = "the straight segment is the answer" if straight else (
            "every class refined runs along the planning area's edge and was polished as a polyline")
        rows.append(f"(no BVP solves: {why})")
    return "\n".join(rows)


def mission_summary(result: MissionPlan, *, version: str = "") -> dict[str, Any]:
    """The ``summary.json`` mapping of a whole pipeline run (fields documented in the README).

    The 2D figures of :func:`plan_summary`, with ``flight_time_s`` now the flown (3D)
    trajectory's time and the planner's ``T = Ṽ / V`` kept as ``flight_time_2d_s``; the speed
    choice (``speed_limited_by``, e.g. ``"descent at 12.6 km"``, ``speed_limited_at_m``,
    ``feasible_speed_range_m_s``); the home and takeoff (``home_amsl_m``, ``takeoff_radius_m``,
    ``takeoff_min_height_m``); the terrain's vertical reference and the cells read from its
    files (``terrain_vertical_reference``, ``terrain_cells_read``, null for a function or a
    point set); the trajectory's figures; the mission's item count, deviation,
    leg clearance and frame; the clearance the autopilot is predicted to keep flying it
    (``predicted_min_clearance_m``, ``predicted_min_clearance_at_m`` along the route,
    ``predicted_fraction_below_requested``; null when it was planned without a model); for each
    site with line of sight (``sites``), the seconds it sees the flight and its share of ``risk_3d``,
    judged at the altitude flown.
    """
    from .trajectory import trajectory_summary

    out = plan_summary(result.plan, scenario_name=result.scenario.name, version=version)
    path = out.pop("path_xy_m")
    out["flight_time_2d_s"] = out.pop("flight_time_s")
    out["active_bound"] = result.active_bound
    speed = result.speed
    out.update({
        "speed_limited_by": speed.description,
        "speed_limited_at_m": speed.limited_at_m,
        "feasible_speed_range_m_s": list(speed.feasible_range_m_s),
        "terrain_vertical_reference": getattr(result.scenario.terrain, "vertical_reference", None),
        "terrain_cells_read": getattr(result.scenario.terrain, "cells_read", None),
        "home_amsl_m": result.takeoff.home_amsl_m,
        "takeoff_radius_m": result.takeoff.radius_m,
        "takeoff_min_height_m": result.takeoff.min_height_m,
    })
    out.update(trajectory_summary(result.trajectory))
    built = result.built
    simp = built.simplification
    out.update({
        "mission_items": len(built.mission),
        "max_deviation_m": built.max_deviation_m,
        "max_horizontal_deviation_m": simp.max_horizontal_deviation_m,
        "max_vertical_deviation_m": simp.max_vertical_deviation_m,
        "min_leg_clearance_m": simp.min_leg_clearance_m,
        "altitude_frame": str(built.altitude_frame),
        "autopilot": str(built.mission.autopilot),
        # The clearance the autopilot is predicted to keep (pipeline step 6); null without a model.
        "predicted_min_clearance_m": None if result.flown is None else round(result.flown.minimum_m, 3),
        "predicted_min_clearance_at_m": None if result.flown is None else round(result.flown.minimum_at_m, 3),
        "predicted_fraction_below_requested": None if result.flown is None else round(result.flown.fraction_below, 4),
        # Sites with line of sight (issue 15), judged at the altitude flown: seconds seen and risk share.
        "sites": _site_figures(result),
        "notes": list(result.notes) + list(built.mission.notes),
        "timings_s": {name: round(t, 6) for name, t in _merge(result.timings_s)},
    })
    out["path_xy_m"] = path
    return out


def _site_figures(result: MissionPlan) -> list[dict[str, float]]:
    """Per site with line of sight: where it is (m), the height above the terrain the plan judged it at (m), how long it
    sees the flight (s) and its risk share."""
    sites = result.scenario.threats.sites
    if not sites:
        return []
    from .site_threat import risk_3d_along, visible_time_s

    traj = result.trajectory
    return [{"x_m": site.x_m, "y_m": site.y_m, "target_height_m": site.target_height_m,
             "visible_time_s": round(visible_time_s(site, traj.xyz_m, traj.t_s), 3),
             "risk_3d": risk_3d_along(site, traj.xyz_m, traj.t_s)} for site in sites]


def _merge(timings: tuple[tuple[str, float], ...]) -> list[tuple[str, float]]:
    total: dict[str, float] = {}
    for name, t in timings:
        total[name] = total.get(name, 0.0) + t
    return list(total.items())


def mission_human_summary(result: MissionPlan) -> str:
    """A few lines for the terminal about a whole pipeline run."""
    plan, traj, built = result.plan, result.trajectory, result.built
    return "\n".join((
        (f"path               {traj.length_3d_m / 1000.0:.3f} km flown ({plan.path_length_m / 1000.0:.3f} km in plan,"
         f" bound: {result.active_bound})"),
        f"flight             {traj.flight_time_s:.1f} s at {plan.speed_m_s:.4g} m/s",
        (f"speed              flyable {result.speed.feasible_range_m_s[0]:.4g} .. {result.speed.feasible_range_m_s[1]:.4g}"
         f" m/s, limited by {result.speed.description}"),
        (f"risk               {traj.risk_3d:.4g} (2D plan {plan.risk:.4g}), success probability"
         f" {math.exp(-traj.risk_3d):.3f}"),
        (f"clearance          {traj.min_clearance_m:.1f} .. {traj.max_clearance_m:.1f} m above terrain;"
         f" along legs >= {built.simplification.min_leg_clearance_m:.1f} m"
         + ("" if result.flown is None else f"; as the autopilot flies >= {result.flown.minimum_m:.1f} m (predicted)")),
        (f"mission            {len(built.mission)} items ({built.mission.autopilot}, {built.altitude_frame} altitudes),"
         f" within {built.max_deviation_m:.2f} m of the trajectory"),
    ))
