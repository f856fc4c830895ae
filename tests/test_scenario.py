"""Scenario files: the examples load, every validation error has its exact one-line message."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcsplan import (
    AltitudeFrame,
    Autopilot,
    EndAction,
    GaussianThreat,
    ModifiedRationalThreat,
    RationalSmoothThreat,
    ScenarioError,
    load_scenario,
    parse_scenario,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

BASE = """\
name = "t"
[frame]
origin = { lat = 36.59, lon = -84.25 }
units = "m"
[route]
start = { x = -3.0, y = -4.0 }
goal = { x = 3.0, y = 3.0 }
[[threats]]
model = "rational_smooth"
at = { x = -1.3, y = -1.3 }
a = 4.0
b = 1.0
c = 1.0
d = 1.0
n = 1
[vehicle]
speed_m_s = [2.0, 4.0]
flight_time_s = [0.0, 1e9]
max_climb_m_s = 5.0
max_descent_m_s = 3.0
[terrain]
source = "flat"
elevation_m = 0.0
[altitude]
clearance_m = 50.0
ceiling_m = 300.0
frame = "relative"
[mission]
autopilot = "ardupilot"
tolerance_m = 10.0
max_items = 700
takeoff_alt_m = 30.0
end = "rtl"
"""


def parse(text: str, **kw):
    return parse_scenario(text, source="s.toml", **kw)


def test_the_contract_example_parses_to_metres():
    s = parse(BASE)
    assert s.name == "t" and s.unit_m == 1.0
    assert s.start_xy_m == (-3.0, -4.0) and s.goal_xy_m == (3.0, 3.0)
    assert s.vehicle.speed_min_m_s == 2.0 and s.vehicle.speed_max_m_s == 4.0
    assert s.vehicle.flight_time_max_s == 1e9
    assert s.altitude.frame is AltitudeFrame.RELATIVE
    assert s.mission.autopilot is Autopilot.ARDUPILOT and s.mission.end is EndAction.RTL
    assert s.threats.value(np.array([[-1.3], [-1.3]]))[0] == pytest.approx(4.0)
    assert s.terrain.height_m(np.array([[1.0], [2.0]]))[0] == 0.0


def test_km_units_scale_positions_and_parameters():
    s = parse(BASE.replace('units = "m"', 'units = "km"'))
    assert s.unit_m == 1000.0 and s.start_xy_m == (-3000.0, -4000.0)
    (t,) = s.threats.sources
    assert isinstance(t, RationalSmoothThreat) and (t.x_m, t.y_m) == (-1300.0, -1300.0)
    # One km away from the centre the rate is 4 / (1 + 1) whatever the unit.
    assert s.threats.value(np.array([[-300.0], [-1300.0]]))[0] == pytest.approx(2.0)


def test_numeric_units_are_metres_per_unit():
    s = parse(BASE.replace('units = "m"', "units = 0.3048"))
    assert s.unit_m == 0.3048 and s.goal_xy_m == pytest.approx((3.0 * 0.3048, 3.0 * 0.3048))


def test_geodetic_points_are_projected():
    text = BASE.replace("goal = { x = 3.0, y = 3.0 }", "goal = { lat = 36.60, lon = -84.24 }")
    s = parse(text)
    lat, lon = s.frame.enu_to_geodetic(*s.goal_xy_m)
    assert float(lat) == pytest.approx(36.60, abs=1e-9) and float(lon) == pytest.approx(-84.24, abs=1e-9)


def test_every_threat_model_and_its_parameters():
    text = BASE.split("[[threats]]")[0] + """
