"""Planner benchmark: gcsplan's plan time against a fine-grid fast-marching baseline.

Run ``python bench/bench_planner.py`` (needs the ``bench`` extra: scikit-fmm; a few minutes).
For each case it prints:

* the time gcsplan needs to plan (best of 3, with and without the sweep table), its line
  integral and its relative error against the independent reference of
  ``tests/reference_optimum.py`` (its Richardson-extrapolated value is the truth here);
* for each accuracy ``rtol`` in 1e-3, 1e-4, 1e-5: the grid (cells along the box's longer side,
  doubled from 50) and the time at which scikit-fmm's traced path first has a line integral
  within ``rtol`` of the truth, and the ratio of that time to gcsplan's.  The ratio is printed
  only where gcsplan itself is within ``rtol``.

The baseline is given its best case.  For a length-bounded problem a fast-marching path must be
feasible (length ``<= L``), so :func:`fmm_baseline.fmm_bounded` searches the multiplier ``λ``
of ``(f + λ)|dx|`` at each grid, starting from the ``λ`` gcsplan found, with f evaluated on
the grid once per grid, and stops as soon as the path is within the tolerance; only the time
of the search on the grid that met it counts (not the coarser grids before it).  A case with a
planning area is the box-constrained free problem, one solve per grid (the box's edges are
scikit-fmm's walls).

Cases: the seed's example (length bound 14.561 active) and a 100-threat field over a 20 km
square, once with the square as the planning area and no length bound, once with a 30 km
length bound.  Targets: the seed's example well under a second, gcsplan at least 5x faster than
the baseline at 0.1 %.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fmm_baseline import fmm_bounded, fmm_solve, random_threat_field, seed_field  # noqa: E402
from reference_optimum import reference_optimum  # noqa: E402

from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path  # noqa: E402

RTOLS = (1e-3, 1e-4, 1e-5)


def best_of(fn, repeats=3):
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def fmm_ladder(problem, box, truth, lam, max_cells):
    """``{rtol: (cells, seconds, line integral)}`` for every rtol the baseline met, and the runs' log."""
    met: dict[float, tuple[int, float, float]] = {}
    log = []
    cells = 50
    while cells <= max_cells and len(met) < len(RTOLS):
        tightest = min(r for r in RTOLS if r not in met)
        if problem.max_length_m is not None and math.isfinite(problem.max_length_m):
            run = fmm_bounded(problem.threats, problem.start_m, problem.goal_m, box, cells, problem.max_length_m,
                              target=truth, rtol=tightest, first_multiplier=lam)
            history = run.history
            best = run.result
            log.append((cells, run.solves, run.seconds, best.line_integral if best else math.inf,
                        best.length_m if best else math.nan))
        else:
            r = fmm_solve(problem.threats, problem.start_m, problem.goal_m, box, cells)
            history = ((r.seconds, r.line_integral if r.traced else math.inf),)
            log.append((cells, 1, r.seconds, r.line_integral, r.length_m))
        for rtol in RTOLS:
            if rtol in met:
                continue
            for seconds, value in history:
                if abs(value - truth) <= rtol * abs(truth):
                    met[rtol] = (cells, seconds, value)
                    break
        cells *= 2
    return met, log


def case(title, problem, fmm_box, reference_kwargs, max_cells):
    print(f"\n{title}", flush=True)
    t = time.perf_counter()
    ref = reference_optimum(problem.threats, problem.start_m, problem.goal_m, problem.max_length_m, **reference_kwargs)
    truth = ref.extrapolated_line_integral
    print(f"  reference        {time.perf_counter() - t:8.1f} s   line integral {truth:.9g} (polyline {ref.line_integral:.9g}),"
          f" length {ref.length_m:.6g} m", flush=True)
    t_full, plan = best_of(lambda: plan_path(problem))
    t_core, core = best_of(lambda: plan_path(problem, PlannerOptions(sweep_points=0)))
    err = (core.line_integral - truth) / truth
    lam = max(core.multiplier_per_s, 0.0) if math.isfinite(core.multiplier_per_s) else 0.0
    print(f"  gcsplan          {t_core:8.3f} s   line integral {core.line_integral:.9g} ({err:+.1e}), length"
          f" {core.path_length_m:.6g} m, bound {core.active_bound}, {len(core.candidates)} candidates, λ = {lam:.3g}")
    print(f"  gcsplan + sweep  {t_full:8.3f} s   ({len(plan.sweep)} BVP samples, {sum(s.converged for s in plan.sweep)} converged)")
    met, log = fmm_ladder(problem, fmm_box, truth, lam, max_cells)
    print("  scikit-fmm runs: cells, solves, seconds, best feasible line integral (rel. error), its length")
    for cells, solves, seconds, value, length in log:
        print(f"    {cells:5d}  {solves:3d}  {seconds:8.3f} s  {value:.9g} ({(value - truth) / truth:+.1e})  {length:.6g} m")
    print("  rtol    fmm cells   fmm s     ratio fmm/gcsplan")
    for rtol in RTOLS:
        if rtol not in met:
            print(f"  {rtol:.0e}  not met up to {max_cells} cells")
            continue
        cells, seconds, _value = met[rtol]
        ratio = f"{seconds / t_core:8.2f}x" if abs(err) <= rtol else "   (gcsplan not within rtol)"
        print(f"  {rtol:.0e}  {cells:8d}  {seconds:8.3f}  {ratio}")
    print(f"  target: ratio >= 5x at 1e-03{'; seed example well under 1 s' if 'seed' in title else ''}")


def main() -> None:
    seed = PlanningProblem(threats=seed_field(), start_m=np.array([-3.0, -4.0]), goal_m=np.array([3.0, 3.0]),
                           speed_range_m_s=(2.0, 4.0), time_range_s=(0.0, math.inf), max_length_m=14.561)
    case("seed example (A=(-3,-4), B=(3,3), length <= 14.561)", seed, (-10.0, 10.0, -10.0, 10.0), {}, 1600)
    side = 20_000.0
    field = random_threat_field(100, side, 2024)
    a, b = np.array([1000.0, 1000.0]), np.array([19000.0, 19000.0])
    square = PlanningProblem(threats=field, start_m=a, goal_m=b, speed_range_m_s=(15.0, 25.0),
                             time_range_s=(0.0, math.inf), area_m=(0.0, side, 0.0, side))
    case("100 threats over a 20 km square (area = the square, no length bound)", square, (0.0, side, 0.0, side),
         {"box_m": (0.0, side, 0.0, side)}, 3200)
    bounded = PlanningProblem(threats=field, start_m=a, goal_m=b, speed_range_m_s=(15.0, 25.0),
                              time_range_s=(0.0, math.inf), max_length_m=30e3)
    case("100 threats over a 20 km square (length <= 30 km)", bounded,
         (-5000.0, side + 5000.0, -5000.0, side + 5000.0), {}, 1600)


if __name__ == "__main__":
    main()
