"""QGroundControl .plan: golden output, exact round trips, reader errors, MAVSDK's plan import."""

from __future__ import annotations

import dataclasses
import json
import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from gcsplan.errors import MissionFormatError
from gcsplan.mission.formats import MavType, qgc_plan, read_mission, write_mission
from gcsplan.mission.items import Mission, MissionItem, degrees_to_int, home_item
from gcsplan.scenario import Autopilot

from mission_samples import NAN, ardupilot_mission, assert_same_mission, px4_mission, small_mission, stripped

GOLDEN = Path(__file__).resolve().parent / "golden"


def test_golden_output_whole_file(tmp_path):
    want = (GOLDEN / "small.plan").read_text()
    assert qgc_plan.dumps(small_mission()) == want
    path = write_mission(small_mission(), tmp_path / "m.plan")
    assert path.read_text() == want
    assert [p.name for p in tmp_path.iterdir()] == ["m.plan"]


@pytest.mark.parametrize("make", [ardupilot_mission, px4_mission, small_mission], ids=["ardupilot", "px4", "small"])
def test_round_trip_gives_back_the_same_mission(make):
    mission = make()
    got = qgc_plan.loads(qgc_plan.dumps(mission))
    assert_same_mission(got, stripped(mission), latlon_tol_deg=0.0, alt_tol_m=0.0)  # JSON numbers are exact


def test_round_trip_of_arbitrary_floats_is_exact():
    rng = np.random.default_rng(11)
    n = 200
    lat, lon, z = rng.uniform(-90, 90, n), rng.uniform(-180, 180, n), rng.uniform(-400, 9000, n)
    items = [home_item(lat_deg=float(lat[0]), lon_deg=float(lon[0]), amsl_m=float(z[0]))]
    items += [
        MissionItem(seq=k, frame=int(rng.choice([0, 3, 10])), command=16, param1=float(rng.normal()), param2=float(rng.normal() * 1e-9),
                    param3=float(rng.normal() * 1e12), param4=NAN, lat_deg=float(lat[k]), lon_deg=float(lon[k]), z_m=float(z[k]))
        for k in range(1, n)
    ]
    mission = Mission(items=tuple(items), home_lat_deg=float(lat[0]), home_lon_deg=float(lon[0]), home_amsl_m=float(z[0]),
                      cruise_speed_m_s=17.25)
    assert_same_mission(qgc_plan.loads(qgc_plan.dumps(mission)), mission, latlon_tol_deg=0.0, alt_tol_m=0.0)


def test_plan_structure_follows_qgroundcontrol():
    plan = json.loads(qgc_plan.dumps(ardupilot_mission()))
    assert (plan["fileType"], plan["version"], plan["groundStation"]) == ("Plan", 1, "gcsplan")
    assert plan["geoFence"] == {"version": 2, "polygons": [], "circles": []}
    assert plan["rallyPoints"] == {"version": 2, "points": []}
    m = plan["mission"]
    # vehicleType: the mission's, 0 (generic) when unknown, never a guess
    assert (m["version"], m["firmwareType"], m["vehicleType"], m["cruiseSpeed"], m["hoverSpeed"]) == (2, 3, 0, 19.73, 19.73)
    assert m["plannedHomePosition"] == [36.5912345, -84.2512345, 412.25]
    items = m["items"]
    assert len(items) == len(ardupilot_mission().items) - 1  # the home is plannedHomePosition, not an item
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert all(i["type"] == "SimpleItem" and i["autoContinue"] is True and len(i["params"]) == 7 for i in items)
    by_command = [(i["command"], i["frame"], i.get("AltitudeMode"), i.get("Altitude"), i.get("AMSLAltAboveTerrain")) for i in items]
    assert by_command == [
        (22, 3, 1, 40.0, 452.25),
        (178, 2, None, None, None),
        (16, 3, 1, 61.125, 473.375),
        (16, 0, 2, 498.75, 498.75),
        (16, 10, 4, 80.0, None),
        (19, 3, 1, 90.0, 502.25),
        (177, 2, None, None, None),
        (20, 2, None, None, None),
    ]
    assert items[2]["params"][3] is None  # NaN as null
    assert items[6]["params"][0] == 3  # DO_JUMP to seq 3 = the item with doJumpId 3
    px4 = json.loads(qgc_plan.dumps(px4_mission(), vehicle_type=MavType.FIXED_WING))["mission"]
    assert (px4["firmwareType"], px4["vehicleType"], px4["plannedHomePosition"]) == (12, 1, [47.3977419, 8.5455938, 488.0])
    assert px4["items"][4]["params"][0] == 3  # DO_JUMP to seq 2 = PX4's third item, doJumpId 3


