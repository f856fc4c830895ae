"""Missions placed for ArduPlane's altitude control keep the clearance when the real ArduPlane SITL flies them.

Issue 17's acceptance, as a test: over the demo and a rugged DEM, the mission planned with the
model of the autopilot (read from the SITL's own parameter file) is rehearsed in ArduPlane SITL
(speed-up 10): every waypoint is reached, the flown clearance past the first waypoint stays at or
above 95 % of the requested one, and the flown altitude stays within 10 m of the altitude the plan
predicts.  Runs only when ``GCSPLAN_SITL_BINARY`` names an ArduPlane SITL (``.ci/run`` sets it
from ../shared/sitl/arduplane, with ``GCSPLAN_SITL_DEFAULTS`` its plane.parm).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

import gcsplan
from gcsplan.altitude_response import arduplane_response
from gcsplan.autopilot_limits import limits_from_parm_file
from gcsplan.pipeline import plan_mission
from gcsplan.planner import PlannerOptions
from gcsplan.rehearsal import rehearse_mission
from gcsplan.scenario import parse_scenario
from sitl_fixtures.ardupilot_sitl import sitl_binary

from rugged_terrain import scenario_text, write_dem

BINARY = sitl_binary()
DEFAULTS = os.environ.get("GCSPLAN_SITL_DEFAULTS") or None
pytestmark = pytest.mark.skipif(BINARY is None, reason="GCSPLAN_SITL_BINARY is not set (path of an ArduPilot SITL "
                                                        "binary; .ci/run sets it when ../shared/sitl/arduplane exists)")
DEMO = Path(gcsplan.__file__).parent / "data" / "demo.toml"


def _flight(scenario: gcsplan.Scenario):
    if BINARY is None:
        pytest.skip("GCSPLAN_SITL_BINARY is not set")
    limits = limits_from_parm_file(DEFAULTS) if DEFAULTS else None
    planned = plan_mission(scenario, planner_options=PlannerOptions(sweep_points=0),
                           altitude_response=arduplane_response(limits))
    result = rehearse_mission(planned.built.mission, scenario, sitl=BINARY, defaults=DEFAULTS, speedup=10.0)
    return planned, result


@pytest.fixture(scope="module")
def demo_flight():
    return _flight(gcsplan.load_scenario(DEMO))


@pytest.fixture(scope="module")
def rugged_flight(tmp_path_factory):
    base = tmp_path_factory.mktemp("rugged")
    write_dem(base / "dem3.asc", 3)
    angle, r = 1.4, 6.0
    text = scenario_text("dem3.asc", start=(-r * math.cos(angle), -r * math.sin(angle)),
                         goal=(r * math.cos(angle), r * math.sin(angle)), speed=(18.0, 25.0), climb=4.0, descent=3.0,
                         clearance=60.0, ceiling=400.0, time_max=1600.0, threats=((0.5, 0.5, 0.001),),
                         max_length_km=16.0, takeoff_alt=60.0)
    return _flight(parse_scenario(text, source="rugged3.toml", base_dir=base))


def _accept(planned, result) -> None:
    sc = planned.scenario
    assert result.all_reached, f"reached {result.reached} of {result.waypoints}"
    assert result.minimum is not None
    assert result.minimum.clearance_m >= 0.95 * sc.altitude.clearance_m, result.summary()["minimum_clearance"]
    gap = result.from_prediction_m[np.isfinite(result.from_prediction_m)]
    assert gap.size > 0.9 * result.past_first_waypoint.sum()
    assert np.abs(gap).max() <= 10.0, result.summary()["from_prediction_m"]
    # The plan itself predicted at least the requested clearance.
    assert planned.flown is not None and planned.flown.minimum_m >= sc.altitude.clearance_m


def test_the_demo_keeps_its_clearance_as_flown(demo_flight):
    _accept(*demo_flight)


def test_a_rugged_dem_keeps_its_clearance_as_flown(rugged_flight):
    planned, result = rugged_flight
    relief = float(np.nanmax(result.terrain_m) - np.nanmin(result.terrain_m))
    assert relief > 500.0  # rugged: the route crosses ridges
    _accept(planned, result)


def test_a_600_s_mission_rehearses_in_under_two_minutes(demo_flight):
    _, result = demo_flight
    assert result.flight_time_s > 500.0
    assert result.wall_time_s < 120.0 * result.flight_time_s / 600.0 + 10.0
