"""The planning area as a state constraint: the polish of :mod:`gcsplan.planner.polish` and its use.

Where the optimum rides along the edge of the planning area no extremal of the BVP (20)-(23)
represents it; the planner polishes such classes as polylines inside the area.  The planner is
checked against the independent reference (tests/reference_optimum.py, with the area as its
box), the polish against finite differences, closed forms and the BVP where the area does not bind.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcsplan.planner import ActiveBound, PlannerOptions, PlanningProblem, line_integral_of_polyline, plan_path
from gcsplan.planner.polish import polish_path, polyline_integral_and_gradient, resample_polyline, touches_area
from gcsplan.threats import GaussianThreat, RationalSmoothThreat, ThreatField

from reference_optimum import reference_optimum

# One strong threat just below the middle of a narrow box, on a nearly uniform background rate
# (a gaussian too wide to vary over the box, so that detours cost length): the free optimum
# passes the threat 4.7 km above the route, the box allows 1.5 km, so the optimum runs along
# the box's upper edge.
EDGE_FIELD = ThreatField((
    GaussianThreat(x_m=0.0, y_m=-300.0, alpha=2.0, beta=1 / 2000.0**2, gamma=1 / 2000.0**2),
    GaussianThreat(x_m=0.0, y_m=0.0, alpha=0.05, beta=1 / 1e5**2, gamma=1 / 1e5**2),
))
EDGE_A, EDGE_B = np.array([-8000.0, 0.0]), np.array([8000.0, 0.0])
EDGE_AREA = (-10000.0, 10000.0, -1500.0, 1500.0)


def edge_problem(area_m=EDGE_AREA, max_length_m=None):
    return PlanningProblem(threats=EDGE_FIELD, start_m=EDGE_A, goal_m=EDGE_B, speed_range_m_s=(15.0, 25.0),
                           time_range_s=(0.0, math.inf), area_m=area_m, max_length_m=max_length_m)


def inside(path, area, rtol=1e-9):
    x0, x1, y0, y1 = area
    slack = rtol * max(x1 - x0, y1 - y0)
    return bool(np.all((path[0] >= x0 - slack) & (path[0] <= x1 + slack) & (path[1] >= y0 - slack) & (path[1] <= y1 + slack)))


def check_polyline_report(plan):
    """The chosen path is reported as the polyline it is: exact ends, its own line integral."""
    assert np.array_equal(plan.path_m[:, 0], plan.problem.start_m)
    assert np.array_equal(plan.path_m[:, -1], plan.problem.goal_m)
    assert plan.terminal_miss_m == 0.0
    value = line_integral_of_polyline(plan.problem.threats, plan.path_m, samples_per_segment=64)
    assert value == pytest.approx(plan.line_integral, rel=1e-4)
    assert float(np.hypot(*np.diff(plan.path_m, axis=1)).sum()) == pytest.approx(plan.path_length_m, rel=1e-9)


# --------------------------------------------------------------------------- the polish alone


def test_polyline_gradient_matches_finite_differences():
    field = ThreatField((
        GaussianThreat(x_m=1.0, y_m=0.5, alpha=2.0, beta=0.7, gamma=1.3),
        RationalSmoothThreat(x_m=-0.5, y_m=1.0, a=1.5, b=1.0, c=0.8, d=1.2, n=1),
    ))
    rng = np.random.default_rng(7)
    path = np.vstack((np.linspace(-2.0, 3.0, 9), rng.uniform(-1.0, 2.0, 9)))
    _, grad = polyline_integral_and_gradient(field, path, points=4)
    h = 1e-6
    numeric = np.zeros_like(path)
    for i in range(2):
        for k in range(path.shape[1]):
            up, down = path.copy(), path.copy()
            up[i, k] += h
            down[i, k] -= h
            numeric[i, k] = (polyline_integral_and_gradient(field, up, 4)[0]
                             - polyline_integral_and_gradient(field, down, 4)[0]) / (2 * h)
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-8)


def test_polyline_integral_is_the_exact_integral_of_a_linear_field_segment():
    # A gaussian too wide to vary is a constant c: J = c * length, whatever the vertices.
    field = ThreatField((GaussianThreat(x_m=0.0, y_m=0.0, alpha=0.25, beta=1e-20, gamma=1e-20),))
    path = np.array([[0.0, 3.0, 3.0, 7.0], [0.0, 4.0, 0.0, 3.0]])
    value, _ = polyline_integral_and_gradient(field, path)
    assert value == pytest.approx(0.25 * (5.0 + 4.0 + 5.0), rel=1e-12)


def test_resample_keeps_the_ends_and_spaces_the_vertices_evenly():
    path = np.array([[0.0, 1.0, 1.0, 4.0], [0.0, 0.0, 2.0, 2.0]])
    out = resample_polyline(path, 12)
    assert out.shape == (2, 13)
    np.testing.assert_array_equal(out[:, [0, -1]], path[:, [0, -1]])
    np.testing.assert_allclose(np.hypot(*np.diff(out, axis=1)), 0.5, rtol=0, atol=1e-12)


def test_polish_in_a_constant_field_gives_the_straight_segment():
    field = ThreatField((GaussianThreat(x_m=0.0, y_m=0.0, alpha=0.5, beta=1e-20, gamma=1e-20),))
    bent = np.array([[0.0, 2.0, 5.0, 10.0], [0.0, 3.0, -2.0, 0.0]])
    done = polish_path(field, bent, area_m=(-1.0, 11.0, -4.0, 4.0), segments=40, coarsest_segments=10)
    assert done.line_integral == pytest.approx(0.5 * 10.0, rel=1e-7)
    assert np.max(np.abs(done.path_m[1])) < 1e-3


def test_polish_moves_a_path_that_starts_outside_into_the_area():
    done = polish_path(EDGE_FIELD, np.array([[-8000.0, 0.0, 8000.0], [0.0, 4000.0, 0.0]]), area_m=EDGE_AREA,
                       segments=50)
    assert inside(done.path_m, EDGE_AREA, rtol=0.0)
    assert touches_area(done.path_m, EDGE_AREA)


def test_polish_with_an_open_area_reproduces_the_bvp_optimum_under_a_length_bound():
    # The seed's example (length <= 14.561 active), where the BVP is exact: the polish, started
    # from the grid's straight guess, must find the same value and meet the bound.
    seed = ThreatField((
        RationalSmoothThreat(x_m=-1.3, y_m=-1.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=1.9, y_m=1.6, a=2.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.4, y_m=0.1, a=1.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.6, y_m=0.1, a=1.0, b=0.5, c=1.0, d=1.0, n=1),
    ))
    problem = PlanningProblem(threats=seed, start_m=np.array([-3.0, -4.0]), goal_m=np.array([3.0, 3.0]),
                              speed_range_m_s=(2.0, 4.0), time_range_s=(0.0, math.inf), max_length_m=14.561)
    plan = plan_path(problem, PlannerOptions(sweep_points=0))
    start = plan.candidates[plan.chosen].path_m
    done = polish_path(seed, start, area_m=(-10.0, 10.0, -10.0, 10.0), length_range_m=(problem.chord_m, 14.561))
    assert done.length_m == pytest.approx(14.561, rel=1e-6)
    assert done.line_integral == pytest.approx(plan.line_integral, rel=2e-4)
    assert done.multiplier_per_s == pytest.approx(plan.multiplier_per_s, rel=2e-2)


# --------------------------------------------------------------------------- the planner


def test_optimum_along_the_edge_of_a_narrow_area_matches_the_reference():
    plan = plan_path(edge_problem(), PlannerOptions(sweep_points=0))
    ref = reference_optimum(EDGE_FIELD, EDGE_A, EDGE_B, None, box_m=EDGE_AREA, grid_cells=200, polyline_points=200)
    best = min(ref.line_integral, ref.extrapolated_line_integral)
    assert abs(plan.line_integral - best) <= 1e-4 * best
    assert plan.line_integral <= ref.line_integral * (1.0 + 1e-6)
    assert plan.active_bound == ActiveBound.AREA
    assert inside(plan.path_m, EDGE_AREA)
    # It rides along the upper edge over the threat, for several kilometres.
    on_edge = plan.path_m[0][np.abs(plan.path_m[1] - EDGE_AREA[3]) <= 1e-9 * 20000.0]
    assert on_edge.size and on_edge.min() < -2000.0 and on_edge.max() > 2000.0
    check_polyline_report(plan)


def test_a_plan_held_by_the_area_says_why_its_sweep_is_empty():
    from gcsplan.summary import sweep_table

    # The grid path already rides the edge, so no BVP is tried for its class.
    plan = plan_path(edge_problem(), PlannerOptions(sweep_points=4))
    assert plan.sweep == () and plan.active_bound == ActiveBound.AREA
    assert sweep_table(plan).splitlines()[-1] == (
        "(no BVP solves: every class refined runs along the planning area's edge and was polished as a polyline)")


def test_free_optimum_leaves_the_narrow_area_so_the_area_changes_the_plan():
    # Without the area the best path passes the threat far above the box: the constraint binds.
    free = plan_path(edge_problem(area_m=None), PlannerOptions(sweep_points=0))
    assert free.path_m[1].max() > 2.0 * EDGE_AREA[3]
    assert free.active_bound == ActiveBound.NONE


def test_length_bound_and_area_together_match_the_reference():
    bound = 16300.0  # the area's optimum is 16.53 km long
    plan = plan_path(edge_problem(max_length_m=bound), PlannerOptions(sweep_points=0))
    ref = reference_optimum(EDGE_FIELD, EDGE_A, EDGE_B, bound, box_m=EDGE_AREA, grid_cells=200, polyline_points=200)
    best = min(ref.line_integral, ref.extrapolated_line_integral)
    assert abs(plan.line_integral - best) <= 1e-3 * best
    assert plan.path_length_m <= bound * (1.0 + 1e-6)
    assert plan.path_length_m == pytest.approx(bound, rel=1e-5)
    assert plan.active_bound == ActiveBound.MAX_LENGTH
    assert inside(plan.path_m, EDGE_AREA)
    # The bounded optimum stays off the edge, so the polished polyline is handed to the BVP,
    # whose extremal (exact, not O(1/M^2) above the optimum) replaces it.
    assert plan.terminal_miss_m <= 1e-3 and plan.line_integral <= best * (1.0 + 1e-6)
    assert any(smp.converged and smp.product == plan.line_integral for smp in plan.sweep)  # a BVP solve
    value = line_integral_of_polyline(plan.problem.threats, plan.path_m, samples_per_segment=64)
    assert value == pytest.approx(plan.line_integral, rel=1e-4)


def test_an_area_that_does_not_bind_leaves_the_bvp_plan_unchanged():
    plain = plan_path(edge_problem(area_m=None, max_length_m=16300.0), PlannerOptions(sweep_points=0))
    roomy = plan_path(edge_problem(area_m=(-20000.0, 20000.0, -20000.0, 20000.0), max_length_m=16300.0),
                      PlannerOptions(sweep_points=0))
    assert roomy.line_integral == plain.line_integral
    assert roomy.active_bound == plain.active_bound == ActiveBound.MAX_LENGTH
    assert roomy.terminal_miss_m == plain.terminal_miss_m


def hundred_threats():
    """``random_threat_field(100, 20000, 2024)`` of bench/fmm_baseline.py (kept here: the bench needs scikit-fmm)."""
    rng = np.random.default_rng(2024)
    threats = []
    for i in range(100):
        x, y = rng.uniform(0.0, 20000.0, 2)
        if i % 2 == 0:
            rx, ry = rng.uniform(300.0, 1500.0, 2)
            threats.append(GaussianThreat(x_m=x, y_m=y, alpha=rng.uniform(0.5, 2.0), beta=rx**-2, gamma=ry**-2))
        else:
            r = rng.uniform(200.0, 1000.0)
            threats.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.0, c=r**-2, d=r**-2, n=1))
    return ThreatField(tuple(threats))


def test_hundred_threats_in_a_20_km_square_area_match_the_reference():
    # The bench's area case: the optimum runs along both the western and the eastern edge.
    field = hundred_threats()
    a, b, area = np.array([1000.0, 1000.0]), np.array([19000.0, 19000.0]), (0.0, 20000.0, 0.0, 20000.0)
    problem = PlanningProblem(threats=field, start_m=a, goal_m=b, speed_range_m_s=(15.0, 25.0),
                              time_range_s=(0.0, math.inf), area_m=area)
    plan = plan_path(problem, PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, None, box_m=area)
    best = min(ref.line_integral, ref.extrapolated_line_integral)
    assert abs(plan.line_integral - best) <= 1e-3 * best
    assert plan.line_integral <= ref.line_integral * (1.0 + 1e-6)
    assert plan.active_bound == ActiveBound.AREA
    assert inside(plan.path_m, area)
    check_polyline_report(plan)