def test_current_is_the_conventional_item():
    ap = qgc_plan.loads(qgc_plan.dumps(ardupilot_mission()))
    assert [i.current for i in ap.items][:3] == [1, 0, 0]  # ArduPilot: the home item
    px4 = qgc_plan.loads(qgc_plan.dumps(px4_mission()))
    assert [i.current for i in px4.items][:3] == [1, 0, 0]  # PX4: the first item


def test_superseded_int_frames_read_as_their_plain_frames_and_terrain_stays_terrain():
    plan = json.loads(qgc_plan.dumps(small_mission()))
    plan["mission"]["items"][0]["frame"] = 6  # relative (AltitudeMode 1)
    plan["mission"]["items"][2]["frame"] = 11  # terrain (AltitudeMode 4)
    got = qgc_plan.loads(json.dumps(plan))
    assert [i.frame for i in got.items] == [0, 3, 2, 10, 2]
    assert_same_mission(got, stripped(small_mission()), latlon_tol_deg=0.0, alt_tol_m=0.0)


def _plan_with(edit) -> str:
    plan = json.loads(qgc_plan.dumps(small_mission()))
    edit(plan)
    return json.dumps(plan, indent=4)


def _set(path, value):
    def edit(plan):
        node = plan
        for key in path[:-1]:
            node = node[key]
        if value is _DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value

    return edit


_DELETE = object()
_ITEMS = ("mission", "items")


