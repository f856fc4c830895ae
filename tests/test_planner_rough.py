"""The planner on a field finer than its mesh limit (:func:`gcsplan.planner.solve._finer_than_mesh`).

Two line-of-sight sites over a rugged 30 m relief: along the route the path crosses more spline
cells than half the BVP's mesh limit, so each class is polished coarsely first and the BVP is
started from that polyline; when it converges no worse than the polyline it stands for the class
and the fine (400-segment) polish is never run.  Its optimum must be the one planned with the
default mesh limit, where the same field is not finer than the mesh and the BVP starts from the
grid geodesic.  And bench_viewshed's three sites over another relief (seed 11), where a class the coarse
polish ranked 16 % above the best holds an extremal 53 % below it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import gcsplan.planner.solve as solve
from gcsplan.planner import PlannerOptions, PlanningProblem, line_integral_of_polyline, plan_path
from gcsplan.site_threat import SiteThreat
from gcsplan.threats import RationalSmoothThreat, ThreatField

CELL_M = 30.0


def rugged_relief(half_m: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Axis ``(n,)`` and heights ``(n, n)`` (metres): 200 m ground, random hills and long ridges."""
    x = np.arange(-half_m, half_m + CELL_M / 2, CELL_M)
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(x, x, sparse=True)
    h = 200.0 + np.zeros((x.size, x.size))
    for _ in range(int(40 * (half_m / 20_000.0) ** 2) + 10):
        cx, cy = rng.uniform(-half_m, half_m, 2)
        s = rng.uniform(400.0, 3000.0)
        h += rng.uniform(50.0, 600.0) * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    for _ in range(6):
        ang, off, height = rng.uniform(0, math.pi), rng.uniform(-half_m, half_m), rng.uniform(100.0, 300.0)
        h += height * np.exp(-((gx * math.cos(ang) + gy * math.sin(ang) - off) / 250.0) ** 2)
    return x, h


@pytest.fixture(scope="module")
def problem() -> PlanningProblem:
    x, h = rugged_relief(9000.0, 15)
    sites = tuple(
        SiteThreat(x_m=sx, y_m=sy, law=RationalSmoothThreat(x_m=sx, y_m=sy, a=2e-3, b=1.0, c=1 / 1500.0**2,
                                                            d=1 / 1500.0**2, n=2.0),
                   sensor_height_m=10.0, target_height_m=50.0, max_range_m=7000.0, grid_x_m=x, grid_y_m=x,
                   grid_heights_m=h)
        for sx, sy in ((-3000.0, -2000.0), (2500.0, 2500.0)))
    a, b = np.array([-6500.0, -5000.0]), np.array([6500.0, 5000.0])
    chord = float(np.hypot(*(b - a)))
    return PlanningProblem(threats=ThreatField(sites), start_m=a, goal_m=b, speed_range_m_s=(15.0, 25.0),
                           time_range_s=(0.0, 1.25 * chord / 25.0), area_m=(x[0], x[-1], x[0], x[-1]))


def test_the_bvp_from_the_coarse_polyline_stands_for_the_class_without_the_fine_polish(problem, monkeypatch):
    segments: list[int] = []
    polish = solve.polish_path

    def counted(*args, **kwargs):
        segments.append(kwargs["segments"])
        return polish(*args, **kwargs)

    monkeypatch.setattr(solve, "polish_path", counted)
    rough = plan_path(problem, PlannerOptions(sweep_points=0, max_nodes=900))
    assert segments and set(segments) == {50}, segments  # coarse polishes only
    chosen = rough.candidates[rough.chosen]
    assert chosen.converged and rough.terminal_miss_m < 1e-6
    segments.clear()
    # The default mesh limit: the field is not finer than it, the BVP starts from the grid geodesic.
    default = plan_path(problem, PlannerOptions(sweep_points=0))
    # Measured: the same optimum (line integral 0.0022543 hazard·m at the 20.5 km bound) 4.9e-9 lower, the
    # paths within 5 mm: the BVP's tolerance (a second grid path of the class, ranked by its extremal from
    # its raw coarse polyline, converged there; from the kept one's resampled polyline it was 3e-15).
    assert rough.line_integral == pytest.approx(default.line_integral, rel=1e-8)
    assert rough.path_length_m == pytest.approx(default.path_length_m, rel=1e-9)


