"""Mission validation: a table of bad missions with their exact messages, terrain along legs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcsplan.mission.build import build_mission
from gcsplan.mission.formats import qgc_plan, waypoints
from gcsplan.mission.items import MavCmd, Mission, MissionItem, home_item
from gcsplan.mission.validate import DEFAULT_CAPACITY, Violation, format_violations, validate_mission
from gcsplan.scenario import AltitudeFrame, Autopilot
from gcsplan.terrain import FlatTerrain

from mission_samples import (
    FRAME,
    NAN,
    ardupilot_mission,
    grid_terrain,
    hill_heights,
    px4_mission,
    ridge_heights,
    scenario,
    small_mission,
    terrain_following_track,
)


def _item(mission: Mission, index: int, **changes) -> Mission:
    items = list(mission.items)
    items[index] = dataclasses.replace(items[index], **changes)
    return dataclasses.replace(mission, items=tuple(items))


def _report(mission: Mission, sc=None) -> list[str]:
    return format_violations(validate_mission(mission, sc), "m.waypoints").splitlines()


@pytest.mark.parametrize("make", [small_mission, ardupilot_mission, px4_mission], ids=["small", "ardupilot", "px4"])
def test_sample_missions_are_clean(make):
    assert validate_mission(make()) == ()


def _capacity(mission: Mission, n: int) -> Mission:
    first = 1 if mission.has_home_item else 0
    extra = tuple(
        MissionItem(seq=first + k, frame=3, command=16, current=1 if (k == 0 and first == 0) else 0, lat_deg=36.6, lon_deg=-84.2, z_m=50.0)
        for k in range(n - first)
    )
    return dataclasses.replace(mission, items=mission.items[:first] + extra)


BAD_MISSIONS = [
    # positions
    ("lat-range", small_mission, lambda m: _item(m, 3, lat_deg=91.0), ["m.waypoints: item 3: lat_deg: must be within [-90, 90] degrees, got 91.0"]),
    ("lon-range", small_mission, lambda m: _item(m, 3, lon_deg=-180.5),
     ["m.waypoints: item 3: lon_deg: must be within [-180, 180] degrees, got -180.5"]),
    ("lat-nan", small_mission, lambda m: _item(m, 3, lat_deg=NAN), ["m.waypoints: item 3: lat_deg: not a number (NaN)"]),
    ("alt-nan", small_mission, lambda m: _item(m, 3, z_m=NAN), ["m.waypoints: item 3: z_m: must be finite, got nan"]),
    # frames and commands
    ("frame-unknown", small_mission, lambda m: _item(m, 3, frame=99), ["m.waypoints: item 3: frame: unknown MAV_FRAME 99"]),
    ("frame-local", small_mission, lambda m: _item(m, 3, frame=1),
     ["m.waypoints: item 3: frame: MAV_CMD 16 (NAV_WAYPOINT) has a position and needs MAV_FRAME 0, 3 or 10, got 1 (LOCAL_NED)"]),
    ("command-ardupilot", small_mission, lambda m: _item(m, 2, command=4501),
     ["m.waypoints: item 2: command: MAV_CMD 4501 (CONDITION_GATE) is not supported by ArduPilot"]),
    ("command-unknown", small_mission, lambda m: _item(m, 2, command=31337),
     ["m.waypoints: item 2: command: MAV_CMD 31337 is not supported by ArduPilot"]),
    ("px4-terrain", px4_mission, lambda m: _item(m, 2, frame=10),
     ["m.waypoints: item 2: frame: PX4 does not support MAV_FRAME 10 (GLOBAL_TERRAIN_ALT)"]),
    ("px4-terrain-int", px4_mission, lambda m: _item(m, 2, frame=11),
     ["m.waypoints: item 2: frame: PX4 does not support MAV_FRAME 11 (GLOBAL_TERRAIN_ALT_INT)"]),
    ("px4-speed-frame", px4_mission, lambda m: _item(m, 1, frame=3),
     ["m.waypoints: item 1: frame: PX4 needs MAV_FRAME 2 (MISSION) for MAV_CMD 178 (DO_CHANGE_SPEED), got 3 (GLOBAL_RELATIVE_ALT)"]),
    ("px4-waypoint-frame", px4_mission, lambda m: _item(m, 2, frame=2),
     ["m.waypoints: item 2: frame: PX4 needs MAV_FRAME 0 or 3 for MAV_CMD 16 (NAV_WAYPOINT), got 2 (MISSION)"]),
    ("px4-loiter-turns", px4_mission, lambda m: _item(m, 2, command=18),
     ["m.waypoints: item 2: command: MAV_CMD 18 (NAV_LOITER_TURNS) is not supported by PX4"]),
    ("px4-local-frame", px4_mission, lambda m: _item(m, 1, frame=1), ["m.waypoints: item 1: frame: PX4 does not support MAV_FRAME 1 (LOCAL_NED)"]),
    # sequence, current, capacity
    ("seq-duplicate", small_mission, lambda m: _item(m, 3, seq=2),
     ["m.waypoints: seq: missing seq 3", "m.waypoints: item 3: seq: duplicate seq 2 (item 2 has it too)"]),
    ("seq-gap", small_mission, lambda m: _item(m, 3, seq=7), ["m.waypoints: seq: missing seq 3", "m.waypoints: item 3: seq: expected 3, got 7"]),
    ("no-current", small_mission, lambda m: _item(m, 0, current=0), []),
    ("two-current", small_mission, lambda m: _item(m, 3, current=1), ["m.waypoints: current: 2 items are current (items 0, 3); at most one may be"]),
    ("current-2", small_mission, lambda m: _item(_item(m, 0, current=0), 1, current=2),
     ["m.waypoints: item 1: current: must be 0 or 1, got 2"]),
    ("autocontinue", small_mission, lambda m: _item(m, 3, autocontinue=5), ["m.waypoints: item 3: autocontinue: must be 0 or 1, got 5"]),
    ("mission-type", small_mission, lambda m: _item(m, 3, mission_type=2), ["m.waypoints: item 3: mission_type: expected 0, got 2"]),
    ("capacity-ardupilot", small_mission, lambda m: _capacity(m, 701),
     ["m.waypoints: items: 701 items exceed the capacity of 700 (ArduPilot default)"]),
    ("capacity-px4", px4_mission, lambda m: _capacity(m, 501), ["m.waypoints: items: 501 items exceed the capacity of 500 (PX4 default)"]),
    # parameters
    ("param-inf", small_mission, lambda m: _item(m, 3, param1=math.inf), ["m.waypoints: item 3: param1: must be finite or NaN, got inf"]),
    ("param-nan-ardupilot", small_mission, lambda m: _item(m, 2, param3=NAN),
     ["m.waypoints: item 2: param3: ArduPilot rejects NaN in param3 of MAV_CMD 178 (DO_CHANGE_SPEED)"]),
    ("speed-zero", small_mission, lambda m: _item(m, 2, param2=0.0),
     ["m.waypoints: item 2: param2: speed must be > 0 m/s (or -1 no change, -2 default), got 0.0"]),
    ("speed-type", small_mission, lambda m: _item(m, 2, param1=5.0),
     ["m.waypoints: item 2: param1: speed type must be 0 (airspeed), 1 (ground speed), 2 (climb) or 3 (descent), got 5.0"]),
    ("jump-target", ardupilot_mission, lambda m: _item(m, 7, param1=42.0),
     ["m.waypoints: item 7: param1: DO_JUMP target 42.0 is not an item of the mission (0..8)"]),
    # ArduPilot's home
    ("home-command", small_mission, lambda m: _item(m, 0, command=22),
     ["m.waypoints: item 0: command: ArduPilot's item 0 is the home position and must be 16 (NAV_WAYPOINT), got 22 (NAV_TAKEOFF)"]),
    ("home-position", small_mission, lambda m: dataclasses.replace(m, home_lat_deg=36.6),
     ["m.waypoints: item 0: home: item 0 at (36.5912345, -84.2512345) differs from the mission's home (36.6000000, -84.2512345)"]),
    ("home-altitude", small_mission, lambda m: dataclasses.replace(m, home_amsl_m=400.0),
     ["m.waypoints: item 0: home: item 0 at 412.250 m AMSL differs from the mission's home altitude 400.000 m AMSL"]),
    ("home-missing", small_mission, lambda m: dataclasses.replace(m, items=()),
     ["m.waypoints: items: an ArduPilot mission needs the home position as item 0"]),
    ("several", small_mission, lambda m: _item(_item(m, 3, frame=99, lat_deg=95.0), 1, lon_deg=NAN),
     ["m.waypoints: item 1: lon_deg: not a number (NaN)", "m.waypoints: item 3: frame: unknown MAV_FRAME 99",
      "m.waypoints: item 3: lat_deg: must be within [-90, 90] degrees, got 95.0"]),
]


@pytest.mark.parametrize("make, change, lines", [b[1:] for b in BAD_MISSIONS], ids=[b[0] for b in BAD_MISSIONS])
def test_bad_missions_and_their_exact_messages(make, change, lines):
    assert validate_mission(make()) == ()
    assert _report(change(make())) == lines


def test_violation_is_data_and_formats_as_one_line():
    v = Violation(seq=7, field="frame", message="unknown MAV_FRAME 99")
    assert str(v) == "item 7: frame: unknown MAV_FRAME 99"
    assert format_violations([v, Violation(seq=None, field="items", message="x")], "mission.waypoints") == (
        "mission.waypoints: item 7: frame: unknown MAV_FRAME 99\nmission.waypoints: items: x"
    )
    assert format_violations((), "m") == ""
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.seq = 3
    with pytest.raises(ValueError, match=r"^leg_step_m: must be > 0, got 0.0$"):
        validate_mission(small_mission(), leg_step_m=0.0)
    assert DEFAULT_CAPACITY == {Autopilot.ARDUPILOT: 700, Autopilot.PX4: 500}


# --------------------------------------------------------------------------- with a scenario


def _wp(seq: int, x: float, y: float, z: float, frame: int = 0, command: int = MavCmd.NAV_WAYPOINT) -> MissionItem:
    lat, lon = FRAME.enu_to_geodetic(x, y)
    return MissionItem(seq=seq, frame=frame, command=command, lat_deg=round(float(lat), 7), lon_deg=round(float(lon), 7), z_m=z)


def _mission(legs, *, home_amsl_m: float, speed_m_s: float | None = 20.0, autopilot=Autopilot.ARDUPILOT) -> Mission:
    """Home at the scenario's start, takeoff, optional DO_CHANGE_SPEED, ``legs`` (x, y, z, frame), RTL."""
    items = []
    hx, hy = -2500.0, -2000.0
    home = _wp(0, hx, hy, home_amsl_m)
    if autopilot is Autopilot.ARDUPILOT:
        items.append(home_item(lat_deg=home.lat_deg, lon_deg=home.lon_deg, amsl_m=home_amsl_m))
    items.append(_wp(len(items), hx, hy, 30.0, frame=3, command=MavCmd.NAV_TAKEOFF))
    if speed_m_s is not None:
        items.append(MissionItem(seq=len(items), frame=2, command=MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=speed_m_s, param3=-1.0))
    for x, y, z, frame in legs:
        items.append(_wp(len(items), x, y, z, frame))
    items.append(MissionItem(seq=len(items), frame=2, command=MavCmd.NAV_RETURN_TO_LAUNCH))
    if autopilot is Autopilot.PX4:
        items[0] = dataclasses.replace(items[0], current=1)
    return Mission(items=tuple(items), autopilot=autopilot, home_lat_deg=home.lat_deg, home_lon_deg=home.lon_deg,
                   home_amsl_m=home_amsl_m, cruise_speed_m_s=NAN if speed_m_s is None else speed_m_s)


