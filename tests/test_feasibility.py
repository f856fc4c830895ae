"""The fastest flyable speed of a path and the single-limit changes that make it flyable, against closed forms.

The ramp: a straight path along x over terrain 0 m up to ``x0``, rising linearly by ``H`` over
``w`` metres, then level.  With clearance ``c`` and ceiling ``C`` above terrain the profile must
be at ``H + c`` where the ramp ends and at most ``C`` where it starts, so the climb gradient
needs ``g >= (H + c - C) / w``: the fastest flyable speed is ``V* = climb w / (H + c - C)``
(less the gradient margin), and at a speed ``V`` the ceiling must be raised (or the clearance
lowered) by ``H + c - C - climb w / V``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcsplan.feasibility import AltitudeLimits, LimitChange, fastest_flyable_speed, limit_changes
from gcsplan.terrain import FunctionTerrain
from gcsplan.trajectory import GRADIENT_MARGIN, ShortfallKind, path_stations

X0, W, H = 4000.0, 1000.0, 560.0
LIMITS = AltitudeLimits(clearance_m=60.0, ceiling_m=400.0, max_climb_m_s=4.0, max_descent_m_s=3.0)


def _ramp(x, y):
    return H * np.clip((np.asarray(x) - X0) / W, 0.0, 1.0) + 0.0 * np.asarray(y)


TERRAIN = FunctionTerrain(func=_ramp, extent_m=(-100.0, 10_100.0, -100.0, 100.0), name="ramp")
STATIONS = path_stations(np.array([[0.0, 10_000.0], [0.0, 0.0]]), TERRAIN)


def _v_star(limits: AltitudeLimits = LIMITS) -> float:
    return limits.max_climb_m_s * W * (1.0 - GRADIENT_MARGIN) / (H + limits.clearance_m - limits.ceiling_m)


def test_fastest_flyable_speed_is_the_closed_form():
    found = fastest_flyable_speed(STATIONS, LIMITS, 5.0, 25.0)
    assert found.speed_m_s == pytest.approx(_v_star(), abs=0.02)
    assert LIMITS.check(STATIONS, found.speed_m_s).ok
    assert not LIMITS.check(STATIONS, found.speed_m_s + 0.02).ok
    assert found.limiting is not None and found.limiting.kind is ShortfallKind.CLIMB
    # The ridge that holds the speed down is the top of the ramp, the worst point its foot.
    assert found.limiting.source_distance_m == pytest.approx(X0 + W, abs=3.0)
    assert found.limiting.distance_m == pytest.approx(X0, abs=3.0)


def test_a_flyable_top_speed_costs_one_envelope():
    found = fastest_flyable_speed(STATIONS, LIMITS, 5.0, 12.0)
    assert found.speed_m_s == 12.0 and found.limiting is None and found.evaluations == 1


def test_no_flyable_speed_in_range_reports_the_slowest():
    found = fastest_flyable_speed(STATIONS, LIMITS, 20.0, 25.0)
    assert found.speed_m_s is None and not found.flyable
    assert found.check.shortfall is not None
    expected = H + 60.0 - 400.0 - 4.0 * W * (1 - GRADIENT_MARGIN) / 20.0
    assert found.check.max_excess_m == pytest.approx(expected, abs=0.5)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(1.0, 40.0), st.floats(0.5, 1.0))
def test_flyability_is_monotone_in_speed(speed, fraction):
    if LIMITS.check(STATIONS, speed).ok:
        assert LIMITS.check(STATIONS, speed * fraction).ok


def test_limit_changes_are_minimal_and_each_works():
    changes = {c.key: c for c in limit_changes(STATIONS, LIMITS, 20.0, min_speed_m_s=20.0, max_time_s=1000.0,
                                               max_length_m=math.inf)}
    assert set(changes) == {"altitude.ceiling_m", "altitude.clearance_m", "vehicle.max_climb_m_s",
                            "vehicle.speed_m_s[0]"}
    gap = H + 60.0 - 400.0 - 4.0 * W * (1 - GRADIENT_MARGIN) / 20.0
    assert changes["altitude.ceiling_m"].value == pytest.approx(400.0 + gap, abs=0.25)
    assert changes["altitude.clearance_m"].value == pytest.approx(60.0 - gap, abs=0.25)
    assert changes["vehicle.max_climb_m_s"].value == pytest.approx(20.0 * (H + 60 - 400) / W, abs=0.15)
    assert changes["vehicle.speed_m_s[0]"].value == pytest.approx(_v_star(), abs=0.15)
    fields = {"altitude.ceiling_m": "ceiling_m", "altitude.clearance_m": "clearance_m",
              "vehicle.max_climb_m_s": "max_climb_m_s"}
    for key, change in changes.items():
        if key == "vehicle.speed_m_s[0]":
            assert LIMITS.check(STATIONS, change.value).ok
            assert not LIMITS.check(STATIONS, change.value + 0.2).ok
            continue
        step = 0.2 if change.relation == ">=" else -0.2
        from dataclasses import replace

        assert replace(LIMITS, **{fields[key]: change.value}).check(STATIONS, 20.0).ok, key
        assert not replace(LIMITS, **{fields[key]: change.value - step}).check(STATIONS, 20.0).ok, key


def test_a_slower_speed_is_not_suggested_when_it_breaks_the_flight_time():
    changes = limit_changes(STATIONS, LIMITS, 20.0, min_speed_m_s=20.0, max_time_s=500.0, max_length_m=math.inf)
    assert "vehicle.speed_m_s[0]" not in {c.key for c in changes}


def test_a_longer_flight_time_is_suggested_when_an_admissible_slower_speed_flies_it():
    # V1 = 5 m/s is below v* (flyable), but v* takes longer than T2 = 500 s: only T2 has to change.
    changes = {c.key: c for c in limit_changes(STATIONS, LIMITS, 20.0, min_speed_m_s=5.0, max_time_s=500.0,
                                               max_length_m=math.inf)}
    assert "vehicle.speed_m_s[0]" not in changes
    change = changes["vehicle.flight_time_s[1]"]
    v = fastest_flyable_speed(STATIONS, LIMITS, 0.1, 20.0).speed_m_s
    length_3d = LIMITS.check(STATIONS, math.floor(v * 10.0 + 1e-9) / 10.0).length_3d_m
    assert change.relation == ">=" and change.value > 500.0
    # 1 % margin over L / v at v rounded down to 0.1 m/s; v is v* of the ramp's closed form.
    assert change.value == pytest.approx(1.01 * length_3d / (math.floor(v * 10.0 + 1e-9) / 10.0), abs=0.1)
    assert change.value == pytest.approx(1.01 * 10_000.0 / _v_star(), rel=0.02)  # L3 a little over 10 km
    assert str(change) == f"vehicle.flight_time_s[1] >= {change.value:.1f}"


def test_no_change_for_a_flyable_path_and_the_text_of_one():
    assert limit_changes(STATIONS, LIMITS, 10.0, min_speed_m_s=5.0, max_time_s=math.inf, max_length_m=math.inf) == ()
    assert str(LimitChange(key="altitude.ceiling_m", relation=">=", value=411.04)) == "altitude.ceiling_m >= 411.0"


def test_speed_range_misuse_is_refused():
    with pytest.raises(ValueError, match=r"feasibility: speed range: expected finite 0 < low <= high, got \(5.0, 4.0\)"):
        fastest_flyable_speed(STATIONS, LIMITS, 5.0, 4.0)
