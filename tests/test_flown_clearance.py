"""Missions placed for the autopilot's altitude control (gcsplan.flown_clearance, pipeline step 6), no SITL.

What the SITL flies is checked in tests/test_flown_sitl.py; here: the prediction on the demo as
planned without the model falls short (the problem is real in the model), the plan placed for it
keeps the clearance plus the margin in the prediction, its legs still pass the validator, small
descents keep the clearance at their end altitude, and the takeoff note.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import gcsplan
from gcsplan.altitude_response import arduplane_response
from gcsplan.autopilot_limits import limits_from_parm_file
from gcsplan.flown_clearance import (
    PREDICTION_MARGIN_M,
    mission_route,
    predict_flown_clearance,
    takeoff_note,
)
from gcsplan.mission.validate import validate_mission
from gcsplan.pipeline import plan_mission
from gcsplan.planner import PlannerOptions

DEMO = Path(gcsplan.__file__).parent / "data" / "demo.toml"
PARM = """# the SITL's plane.parm values the model reads
TECS_CLMB_MAX 5
TECS_SINK_MAX 5
TECS_HDEM_TCONST 3
ALT_SLOPE_MIN 15
WP_RADIUS 50
"""


@pytest.fixture(scope="module")
def response(tmp_path_factory):
    path = tmp_path_factory.mktemp("parm") / "plane.parm"
    path.write_text(PARM)
    return arduplane_response(limits_from_parm_file(path))


@pytest.fixture(scope="module")
def demo():
    return gcsplan.load_scenario(DEMO)


@pytest.fixture(scope="module")
def plans(demo, response):
    options = PlannerOptions(sweep_points=0)
    return (plan_mission(demo, planner_options=options),
            plan_mission(demo, planner_options=options, altitude_response=response))


def test_the_model_sees_the_demo_as_planned_fly_under_its_clearance(demo, plans, response):
    plain, _ = plans
    predicted = predict_flown_clearance(plain.built.mission, demo, response, plain.trajectory.speed_m_s)
    # The legs keep 60 m; the autopilot, climbing behind its target, does not (SITL flew 48 m).
    assert plain.built.simplification.min_leg_clearance_m >= demo.altitude.clearance_m - 1e-6
    assert predicted.minimum_m < demo.altitude.clearance_m - 8.0
    assert plain.flown is None


def test_the_plan_for_the_autopilot_keeps_the_clearance_in_the_prediction(demo, plans, response):
    _, held = plans
    assert held.flown is not None
    again = predict_flown_clearance(held.built.mission, demo, response, held.trajectory.speed_m_s)
    assert again.minimum_m == pytest.approx(held.flown.minimum_m, abs=1e-9)
    assert again.minimum_m >= demo.altitude.clearance_m + PREDICTION_MARGIN_M - 0.25
    assert again.fraction_below == 0.0
    assert any("climbs placed earlier" in n for n in held.notes)


def test_the_placed_mission_still_passes_the_validator_and_the_limits(demo, plans):
    plain, held = plans
    assert validate_mission(held.built.mission, demo) == ()
    assert held.trajectory.length_3d_m <= demo.max_length_m * (1 + 1e-6)
    assert held.trajectory.flight_time_s <= demo.vehicle.flight_time_max_s
    # The same 2D path problem, flown at the same speed: only the altitudes moved, and only up
    # (the raised floor is the clearance plus the margin, plus the lead before climbs).
    assert held.trajectory.speed_m_s == pytest.approx(plain.trajectory.speed_m_s, rel=1e-9)
    clear = held.trajectory.clearance_above_terrain_m
    assert clear.min() >= demo.altitude.clearance_m + PREDICTION_MARGIN_M - 1e-6


def test_small_descents_keep_the_clearance_at_their_end_altitude(demo, plans, response):
    _, held = plans
    xy, z, _ = mission_route(held.built.mission, demo)
    small = 0
    for k in range(1, z.size):
        drop = z[k - 1] - z[k]
        if 0.0 < drop < response.glide_slope_min_m:
            small += 1
            t = np.linspace(0.0, 1.0, 200)
            pts = xy[:, k - 1:k] + t * (xy[:, k:k + 1] - xy[:, k - 1:k])
            ground = np.asarray(demo.terrain.height_m(pts))
            assert z[k] - ground.max() >= demo.altitude.clearance_m - 0.05, f"leg to route position {k}"
    assert small > 0  # the demo has such legs: the check ran


def test_takeoff_note_names_the_takeoff_altitude_that_avoids_it(demo, plans):
    _, held = plans
    assert takeoff_note(held.built.mission, demo) is None  # the demo takes off to its clearance
    low = dataclasses.replace(demo, mission=dataclasses.replace(demo.mission, takeoff_alt_m=40.0))
    mission = dataclasses.replace(held.built.mission)
    items = list(mission.items)
    takeoff = next(i for i, it in enumerate(items) if it.command == 22)
    items[takeoff] = dataclasses.replace(items[takeoff], z_m=40.0)
    note = takeoff_note(dataclasses.replace(mission, items=tuple(items)), low)
    assert note is not None and note.startswith("mission.takeoff_alt_m: the takeoff ends 40 m above home")
    need = float(note.rsplit(">= ", 1)[1].split()[0])
    xy, _, _ = mission_route(held.built.mission, demo)
    ground = float(np.asarray(demo.terrain.height_m(xy[:, :1])).reshape(-1)[0])
    assert need == pytest.approx(ground + 60.0 - held.built.mission.home_amsl_m, abs=0.1)
    assert math.isfinite(need)


FLAT_LOW_TAKEOFF = """
name = "flat, low takeoff"
[frame]
origin = { lat = 36.4, lon = -84.5 }
units = "m"
[route]
start = { x = 0.0, y = 0.0 }
goal = { x = 6000.0, y = 2000.0 }
[[threats]]
model = "gaussian"
at = { x = 3000.0, y = 800.0 }
alpha = 1.0
beta = 1e-6
gamma = 1e-6
[vehicle]
speed_m_s = [15.0, 25.0]
max_climb_m_s = 5.0
max_descent_m_s = 4.0
[terrain]
source = "flat"
elevation_m = 300.0
[altitude]
clearance_m = 100.0
ceiling_m = 400.0
frame = "relative"
[mission]
autopilot = "ardupilot"
tolerance_m = 10.0
takeoff_alt_m = 40.0
end = "rtl"
"""


def test_a_low_takeoff_over_flat_ground_is_not_raised_round_after_round(tmp_path, response):
    # The climb from a 40 m takeoff to the 102.5 m legs ends where the flight has caught up with its
    # target; it must not count as a shortfall there (raising the target only moves the catch-up):
    # the flight past it keeps the clearance plus the margin, and the mission is built once.
    path = tmp_path / "flat.toml"
    path.write_text(FLAT_LOW_TAKEOFF)
    sc = gcsplan.load_scenario(path)
    held = plan_mission(sc, planner_options=PlannerOptions(sweep_points=0), altitude_response=response)
    assert held.flown is not None
    assert held.flown.minimum_m >= sc.altitude.clearance_m + PREDICTION_MARGIN_M - 0.25
    assert [name for name, _ in held.timings_s].count("mission") == 1
    assert not any("round(s)" in n for n in held.notes)
    assert any(n.startswith("mission.takeoff_alt_m: the takeoff ends 40 m above home") for n in held.notes)


def test_a_raise_that_does_not_lift_the_flight_stops_and_keeps_the_lower_plan(demo, plans, response):
    # A lift that ignores the raised floor: the first round cannot lift the predicted flight, so the
    # step stops there (not after max_rounds builds) and keeps the plan it had, with a note.
    from gcsplan.flown_clearance import keep_flown_clearance
    from gcsplan.mission.build import mission_from_scenario
    from gcsplan.trajectory import lift_stations, path_stations

    plain, _ = plans
    speed = plain.trajectory.speed_m_s
    stations = path_stations(plain.plan.path_m, demo.terrain)
    builds = []

    def lift(_st):
        return lift_stations(stations, speed_m_s=speed, clearance_m=demo.altitude.clearance_m,
                             ceiling_m=demo.altitude.ceiling_m, max_climb_m_s=demo.vehicle.max_climb_m_s,
                             max_descent_m_s=demo.vehicle.max_descent_m_s, threats=demo.threats)

    def build(traj):
        builds.append(traj)
        return mission_from_scenario(traj, demo)

    traj, _, predicted, notes = keep_flown_clearance(stations, lift, build, demo, response, speed)
    assert len(builds) == 2
    assert traj is builds[0]
    assert predicted.minimum_m < demo.altitude.clearance_m
    assert notes[-1].endswith("raising the plan there does not lift the predicted flight (after 0 round(s) that did)")
