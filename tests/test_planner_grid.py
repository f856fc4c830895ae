"""The grid stage's length-constrained search (gcsplan.planner.globalinit): the λ it returns is the
least one whose geodesic meets the bound, found by crossing the cost lines of a bracket's paths."""

from __future__ import annotations

import numpy as np
import pytest

from gcsplan.planner.globalinit import (
    build_grid_graph,
    grid_shortest_path,
    length_constrained_grid_path,
    reachable_box,
)
from gcsplan.threats import RationalSmoothThreat, ThreatField

A, B = np.array([0.0, 0.0]), np.array([10.0, 0.0])


def _field() -> ThreatField:
    # Two threats either side of AB's middle: the free geodesic detours round them, a bound pulls it in.
    return ThreatField((RationalSmoothThreat(x_m=4.0, y_m=0.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
                        RationalSmoothThreat(x_m=6.5, y_m=-0.4, a=3.0, b=1.0, c=1.0, d=1.0, n=1)))


@pytest.mark.parametrize("bound_m", [10.4, 10.8, 11.2])
def test_the_multiplier_is_the_least_one_whose_geodesic_meets_the_bound(bound_m: float) -> None:
    graph = build_grid_graph(_field(), reachable_box(A, B, 13.0), 60)
    free = grid_shortest_path(graph, A, B, 0.0)
    assert free is not None and free.length_m > bound_m  # the bound binds
    found = length_constrained_grid_path(graph, A, B, bound_m, iterations=60)
    assert found is not None and found.length_m <= bound_m
    lam = found.multiplier_per_s
    assert lam > 0.0
    # A slightly smaller λ's geodesic is too long: no λ below it meets the bound.
    below = grid_shortest_path(graph, A, B, lam * (1.0 - 1e-9))
    assert below is not None and below.length_m > bound_m


def _searches_counted(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The multipliers of every grid search (one Dijkstra run each) from now on, in order."""
    from gcsplan.planner import globalinit

    runs: list[float] = []
    original = globalinit._Search.path_and_cost

    def counted(self: globalinit._Search, multiplier: float) -> tuple[object, float, float]:
        runs.append(multiplier)
        return original(self, multiplier)

    monkeypatch.setattr(globalinit._Search, "path_and_cost", counted)
    return runs


def test_the_search_stops_when_the_bracket_paths_are_neighbours(monkeypatch: pytest.MonkeyPatch) -> None:
    """With 60 steps allowed, the crossing of the bracket's cost lines ends the search far sooner
    (bisection would use all 60)."""

    graph = build_grid_graph(_field(), reachable_box(A, B, 13.0), 60)
    runs = _searches_counted(monkeypatch)
    found = length_constrained_grid_path(graph, A, B, 10.8, iterations=60)
    assert found is not None
    assert len(runs) < 30
    assert found.multiplier_per_s == runs[-1]


def test_few_steps_still_give_a_path_within_the_bound() -> None:
    graph = build_grid_graph(_field(), reachable_box(A, B, 13.0), 60)
    exact = length_constrained_grid_path(graph, A, B, 10.4, iterations=60)
    rough = length_constrained_grid_path(graph, A, B, 10.4, iterations=1)
    assert exact is not None and rough is not None
    assert rough.length_m <= 10.4
    assert rough.multiplier_per_s >= exact.multiplier_per_s * (1.0 - 1e-12)


def test_classes_dropped_for_their_cost_are_only_the_costly_ones() -> None:
    """``drop_above`` leaves out, after one search, only classes the planner would skip: the rest
    are the same paths."""
    from gcsplan.planner.globalinit import homotopy_grid_paths

    field = ThreatField((RationalSmoothThreat(x_m=3.0, y_m=0.2, a=30.0, b=1.0, c=0.2, d=1.0, n=1),
                         RationalSmoothThreat(x_m=5.0, y_m=-0.3, a=10.0, b=1.0, c=0.2, d=1.0, n=1),
                         RationalSmoothThreat(x_m=7.0, y_m=0.1, a=30.0, b=1.0, c=0.2, d=1.0, n=1)))
    centres = np.array([[3.0, 5.0, 7.0], [0.2, -0.3, 0.1]])
    graph = build_grid_graph(field, reachable_box(A, B, 12.0), 60)
    every = homotopy_grid_paths(graph, A, B, 11.0, centres)
    kept = homotopy_grid_paths(graph, A, B, 11.0, centres, drop_above=1.5)
    free = min(p.line_integral for p, _ in every)
    assert len(kept) < len(every)  # the case drops some
    cheap = [(sig, p.line_integral, p.length_m) for p, sig in every if p.line_integral <= 1.5 * free]
    assert [(sig, p.line_integral, p.length_m) for p, sig in kept if p.line_integral <= 1.5 * free] == cheap


def test_a_search_gives_up_once_a_too_long_geodesic_costs_more_than_the_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The geodesic's line integral grows with λ, so a too-long path above ``give_up_above`` proves the
    bounded one is above it too: the search may stop there; it never drops a class below the limit
    and otherwise returns the path it finds without one."""
    from gcsplan.planner import globalinit

    graph = build_grid_graph(_field(), reachable_box(A, B, 13.0), 60)
    full, _over = globalinit._bracketed_grid_paths(graph, A, B, 10.4, None, 60, None)
    free = grid_shortest_path(graph, A, B, 0.0)
    assert full is not None and free is not None and free.line_integral < full.line_integral
    runs = _searches_counted(monkeypatch)
    globalinit._bracketed_grid_paths(graph, A, B, 10.4, None, 60, None)
    every = len(runs)
    outcomes = []
    for frac in np.linspace(0.0, 1.2, 13):
        limit = free.line_integral + frac * (full.line_integral - free.line_integral)
        runs.clear()
        got, _ = globalinit._bracketed_grid_paths(graph, A, B, 10.4, None, 60, None, give_up_above=limit)
        if got is None:
            assert full.line_integral > limit  # only a class above the limit is dropped
        else:  # else the search ran as without a limit
            assert np.array_equal(got.path_m, full.path_m) and got.multiplier_per_s == full.multiplier_per_s
        outcomes.append((got is None, len(runs)))
    assert any(gave_up and n < every for gave_up, n in outcomes[1:])  # a limit above λ = 0's stopped early