@pytest.mark.parametrize(
    "text, message",
    [
        ("{\n  \"fileType\": \"Plan\",\n  oops\n}", "m.plan:3: json: Expecting property name enclosed in double quotes (column 3)"),
        ("[1, 2]", "m.plan: plan: expected an object, got an array"),
        (_plan_with(_set(("fileType",), "Mission")), 'm.plan: fileType: expected "Plan", got "Mission"'),
        (_plan_with(_set(("version",), 2)), "m.plan: version: expected 1, got 2"),
        (_plan_with(_set(("mission", "version"), 1)), "m.plan: mission.version: expected 2, got 1"),
        (_plan_with(_set(("mission", "firmwareType"), 0)), "m.plan: mission.firmwareType: expected 3 (ArduPilot) or 12 (PX4), got 0"),
        (_plan_with(_set(("mission", "plannedHomePosition"), [36.6, -84.2])),
         "m.plan: mission.plannedHomePosition: expected [lat, lon, alt], got 2 values"),
        (_plan_with(_set(("mission", "plannedHomePosition", 2), None)),
         "m.plan: mission.plannedHomePosition[2]: ArduPilot's home item needs a number (alt), got null"),
        (_plan_with(_set(("mission", "items"), {})), "m.plan: mission.items: expected an array, got an object"),
        (_plan_with(_set((*_ITEMS, 3, "frame"), "x")), 'm.plan: mission.items[3].frame: expected an integer, got "x"'),
        (_plan_with(_set((*_ITEMS, 2, "AltitudeMode"), 2)),
         "m.plan: mission.items[2].AltitudeMode: 2 (AMSL) contradicts frame 10 (terrain); refusing to guess which altitude is meant"),
        (_plan_with(_set((*_ITEMS, 2, "frame"), 0)),
         "m.plan: mission.items[2].AltitudeMode: 4 (terrain frame) contradicts frame 0 (AMSL); refusing to guess which altitude is meant"),
        (_plan_with(_set((*_ITEMS, 0, "Altitude"), 35.0)), "m.plan: mission.items[0].Altitude: 35.0 differs from params[6] 30.0"),
        (_plan_with(_set((*_ITEMS, 0, "AMSLAltAboveTerrain"), _DELETE)),
         "m.plan: mission.items[0].AMSLAltAboveTerrain: missing (required with AltitudeMode)"),
        (_plan_with(_set((*_ITEMS, 1, "params"), [1, 18.5, -1, 0, 0, 0])), "m.plan: mission.items[1].params: expected 7 numbers, got 6"),
        (_plan_with(_set((*_ITEMS, 1, "params", 1), "fast")), 'm.plan: mission.items[1].params[1]: expected a number or null, got "fast"'),
        (_plan_with(_set((*_ITEMS, 1, "autoContinue"), 1)), "m.plan: mission.items[1].autoContinue: expected true or false, got 1"),
        (_plan_with(_set((*_ITEMS, 1, "command"), _DELETE)), "m.plan: mission.items[1].command: missing"),
        (_plan_with(_set((*_ITEMS, 3, "doJumpId"), 2)), "m.plan: mission.items[3].doJumpId: 2 is also the doJumpId of an earlier item"),
        (_plan_with(_set((*_ITEMS, 3, "doJumpId"), 0)), "m.plan: mission.items[3].doJumpId: must be > 0, got 0"),
        (_plan_with(_set((*_ITEMS, 1, "type"), "ComplexItem")),
         "m.plan: mission.items[1].type: ComplexItem (?) is not supported; save it as simple items first"),
        (_plan_with(_set(("geoFence",), _DELETE)), "m.plan: geoFence: missing"),
        (_plan_with(_set(("rallyPoints", "version"), 1)), "m.plan: rallyPoints.version: expected 2, got 1"),
    ],
    ids=["json", "not-object", "fileType", "version", "mission-version", "firmware", "home-len", "home-null", "items", "frame",
         "amsl-for-terrain", "terrain-for-amsl", "altitude", "alt-keys", "params-len", "param", "autoContinue", "command",
         "doJumpId-dup", "doJumpId-zero", "complex", "no-geofence", "rally-version"],
)
def test_reader_errors_name_the_json_path(text, message):
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(text, "m.plan")
    assert str(info.value) == message


def test_do_jump_targets_are_doJumpIds_in_the_file_and_seqs_in_the_mission():
    for make in (ardupilot_mission, px4_mission):
        mission = make()
        plan = json.loads(qgc_plan.dumps(mission))
        got = qgc_plan.loads(json.dumps(plan))
        jumps = [i for i in got.items if i.command == 177]
        assert [j.param1 for j in jumps] == [i.param1 for i in mission.items if i.command == 177]
    plan = json.loads(qgc_plan.dumps(px4_mission()))
    plan["mission"]["items"][4]["params"][0] = 9
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(json.dumps(plan), "m.plan")
    assert str(info.value) == "m.plan: mission.items[4].params[0]: DO_JUMP target doJumpId 9.0 is not in the plan"


def test_calculated_above_terrain_reads_as_amsl_with_a_note():
    plan = json.loads(qgc_plan.dumps(small_mission()))
    item = plan["mission"]["items"][2]
    item.update(frame=0, AltitudeMode=3, Altitude=60.0, AMSLAltAboveTerrain=None)
    item["params"][6] = 512.5
    got = qgc_plan.loads(json.dumps(plan), "m.plan")
    assert (got.items[3].frame, got.items[3].z_m) == (0, 512.5)
    assert got.notes == (
        "m.plan: mission.items[2]: AltitudeMode 3 (calculated above terrain) read as AMSL (frame 0), 512.5 m from params[6]",
    )


