"""The 2D planner: admissible lengths, closed-form cases, the seed's example, error paths."""

from __future__ import annotations

import math
import re
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from gcsplan import load_scenario
from gcsplan.errors import InfeasibleError, PlanningError
from gcsplan.planner import (
    ActiveBound,
    PlannerOptions,
    PlanningProblem,
    admissible_speed_range,
    fastest_speed,
    length_bounds,
    line_integral_of_polyline,
    plan_path,
    problem_from_scenario,
)
from gcsplan.threats import GaussianThreat, RationalSmoothThreat, RationalThreat, ThreatField

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# The seed's section III.E table: (Ṽ, J_aux, Ṽ·J_aux); its smallest product is 5.865.
SEED_TABLE_PRODUCTS = (6.192, 5.865)


def problem(threats=(), start=(0.0, 0.0), goal=(10.0, 0.0), speeds=(2.0, 4.0), times=(0.0, math.inf), **kw):
    return PlanningProblem(threats=ThreatField(tuple(threats)), start_m=np.array(start), goal_m=np.array(goal),
                           speed_range_m_s=speeds, time_range_s=times, **kw)


@pytest.fixture(scope="module")
def seed_plan():
    return plan_path(problem_from_scenario(load_scenario(EXAMPLES / "seed-example.toml")))


# --------------------------------------------------------------------------- admissible lengths


def test_length_bounds_from_speeds_times_and_max_length():
    p = problem(speeds=(2.0, 4.0), times=(6.0, 5.0e3))
    assert length_bounds(p) == (12.0, 20000.0, "speed_time")
    p = problem(speeds=(2.0, 4.0), times=(1.0, 5.0e3), max_length_m=30.0)
    assert length_bounds(p) == (10.0, 30.0, "max_length")


def test_speed_range_for_a_length_and_proposition_1_speed():
    p = problem(speeds=(2.0, 4.0), times=(5.0, 8.0))
    # 20 m in [5, 8] s needs V in [2.5, 4]; 12 m needs V in [2, 2.4].
    assert admissible_speed_range(p, 20.0) == (2.5, 4.0)
    assert admissible_speed_range(p, 12.0) == (2.0, 2.4)
    assert fastest_speed(p, 12.0) == 2.4
    with pytest.raises(InfeasibleError) as info:
        fastest_speed(p, 40.0)
    assert str(info.value) == ("vehicle.flight_time_s: no admissible speed flies a path of 40 m within the flight times;"
                               " it needs V in [5, 4] m/s (vehicle.speed_m_s and length / T2 .. length / T1)")