def test_leg_clearance_catches_a_ridge_between_two_items_that_clear_it():
    sc = scenario(grid_terrain(ridge_heights), frame=AltitudeFrame.AMSL, ceiling_m=400.0)  # clearance 50 m
    mission = _mission([(-400.0, 0.0, 260.0, 0), (400.0, 0.0, 260.0, 0)], home_amsl_m=200.0)
    # Each item clears the 200 m plain by 60 m ...
    for item in mission.items[3:5]:
        x, y = FRAME.geodetic_to_enu(item.lat_deg, item.lon_deg)
        assert item.z_m - float(sc.terrain.height_m(np.array([float(x), float(y)]))) >= 60.0 - 1e-6
    # ... but the straight leg between them goes through the 450 m crest.
    assert _report(mission, sc) == [
        "m.waypoints: item 4: clearance: leg from item 3 to item 4 is 190.0 m below the terrain at 400 m of 800 m (clearance_m 50)"
    ]
    over = _mission([(-400.0, 0.0, 510.0, 0), (400.0, 0.0, 510.0, 0)], home_amsl_m=200.0)
    assert _report(over, sc) == []


@pytest.mark.parametrize("frame, z", [(0, 330.0), (3, 30.0), (10, 30.0)], ids=["amsl", "relative", "terrain"])
def test_altitudes_are_converted_to_amsl_from_their_frame(frame, z):
    sc = scenario(FlatTerrain(elevation_m=300.0))
    mission = _mission([(-1000.0, 0.0, z, frame), (-200.0, 0.0, z, frame)], home_amsl_m=300.0)
    assert _report(mission, sc) == [
        "m.waypoints: item 4: clearance: leg from item 3 to item 4 is 30.0 m above the terrain at 0 m of 800 m, less than clearance_m 50"
    ]


