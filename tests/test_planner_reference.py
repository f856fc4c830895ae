"""The planner against an independent reference optimum (tests/reference_optimum.py).

The reference solves the same problem another way (a fine grid geodesic over 2^k forced
homotopy classes, then a dense fixed-length polyline optimised by an augmented Lagrangian);
gcsplan's chosen path must be within 0.1 % of it, with and without an active length bound.
The reference polyline is a real path, so its value bounds the optimum from above: gcsplan,
being exact up to the BVP tolerance, must not be worse than it by more than the tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcsplan.planner import ActiveBound, PlannerOptions, PlanningProblem, plan_path
from gcsplan.threats import GaussianThreat, RationalSmoothThreat, ThreatField

from reference_optimum import reference_optimum

SEED = ThreatField((
    RationalSmoothThreat(x_m=-1.3, y_m=-1.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
    RationalSmoothThreat(x_m=1.9, y_m=1.6, a=2.0, b=1.0, c=1.0, d=1.0, n=1),
    RationalSmoothThreat(x_m=0.4, y_m=0.1, a=1.0, b=1.0, c=1.0, d=1.0, n=1),
    RationalSmoothThreat(x_m=0.6, y_m=0.1, a=1.0, b=0.5, c=1.0, d=1.0, n=1),
))
A, B = np.array([-3.0, -4.0]), np.array([3.0, 3.0])


def problem(field, a, b, max_length_m, speeds=(2.0, 4.0)):
    return PlanningProblem(threats=field, start_m=a, goal_m=b, speed_range_m_s=speeds,
                           time_range_s=(0.0, math.inf), max_length_m=max_length_m)


def check(plan, ref):
    best = min(ref.extrapolated_line_integral, ref.line_integral)
    assert abs(plan.line_integral - best) <= 1e-3 * best
    # Never worse than a path the reference actually found (beyond the BVP tolerance).
    assert plan.line_integral <= ref.line_integral * (1.0 + 1e-6)
    assert plan.terminal_miss_m < 1e-3


@pytest.mark.parametrize("max_length", [12.0, 14.561, 20.0])
def test_seed_field_matches_the_reference_with_the_bound_active(max_length):
    plan = plan_path(problem(SEED, A, B, max_length), PlannerOptions(sweep_points=0))
    ref = reference_optimum(SEED, A, B, max_length)
    check(plan, ref)
    assert plan.active_bound == ActiveBound.MAX_LENGTH
    assert plan.path_length_m == pytest.approx(max_length, rel=1e-9)
    assert plan.multiplier_per_s == pytest.approx(ref.multiplier, rel=2e-2)


def test_seed_choice_is_below_every_value_of_the_seeds_table():
    # The seed's table (section III.E): 6.192 at Ṽ = 13.289 and 5.865 at 14.052 are its best.
    plan = plan_path(problem(SEED, A, B, 14.561), PlannerOptions(sweep_points=0))
    assert plan.line_integral < 5.865
    ref = reference_optimum(SEED, A, B, 14.561)
    assert abs(plan.line_integral - ref.extrapolated_line_integral) <= 1e-3 * ref.extrapolated_line_integral


def gaussian_field():
    # Compact threats on a uniform background rate (a gaussian too wide to vary over the
    # route): the free optimum is a detour of finite length inside the range.  Without the
    # background the far field is free of risk and the free optimum is not unique.
    return ThreatField((
        GaussianThreat(x_m=5e3, y_m=0.0, alpha=2e-4, beta=1e-14, gamma=1e-14),
        GaussianThreat(x_m=4e3, y_m=0.3e3, alpha=2e-3, beta=1 / (1.2e3) ** 2, gamma=1 / (1.2e3) ** 2),
        GaussianThreat(x_m=7e3, y_m=-1.5e3, alpha=1.5e-3, beta=1 / (1.0e3) ** 2, gamma=1 / (1.5e3) ** 2),
        GaussianThreat(x_m=2e3, y_m=-2e3, alpha=1e-3, beta=1 / (0.8e3) ** 2, gamma=1 / (0.8e3) ** 2),
    ))


def test_gaussian_field_free_optimum_inside_the_range():
    field = gaussian_field()
    a, b = np.array([0.0, 0.0]), np.array([10e3, 0.0])
    plan = plan_path(problem(field, a, b, 25e3, speeds=(15.0, 25.0)), PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, 25e3)
    check(plan, ref)
    assert plan.active_bound == ActiveBound.NONE
    assert ref.multiplier < 1e-9 and ref.length_m < 25e3 * (1 - 1e-3)
    assert plan.path_length_m == pytest.approx(ref.length_m, rel=2e-3)


def test_gaussian_field_with_a_tight_bound():
    field = gaussian_field()
    a, b = np.array([0.0, 0.0]), np.array([10e3, 0.0])
    plan = plan_path(problem(field, a, b, 10.6e3, speeds=(15.0, 25.0)), PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, 10.6e3)
    check(plan, ref)
    assert plan.active_bound == ActiveBound.MAX_LENGTH


def test_hundred_threats_over_20_km_with_a_length_bound():
    rng = np.random.default_rng(2024)
    n = 100
    xs, ys = rng.uniform(0.0, 20e3, n), rng.uniform(0.0, 20e3, n)
    threats = []
    for k in range(n):
        if k % 2:
            w = rng.uniform(0.6e3, 1.5e3)
            threats.append(GaussianThreat(x_m=float(xs[k]), y_m=float(ys[k]), alpha=float(rng.uniform(1e-3, 3e-3)),
                                          beta=1 / w**2, gamma=1 / w**2))
        else:
            r = rng.uniform(0.5e3, 1.2e3)
            threats.append(RationalSmoothThreat(x_m=float(xs[k]), y_m=float(ys[k]), a=float(rng.uniform(1e-3, 3e-3)),
                                                b=1.0, c=1 / r**2, d=1 / r**2, n=2))
    field = ThreatField(tuple(threats))
    a, b = np.array([1e3, 1e3]), np.array([19e3, 19e3])
    bound = 30e3
    plan = plan_path(problem(field, a, b, bound, speeds=(15.0, 25.0)), PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, bound)
    check(plan, ref)


def test_a_fine_field_of_300_small_threats_matches_the_reference():
    # Threats of 100-300 m across a 28 km route: the BVP extremals need more mesh than the limit
    # or end in a worse basin when continued to the bound; the polish check rescues the plan
    # (before it, every BVP failed here and the straight segment, 66 % worse, was chosen).
    rng = np.random.default_rng(1)
    threats = []
    for i in range(300):
        x, y = rng.uniform(0.0, 20e3, 2)
        r = rng.uniform(100.0, 300.0)
        if i % 2 == 0:
            threats.append(GaussianThreat(x_m=x, y_m=y, alpha=rng.uniform(0.5, 2.0), beta=r**-2, gamma=r**-2))
        else:
            threats.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.0, c=r**-2, d=r**-2, n=1))
    field = ThreatField(tuple(threats))
    a, b = np.array([1000.0, 1000.0]), np.array([19000.0, 19000.0])
    plan = plan_path(problem(field, a, b, 28e3, speeds=(15.0, 25.0)), PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, 28e3)
    check(plan, ref)
    assert plan.active_bound == ActiveBound.MAX_LENGTH
    assert plan.path_length_m == pytest.approx(28e3, rel=1e-6)


def bench_field(count, seed):
    """``random_threat_field(count, 20000, seed)`` of bench/fmm_baseline.py (the bench needs scikit-fmm)."""
    rng = np.random.default_rng(seed)
    threats = []
    for i in range(count):
        x, y = rng.uniform(0.0, 20000.0, 2)
        if i % 2 == 0:
            rx, ry = rng.uniform(300.0, 1500.0, 2)
            threats.append(GaussianThreat(x_m=x, y_m=y, alpha=rng.uniform(0.5, 2.0), beta=rx**-2, gamma=ry**-2))
        else:
            r = rng.uniform(200.0, 1000.0)
            threats.append(RationalSmoothThreat(x_m=x, y_m=y, a=rng.uniform(0.5, 2.0), b=1.0, c=r**-2, d=r**-2, n=1))
    return ThreatField(tuple(threats))


@pytest.mark.parametrize("seed", [1, 7])
def test_ten_threat_fields_of_the_bench_match_the_reference_to_1e_4(seed):
    # Seed 1: the optimum (1836.25 at the 30 km bound) lies in a class whose grid geodesics are all
    # too long at the λ the bracket jumps over; the three cut threats do not separate it, so only
    # the too-long grid path seeds it (globalinit._bracketed_grid_paths).  Before, the plan was the
    # 8 % worse class of 1983.7, free at 28.8 km.
    field = bench_field(10, seed)
    a, b = np.array([1000.0, 1000.0]), np.array([19000.0, 19000.0])
    plan = plan_path(problem(field, a, b, 30e3, speeds=(15.0, 25.0)), PlannerOptions(sweep_points=0))
    ref = reference_optimum(field, a, b, 30e3)
    best = min(ref.extrapolated_line_integral, ref.line_integral)
    assert abs(plan.line_integral - best) <= 1e-4 * best
    assert plan.line_integral <= ref.line_integral * (1.0 + 1e-6)
    if seed == 1:
        assert plan.active_bound == ActiveBound.MAX_LENGTH
        assert plan.line_integral == pytest.approx(1836.2523, rel=1e-6)