@pytest.mark.parametrize("kw, message", [
    (dict(speeds=(1.0, 2.0), times=(0.0, 4.0)),
     ("vehicle.flight_time_s: the straight distance |AB| = 10 m exceeds V2*T2 = 2 m/s * 4 s = 8 m, the longest path"
      " the top speed flies in the longest flight time")),
    (dict(max_length_m=9.0),
     "route.max_length: the straight distance |AB| = 10 m exceeds the maximum length 9 m"),
    (dict(speeds=(3.0, 4.0), times=(10.0, 100.0), max_length_m=20.0),
     ("vehicle.flight_time_s: the shortest admissible length V1*T1 = 3 m/s * 10 s = 30 m exceeds the longest, 20 m"
      " (route.max_length)")),
])
def test_unreachable_limits_name_the_numbers(kw, message):
    with pytest.raises(InfeasibleError) as info:
        plan_path(problem(**kw))
    assert str(info.value) == message
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("kw, message", [
    (dict(goal=(0.0, 0.0)), "planner: goal_m: must differ from start_m, both are [0.0, 0.0]"),
    (dict(speeds=(0.0, 2.0)), "planner: speed_range_m_s: expected finite 0 < V1 <= V2, got (0.0, 2.0)"),
    (dict(area_m=(1.0, 20.0, -5.0, 5.0)), "planner: start_m: [0.0, 0.0] lies outside area_m (1.0, 20.0, -5.0, 5.0)"),
])
def test_problem_misuse_raises_value_error(kw, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        problem(**kw)


# --------------------------------------------------------------------------- closed forms


def test_zero_field_gives_the_straight_segment():
    plan = plan_path(problem(start=(1.0, 2.0), goal=(4.0, 6.0)))
    assert plan.path_length_m == pytest.approx(5.0, rel=1e-12)
    assert plan.line_integral == 0.0 and plan.risk == 0.0 and plan.success_probability == 1.0
    assert np.allclose(plan.path_m[:, [0, -1]], [[1.0, 4.0], [2.0, 6.0]])
    assert plan.speed_m_s == 4.0 and plan.flight_time_s == pytest.approx(1.25)
    from gcsplan.summary import sweep_table

    assert plan.sweep == () and sweep_table(plan).splitlines()[-1] == "(no BVP solves: the straight segment is the answer)"


def test_constant_field_gives_the_straight_segment_and_c_times_length():
    # A gaussian so wide it is constant over the route: the shortest path is the cheapest.
    c = 0.2
    wide = GaussianThreat(x_m=5.0, y_m=0.0, alpha=c, beta=1e-12, gamma=1e-12)
    plan = plan_path(problem([wide], times=(0.0, 10.0)))
    assert plan.line_integral == pytest.approx(c * 10.0, rel=1e-6)
    assert np.max(np.abs(plan.path_m[1])) < 1e-4
    assert plan.active_bound == ActiveBound.STRAIGHT


def test_threat_at_the_start_gives_the_radial_segment():
    # f decreasing with the distance from A: every path costs at least ∫_0^R f(r) dr, which only
    # the straight radial segment attains; for a / (b + r^2) that is a/sqrt(b) atan(R/sqrt(b)).
    a, b, r = 3.0, 0.5, 6.0
    threat = RationalSmoothThreat(x_m=0.0, y_m=0.0, a=a, b=b, c=1.0, d=1.0, n=1)
    plan = plan_path(problem([threat], goal=(r, 0.0), times=(0.0, 4.0)))
    exact = a / math.sqrt(b) * math.atan(r / math.sqrt(b))
    assert plan.line_integral == pytest.approx(exact, rel=1e-6)
    assert plan.path_length_m == pytest.approx(r, rel=1e-6)
    assert plan.terminal_miss_m < 1e-6


def test_symmetric_field_gives_two_mirror_optima_of_equal_cost():
    # One threat on the middle of AB: passing above and below cost the same, the paths mirror.
    threat = RationalSmoothThreat(x_m=5.0, y_m=0.0, a=2.0, b=0.5, c=1.0, d=1.0, n=1)
    plan = plan_path(problem([threat], max_length_m=14.0))
    assert len(plan.candidates) >= 2
    up, down = plan.candidates[0], plan.candidates[1]
    assert up.line_integral == pytest.approx(down.line_integral, rel=1e-6)
    assert np.allclose(up.path_m[0], down.path_m[0], atol=1e-4)
    assert np.allclose(up.path_m[1], -down.path_m[1], atol=1e-4)
    assert np.max(np.abs(up.path_m[1])) > 1.0
    # Each path is itself symmetric about the perpendicular bisector x = 5.
    assert np.allclose(up.path_m[0] + up.path_m[0][::-1], 10.0, atol=1e-4)
    assert np.allclose(up.path_m[1], up.path_m[1][::-1], atol=1e-4)


# --------------------------------------------------------------------------- the seed's example


def test_seed_example_beats_every_table_value_with_the_bound_active(seed_plan):
    p = seed_plan
    assert p.line_integral < min(SEED_TABLE_PRODUCTS)
    assert p.path_length_m == pytest.approx(14.561, rel=1e-9)
    assert p.active_bound == ActiveBound.MAX_LENGTH
    assert p.multiplier_per_s > 0.0  # a longer path would still be cheaper
    assert p.terminal_miss_m < 1e-3
    assert p.speed_m_s == 4.0
    assert p.risk == pytest.approx(p.line_integral / 4.0)
    assert p.success_probability == pytest.approx(math.exp(-p.risk))


def test_seed_example_risk_at_each_speed_matches_the_papers_comparison(seed_plan):
    # The seed: V = 2 gives J ≈ 3.1, P ≈ 0.045; V = 4 gives P ≈ 0.21 (for its product 6.192).
    # gcsplan's path is cheaper, so its risks are lower and its probabilities higher.
    by_speed = {r.speed_m_s: r for r in seed_plan.speed_risks}
    assert set(by_speed) == {2.0, 4.0}
    assert by_speed[2.0].risk == pytest.approx(2.0 * by_speed[4.0].risk)
    assert 0.045 < by_speed[2.0].success_probability < 0.07
    assert 0.21 < by_speed[4.0].success_probability < 0.26
    assert by_speed[2.0].flight_time_s == pytest.approx(14.561 / 2.0)


def test_seed_sweep_shows_decreasing_products_and_several_local_optima(seed_plan):
    sweep = seed_plan.sweep
    lengths = sorted({round(s.specified_speed_m, 9) for s in sweep})
    assert len(lengths) >= 5
    assert sum(s.converged for s in sweep) >= 8
    for cls in {s.candidate for s in sweep}:
        conv = sorted((s.specified_speed_m, s.product) for s in sweep if s.converged and s.candidate == cls)
        products = [pr for _, pr in conv]
        # The best path of a fixed length gets cheaper as the length grows across the range.
        assert all(b < a for a, b in pairwise(products))
    best = min((s for s in sweep if s.converged), key=lambda s: s.product)
    assert best.product == pytest.approx(seed_plan.line_integral, rel=1e-9)
    assert best.j_aux == pytest.approx(best.product / best.specified_speed_m)
    assert len(seed_plan.candidates) >= 2
    assert seed_plan.candidates[0].line_integral < seed_plan.candidates[1].line_integral
    for s in sweep:
        assert s.converged == (s.reason == "")


def test_seed_sweep_converges_down_to_near_the_straight_segment(seed_plan):
    from reference_optimum import reference_optimum

    sweep = seed_plan.sweep
    assert all(s.converged for s in sweep), [s.reason for s in sweep if not s.converged]
    chord = seed_plan.problem.chord_m
    shortest = min(sweep, key=lambda s: (s.specified_speed_m, s.product))
    assert shortest.specified_speed_m < 1.1 * chord
    # The product falls with the length here, so the best path of length <= Ṽ has length Ṽ.
    ref = reference_optimum(seed_plan.problem.threats, seed_plan.problem.start_m, seed_plan.problem.goal_m,
                            shortest.specified_speed_m)
    assert shortest.product == pytest.approx(ref.extrapolated_line_integral, rel=1e-4)


def test_reported_path_polyline_has_the_reported_line_integral(seed_plan):
    p = seed_plan
    value = line_integral_of_polyline(p.problem.threats, p.path_m, samples_per_segment=16)
    assert value == pytest.approx(p.line_integral, rel=1e-4)
    seg = np.hypot(*np.diff(p.path_m, axis=1))
    assert seg.sum() == pytest.approx(p.path_length_m, rel=1e-4)
    assert np.allclose(p.path_m[:, 0], p.problem.start_m) and np.allclose(p.path_m[:, -1], p.problem.goal_m)


def test_unbounded_length_is_limited_and_said_so():
    sc = load_scenario(EXAMPLES / "seed-example.toml")
    pr = problem_from_scenario(sc)
    free = PlanningProblem(threats=pr.threats, start_m=pr.start_m, goal_m=pr.goal_m,
                           speed_range_m_s=pr.speed_range_m_s, time_range_s=(0.0, math.inf))
    plan = plan_path(free, PlannerOptions(sweep_points=0))
    assert plan.active_bound == ActiveBound.SEARCH_LIMIT
    assert plan.path_length_m == pytest.approx(3.0 * pr.chord_m, rel=1e-9)
    assert plan.line_integral < 5.0


def test_seeds_penalised_terminal_condition_misses_b_and_is_refused():
    # The seed's (21) with a small k stops short of B: such a solution is never converged.
    # T1 = 5 s at V1 = 2 m/s makes the straight segment (9.22 m) too short to be admissible.
    pr = problem_from_scenario(load_scenario(EXAMPLES / "seed-example.toml"))
    pr = PlanningProblem(threats=pr.threats, start_m=pr.start_m, goal_m=pr.goal_m, speed_range_m_s=(2.0, 4.0),
                         time_range_s=(5.0, math.inf), max_length_m=pr.max_length_m)
    with pytest.raises(PlanningError) as info:
        plan_path(pr, PlannerOptions(terminal_weight=1e-3, sweep_points=0))
    msg = str(info.value)
    assert msg.startswith("planner: no candidate converged: ")
    assert "terminal miss" in msg and "exceeds 0.001 m" in msg


def test_large_penalty_reproduces_the_hard_terminal_condition(seed_plan):
    sc = load_scenario(EXAMPLES / "seed-example.toml")
    plan = plan_path(problem_from_scenario(sc), PlannerOptions(terminal_weight=1e6, sweep_points=0))
    assert plan.terminal_miss_m < 1e-5
    assert plan.line_integral == pytest.approx(seed_plan.line_integral, rel=1e-5)


# --------------------------------------------------------------------------- fields the seed leaves out


def test_threats_far_outside_the_route_change_nothing(seed_plan):
    far = RationalSmoothThreat(x_m=5e5, y_m=5e5, a=1.0, b=1.0, c=1.0, d=1.0, n=1)
    pr = seed_plan.problem
    plan = plan_path(PlanningProblem(threats=ThreatField(pr.threats.sources + (far,)), start_m=pr.start_m,
                                     goal_m=pr.goal_m, speed_range_m_s=pr.speed_range_m_s,
                                     time_range_s=pr.time_range_s, max_length_m=pr.max_length_m),
                     PlannerOptions(sweep_points=0))
    assert plan.line_integral == pytest.approx(seed_plan.line_integral, rel=1e-6)


def test_start_inside_a_strong_singular_threat():
    # A rational threat (regularised near its centre) sitting on A.
    threat = RationalThreat(x_m=0.0, y_m=0.0, alpha=5.0, v=1.0, m=2.0, min_distance_m=0.1)
    other = RationalSmoothThreat(x_m=5.0, y_m=1.0, a=2.0, b=0.5, c=1.0, d=1.0, n=1)
    plan = plan_path(problem([threat, other], max_length_m=13.0), PlannerOptions(sweep_points=0))
    assert plan.terminal_miss_m < 1e-3
    assert math.isfinite(plan.line_integral) and plan.line_integral > 0.0
    # Leaving the threat straight away is right: the path first heads away from its centre.
    assert np.hypot(*plan.path_m[:, 5]) > np.hypot(*plan.path_m[:, 1])


def test_hundreds_of_threats():
    rng = np.random.default_rng(7)
    threats = [GaussianThreat(x_m=float(x), y_m=float(y), alpha=float(a), beta=float(w), gamma=float(w))
               for x, y, a, w in zip(rng.uniform(-2e3, 12e3, 300), rng.uniform(-5e3, 5e3, 300),
                                     rng.uniform(0.5e-3, 2e-3, 300), rng.uniform(1e-6, 4e-6, 300), strict=True)]
    plan = plan_path(problem(threats, goal=(10e3, 0.0), speeds=(15.0, 25.0), times=(0.0, 600.0)),
                     PlannerOptions(sweep_points=0))
    assert plan.terminal_miss_m < 1e-3
    straight = line_integral_of_polyline(plan.problem.threats, np.array([[0.0, 10e3], [0.0, 0.0]]), 2000)
    # The free optimum (H = 0) lies inside the range and detours well around the threats.
    assert plan.line_integral < 0.8 * straight
    assert plan.active_bound == ActiveBound.NONE
    assert abs(plan.multiplier_per_s) * plan.path_length_m < 1e-6 * plan.line_integral
    assert plan.candidates[0].line_integral <= plan.candidates[0].grid_line_integral


# --------------------------------------------------------------------------- rates near the range of a double


@pytest.mark.parametrize("factor", [1e-300, 1e160, 1e300])
def test_scaling_every_rate_leaves_the_path_unchanged(seed_plan, factor):
    """f -> k f scales ∫ f dl and the multiplier by k and keeps the optimum (issue 14: at k = 1e160
    and above, the λ bisection's sqrt(lo * hi) overflowed and the global stage raised AttributeError)."""
    seed = problem_from_scenario(load_scenario(EXAMPLES / "seed-example.toml"))
    scaled = ThreatField(tuple(RationalSmoothThreat(x_m=s.x_m, y_m=s.y_m, a=s.a * factor, b=s.b, c=s.c, d=s.d, n=s.n)
                               for s in seed.threats.sources))
    plan = plan_path(PlanningProblem(threats=scaled, start_m=seed.start_m, goal_m=seed.goal_m,
                                     speed_range_m_s=seed.speed_range_m_s, time_range_s=seed.time_range_s,
                                     max_length_m=seed.max_length_m))
    assert plan.path_m.shape == seed_plan.path_m.shape
    np.testing.assert_allclose(plan.path_m, seed_plan.path_m, rtol=0.0, atol=1e-9)
    assert plan.line_integral / factor == pytest.approx(seed_plan.line_integral, rel=1e-12)
    assert plan.multiplier_per_s / factor == pytest.approx(seed_plan.multiplier_per_s, rel=1e-9)


def test_grid_costs_that_overflow_raise_planning_error_not_attribute_error():
    """A bound that needs a multiplier whose edge weights overflow is a PlanningError naming it."""
    from gcsplan.planner.globalinit import build_grid_graph, length_constrained_grid_path, reachable_box

    field = ThreatField((RationalSmoothThreat(x_m=5.0, y_m=0.0, a=1e307, b=1.0, c=1.0, d=1.0, n=1),))
    a, b = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    graph = build_grid_graph(field, reachable_box(a, b, 30.0), 40)
    # Shorter than the straight line: no λ meets it, the bracket grows until the weights overflow.
    with pytest.raises(PlanningError, match=r"^planner: the grid search's path costs overflow a double at the length"
                                            r" multiplier .* the threat rates are too large$"):
        length_constrained_grid_path(graph, a, b, 9.0)


def test_a_path_on_the_bound_within_the_solvers_accuracy_flies_at_the_top_speed():
    # Issue 12: a polished path 6e-9 (relative) longer than V2*T2 (60000.00037 m against 60000 m, seen
    # planning bench/bench_viewshed.py's three threats with T2 = 2400 s) made fastest_speed raise
    # InfeasibleError (its tolerance 1e-12): it is the optimum at that bound and flies at V2.
    from dataclasses import replace

    from gcsplan.planner.solve import solved_length

    laws = [RationalSmoothThreat(x_m=sx, y_m=sy, a=2e-3, b=1.0, c=1 / 3000.0**2, d=1 / 3000.0**2, n=2.0)
            for sx, sy in ((-6000.0, -5000.0), (4000.0, 6000.0), (9000.0, -3000.0))]
    pr = problem(laws, start=(-15_000.0, -12_000.0), goal=(15_000.0, 12_000.0), speeds=(15.0, 25.0), times=(0.0, 2400.0),
                 area_m=(-20_000.0, 20_000.0, -20_000.0, 20_000.0))
    plan = plan_path(pr, PlannerOptions(sweep_points=0))
    assert plan.active_bound == ActiveBound.SPEED_TIME and plan.path_length_m <= 60_000.0 * (1 + 1e-9)
    chosen = plan.candidates[plan.chosen]
    over = 60_000.00037
    with pytest.raises(InfeasibleError, match=r"^vehicle\.flight_time_s: no admissible speed flies a path of 60000 m"):
        fastest_speed(pr, over)  # the raw length needs V > V2: what _assemble asked before
    again = replace(plan, candidates=(replace(chosen, path_length_m=over),), chosen=0).with_candidate(0)
    assert again.speed_m_s == 25.0 and again.path_length_m == over
    assert all(s.speed_m_s <= 25.0 for s in again.speed_risks)
    # Judged at the bound within the solvers' slack (1e-9 of the bound, 1e-6 |AB|), not beyond it.
    chord = pr.chord_m
    assert solved_length(over, 1.0, 60_000.0, chord) == 60_000.0
    assert solved_length(60_000.0 * (1 + 1e-9) + 1e-6 * chord, 1.0, 60_000.0, chord) == 60_000.0
    beyond = 60_000.0 * (1 + 1e-9) + 2e-6 * chord
    assert solved_length(beyond, 1.0, 60_000.0, chord) == beyond
    assert solved_length(59_999.0, 1.0, 60_000.0, chord) == 59_999.0
    with pytest.raises(InfeasibleError):
        replace(plan, candidates=(replace(chosen, path_length_m=beyond),), chosen=0).with_candidate(0)