def test_reads_a_qgroundcontrol_written_plan():
    # Shaped like QGroundControl 4.x output: extra keys, integers for floats, no AltitudeMode on old items.
    text = json.dumps({
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5, "vehicleType": 2, "version": 2,
            "plannedHomePosition": [47.3977419, 8.5455938, 487.9],
            "items": [
                {"AMSLAltAboveTerrain": None, "Altitude": 50, "AltitudeMode": 1, "autoContinue": True, "command": 22,
                 "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, 47.3977419, 8.5455938, 50], "type": "SimpleItem"},
                {"autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
                 "params": [0, 0, 0, None, 47.3985, 8.5466, 50], "type": "SimpleItem"},
            ],
        },
    })
    got = qgc_plan.loads(text)
    assert got.autopilot is Autopilot.PX4 and got.cruise_speed_m_s == 15.0
    assert [(i.seq, i.current, i.frame, i.command, i.z_m) for i in got.items] == [(0, 1, 3, 22, 50.0), (1, 0, 3, 16, 50.0)]


@pytest.mark.parametrize(
    "mission, message",
    [
        (dataclasses.replace(px4_mission(), home_amsl_m=NAN),
         "out.plan: mission.plannedHomePosition: needs the mission's home position (home_lat_deg, home_lon_deg, home_amsl_m), which is unknown"),
        (dataclasses.replace(small_mission(), items=(dataclasses.replace(small_mission().items[0], frame=3, z_m=0.0), *small_mission().items[1:]),
                             home_amsl_m=NAN),
         "out.plan: mission.plannedHomePosition: needs item 0's altitude AMSL; item 0 is in frame 3 and home_amsl_m is unknown"),
        (dataclasses.replace(px4_mission(), items=(*px4_mission().items[:4], dataclasses.replace(px4_mission().items[4], param1=9.0),
                                                   px4_mission().items[5])),
         "out.plan: item 4: param1: DO_JUMP target 9.0 is not an item of the plan"),
        (dataclasses.replace(small_mission(), items=(*small_mission().items[:3], dataclasses.replace(small_mission().items[3], mission_type=1),
                                                     small_mission().items[4])),
         "out.plan: item 3: mission_type: only mission items (0) can be written, got 1"),
    ],
    ids=["px4-home", "ardupilot-home-alt", "jump", "mission-type"],
)
def test_writer_refuses_before_the_first_byte_and_leaves_no_file(tmp_path, mission, message):
    target = tmp_path / "out.plan"
    with pytest.raises(MissionFormatError) as info:
        write_mission(mission, target)
    assert str(info.value) == message.replace("out.plan", str(target))
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_no_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(MissionFormatError) as info:
        write_mission(small_mission(), blocker / "m.plan")
    assert str(info.value).startswith(f"{blocker / 'm.plan'}: cannot write: ")
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_read_mission_checks_a_given_flavour(tmp_path):
    path = write_mission(px4_mission(), tmp_path / "m.plan")
    assert read_mission(path, autopilot="px4").autopilot is Autopilot.PX4
    with pytest.raises(MissionFormatError) as info:
        read_mission(path, autopilot="ardupilot")
    assert str(info.value) == f"{path}: mission.firmwareType: the plan is for px4, not ardupilot"


# --------------------------------------------------------------------------- MAVSDK


