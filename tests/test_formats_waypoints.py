"""QGC WPL 110 .waypoints: golden output, exact round trips, reader errors, pymavlink interop."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from gcsplan.errors import MissionFormatError
from gcsplan.mission.formats import read_mission, waypoints, write_mission
from gcsplan.mission.items import Mission, MissionItem, home_item
from gcsplan.scenario import Autopilot

from mission_samples import NAN, ardupilot_mission, assert_same_mission, px4_mission, small_mission, stripped

GOLDEN = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t36.5912345000\t-84.2512345000\t412.25\t1\n"
    "1\t0\t3\t22\t0.0\t0.0\t0.0\t0.0\t36.5912345000\t-84.2512345000\t30.0\t1\n"
    "2\t0\t2\t178\t1.0\t18.5\t-1.0\t0.0\t0.0000000000\t0.0000000000\t0.0\t1\n"
    "3\t0\t10\t16\t0.0\t0.0\t0.0\tNaN\t36.6000000000\t-84.2400001000\t75.125\t1\n"
    "4\t0\t2\t20\t0.0\t0.0\t0.0\t0.0\t0.0000000000\t0.0000000000\t0.0\t1\n"
)


def test_golden_output_whole_file(tmp_path):
    assert waypoints.dumps(small_mission()) == GOLDEN
    path = write_mission(small_mission(), tmp_path / "m.waypoints")
    assert path.read_bytes() == GOLDEN.encode("ascii")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.waypoints"]


@pytest.mark.parametrize("make", [ardupilot_mission, px4_mission], ids=["ardupilot", "px4"])
def test_round_trip_is_exact(make):
    mission = make()
    got = waypoints.loads(waypoints.dumps(mission))
    # A .waypoints file records neither the planned speed nor, for PX4, the home position.
    want = stripped(mission, cruise_speed_m_s=NAN)
    if mission.autopilot is Autopilot.PX4:
        want = dataclasses.replace(want, home_lat_deg=NAN, home_lon_deg=NAN, home_amsl_m=NAN)
    assert_same_mission(got, want)
    # lat/lon with 10 decimals are bit-exact for values on MISSION_ITEM_INT's 1e-7 grid
    assert [i.lat_deg for i in got.items] == [i.lat_deg for i in mission.items]
    assert [i.lon_deg for i in got.items] == [i.lon_deg for i in mission.items]
    assert [i.z_m for i in got.items] == [i.z_m for i in mission.items]


def test_round_trip_of_arbitrary_floats_within_1e7_degree_and_1_mm():
    rng = np.random.default_rng(7)
    n = 300
    lat = rng.uniform(-90.0, 90.0, n)
    lon = rng.uniform(-180.0, 180.0, n)
    z = rng.uniform(-500.0, 9000.0, n)
    p = rng.normal(0.0, 1e3, (4, n)) * rng.choice([1e-9, 1.0, 1e9], (4, n))
    items = [home_item(lat_deg=float(lat[0]), lon_deg=float(lon[0]), amsl_m=float(z[0]))]
    items += [
        MissionItem(seq=k, frame=int(rng.choice([0, 3, 10])), command=16, param1=float(p[0, k]), param2=float(p[1, k]),
                    param3=float(p[2, k]), param4=float(p[3, k]), lat_deg=float(lat[k]), lon_deg=float(lon[k]), z_m=float(z[k]))
        for k in range(1, n)
    ]
    mission = Mission(items=tuple(items), home_lat_deg=float(lat[0]), home_lon_deg=float(lon[0]), home_amsl_m=float(z[0]))
    got = waypoints.loads(waypoints.dumps(mission))
    assert_same_mission(got, mission, latlon_tol_deg=1e-7, alt_tol_m=1e-3)
    err = max(max(abs(g.lat_deg - w.lat_deg), abs(g.lon_deg - w.lon_deg)) for g, w in zip(got.items, mission.items, strict=True))
    assert err <= 0.5e-10  # 10 decimals
    assert [(g.param1, g.param2, g.param3, g.param4, g.z_m) for g in got.items] == [
        (w.param1, w.param2, w.param3, w.param4, w.z_m) for w in mission.items
    ]


def test_superseded_int_frames_read_as_their_plain_frames_and_terrain_stays_terrain():
    text = (
        "QGC WPL 110\n"
        "0\t1\t5\t16\t0\t0\t0\t0\t36.59\t-84.25\t400\t1\n"
        "1\t0\t6\t16\t0\t0\t0\t0\t36.60\t-84.25\t50\t1\n"
        "2\t0\t11\t16\t0\t0\t0\t0\t36.61\t-84.25\t60\t1\n"
        "3\t0\t10\t16\t0\t0\t0\t0\t36.62\t-84.25\t70\t1\n"
        "4\t0\t0\t16\t0\t0\t0\t0\t36.63\t-84.25\t480\t1\n"
        "5\t0\t3\t16\t0\t0\t0\t0\t36.64\t-84.25\t80\t1\n"
    )
    mission = waypoints.loads(text)
    assert [item.frame for item in mission.items] == [0, 3, 10, 10, 0, 3]
    assert [item.z_m for item in mission.items] == [400.0, 50.0, 60.0, 70.0, 480.0, 80.0]
    assert mission.autopilot is Autopilot.ARDUPILOT  # line 0 is a home line (frame 5 = 0)
    assert (mission.home_lat_deg, mission.home_lon_deg, mission.home_amsl_m) == (36.59, -84.25, 400.0)
    # written back in the canonical numbers
    assert [line.split("\t")[2] for line in waypoints.dumps(mission).splitlines()[1:]] == ["0", "3", "10", "10", "0", "3"]


def test_flavour_is_inferred_from_the_home_line_or_given():
    assert waypoints.loads(waypoints.dumps(ardupilot_mission())).autopilot is Autopilot.ARDUPILOT
    assert waypoints.loads(waypoints.dumps(px4_mission())).autopilot is Autopilot.PX4
    forced = waypoints.loads(waypoints.dumps(ardupilot_mission()), autopilot="px4")
    assert forced.autopilot is Autopilot.PX4 and math.isnan(forced.home_lat_deg)
    assert waypoints.loads("QGC WPL 110\n").autopilot is Autopilot.PX4  # no items, no home
    with pytest.raises(ValueError, match=r"^autopilot: expected 'ardupilot' or 'px4', got 'apm'$"):
        waypoints.loads(GOLDEN, autopilot="apm")


def test_reads_a_mission_planner_file():
    # Mission Planner: 8 decimals, home line current 1 in frame 0, CRLF line ends.
    text = (
        "QGC WPL 110\r\n"
        "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.36326200\t149.16523700\t584.090000\t1\r\n"
        "1\t0\t3\t22\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36128180\t149.16505550\t20.000000\t1\r\n"
        "2\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36049370\t149.16383240\t100.000000\t1\r\n"
        "\r\n"
    )
    mission = waypoints.loads(text, "mp.waypoints")
    assert mission.autopilot is Autopilot.ARDUPILOT
    assert [i.seq for i in mission.items] == [0, 1, 2]
    assert mission.items[2].lat_deg == -35.3604937 and mission.items[2].z_m == 100.0
    assert mission.home_amsl_m == 584.09


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "m.waypoints:1: header: expected 'QGC WPL 110', got an empty file"),
        ("QGC WPL 120\n", "m.waypoints:1: header: expected 'QGC WPL 110', got 'QGC WPL 120'"),
        (GOLDEN.replace("\t412.25\t1\n", "\t412.25\n"), "m.waypoints:2: fields: expected 12 tab-separated fields, got 11"),
        (GOLDEN.replace("3\t0\t10\t16", "3\t0\tten\t16"), "m.waypoints:5: frame: expected an integer, got 'ten'"),
        (GOLDEN.replace("2\t0\t2\t178", "2\t0\t2\t178.0"), "m.waypoints:4: command: expected an integer, got '178.0'"),
        (GOLDEN.replace("36.6000000000", "36,6"), "m.waypoints:5: lat_deg: expected a number, got '36,6'"),
        (GOLDEN.replace("\t75.125\t", "\t75m\t"), "m.waypoints:5: z_m: expected a number, got '75m'"),
    ],
    ids=["empty", "header", "fields", "frame", "command", "lat", "alt"],
)
def test_reader_errors_name_file_line_field_and_reason(text, message):
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(text, "m.waypoints")
    assert str(info.value) == message


def test_reader_keeps_bad_values_for_validation_to_report():
    text = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tnan\t-84.25\t400\t1\n"
            "1\t0\t99\t16\t0\t0\t0\t0\t91.5\t-84.25\t50\t1\n1\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n")
    mission = waypoints.loads(text)
    assert math.isnan(mission.items[0].lat_deg)
    assert (mission.items[1].frame, mission.items[1].lat_deg) == (99, 91.5)
    assert [i.seq for i in mission.items] == [0, 1, 1]


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: _item(m, 3, lat_deg=91.0), "out.waypoints: item 3: lat_deg: must be within [-90, 90] degrees, got 91.0"),
        (lambda m: _item(m, 3, lon_deg=NAN), "out.waypoints: item 3: lon_deg: must be within [-180, 180] degrees, got nan"),
        (lambda m: _item(m, 3, z_m=math.inf), "out.waypoints: item 3: z_m: must be finite or NaN, got inf"),
        (lambda m: _item(m, 3, z_m=NAN), "out.waypoints: item 3: z_m: must be finite, got nan"),
        (lambda m: _item(m, 2, seq=7), "out.waypoints: item 2: seq: expected 2 (items must be in seq order), got 7"),
        (lambda m: _item(m, 3, frame=1), "out.waypoints: item 3: frame: a position command needs MAV_FRAME 0, 3 or 10 (or 5, 6, 11), got 1"),
        (lambda m: _item(m, 1, current=2), "out.waypoints: item 1: current: must be 0 or 1, got 2"),
        (lambda m: dataclasses.replace(m, home_lat_deg=36.6),
         "out.waypoints: home_lat_deg: 36.6 differs from item 0's 36.5912345 (ArduPilot's home is item 0)"),
        (lambda m: dataclasses.replace(m, items=m.items[1:]), "out.waypoints: item 0: seq: expected 0 (items must be in seq order), got 1"),
    ],
    ids=["lat", "lon-nan", "alt-inf", "alt-nan", "seq", "frame", "current", "home", "no-home"],
)
def test_writer_refuses_before_the_first_byte_and_leaves_no_file(tmp_path, change, message):
    target = tmp_path / "out.waypoints"
    with pytest.raises(MissionFormatError) as info:
        write_mission(change(small_mission()), target)
    assert str(info.value) == message.replace("out.waypoints", str(target))
    assert list(tmp_path.iterdir()) == []


def test_refusal_does_not_touch_an_existing_file(tmp_path):
    target = tmp_path / "m.waypoints"
    target.write_text("previous\n")
    with pytest.raises(MissionFormatError):
        write_mission(_item(small_mission(), 3, lat_deg=-95.0), target)
    assert target.read_text() == "previous\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.waypoints"]


def _item(mission: Mission, index: int, **changes) -> Mission:
    items = list(mission.items)
    items[index] = dataclasses.replace(items[index], **changes)
    return dataclasses.replace(mission, items=tuple(items))


# --------------------------------------------------------------------------- pymavlink


_PYMAVLINK_DUMP = r"""
import json, math, sys
from pymavlink import mavwp
loader = mavwp.MAVWPLoader()
n = loader.load(sys.argv[1])
out = []
for i in range(loader.count()):
    w = loader.wp(i)
    out.append([w.seq, w.frame, w.command, w.current, w.autocontinue,
                *[None if math.isnan(v) else v for v in (w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z)],
                type(w).__name__])