def test_terrain_frame_legs_follow_the_terrain_and_relative_legs_do_not():
    sc = scenario(grid_terrain(hill_heights), frame=AltitudeFrame.TERRAIN)  # hill of 60 m at (500, -300)
    follow = _mission([(-1500.0, -300.0, 60.0, 10), (2500.0, -300.0, 60.0, 10)], home_amsl_m=300.0)
    assert _report(follow, sc) == []
    level = _mission([(-1500.0, -300.0, 60.0, 3), (2500.0, -300.0, 60.0, 3)], home_amsl_m=300.0)
    assert _report(level, sc) == [
        "m.waypoints: item 4: clearance: leg from item 3 to item 4 is 0.0 m above the terrain at 2000 m of 4000 m, less than clearance_m 50"
    ]


def test_ceiling_along_legs():
    sc = scenario(FlatTerrain(elevation_m=300.0))  # ceiling 300 m above terrain
    mission = _mission([(-1000.0, 0.0, 650.0, 0), (-200.0, 0.0, 650.0, 0)], home_amsl_m=300.0)
    assert _report(mission, sc) == [
        "m.waypoints: item 4: ceiling: leg from item 3 to item 4 is 350.0 m above the terrain at 0 m of 800 m, above ceiling_m 300"
    ]


def test_climb_and_descent_at_the_commanded_speed():
    sc = scenario(FlatTerrain(elevation_m=300.0), ceiling_m=500.0)  # climb 5 m/s, descent 3 m/s
    up = _mission([(-1000.0, 0.0, 400.0, 0), (0.0, 0.0, 700.0, 0)], home_amsl_m=300.0)
    assert _report(up, sc) == [
        "m.waypoints: item 4: climb: leg from item 3 to item 4 climbs 300.0 m over 1000 m: 6.00 m/s at 20 m/s, above max_climb_m_s 5"
    ]
    down = _mission([(-1000.0, 0.0, 700.0, 0), (0.0, 0.0, 400.0, 0)], home_amsl_m=300.0, speed_m_s=None)  # V2 = 25 m/s
    assert _report(down, sc) == [
        "m.waypoints: item 3: descent: leg from item 2 to item 3 descends 300.0 m over 1000 m: 7.50 m/s at 25 m/s, above max_descent_m_s 3"
    ]
    slow = _mission([(-1000.0, 0.0, 400.0, 0), (0.0, 0.0, 600.0, 0)], home_amsl_m=300.0, speed_m_s=25.0)
    assert _report(slow, sc) == []  # 200 m over 1000 m at 25 m/s is exactly 5 m/s