def test_a_sweep_branch_ends_at_its_first_failure_and_the_progress_still_completes(problem):
    # There the sweep's continuations fail on the mesh limit, and the entries further out would start
    # from the same solution: each branch (lengths above and below the optimum) stops at its first failure.
    calls: list[tuple[int, int]] = []
    plan = plan_path(problem, PlannerOptions(sweep_points=8, max_nodes=900), progress=lambda d, t: calls.append((d, t)))
    length = plan.path_length_m
    above = sorted((s for s in plan.sweep if s.specified_speed_m > length * (1 + 1e-9)), key=lambda s: s.specified_speed_m)
    below = sorted((s for s in plan.sweep if s.specified_speed_m < length * (1 - 1e-9)), key=lambda s: -s.specified_speed_m)
    assert below, plan.sweep  # the optimum sits at the upper bound: the table lies below it
    for branch in (above, below):
        assert all(s.converged for s in branch[:-1]), [(s.specified_speed_m, s.converged) for s in branch]
    assert any(not s.converged for s in below) and len(plan.sweep) < 8
    done = [d for d, _t in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1] > 0


@pytest.fixture(scope="module")
def seed11_problem() -> PlanningProblem:
    # bench_viewshed's three sites and route over the relief of seed 11 (the bench's own is seed 15).
    x, h = rugged_relief(21000.0, 11)
    centres = ((-6000.0, -5000.0), (4000.0, 6000.0), (9000.0, -3000.0))
    sites = tuple(
        SiteThreat(x_m=sx, y_m=sy, law=RationalSmoothThreat(x_m=sx, y_m=sy, a=2e-3, b=1.0, c=1 / 3000.0**2,
                                                            d=1 / 3000.0**2, n=2.0),
                   sensor_height_m=10.0, target_height_m=50.0, max_range_m=15_000.0, grid_x_m=x, grid_y_m=x,
                   grid_heights_m=h)
        for sx, sy in centres)
    return PlanningProblem(threats=ThreatField(sites), start_m=np.array([-15_000.0, -12_000.0]),
                           goal_m=np.array([15_000.0, 12_000.0]), speed_range_m_s=(15.0, 25.0),
                           time_range_s=(0.0, 1920.0), area_m=(-20_000.0, 20_000.0, -20_000.0, 20_000.0))


def test_a_class_whose_coarse_polyline_ranks_it_out_is_ranked_by_its_extremal(seed11_problem):
    # The grid's too-long class (its geodesic 49.7 km, line integral 6e-6 hazard·m, the bound 48 km)
    # polishes at 50 segments to 0.00415, 16 % above the other class's 0.00358, outside the 2 % keep:
    # its shadows are finer than 1 km segments (the extremal's own 50-segment polyline is worth
    # 0.00384).  The BVP from that coarse polyline converges at the bound to 0.0016496; the planner
    # used to plan the other class, 0.0035063 at 44.2 km.
    plan = plan_path(seed11_problem, PlannerOptions(sweep_points=0))
    assert plan.line_integral == pytest.approx(0.0016496135564539978, rel=1e-6)
    assert plan.risk == pytest.approx(plan.line_integral / 25.0, rel=1e-12)
    assert plan.path_length_m == pytest.approx(48_000.0, rel=1e-9)
    # The extremal's value is its path's: a dense polyline along it, judged by the field alone.
    path = plan.path_m
    assert line_integral_of_polyline(seed11_problem.threats, path, samples_per_segment=8) == pytest.approx(
        plan.line_integral, rel=1e-4)
    assert path[0].min() >= -20_000.0 and path[0].max() <= 20_000.0
    assert path[1].min() >= -20_000.0 and path[1].max() <= 20_000.0
    assert plan.line_integral < 0.5 * 0.0035062529295806807
