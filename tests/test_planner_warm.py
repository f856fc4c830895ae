"""The warm re-plan (``plan_path(..., warm=previous)``) against a full re-plan of the same problem.

The pipeline's 3D-length loop tightens the 2D length bound by a fraction of a per cent and plans
again; the warm start continues the previous plan's candidates to the new bound.  It must find
the full re-plan's optimum (to 1e-6 relative), fall back to a full plan where it does not apply,
and say which it did (``warm_started``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gcsplan.planner import ActiveBound, PlannerOptions, PlanningProblem, plan_path

from test_planner_area import hundred_threats
from test_planner_reference import SEED, A, B

OPTS = PlannerOptions(sweep_points=0)


def seed_problem(max_length_m=14.561):
    return PlanningProblem(threats=SEED, start_m=A, goal_m=B, speed_range_m_s=(2.0, 4.0),
                           time_range_s=(0.0, math.inf), max_length_m=max_length_m)


def hundred_problem(**kw):
    return PlanningProblem(threats=hundred_threats(), start_m=np.array([1000.0, 1000.0]),
                           goal_m=np.array([19000.0, 19000.0]), speed_range_m_s=(15.0, 25.0),
                           time_range_s=(0.0, math.inf), **kw)


def check_same_optimum(first, fraction):
    tighter = replace(first.problem, max_length_m=first.path_length_m * fraction)
    full = plan_path(tighter, OPTS)
    warm = plan_path(tighter, OPTS, warm=first)
    assert warm.warm_started and not full.warm_started
    assert warm.line_integral == pytest.approx(full.line_integral, rel=1e-6)
    assert warm.path_length_m == pytest.approx(full.path_length_m, rel=1e-6)
    assert warm.path_length_m <= tighter.max_length_m * (1.0 + 1e-9)
    assert warm.active_bound == full.active_bound
    # The chosen path's polyline carries its reported value (as a full plan's does).
    from gcsplan.planner import line_integral_of_polyline
    assert line_integral_of_polyline(tighter.threats, warm.path_m) == pytest.approx(warm.line_integral, rel=1e-4)
    assert np.allclose(warm.path_m[:, 0], tighter.start_m) and np.allclose(warm.path_m[:, -1], tighter.goal_m,
                                                                            atol=1e-3)
    return warm, full


@pytest.mark.parametrize("fraction", [0.9999, 0.997])
def test_seed_example_warm_replan_equals_the_full_replan(fraction):
    first = plan_path(seed_problem(), OPTS)
    assert first.active_bound == ActiveBound.MAX_LENGTH
    warm, _full = check_same_optimum(first, fraction)
    assert warm.active_bound == ActiveBound.MAX_LENGTH
    # Tighter bound, higher cost: the multiplier H of (19) is the slope.
    assert warm.line_integral > first.line_integral


def test_hundred_threats_with_a_length_bound_warm_replan_equals_the_full_replan():
    first = plan_path(hundred_problem(max_length_m=30e3), OPTS)
    warm, _full = check_same_optimum(first, 0.998)
    assert warm.active_bound == ActiveBound.MAX_LENGTH
    # Candidates short enough for the new bound are kept as they were (still their classes' best);
    # those at the old bound are continued to the new one, so every candidate is admissible.
    bound = warm.problem.max_length_m
    short = [c for c in first.candidates if c.path_length_m <= bound]
    assert short  # this field has classes whose optimum is shorter than 30 km
    for c in short:
        assert any(k.line_integral == c.line_integral and k.path_length_m == c.path_length_m for k in warm.candidates)
    assert len(warm.candidates) == len(first.candidates)
    assert all(c.path_length_m <= bound * (1 + 1e-9) for c in warm.candidates)
    assert [c.index for c in warm.candidates] == list(range(len(warm.candidates)))
    values = [c.line_integral for c in warm.candidates]
    assert values == sorted(values) and warm.line_integral == values[0]


def test_hundred_threats_held_by_the_area_warm_replan_equals_the_full_replan():
    # The chosen path is a polished polyline along the area's edge: continued by the polish.
    first = plan_path(hundred_problem(area_m=(0.0, 20000.0, 0.0, 20000.0)), OPTS)
    assert first.active_bound == ActiveBound.AREA
    check_same_optimum(first, 0.999)


@pytest.mark.parametrize("change", [
    {"max_length_m": 14.561 * 0.95},              # shortens the path by 5 %: beyond the warm start's reach
    {"max_length_m": 15.0},                       # looser than before
    {"start_m": np.array([-3.0, -4.1])},          # another problem
])
def test_a_warm_plan_that_does_not_apply_is_a_full_plan(change):
    first = plan_path(seed_problem(), OPTS)
    other = replace(first.problem, **change)
    got = plan_path(other, OPTS, warm=first)
    assert not got.warm_started
    assert got.line_integral == plan_path(other, OPTS).line_integral


def test_the_warm_optimum_does_not_depend_on_the_sweep():
    swept, plain = PlannerOptions(sweep_points=4), OPTS
    first_s, first_p = plan_path(seed_problem(), swept), plan_path(seed_problem(), plain)
    bound = first_p.path_length_m * 0.999
    got_s = plan_path(seed_problem(bound), swept, warm=first_s)
    got_p = plan_path(seed_problem(bound), plain, warm=first_p)
    assert got_s.warm_started and got_p.warm_started
    assert got_s.line_integral == got_p.line_integral
    assert np.array_equal(got_s.path_m, got_p.path_m)
    # Every sample lies in the new range and names a candidate of the new plan.
    assert len(got_s.sweep) > len(got_s.candidates)  # the previous table, cut to the new range
    assert all(s.specified_speed_m <= bound * (1 + 1e-9) for s in got_s.sweep)
    assert all(0 <= s.candidate < len(got_s.candidates) for s in got_s.sweep)


def test_warm_must_be_a_plan():
    with pytest.raises(TypeError, match="warm: expected PathPlan"):
        plan_path(seed_problem(), OPTS, warm="previous")