[[threats]]
model = "gaussian"
at = { x = 1.0, y = 2.0 }
alpha = 2.0
beta = 0.5
gamma = 0.25
[[threats]]
model = "rational"
at = { x = 0.0, y = 0.0 }
alpha = 1.0
v = 2.0
m = 1.0
[[threats]]
model = "modified_rational"
at = { x = 0.0, y = 1.0 }
alpha = 1.0
v = 2.0
m = 1.0
n = 4
min_distance = 0.2
""" + "[vehicle]" + BASE.split("[vehicle]")[1]
    s = parse(text.replace('units = "m"', 'units = "km"'))
    g, r, mr = s.threats.sources
    assert isinstance(g, GaussianThreat) and g.beta == pytest.approx(0.5e-6) and g.gamma == pytest.approx(0.25e-6)
    # The default minimum distance of a rational threat is 1 % of |AB| (here 92.2 m).
    assert r.min_distance_m == pytest.approx(0.01 * math.hypot(6000.0, 7000.0))
    assert isinstance(mr, ModifiedRationalThreat) and mr.min_distance_m == pytest.approx(200.0)


def test_defaults_for_optional_sections():
    text = BASE.split("[terrain]")[0]
    s = parse(text)
    assert s.vehicle.flight_time_max_s == 1e9
    assert s.altitude.clearance_m == 50.0 and s.mission.max_items == 700
    assert s.terrain.height_m(np.array([[0.0], [0.0]]))[0] == 0.0


def test_seed_example_is_the_papers_field():
    s = load_scenario(EXAMPLES / "seed-example.toml")
    x, y = np.meshgrid(np.linspace(-4, 4, 9), np.linspace(-4, 4, 9))
    xy = np.vstack([x.ravel(), y.ravel()])
    paper = (
        4.0 / ((x + 1.3) ** 2 + (y + 1.3) ** 2 + 1.0)
        + 2.0 / ((x - 1.9) ** 2 + (y - 1.6) ** 2 + 1.0)
        + 1.0 / ((x - 0.4) ** 2 + (y - 0.1) ** 2 + 1.0)
        + 1.0 / ((y - 0.1) ** 2 + (x - 0.6) ** 2 + 0.5)
    ).ravel()
    np.testing.assert_allclose(s.threats.value(xy), paper, rtol=1e-13)
    assert s.start_xy_m == (-3.0, -4.0) and s.goal_xy_m == (3.0, 3.0)
    assert s.max_length_m == 14.561
    # The seed's terrain, h = 1 / (1 + 0.5 x^2 + (y + 1)^2).
    assert s.terrain.height_m(np.array([[0.0, 2.0], [-1.0, 0.0]])) == pytest.approx([1.0, 1.0 / 4.0])


def test_km_example_loads_over_its_dem():
    s = load_scenario(EXAMPLES / "ridge-valley.toml")
    assert s.unit_m == 1000.0 and len(s.threats) == 4
    h = s.terrain.height_m(np.array([[s.start_xy_m[0], s.goal_xy_m[0]], [s.start_xy_m[1], s.goal_xy_m[1]]]))
    assert np.all((h > 250.0) & (h < 800.0))


BAD = [
    # (replace this, with this, expected message)
    ('name = "t"\n', "", "s.toml: name: missing"),
    ('name = "t"', "name = 3", "s.toml: name: must be a string, got 3"),
    ('name = "t"', 'name = "t"\ncolour = "red"', "s.toml: colour: unknown key"),
    ("[frame]\norigin = { lat = 36.59, lon = -84.25 }", "[frame]\norigin = { lat = 95.0, lon = -84.25 }",
     "s.toml: frame.origin.lat: must be within [-89, 89] degrees, got 95.0"),
    ("lon = -84.25 }", "lon = -84.25, alt = 3 }", "s.toml: frame.origin.alt: unknown key; did you mean frame.origin.lat?"),
    ('units = "m"', 'units = "ft"', "s.toml: frame.units: must be 'm', 'km' or metres per unit as a number, got 'ft'"),
    ('units = "m"', "units = -2",
     "s.toml: frame.units: must be within [1.49e-154, 1.34e+154] metres per unit (its square must be a double), got -2.0"),
    ("start = { x = -3.0, y = -4.0 }", "", "s.toml: route.start: missing"),
    ("start = { x = -3.0, y = -4.0 }", "start = { x = -3.0 }", "s.toml: route.start.y: missing"),
    ("start = { x = -3.0, y = -4.0 }", "start = { x = -3.0, y = -4.0, z = 1.0 }",
     "s.toml: route.start.z: unknown key; a point is { x = ..., y = ... } or { lat = ..., lon = ... }"),
    ("start = { x = -3.0, y = -4.0 }", 'start = { x = "a", y = -4.0 }', "s.toml: route.start.x: must be a number, got 'a'"),
    ("start = { x = -3.0, y = -4.0 }", "start = { lat = 36.6, lon = 190.0 }",
     "s.toml: route.start.lon: must be within [-180, 180] degrees, got 190.0"),
    ("start = { x = -3.0, y = -4.0 }", "start = { east = 1.0 }",
     "s.toml: route.start.east: unknown key; a point is { x = ..., y = ... } or { lat = ..., lon = ... }"),
    ("start = { x = -3.0, y = -4.0 }", "start = {}",
     "s.toml: route.start: must be { x = ..., y = ... } or { lat = ..., lon = ... }"),
    ("goal = { x = 3.0, y = 3.0 }", "goal = { x = -3.0, y = -4.0 }", "s.toml: route.goal: coincides with route.start"),
    ("goal = { x = 3.0, y = 3.0 }", "goal = { x = 3.0, y = 3.0 }\nmax_length = 5.0",
     "s.toml: route.max_length: 5 is shorter than the straight distance 9.21954 from start to goal"),
    ("goal = { x = 3.0, y = 3.0 }", "goal = { x = 3.0, y = 3.0 }\narea = { x_min = -2.0, x_max = 5.0, y_min = -5.0, y_max = 5.0 }",
     "s.toml: route.start: lies outside route.area"),
    ('model = "rational_smooth"', 'model = "cubic"',
     "s.toml: threats[0].model: must be one of 'gaussian', 'rational', 'modified_rational', 'rational_smooth', 'site', got 'cubic'"),
    ("b = 1.0", "b = -5.0", "s.toml: threats[0].b: must be > 0, got -5.0"),
    ("b = 1.0", "", "s.toml: threats[0].b: missing"),
    ("b = 1.0", "b = 1.0\nalpha = 3.0", "s.toml: threats[0].alpha: not a parameter of model 'rational_smooth' (it takes a, b, c, d, n)"),
    ("n = 1\n", "n = true\n", "s.toml: threats[0].n: must be a number, got true"),
    ("at = { x = -1.3, y = -1.3 }", "", "s.toml: threats[0].at: missing"),
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = [4.0, 2.0]", "s.toml: vehicle.speed_m_s: first value must not exceed the second, got [4.0, 2.0]"),
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = [0.0, 4.0]", "s.toml: vehicle.speed_m_s[0]: must be > 0, got 0.0"),
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = 3.0", "s.toml: vehicle.speed_m_s: must be a list of two numbers, got 3.0"),
    ("speed_m_s = [2.0, 4.0]", "", "s.toml: vehicle.speed_m_s: missing"),
    ("flight_time_s = [0.0, 1e9]", "flight_time_s = [-1.0, 1e9]", "s.toml: vehicle.flight_time_s[0]: must be >= 0, got -1.0"),
    ("max_climb_m_s = 5.0", "max_climb_m_s = 0", "s.toml: vehicle.max_climb_m_s: must be > 0, got 0.0"),
    ("max_climb_m_s = 5.0", "max_climb = 5.0", "s.toml: vehicle.max_climb: unknown key; did you mean vehicle.max_climb_m_s?"),
    ("max_climb_m_s = 5.0", "max_climb_m_s = 5.0\nmax_bank_deg = 90", "s.toml: vehicle.max_bank_deg: must be > 0 and < 90 degrees, got 90.0"),
    ('source = "flat"', 'source = "moon"',
     "s.toml: terrain.source: must be 'flat', 'seed', a file GDAL reads, a .csv file, a directory or a list of files, got 'moon'"),
    ('source = "flat"\nelevation_m = 0.0', 'source = "missing.hgt"', "s.toml: terrain.source: no such file: 'missing.hgt'"),
    ('source = "flat"', 'source = "seed"', "s.toml: terrain.elevation_m: only for source = 'flat', not 'seed'"),
    ('source = "flat"\nelevation_m = 0.0', 'source = "seed"\ncrs = "local"', "s.toml: terrain.crs: unknown key"),
    ("elevation_m = 0.0", "elevation_m = inf", "s.toml: terrain.elevation_m: must be finite, got inf"),
    ("clearance_m = 50.0", "clearance_m = -1.0", "s.toml: altitude.clearance_m: must be >= 0, got -1.0"),
    ("ceiling_m = 300.0", "ceiling_m = 40.0", "s.toml: altitude.ceiling_m: must be > clearance_m (50.0), got 40.0"),
    ('frame = "relative"', 'frame = "agl"', "s.toml: altitude.frame: must be one of 'amsl', 'relative', 'terrain', got 'agl'"),
    ('autopilot = "ardupilot"', 'autopilot = "inav"', "s.toml: mission.autopilot: must be one of 'ardupilot', 'px4', got 'inav'"),
    ("tolerance_m = 10.0", "tolerance_m = 0.0", ("s.toml: mission.tolerance_m: must be >= 0.0111 m, the position resolution of a MISSION_ITEM_INT"
                                                 " (1e-7 degree of latitude here), got 0.0")),
    ("max_items = 700", "max_items = 7.5", "s.toml: mission.max_items: must be an integer, got 7.5"),
    ("max_items = 700", "max_items = 1", ("s.toml: mission.max_items: must be >= 6 for this mission (home, takeoff, speed change,"
                                          " a waypoint at the start and at the goal, the end action), got 1")),
    ('end = "rtl"', 'end = "crash"', "s.toml: mission.end: must be one of 'land', 'rtl', 'loiter', got 'crash'"),
    ('end = "rtl"', "end = [", "s.toml: toml: Invalid value (at end of document)"),
]


@pytest.mark.parametrize("old, new, message", BAD, ids=[m.split(": ", 1)[1] for _, _, m in BAD])
def test_bad_scenarios_give_one_line_messages(old, new, message, tmp_path):
    assert old in BASE
    with pytest.raises(ScenarioError) as info:
        parse(BASE.replace(old, new, 1), base_dir=tmp_path)
    assert str(info.value) == message
    assert isinstance(info.value, ValueError)


def test_terrain_paths_are_relative_to_the_file(tmp_path):
    (tmp_path / "sub").mkdir()
    text = BASE.replace('source = "flat"\nelevation_m = 0.0', 'source = "sub/pts.csv"')
    (tmp_path / "sub" / "pts.csv").write_text("x,y,h\n-10,-10,100\n10,-10,120\n10,10,140\n-10,10,120\n")
    path = tmp_path / "s.toml"
    path.write_text(text)
    s = load_scenario(path)
    # A plane through the four corners: h = 120 + x + y.
    assert s.terrain.height_m(np.array([[1.0], [2.0]]))[0] == pytest.approx(123.0)


def test_route_outside_the_terrain_data_is_refused(tmp_path):
    text = BASE.replace('source = "flat"\nelevation_m = 0.0', 'source = "pts.csv"')
    (tmp_path / "pts.csv").write_text("x,y,h\n-10,-10,100\n10,-10,120\n10,2,140\n-10,2,120\n")
    with pytest.raises(ScenarioError) as info:
        parse(text, base_dir=tmp_path)
    assert str(info.value) == "s.toml: route.goal: (3.0, 3.0) m lies outside the terrain data"


def test_unreadable_files_name_the_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "nope.toml")
    assert str(info.value) == f"{tmp_path / 'nope.toml'}: no such scenario"
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value) == f"{bad}: encoding: not UTF-8 text (byte 8)"


# --------------------------------------------------------------------------- vehicle.type and the takeoff pitch


def test_vehicle_type_defaults_to_fixed_wing_with_a_takeoff_pitch():
    from gcsplan.scenario import DEFAULT_TAKEOFF_PITCH_DEG, VehicleType

    s = parse(BASE)
    assert s.vehicle.kind is VehicleType.FIXED_WING and s.vehicle.kind.mav_type == 1
    assert s.mission.takeoff_pitch_deg == DEFAULT_TAKEOFF_PITCH_DEG == 15.0
    no_mission = parse(BASE[: BASE.index("[mission]")])
    assert no_mission.mission.takeoff_pitch_deg == 15.0


@pytest.mark.parametrize("kind, mav_type, pitch", [("fixed_wing", 1, 15.0), ("multirotor", 2, 0.0), ("vtol", 22, 15.0)])
def test_vehicle_type_sets_the_mav_type_and_the_default_pitch(kind, mav_type, pitch):
    s = parse(BASE.replace("speed_m_s = [2.0, 4.0]", f'speed_m_s = [2.0, 4.0]\ntype = "{kind}"'))
    assert (s.vehicle.kind.value, s.vehicle.kind.mav_type, s.mission.takeoff_pitch_deg) == (kind, mav_type, pitch)


def test_takeoff_pitch_is_read_for_planes():
    s = parse(BASE.replace("end = \"rtl\"", "end = \"rtl\"\ntakeoff_pitch_deg = 12.5"))
    assert s.mission.takeoff_pitch_deg == 12.5


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("speed_m_s = [2.0, 4.0]", 'speed_m_s = [2.0, 4.0]\ntype = "helicopter"',
         "s.toml: vehicle.type: must be one of 'fixed_wing', 'multirotor', 'vtol', got 'helicopter'"),
        ('end = "rtl"', 'end = "rtl"\ntakeoff_pitch_deg = 90', "s.toml: mission.takeoff_pitch_deg: must be >= 0 and < 90 degrees, got 90.0"),
        ('end = "rtl"', 'end = "rtl"\ntakeoff_pitch_deg = -5', "s.toml: mission.takeoff_pitch_deg: must be >= 0 and < 90 degrees, got -5.0"),
        ("speed_m_s = [2.0, 4.0]\n", 'speed_m_s = [2.0, 4.0]\ntype = "multirotor"\n',
         None),
    ],
    ids=["unknown-type", "pitch-90", "pitch-negative", "multirotor-ok"],
)
def test_vehicle_type_and_pitch_errors(old, new, message):
    text = BASE.replace(old, new)
    if message is None:
        assert parse(text).mission.takeoff_pitch_deg == 0.0
        text = text.replace('end = "rtl"', 'end = "rtl"\ntakeoff_pitch_deg = 10')
        message = "s.toml: mission.takeoff_pitch_deg: only for vehicle.type 'fixed_wing' or 'vtol' (a multirotor climbs vertically), not 'multirotor'"
    with pytest.raises(ScenarioError) as info:
        parse(text)
    assert str(info.value) == message


def test_takeoff_pitch_is_the_takeoff_items_param1():
    from gcsplan.mission.build import build_mission
    from gcsplan.scenario import MissionOptions

    from mission_samples import FRAME, grid_terrain, hill_heights, scenario, terrain_following_track

    sc = scenario(grid_terrain(hill_heights))
    track = terrain_following_track(sc)
    for pitch in (15.0, 0.0, 7.5):
        built = build_mission(track, sc.terrain, FRAME, altitude=sc.altitude,
                              options=MissionOptions(takeoff_pitch_deg=pitch))
        takeoff = next(i for i in built.mission.items if i.command == 22)
        assert (takeoff.param1, takeoff.param2, takeoff.param3, takeoff.param4) == (pitch, 0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- geofence and rally points

FENCE = """
[[geofence.polygons]]
points = [{ x = -5.0, y = -5.0 }, { x = 5.0, y = -5.0 }, { lat = 36.59005, lon = -84.24994 }, { x = -5.0, y = 5.0 }]

