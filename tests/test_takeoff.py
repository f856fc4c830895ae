"""The home and the takeoff climb-out over the terrain, against planes whose answer is known."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gcsplan.mission.takeoff import HOME_TOLERANCE_M, check_takeoff
from gcsplan.terrain import FunctionTerrain


def _slope(slope: float) -> FunctionTerrain:
    """A plane rising ``slope`` metres per metre to the east, 500 m AMSL at the origin."""
    return FunctionTerrain(func=lambda x, y: 500.0 + slope * np.asarray(x) + 0.0 * np.asarray(y),
                           extent_m=(-5000.0, 5000.0, -5000.0, 5000.0), name="slope")


def test_home_below_the_terrain_is_refused_and_on_it_accepted():
    flat = _slope(0.0)
    ok = check_takeoff(flat, (0.0, 0.0), home_amsl_m=500.0 - HOME_TOLERANCE_M, takeoff_alt_m=30.0,
                       climb_gradient=0.2)
    assert ok.home_ok and ok.climb_ok and ok.ok
    low = check_takeoff(flat, (0.0, 0.0), home_amsl_m=450.0, takeoff_alt_m=30.0, climb_gradient=0.2)
    assert not low.home_ok and not low.ok
    assert low.home_reason == ("the home at 450.0 m AMSL lies 50.0 m below the terrain at the start (500.0 m AMSL);"
                               " give the home's true altitude, at least 499.5 m")


def test_the_climb_out_clears_a_slope_gentler_than_the_climb_gradient():
    check = check_takeoff(_slope(0.1), (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0, climb_gradient=0.16)
    assert check.climb_ok and check.radius_m == pytest.approx(250.0)
    # Uphill the cone gains 0.06 m per metre on the terrain: it is closest at the first samples.
    assert check.worst_xy_m[0] > 0.0 and check.worst_distance_m < 20.0
    assert check.min_height_m == pytest.approx(0.06 * check.worst_distance_m, rel=1e-3)


def test_a_slope_steeper_than_the_climb_gradient_is_refused_with_fixes_that_work():
    terrain = _slope(0.25)
    check = check_takeoff(terrain, (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0, climb_gradient=0.16)
    assert not check.climb_ok and check.home_ok
    assert check.worst_xy_m[0] > 0.0  # uphill
    assert check.min_height_m == pytest.approx(-(0.25 - 0.16) * 250.0, abs=0.5)
    assert check.min_climb_gradient == pytest.approx(0.25, rel=1e-6)
    steeper = check_takeoff(terrain, (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0,
                            climb_gradient=check.min_climb_gradient)
    assert steeper.climb_ok
    # On a plane the cone meets the terrain at the first ring whatever the altitude: no lower takeoff helps.
    assert check.max_takeoff_alt_m is None
    assert "mission.takeoff_alt_m" not in check.climb_reason("(x)", 0.16, 25.0)
    assert "vehicle.max_climb_m_s >= 6.3" in check.climb_reason("(x)", 0.16, 25.0)


def test_a_lower_takeoff_ends_before_a_distant_hill():
    hill = FunctionTerrain(func=lambda x, y: 500.0 + np.where(np.hypot(x, y) > 200.0, 100.0, 0.0),
                           extent_m=(-5000.0, 5000.0, -5000.0, 5000.0), name="hill")
    check = check_takeoff(hill, (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0, climb_gradient=0.16)
    assert not check.climb_ok
    # The climb-out must end before 200 m (to within the 15 m spacing of the samples).
    assert check.max_takeoff_alt_m is not None and 0.16 * 185.0 < check.max_takeoff_alt_m < 0.16 * 215.0
    lower = check_takeoff(hill, (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=check.max_takeoff_alt_m,
                          climb_gradient=0.16)
    assert lower.climb_ok


def test_a_vertical_takeoff_judges_the_home_only():
    check = check_takeoff(_slope(1.0), (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0, climb_gradient=None)
    assert check.ok and check.radius_m == 0.0


def test_misuse_is_refused():
    with pytest.raises(ValueError, match=re.escape("takeoff: takeoff_alt_m: must be > 0, got 0.0")):
        check_takeoff(_slope(0.0), (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=0.0, climb_gradient=0.1)


def test_a_climb_gradient_near_zero_is_judged_within_the_terrain_not_beyond():
    # 1e-154 m/s of climb: the cone's radius is astronomical; the rings stop where the data stop
    # (they were built out to it: "Maximum allowed size exceeded"), and the message prints it.
    terrain = _slope(0.1)
    check = check_takeoff(terrain, (0.0, 0.0), home_amsl_m=500.0, takeoff_alt_m=40.0, climb_gradient=1e-156)
    assert not check.climb_ok
    assert check.radius_m == pytest.approx(4e157)
    assert "4e+157 m from home in any direction" in check.climb_reason("(x)", 1e-156, 25.0)
