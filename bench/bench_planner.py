"""Planner benchmark: gcsplan's plan time against a fine-grid fast-marching baseline.

Run ``python bench/bench_planner.py`` (needs the ``bench`` extra: scikit-fmm).  For each case it
prints the time gcsplan needs to plan (with and without the sweep table), the line integral it
reaches, and the time scikit-fmm needs, doubling its grid, to reach the same line integral
within 0.1 %, and the ratio.  The baseline is given its best chance: for a length-bounded case
it runs with the length multiplier λ that gcsplan found, and is asked for the same value of
the Lagrangian ``∫ (f + λ) dl`` (a user of fast marching alone would also have to search for
λ, one solve per step, so the ratio is a lower bound).  A case with a planning area compares
the free problem (λ = 0) in the same box; there gcsplan's optimum rides along the area's edge
(bound ``area``), found by the polyline polish of :mod:`gcsplan.planner.polish` since no BVP
extremal stays inside, and its sweep table stays BVP-only (most of its samples leave the area).

Cases: the seed's example (length bound 14.561 active) and a 100-threat field over a 20 km
square, once with the square as the planning area and no length bound, once with a 30 km
length bound.  Targets: the seed's example well under a
second, gcsplan at least 5x faster than the baseline at equal accuracy.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmm_baseline import fmm_solve, random_threat_field, seed_field  # noqa: E402

from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path  # noqa: E402


def best_of(fn, repeats=3):
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def fmm_to_target(problem, box, lam, target, rtol=1e-3, cells=50, max_cells=3200):
    """Double scikit-fmm's grid until ``∫ (f + λ) dl`` of its path is within ``rtol`` of ``target``.

    With ``λ`` the length multiplier of gcsplan's solution, both solve the same Lagrangian
    problem: ``min ∫ (f + λ) dl``, whose value at gcsplan's path is ``J + λ L``.
    """
    history = []
    while True:
        r = fmm_solve(problem.threats, problem.start_m, problem.goal_m, box, cells, lam)
        value = r.line_integral + lam * r.length_m
        history.append((cells, value, r.seconds))
        if abs(value - target) <= rtol * abs(target) or 2 * cells > max_cells:
            return cells, r, value, abs(value - target) <= rtol * abs(target)
        cells *= 2


def case(title, problem, fmm_box):
    t_full, plan = best_of(lambda: plan_path(problem))
    t_core, core = best_of(lambda: plan_path(problem, PlannerOptions(sweep_points=0)))
    lam = max(core.multiplier_per_s, 0.0) if math.isfinite(core.multiplier_per_s) else 0.0
    target = core.line_integral + lam * core.path_length_m
    cells, r, value, met = fmm_to_target(problem, fmm_box, lam, target)
    print(f"\n{title}")
    print(f"  gcsplan          {t_core:8.3f} s   line integral {core.line_integral:.7g}, length {core.path_length_m:.6g} m,"
          f" bound {core.active_bound}, {len(core.candidates)} candidates; ∫(f+λ)dl = {target:.7g} (λ = {lam:.3g})")
    print(f"  gcsplan + sweep  {t_full:8.3f} s   ({len(plan.sweep)} BVP samples,"
          f" {sum(s.converged for s in plan.sweep)} converged)")
    status = "within 0.1 %" if met else "NOT within 0.1 % at the largest grid"
    print(f"  scikit-fmm       {r.seconds:8.3f} s   {status} at {cells} cells: ∫(f+λ)dl = {value:.7g}"
          f" (line integral {r.line_integral:.7g}, length {r.length_m:.6g} m)")
    print(f"  ratio fmm/gcsplan {r.seconds / t_core:7.2f}x   (target >= 5x)")


def main() -> None:
    seed = PlanningProblem(threats=seed_field(), start_m=np.array([-3.0, -4.0]), goal_m=np.array([3.0, 3.0]),
                           speed_range_m_s=(2.0, 4.0), time_range_s=(0.0, math.inf), max_length_m=14.561)
    case("seed example (A=(-3,-4), B=(3,3), length <= 14.561)", seed, (-10.0, 10.0, -10.0, 10.0))
    side = 20_000.0
    field = random_threat_field(100, side, 2024)
    square = PlanningProblem(threats=field, start_m=np.array([1000.0, 1000.0]), goal_m=np.array([19000.0, 19000.0]),
                             speed_range_m_s=(15.0, 25.0), time_range_s=(0.0, math.inf), area_m=(0.0, side, 0.0, side))
    case("100 threats over a 20 km square (area = the square, no length bound)", square, (0.0, side, 0.0, side))
    bounded = PlanningProblem(threats=field, start_m=np.array([1000.0, 1000.0]), goal_m=np.array([19000.0, 19000.0]),
                              speed_range_m_s=(15.0, 25.0), time_range_s=(0.0, math.inf), max_length_m=30e3)
    case("100 threats over a 20 km square (length <= 30 km)", bounded, (-5000.0, side + 5000.0, -5000.0, side + 5000.0))


if __name__ == "__main__":
    main()
