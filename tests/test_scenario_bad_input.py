"""Issue 14's bad scenarios: overflowing numbers, endless files, typos, huge values, byte-order marks.

Every case is one exact line ``FILE: KEY: reason`` naming the key the user wrote, never a crash
further down the pipeline.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from gcsplan import ScenarioError, TerrainDataError, load_scenario, parse_scenario
from gcsplan.threats import FINEST_SIMPSON_SAMPLES, max_field_rate_per_s

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SEED = (EXAMPLES / "seed-example.toml").read_text()
RIDGE = (EXAMPLES / "ridge-valley.toml").read_text()
DBL_MAX = sys.float_info.max


def parse(text: str) -> object:
    return parse_scenario(text, source="s.toml", base_dir=EXAMPLES)


def error_of(text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        parse(text)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400
    return message


def with_(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


# --------------------------------------------------------------------------- rates and overflow


def test_the_rate_bound_is_the_largest_double_over_simpson_weights_and_length():
    # Independent arithmetic: 1.8e308 / (3 * 4096 * 14.561 m) and, below 1 m, / (3 * 4096).
    assert max_field_rate_per_s(14.561) == pytest.approx(1.7976931348623157e308 / (12288 * 14.561), rel=1e-15)
    assert max_field_rate_per_s(0.01) == pytest.approx(1.7976931348623157e308 / 12288, rel=1e-15)
    assert FINEST_SIMPSON_SAMPLES == 4096


def test_a_rate_of_1e300_on_the_seed_example_is_read_it_plans_like_the_original():
    # 1e300 /s is below the bound 1.0e303 /s of the seed's 14.561 m: read, and planned (tests/test_planner.py).
    scenario = parse(with_(SEED, "a = 4.0", "a = 1e300"))
    assert scenario.threats.sources[0].a == 1e300


def test_a_rate_beyond_the_bound_names_threats_a_and_the_largest_value_that_fits():
    bound = DBL_MAX / (3 * 4096 * 14.561)
    others = 2.0 + 1.0 + 1.0 / 0.5  # peaks a / b^n of the other three threats
    message = error_of(with_(SEED, "a = 4.0", "a = 1e305"))
    assert message == (f"s.toml: threats[0].a: must be <= {bound - others:.3g} for this scenario, got 1e+305:"
                       f" the field's peak rate (1e+305 /s) must stay below {bound:.3g} /s, beyond which the"
                       " planner's line integrals over paths of up to 14.561 m overflow a double")


def test_a_peak_a_over_b_to_the_n_that_overflows_names_the_threat():
    message = error_of(with_(with_(SEED, "b = 1.0", "b = 1e-300"), "n = 1", "n = 3"))
    assert message.startswith("s.toml: threats[0].a: is too large, got 4.0: the field's peak rate (inf /s)")


@pytest.mark.parametrize("old, new, message", [
    # c in 1/m^2 so large that the Hessian coefficient 4 n (n+1) a c^2 is inf.
    ("c = 1.0", "c = 1e300", ("s.toml: threats[0].c: the Hessian coefficient of this source overflows a double"
                              f" (needs c <= {math.sqrt(DBL_MAX / (4 * 1 * 2 * 4.0)):.3g} in metres)")),
    # A width per unit squared that underflows in metres.
    ("c = 1.0", "c = 1e-300", None),
    ("units = \"m\"", "units = 1e-300", ("s.toml: frame.units: must be within [1.49e-154, 1.34e+154] metres per unit"
                                         " (its square must be a double), got 1e-300")),
    ("a = 4.0", "a = 4.0\nbeta = 1.0", "s.toml: threats[0].beta: not a parameter of model 'rational_smooth' (it takes a, b, c, d, n)"),
])
def test_threat_parameters_out_of_the_range_of_a_double(old, new, message):
    text = with_(SEED, old, new)
    if message is None:  # 1e-300 per unit squared is 1e-340 /m^2 with 1e20 m units: it underflows to 0
        text = with_(text, 'units = "m"', "units = 1e20")
        # Ends in degrees: at 1e20 m per unit, x = -3 lies beyond the local frame.
        text = with_(with_(text, "start = { x = -3.0, y = -4.0 }", "start = { lat = 36.58, lon = -84.26 }"),
                     "goal = { x = 3.0, y = 3.0 }", "goal = { lat = 36.6, lon = -84.24 }")
        message = "s.toml: threats[0].c: must be > 0, got 0.0 (lengths in metres: frame.units is 1e+20 m)"
    assert error_of(text) == message


@pytest.mark.parametrize("old, new, message", [
    # alpha v^m (the regularised rational's numerator) overflows a Python float power.
    ("m = 1.0", "m = 1e3\nv = 1e10", None),
    # alpha * 1000^n when km are converted to metres.
    # rho_0^2 of the regularisation beyond a double (a Python float power raised OverflowError).
    ("min_distance = 0.3", "min_distance = 1e160", ("s.toml: threats[3].min_distance: its square inf is out of the range"
                                                   " of a double (lengths in metres: frame.units is 1000.0 m)")),
    ("n = 2\n", "n = 300\n", ("s.toml: threats[3].alpha: alpha * factor^n = 0.0005 * 1000.0^300.0 overflows a double"
                              " (lengths in metres: frame.units is 1000.0 m)")),
])
def test_rational_threats_whose_numerator_overflows(old, new, message):
    text = with_(RIDGE, old, new)
    if "v = 1e10" in new:
        text = with_(text, "v = 1.0\n", "")
        message = ("s.toml: threats[3].m: alpha v^m = 500.0 * 10000000000.0^1000.0 is out of the range of a double"
                   " (lengths in metres: frame.units is 1000.0 m)")
    assert error_of(text) == message


def test_a_start_that_overflows_in_metres_names_route_start_x_not_max_length():
    text = with_(with_(SEED, 'units = "m"', 'units = "km"'), "start = { x = -3.0", "start = { x = -1e306")
    assert error_of(text) == "s.toml: route.start.x: -1e+306 frame units (1000.0 m each) is beyond the range of a double in metres"


@pytest.mark.parametrize("old, new, key, value", [
    ("goal = { x = 3.0", "goal = { x = 1e306", "route.goal.x", "1e+306"),
    ("max_length = 14.561", "max_length = 1e306", "route.max_length", "1e+306"),
    ("max_length = 14.561", "max_length = 14.561\narea = { x_min = -1e306, x_max = 10.0, y_min = -10.0, y_max = 10.0 }",
     "route.area.x_min", "-1e+306"),
    ("[vehicle]", "[geofence]\ncircles = [{ center = { x = 0.0, y = 0.0 }, radius = 1e306 }]\n[vehicle]",
     "geofence.circles[0].radius", "1e+306"),
    ("[vehicle]", "[[rally_points]]\nat = { x = 0.0, y = 1e306 }\nalt_m = 10.0\n[vehicle]", "rally_points[0].at.y", "1e+306"),
])
def test_every_length_is_checked_finite_after_conversion_to_metres(old, new, key, value):
    text = with_(with_(SEED, 'units = "m"', 'units = "km"'), old, new)
    assert error_of(text) == f"s.toml: {key}: {value} frame units (1000.0 m each) is beyond the range of a double in metres"


def test_ends_whose_distance_would_overflow_are_beyond_the_local_frame():
    text = with_(with_(SEED, "start = { x = -3.0", "start = { x = -1e308"), "goal = { x = 3.0", "goal = { x = 1e308")
    assert error_of(text) == ("s.toml: route.start: (-1e+308, -4) m is too far from frame.origin for the local frame:"
                              " it has no latitude and longitude a mission item can hold")


def test_an_integer_beyond_a_double_is_a_number_error():
    assert error_of(with_(SEED, "a = 4.0", "a = " + "9" * 400)).startswith(
        "s.toml: threats[0].a: must be a finite number, got 9999")


# --------------------------------------------------------------------------- files


def test_an_endless_file_is_refused_after_the_size_limit():
    with pytest.raises(ScenarioError, match=r"^/dev/zero: larger than 64 MiB; not a scenario gcsplan reads$"):
        load_scenario("/dev/zero")


def test_a_directory_is_one_line(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path)
    assert str(info.value) == f"{tmp_path}: is a directory, not a scenario"


def test_a_byte_order_mark_is_accepted(tmp_path):
    plain = tmp_path / "plain.toml"
    bom = tmp_path / "bom.toml"
    plain.write_text(SEED.replace('source = "seed"', 'source = "flat"'), encoding="utf-8")
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = load_scenario(plain), load_scenario(bom)
    assert (a.name, a.start_xy_m, a.goal_xy_m, a.max_length_m) == (b.name, b.start_xy_m, b.goal_xy_m, b.max_length_m)
    assert a.threats.sources == b.threats.sources


# --------------------------------------------------------------------------- unknown keys first


@pytest.mark.parametrize("old, new, message", [
    ("speed_m_s = ", "sped_m_s = ", "s.toml: vehicle.sped_m_s: unknown key; did you mean vehicle.speed_m_s?"),
    ('name = "seed-example"', 'nmae = "seed-example"', "s.toml: nmae: unknown key; did you mean name?"),
    ("origin = { lat = 36.59,", "origin = { lta = 36.59,", "s.toml: frame.origin.lta: unknown key; did you mean frame.origin.lat?"),
    ("[frame]\n", "[frame]\nunit = 1.0\n", "s.toml: frame.unit: unknown key; did you mean frame.units?"),
    ("start = {", "strat = {", "s.toml: route.strat: unknown key; did you mean route.start?"),
    ("start = { x = -3.0", "start = { xx = -3.0", "s.toml: route.start.xx: unknown key; did you mean route.start.x?"),
    ('model = "rational_smooth"', 'modle = "rational_smooth"', "s.toml: threats[0].modle: unknown key; did you mean threats[0].model?"),
    ("at = { x = -1.3, y = -1.3 }", "att = { x = -1.3, y = -1.3 }", "s.toml: threats[0].att: unknown key; did you mean threats[0].at?"),
    ('source = "seed"', 'sorce = "seed"', "s.toml: terrain.sorce: unknown key; did you mean terrain.source?"),
    ("clearance_m = 0.5", "clearence_m = 0.5", "s.toml: altitude.clearence_m: unknown key; did you mean altitude.clearance_m?"),
    ("max_items = 700", "max_item = 700", "s.toml: mission.max_item: unknown key; did you mean mission.max_items?"),
    ("[vehicle]", "[geofence]\npolygon = []\n[vehicle]", "s.toml: geofence.polygon: unknown key; did you mean geofence.polygons?"),
    ("[vehicle]", "[[rally_points]]\natt = { x = 0.0, y = 0.0 }\n[vehicle]",
     "s.toml: rally_points[0].att: unknown key; did you mean rally_points[0].at?"),
    ("[vehicle]", "[[rally_points]]\nat = { x = 0.0, y = 0.0 }\nalt = 3.0\n[vehicle]",
     "s.toml: rally_points[0].alt: unknown key; did you mean rally_points[0].alt_m?"),
    ("[vehicle]\n", "[vehicle]\nwingspan_m = 2.0\n", "s.toml: vehicle.wingspan_m: unknown key"),
])
def test_an_unknown_key_is_reported_before_the_missing_one_it_replaces(old, new, message):
    assert error_of(with_(SEED, old, new)) == message


# --------------------------------------------------------------------------- values cut in messages


@pytest.mark.parametrize("old, new, key", [
    ('units = "m"', 'units = "{big}"', "frame.units"),
    ('model = "rational_smooth"', 'model = "{big}"', "threats[0].model"),
    ('source = "seed"', 'source = "{big}"', "terrain.source"),
    ('autopilot = "ardupilot"', 'autopilot = "{big}"', "mission.autopilot"),
    ('name = "seed-example"', 'name = ["{big}"]', "name"),
    ("speed_m_s = [2.0, 4.0]", 'speed_m_s = ["{big}", 4.0]', "vehicle.speed_m_s[0]"),
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = [{many}]", "vehicle.speed_m_s"),
])
def test_a_huge_value_is_cut_in_the_message(old, new, key):
    big = "a" * 1_000_000
    many = ", ".join(["1.0"] * 100_000)
    message = error_of(with_(SEED, old, new.format(big=big, many=many)))
    assert message.startswith(f"s.toml: {key}: ")
    assert "... (1000000 characters)" in message or "... (100000 items)" in message or "... (1 items)" in message


def test_a_huge_or_multiline_key_is_quoted_on_one_line():
    assert error_of(with_(SEED, "[vehicle]\n", '[vehicle]\n"a\\nb" = 1\n')) == "s.toml: vehicle.'a\\nb': unknown key"
    message = error_of(with_(SEED, "[vehicle]\n", "[vehicle]\n" + "z" * 100_000 + " = 1\n"))
    assert message.endswith("... (100000 characters): unknown key")


def test_the_examples_still_load():
    for path in (EXAMPLES / "seed-example.toml", EXAMPLES / "ridge-valley.toml"):
        scenario = load_scenario(path)
        assert np.isfinite(scenario.start_xy_m).all()


# --------------------------------------------------------------------------- limits that name their keys


@pytest.mark.parametrize("autopilot, fewest, needed", [
    ("ardupilot", 6, "home, takeoff, speed change, a waypoint at the start and at the goal, the end action"),
    ("px4", 5, "takeoff, speed change, a waypoint at the start and at the goal, the end action"),
])
def test_a_capacity_no_mission_fits_names_the_minimum(autopilot, fewest, needed):
    text = with_(with_(SEED, "max_items = 700", "max_items = 2"), 'autopilot = "ardupilot"', f'autopilot = "{autopilot}"')
    assert error_of(text) == f"s.toml: mission.max_items: must be >= {fewest} for this mission ({needed}), got 2"
    assert parse(with_(text, "max_items = 2", f"max_items = {fewest}")).mission.max_items == fewest


def test_an_infinite_shortest_flight_time_is_refused_at_read():
    text = with_(SEED, "speed_m_s = [2.0, 4.0]", "speed_m_s = [2.0, 4.0]\nflight_time_s = [inf, inf]")
    assert error_of(text) == ("s.toml: vehicle.flight_time_s[0]: must be finite (the shortest flight time;"
                              " inf is for the longest), got inf")


def test_flight_times_too_short_for_the_route_name_vehicle_flight_time_s():
    from gcsplan.errors import InfeasibleError
    from gcsplan.pipeline import plan_mission

    scenario = parse(with_(SEED, "speed_m_s = [2.0, 4.0]", "speed_m_s = [2.0, 4.0]\nflight_time_s = [0.0, 1.0]"))
    with pytest.raises(InfeasibleError) as info:
        plan_mission(scenario)
    assert str(info.value) == ("vehicle.flight_time_s: the straight distance |AB| = 9.21954 m exceeds V2*T2 = 4 m/s * 1 s"
                               " = 4 m, the longest path the top speed flies in the longest flight time")


def test_a_3d_trajectory_over_the_length_limit_names_route_max_length_not_the_tightened_bound():
    from gcsplan.errors import InfeasibleError
    from gcsplan.pipeline import plan_mission

    # |AB| = 9.22 m; the 2D path fits 9.3 m, its 3D trajectory (climbs) does not, and no shorter 2D path exists.
    text = with_(with_(SEED, "max_length = 14.561", "max_length = 9.3"),
                 "speed_m_s = [2.0, 4.0]", "speed_m_s = [2.0, 4.0]\nflight_time_s = [0.0, 2.4]")
    with pytest.raises(InfeasibleError) as info:
        plan_mission(parse(text))
    message = str(info.value)
    assert message.startswith("route.max_length: the 3D trajectory (")
    assert "exceeds the maximum length 9.3 m, and a 2D path short enough for it (" in message
    assert message.endswith("would be shorter than the straight distance |AB| = 9.21954 m or the shortest admissible length")


@pytest.mark.parametrize("old, new, message", [
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = [2.0, 4.0]\nflight_time_s = [0.0, 1e300]",
     ("s.toml: vehicle.flight_time_s[1]: with vehicle.speed_m_s[1] = 4.0, makes the longest path 4e+300 m,"
      " beyond 1.34e+154 m (its square must be a double)")),
    ("speed_m_s = [2.0, 4.0]", "speed_m_s = [2.0, 4.0]\nflight_time_s = [1e160, inf]",
     ("s.toml: vehicle.flight_time_s[0]: with vehicle.speed_m_s[0] = 2.0, makes the longest path 6e+160 m,"
      " beyond 1.34e+154 m (its square must be a double)")),
    ("max_length = 14.561", "max_length = 1e300", ("s.toml: route.max_length: makes the longest path 1e+300 m, beyond"
                                                   " 1.34e+154 m (its square must be a double)")),
])
def test_a_longest_path_whose_square_overflows_names_the_key_that_sets_it(old, new, message):
    text = with_(SEED if "max_length" in old else with_(SEED, "max_length = 14.561", ""), old, new)
    assert error_of(text) == message


def test_a_tolerance_below_a_mission_items_resolution_is_refused():
    from pyproj import Geod

    # 1e-7 degree of latitude at the origin, by an independent geodesic: about 1.11 cm.
    step_m = Geod(ellps="WGS84").inv(-84.25, 36.59, -84.25, 36.59 + 1e-7)[2]
    assert step_m == pytest.approx(0.0111, abs=1e-4)
    assert error_of(with_(SEED, "tolerance_m = 0.1", "tolerance_m = 1e-60")) == (
        f"s.toml: mission.tolerance_m: must be >= {step_m:.3g} m, the position resolution of a MISSION_ITEM_INT"
        " (1e-7 degree of latitude here), got 1e-60")
    assert parse(with_(SEED, "tolerance_m = 0.1", "tolerance_m = 0.012")).mission.tolerance_m == 0.012


def test_an_end_beyond_the_local_frames_reach_is_refused():
    # 2e7 m (half the Earth's circumference) east: the transverse Mercator frame has no latitude for it.
    text = with_(SEED, "goal = { x = 3.0", "goal = { x = 2e7")
    assert error_of(text) == ("s.toml: route.goal: (2e+07, 3) m is too far from frame.origin for the local frame:"
                              " it has no latitude and longitude a mission item can hold")
    # 1000 km is far, but the frame maps it (round trip well below the 1.1 cm resolution).
    assert parse(with_(with_(SEED, "goal = { x = 3.0", "goal = { x = 1e6"), "max_length = 14.561", "")).goal_xy_m[0] == 1e6


def test_a_csv_terrain_source_that_is_a_directory_is_named_by_the_reader(tmp_path):
    # Was "CSV points cannot be mixed with gridded files": the reader's own line is the right one.
    (tmp_path / "pts.csv").mkdir()
    demo = Path(__file__).resolve().parent.parent / "gcsplan" / "data" / "demo.toml"
    text = demo.read_text().replace('source = "demo-terrain.asc"', 'source = "pts.csv"')
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("crs = ", "method = ")))
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(TerrainDataError) as info:
        load_scenario(tmp_path / "s.toml")
    assert str(info.value) == f"{tmp_path / 'pts.csv'}: is a directory, not a CSV file"