@contextmanager
def mavsdk_mission_raw(autopilot: Autopilot, timeout_s: float = 5.0):
    """MAVSDK's MissionRaw plugin on a System made from one heartbeat fed through ``raw://``.

    mavsdk >= 4 is the native binding (ctypes): ``System()`` cannot be constructed; a
    ``Mavsdk`` with a ``raw://`` connection discovers an autopilot from one HEARTBEAT passed
    in with ``pass_received_raw_bytes``, and the heartbeat's autopilot decides whether the
    plan import inserts ArduPilot's home item.  No socket is opened.
    """
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mav

    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        sdk.subscribe_raw_bytes_to_be_sent(lambda data: None)  # MAVSDK's own heartbeats go nowhere
        assert sdk.add_any_connection("raw://") == mavsdk.ConnectionResult.SUCCESS
        link = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        firmware = mav.MAV_AUTOPILOT_ARDUPILOTMEGA if autopilot is Autopilot.ARDUPILOT else mav.MAV_AUTOPILOT_PX4
        heartbeat = link.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, firmware, 0, 0, mav.MAV_STATE_STANDBY)
        sdk.pass_received_raw_bytes(bytes(heartbeat.pack(link)))
        system = sdk.first_autopilot(timeout_s)
        assert system is not None, f"MAVSDK discovered no autopilot within {timeout_s} s"
        yield MissionRaw(system)
    finally:
        sdk.destroy()


def _assert_mavsdk_items_match(imported, mission: Mission) -> None:
    assert len(imported) == len(mission.items)
    f32 = np.float32
    for got, want in zip(imported, mission.items, strict=True):
        assert got.seq == want.seq
        assert (got.command, got.autocontinue, got.mission_type) == (want.command, want.autocontinue, want.mission_type)
        if want.seq == 0 and mission.has_home_item:
            assert got.frame == 5  # MAVSDK writes the home item in GLOBAL_INT, a synonym of our frame 0
        else:
            assert got.frame == want.frame
        want_params = [want.param1, want.param2, want.param3, want.param4]
        if want.command == 177 and not mission.has_home_item:
            # MAVSDK copies DO_JUMP's param1 verbatim: the target's doJumpId, which QGroundControl
            # maps back to a seq and MAVSDK does not; for PX4 (no home item) it is the seq + 1.
            want_params[0] += 1
        for g, w in zip((got.param1, got.param2, got.param3, got.param4), want_params, strict=True):
            assert (math.isnan(g) and math.isnan(w)) or g == f32(w)
        if want.has_position:
            assert (got.x, got.y) == (degrees_to_int(want.lat_deg), degrees_to_int(want.lon_deg))
        assert abs(got.z - want.z_m) <= 1e-3 * max(1.0, abs(want.z_m) / 1e3)  # float32
    # MAVSDK marks the first plan item current; for ArduPilot gcsplan marks the home item.
    first = 1 if mission.has_home_item else 0
    assert [i.current for i in imported] == [1 if k == first else 0 for k in range(len(imported))]


@pytest.mark.parametrize("make", [ardupilot_mission, px4_mission, small_mission], ids=["ardupilot", "px4", "small"])
def test_mavsdk_imports_our_plan_with_the_same_items(tmp_path, make):
    mission = make()
    path = write_mission(mission, tmp_path / "m.plan")
    with mavsdk_mission_raw(mission.autopilot) as mission_raw:
        from_file = mission_raw.import_qgroundcontrol_mission(str(path))
        from_text = mission_raw.import_qgroundcontrol_mission_from_string(path.read_text())
    for imported in (from_file, from_text):
        _assert_mavsdk_items_match(imported.mission_items, mission)
        assert imported.geofence_items == [] and imported.rally_items == []


def test_mavsdk_refuses_a_plan_without_rally_points_as_we_do(tmp_path):
    plan = json.loads(qgc_plan.dumps(px4_mission()))
    del plan["rallyPoints"]
    text = json.dumps(plan)
    with mavsdk_mission_raw(Autopilot.PX4) as mission_raw:
        from mavsdk.plugins.mission_raw.mission_raw import MissionRawError

        with pytest.raises(MissionRawError):
            mission_raw.import_qgroundcontrol_mission_from_string(text)
    with pytest.raises(MissionFormatError, match=r"^m.plan: rallyPoints: missing$"):
        qgc_plan.loads(text, "m.plan")