def test_speeds_outside_the_vehicle_limits_and_other_scenario_checks():
    sc = scenario(FlatTerrain(elevation_m=300.0), max_items=4)
    fast = _mission([(-1000.0, 0.0, 400.0, 0)], home_amsl_m=300.0, speed_m_s=30.0)
    assert _report(fast, sc) == [
        "m.waypoints: items: 5 items exceed the capacity of 4 (scenario mission.max_items)",
        "m.waypoints: item 2: param2: ground speed 30 m/s is outside the vehicle's [15, 25] m/s",
    ]
    px4 = _mission([(-1000.0, 0.0, 400.0, 0)], home_amsl_m=300.0, autopilot=Autopilot.PX4)
    assert _report(px4, scenario(FlatTerrain(elevation_m=300.0))) == [
        "m.waypoints: autopilot: the mission is for px4, the scenario's mission.autopilot is ardupilot"
    ]
    low = _mission([(-1000.0, 0.0, 320.0, 0)], home_amsl_m=300.0)
    assert _report(low, scenario(FlatTerrain(elevation_m=300.0))) == [
        "m.waypoints: item 3: clearance: 20.0 m above the terrain, less than clearance_m 50"
    ]
    outside = _mission([(-1000.0, 0.0, 400.0, 0), (5000.0, 0.0, 400.0, 0)], home_amsl_m=300.0)
    far = outside.items[4]
    assert _report(outside, scenario(grid_terrain(hill_heights))) == [
        f"m.waypoints: item 4: terrain: ({far.lat_deg:.7f}, {far.lon_deg:.7f}) is outside the terrain data"
    ]


