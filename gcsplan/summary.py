"""Plain-data summaries of a plan for ``summary.json`` and the terminal (no I/O here).

Every figure comes from the plan object; lengths are metres, times seconds, speeds m/s,
whatever the scenario's ``units``.
"""

from __future__ import annotations

import math
from typing import Any

from .planner.solve import PathPlan

__all__ = ["plan_summary", "sweep_table", "human_summary"]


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
    return "\n".join(rows)


def human_summary(plan: PathPlan) -> str:
    """A few lines for the terminal: the chosen path's length, speed, time, risk and success."""
    return "\n".join((
        f"path length        {plan.path_length_m:.6g} m  (admissible {plan.length_range_m[0]:.6g} .. "
        f"{plan.length_range_m[1]:.6g} m, bound: {plan.active_bound})",
        f"line integral      {plan.line_integral:.6g}  (J_aux {plan.j_aux:.6g} per s)",
        f"speed, time        {plan.speed_m_s:.6g} m/s, {plan.flight_time_s:.6g} s",
        f"risk J             {plan.risk:.6g}  (success probability {plan.success_probability:.4f})",
        f"candidates         {len(plan.candidates)} homotopy classes, {sum(s.converged for s in plan.sweep)}"
        f"/{len(plan.sweep)} sweep solves converged",
    ))
