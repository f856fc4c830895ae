"""The collocation BVP solver against scipy's ``solve_bvp`` (the same method), on the planner's BVP.

Run ``python bench/bench_bvp.py [--repeats N]`` (default 5).  For the seed's example, a 10-threat
and a 100-threat field of :func:`fmm_baseline.random_threat_field` (20 km, 30 km bound), the
planner's fixed-length BVP (:func:`gcsplan.planner.bvp.solve_fixed_length`, eqs. (20)-(23)) at the
planned optimum's length, started from the optimum's path thinned to 13 points and resampled on 61
nodes (as the planner starts a class from a grid path), is solved to the planner's tolerance
(``PlannerOptions().tol``) by :func:`gcsplan.planner.collocation.solve_collocation` and by
``scipy.integrate.solve_bvp`` with the same analytic Jacobians.  Printed per case: wall-clock
seconds (best of N), final nodes, the largest difference of the two paths (metres, on 2001
parameters) and of their line integrals (relative), and the ratio of the times.  Also Bratu's
problem at tol 1e-8.  Needs scipy's ``solve_bvp`` only here: a plan no longer imports it; and the
``bench`` extra (``fmm_baseline``, whose random fields it uses, imports scikit-fmm).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from scipy.integrate import solve_bvp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from gcsplan import load_scenario  # noqa: E402
from gcsplan.planner import (  # noqa: E402
    PlannerOptions,
    PlanningProblem,
    line_integral_of_polyline,
    plan_path,
    problem_from_scenario,
)
from gcsplan.planner.bvp import (  # noqa: E402
    Scaling,
    boundary_jacobian,
    boundary_residual,
    costate_jacobian,
    costate_rhs,
    initial_state,
    solve_fixed_length,
)
from gcsplan.planner.collocation import solve_collocation  # noqa: E402

from fmm_baseline import random_threat_field  # noqa: E402

_T = TypeVar("_T")


def best(fn: Callable[[], _T], repeats: int) -> tuple[float, _T]:
    """Least wall-clock seconds of ``repeats`` calls of ``fn`` and its last result."""
    seconds, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        seconds = min(seconds, time.perf_counter() - t)
    assert out is not None
    return seconds, out


def problems() -> list[tuple[str, PlanningProblem]]:
    seed = problem_from_scenario(load_scenario(HERE.parent / "examples" / "seed-example.toml"))
    out = [("seed example (4 threats)", seed)]
    for n, rng_seed in ((10, 1), (100, 2024)):
        field = random_threat_field(n, 20_000.0, rng_seed)
        out.append((f"{n} threats, 30 km bound", PlanningProblem(
            threats=field, start_m=np.array([1000.0, 1000.0]), goal_m=np.array([19000.0, 19000.0]),
            speed_range_m_s=(15.0, 25.0), time_range_s=(0.0, 1e9), max_length_m=30_000.0)))
    return out


def planner_case(name: str, problem: PlanningProblem, repeats: int) -> None:
    tol, max_nodes = PlannerOptions().tol, PlannerOptions().max_nodes
    plan = plan_path(problem, PlannerOptions(sweep_points=0))
    path = np.asarray(plan.path_m, dtype=float)
    coarse = path[:, np.linspace(0, path.shape[1] - 1, 13).round().astype(int)]
    peak = float(np.max(problem.threats.value(path)))
    scaling = Scaling(origin_m=problem.start_m, length_m=problem.chord_m, rate_per_s=peak)
    length = plan.path_length_m
    mult_hat = max(plan.multiplier_per_s, 0.0) / scaling.rate_per_s
    s0, y0 = initial_state(coarse, mult_hat, length / scaling.length_m, problem.threats, scaling, 61)
    field, goal = problem.threats, problem.goal_m
    v_hat = length / scaling.length_m
    goal_u = scaling.to_unit(goal[:, None])[:, 0]
    dya, dyb = boundary_jacobian(None)

    def ours():
        return solve_fixed_length(field, goal, length, s0, y0, scaling, tol=tol, max_nodes=max_nodes)

    def scipys():
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return solve_bvp(lambda _s, yy: costate_rhs(yy, v_hat, field, scaling),
                             lambda ya, yb: boundary_residual(ya, yb, goal_u, None), s0, y0,
                             fun_jac=lambda _s, yy: costate_jacobian(yy, v_hat, field, scaling)[0],
                             bc_jac=lambda _ya, _yb: (dya, dyb), tol=tol, max_nodes=max_nodes)

    t_ours, a = best(ours, repeats)
    t_scipy, b = best(scipys, repeats)
    s = np.linspace(0.0, 1.0, 2001)
    pa, pb = a.path_m(s), scaling.to_metres(b.sol(s)[:2])
    ia = line_integral_of_polyline(field, pa, samples_per_segment=8)
    ib = line_integral_of_polyline(field, pb, samples_per_segment=8)
    print(f"  {name:28s} {t_ours:8.4f} s ({a.s.size:4d} nodes, status {a.status})   {t_scipy:8.4f} s "
          f"({b.x.size:4d} nodes, status {b.status})   {t_scipy / t_ours:5.2f}x   paths within "
          f"{float(np.max(np.hypot(*(pa - pb)))):.2e} m, integrals {abs(ia - ib) / ib:.1e}")


def bratu_case(repeats: int) -> None:
    def f(_x, y, _p):
        return np.vstack((y[1], -np.exp(y[0])))

    def jac(_x, y, _p):
        m = y.shape[1]
        j = np.zeros((2, 2, m))
        j[0, 1] = 1.0
        j[1, 0] = -np.exp(y[0])
        return j, np.zeros((2, 0, m))

    def bc(ya, yb, _p):
        return np.array([ya[0], yb[0]])

    dya, dyb = np.zeros((2, 2)), np.zeros((2, 2))
    dya[0, 0] = dyb[1, 0] = 1.0
    x, y = np.linspace(0.0, 1.0, 5), np.zeros((2, 5))
    t_ours, a = best(lambda: solve_collocation(f, jac, bc, lambda *_: (dya, dyb, np.zeros((2, 0))), x, y, tol=1e-8,
                                               max_nodes=10_000), repeats)
    t_scipy, b = best(lambda: solve_bvp(lambda xx, yy: f(xx, yy, None), lambda ya, yb: bc(ya, yb, None), x, y,
                                        fun_jac=lambda xx, yy: jac(xx, yy, None)[0], bc_jac=lambda *_: (dya, dyb),
                                        tol=1e-8, max_nodes=10_000), repeats)
    t = np.linspace(0.0, 1.0, 2001)
    print(f"  {'Bratu, tol 1e-8':28s} {t_ours:8.4f} s ({a.x.size:4d} nodes, status {a.status})   {t_scipy:8.4f} s "
          f"({b.x.size:4d} nodes, status {b.status})   {t_scipy / t_ours:5.2f}x   solutions within "
          f"{float(np.max(np.abs(a.sol(t) - b.sol(t)))):.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="best of this many solves (default 5)")
    args = ap.parse_args()
    print(f"BVP solves, wall-clock seconds, best of {args.repeats}: gcsplan's collocation solver, then scipy's "
          "solve_bvp, scipy's time over gcsplan's")
    bratu_case(args.repeats)
    for name, problem in problems():
        planner_case(name, problem, args.repeats)


if __name__ == "__main__":
    main()