print(json.dumps({"n": n, "items": out}))
"""


@pytest.mark.parametrize("mavlink20", [False, True], ids=["mavlink1", "mavlink2"])
@pytest.mark.parametrize("make", [ardupilot_mission, px4_mission], ids=["ardupilot", "px4"])
def test_pymavlink_mavwploader_reads_the_same_items(tmp_path, make, mavlink20):
    """pymavlink's MAVWPLoader (MAVProxy's loader) reads our file with the same items.

    It keeps x/y/z as Python floats (MISSION_ITEM), so lat/lon compare to 1e-7 degree and
    better; MAVLINK20 only adds the mission type.  Run in a subprocess: pymavlink picks its
    MAVLink version from the environment at import.
    """
    mission = make()
    path = write_mission(mission, tmp_path / "m.waypoints")
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    if mavlink20:
        env["MAVLINK20"] = "1"
    out = subprocess.run([sys.executable, "-c", _PYMAVLINK_DUMP, str(path)], capture_output=True, text=True, env=env, timeout=60,
                         check=False)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout)
    assert loaded["n"] == len(mission.items)
    for got, want in zip(loaded["items"], mission.items, strict=True):
        seq, frame, command, current, auto, p1, p2, p3, p4, x, y, z, kind = got
        assert kind == "MAVLink_mission_item_message"
        assert (seq, frame, command, current, auto) == (want.seq, want.frame, want.command, want.current, want.autocontinue)
        for g, w in zip((p1, p2, p3, p4), (want.param1, want.param2, want.param3, want.param4), strict=True):
            assert (g is None and math.isnan(w)) or g == w
        assert abs(x - want.lat_deg) <= 1e-7 and abs(y - want.lon_deg) <= 1e-7
        assert abs(z - want.z_m) <= 1e-3


def test_read_mission_dispatches_and_passes_the_flavour(tmp_path):
    path = write_mission(px4_mission(), tmp_path / "m.WAYPOINTS")
    assert read_mission(path).autopilot is Autopilot.PX4
    assert read_mission(path, autopilot=Autopilot.ARDUPILOT).autopilot is Autopilot.ARDUPILOT
    with pytest.raises(MissionFormatError) as info:
        read_mission(tmp_path / "missing.waypoints")
    assert str(info.value) == f"{tmp_path / 'missing.waypoints'}: no such mission file"
    bad = tmp_path / "latin1.waypoints"
    bad.write_bytes(b"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1 \xe9\n")
    with pytest.raises(MissionFormatError) as info:
        read_mission(bad)
    assert str(info.value) == f"{bad}: encoding: not UTF-8 text (byte 37)"