[[geofence.polygons]]
inclusion = false
points = [{ x = -1.0, y = 0.0 }, { x = 0.0, y = 1.0 }, { x = 0.5, y = -0.5 }]

[[geofence.circles]]
center = { lat = 36.59, lon = -84.25 }
radius = 8.0

[[geofence.circles]]
center = { x = 2.0, y = 2.0 }
radius = 0.5
inclusion = false

[geofence.return_point]
at = { x = -3.0, y = -4.0 }
alt_m = 40.0

[[rally_points]]
at = { lat = 36.5901234, lon = -84.2498765 }
alt_m = 50.0

[[rally_points]]
at = { x = 3.0, y = 3.0 }
alt_m = 62.5
"""


def test_geofence_and_rally_points_parse_in_degrees():
    s = parse(BASE + FENCE)
    fence = s.geofence
    assert [p.inclusion for p in fence.polygons] == [True, False] and [c.inclusion for c in fence.circles] == [True, False]
    assert fence.polygons[0].vertices_deg[2] == (36.59005, -84.24994)  # lat/lon kept exactly
    lat, lon = s.frame.enu_to_geodetic(5.0, -5.0)
    assert fence.polygons[0].vertices_deg[1] == (float(lat), float(lon))
    assert (fence.circles[0].lat_deg, fence.circles[0].lon_deg, fence.circles[0].radius_m) == (36.59, -84.25, 8.0)
    assert fence.return_point is not None and fence.return_point.alt_m == 40.0
    first = s.rally_points[0]
    assert (first.lat_deg, first.lon_deg, first.alt_m) == (36.5901234, -84.2498765, 50.0)
    assert s.rally_points[1].alt_m == 62.5
    assert parse(BASE).geofence.is_empty and parse(BASE).rally_points == ()


def test_fence_lengths_are_in_frame_units():
    s = parse(BASE.replace('units = "m"', 'units = "km"') + FENCE)
    assert s.geofence.circles[1].radius_m == 500.0
    lat, lon = s.frame.enu_to_geodetic(5000.0, -5000.0)
    assert s.geofence.polygons[0].vertices_deg[1] == (float(lat), float(lon))


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("{ x = 0.5, y = -0.5 }]", "]", "s.toml: geofence.polygons[1].points: needs at least 3 vertices, got 2"),
        ("{ x = 0.5, y = -0.5 }", "{ x = 0.5 }", "s.toml: geofence.polygons[1].points[2].y: missing"),
        ("{ x = 0.5, y = -0.5 }", "{ lat = 95.0, lon = 1.0 }",
         "s.toml: geofence.polygons[1].points[2].lat: must be within [-90, 90] degrees, got 95.0"),
        ("{ x = 0.5, y = -0.5 }", "{ z = 1.0 }",
         "s.toml: geofence.polygons[1].points[2].z: unknown key; a point is { x = ..., y = ... } or { lat = ..., lon = ... }"),
        ("inclusion = false\npoints", 'inclusion = "no"\npoints',
         "s.toml: geofence.polygons[1].inclusion: must be true (stay inside) or false (stay outside), got 'no'"),
        ("radius = 0.5", "radius = 0.0", "s.toml: geofence.circles[1].radius: must be > 0, got 0.0"),
        ("radius = 8.0\n", "", "s.toml: geofence.circles[0].radius: missing"),
        ("center = { lat = 36.59, lon = -84.25 }\n", "", "s.toml: geofence.circles[0].center: missing"),
        ("alt_m = 62.5", "alt_m = 62.5\nalt = 1", "s.toml: rally_points[1].alt: unknown key; did you mean rally_points[1].alt_m?"),
        ("alt_m = 40.0", "alt_m = nan", "s.toml: geofence.return_point.alt_m: must be a number, got nan"),
        ("[geofence.return_point]", "[geofence.return]", "s.toml: geofence.return: unknown key; did you mean geofence.return_point?"),
    ],
    ids=["two-vertices", "vertex-y", "vertex-lat", "vertex-kind", "inclusion", "radius", "no-radius", "no-center", "rally-key",
         "return-alt", "fence-key"],
)
def test_bad_fences_give_one_line_messages(old, new, message):
    text = BASE + FENCE
    assert old in text
    with pytest.raises(ScenarioError) as info:
        parse(text.replace(old, new, 1))
    assert str(info.value) == message