@pytest.mark.parametrize(
    "autopilot, frame",
    [(Autopilot.ARDUPILOT, AltitudeFrame.RELATIVE), (Autopilot.ARDUPILOT, AltitudeFrame.AMSL), (Autopilot.ARDUPILOT, AltitudeFrame.TERRAIN),
     (Autopilot.PX4, AltitudeFrame.RELATIVE), (Autopilot.PX4, AltitudeFrame.TERRAIN)],
    ids=["ardupilot-relative", "ardupilot-amsl", "ardupilot-terrain", "px4-relative", "px4-terrain-as-amsl"],
)
def test_a_generated_mission_passes_also_after_a_round_trip_through_both_files(autopilot, frame):
    sc = scenario(grid_terrain(hill_heights), autopilot=autopilot, frame=frame)
    built = build_mission(terrain_following_track(sc), sc.terrain, sc.frame, altitude=sc.altitude, options=sc.mission).mission
    assert len(built.items) > 6
    assert validate_mission(built, sc) == ()
    for codec in (waypoints, qgc_plan):
        again = codec.loads(codec.dumps(built))
        assert validate_mission(again, sc) == (), codec.__name__


def test_dense_sampling_is_needed_and_done():
    # A ridge 120 m wide at its foot: sampling every 200 m would step over it, every 2 m does not.
    sc = scenario(grid_terrain(ridge_heights), frame=AltitudeFrame.AMSL)
    mission = _mission([(-1000.0, 0.0, 260.0, 0), (1000.0, 0.0, 260.0, 0)], home_amsl_m=200.0)
    assert validate_mission(mission, sc, leg_step_m=2.0)[0].field == "clearance"
    assert validate_mission(mission, sc, leg_step_m=300.0) == ()  # samples at x = +-142.9 m miss it
