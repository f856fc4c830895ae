"""Reading a mission back and comparing it item by item; the wire codec it relies on."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

import gcsplan
from gcsplan.link.codec import item_to_message, message_to_item, opaque_id_of, result_name
from gcsplan.link.protocol import run_upload
from gcsplan.link.verify import ardupilot_stored_cm, compare_missions
from gcsplan.mission.items import Mission, MissionItem
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, Fault, SimulatedLink
from sitl_fixtures.missions import expected_wire, sample_mission

UP_S = 60.0  # the fake booted a minute before the link: its mission store is ready


def _mav(system=255, component=190):
    return mavlink2.MAVLink(None, srcSystem=system, srcComponent=component)


def _through_the_wire(msg):
    parser = _mav(1, 1)
    return parser.parse_buffer(msg.pack(_mav()))[0]


# -- codec ------------------------------------------------------------------------------------

@pytest.mark.parametrize("lat, lon", [(47.3977419, 8.5455938), (-35.3632621, 149.1652374), (89.9999999, -179.9999999)])
def test_positions_survive_the_wire_to_1e_7_degree(lat, lon):
    item = MissionItem(seq=3, frame=3, command=16, lat_deg=lat, lon_deg=lon, z_m=123.45)
    back = message_to_item(_through_the_wire(item_to_message(_mav(), item, 1, 1)))
    assert round(back.lat_deg * 1e7) == round(lat * 1e7) and round(back.lon_deg * 1e7) == round(lon * 1e7)
    assert abs(back.lat_deg - lat) < 0.6e-7 and back.z_m == pytest.approx(123.45, abs=1e-5)


def test_superseded_int_frames_are_sent_and_read_as_plain_frames():
    for sent, plain in ((5, 0), (6, 3), (11, 10)):
        item = MissionItem(seq=0, frame=sent, command=16, lat_deg=1.0, lon_deg=2.0)
        msg = item_to_message(_mav(), item, 1, 1)
        assert msg.frame == plain and msg.x == 10_000_000
        vehicle_msg = _mav(1, 1).mission_item_int_encode(255, 190, 0, sent, 16, 0, 1, 0, 0, 0, 0, 10_000_000, 20_000_000, 5.0, 0)
        assert message_to_item(_through_the_wire(vehicle_msg)).frame == plain


def test_params_5_and_6_of_items_without_a_position_are_unscaled():
    item = MissionItem(seq=1, frame=2, command=177, param1=2.0, param2=3.0, lat_deg=0.0)  # DO_JUMP
    assert item_to_message(_mav(), item, 1, 1).x == 0
    item = MissionItem(seq=1, frame=2, command=31000, lat_deg=42.0, lon_deg=-7.0)
    msg = item_to_message(_mav(), item, 1, 1)
    assert (msg.x, msg.y) == (42, -7)
    assert message_to_item(_through_the_wire(msg)).lat_deg == 42.0


def test_deprecated_mission_item_is_read():
    msg = _mav(1, 1).mission_item_encode(255, 190, 4, 3, 16, 0, 1, 0, 2.0, 0, 0, 47.25, 8.5, 60.0, 0)
    item = message_to_item(_through_the_wire(msg))
    assert (item.seq, item.frame, item.param2, item.z_m) == (4, 3, 2.0, 60.0)
    assert item.lat_deg == pytest.approx(47.25, abs=1e-5)


def test_opaque_id_is_read_from_the_extension_bytes():
    vehicle = FakeVehicle(PX4, uptime_s=UP_S)
    frame = vehicle._ack((255, 190), 0, 0, opaque_id=0xDEADBEEF)
    msg = _mav().parse_buffer(frame)[0]
    assert msg.get_type() == "MISSION_ACK" and opaque_id_of(msg) == 0xDEADBEEF
    plain = _through_the_wire(_mav(1, 1).mission_ack_encode(255, 190, 0, 0))
    assert opaque_id_of(plain) == 0


def test_result_names():
    assert result_name(4) == "MAV_MISSION_NO_SPACE (4)"
    assert result_name(13) == "MAV_MISSION_INVALID_SEQUENCE (13)"
    assert result_name(99) == "MAV_MISSION_RESULT 99"
    assert gcsplan.MissionResult.INVALID_PARAM5_X == 10


# -- comparison -------------------------------------------------------------------------------

def test_compare_tolerances():
    mission = sample_mission(6, "px4")
    items = list(mission.items)
    wp = items[2]
    assert wp.command == 16
    same = dataclasses.replace(wp, lat_deg=wp.lat_deg + 0.4e-7, z_m=wp.z_m + 1e-9, current=1)
    items_on_board = items[:2] + [same] + items[3:]
    on_board = dataclasses.replace(mission, items=tuple(items_on_board))
    assert compare_missions(mission, on_board) == ((), ("opaque_id: the vehicle gives none",))

    off = dataclasses.replace(wp, lat_deg=wp.lat_deg + 3e-7, z_m=wp.z_m + 0.004, param2=2.5)
    mismatches, _ = compare_missions(mission, dataclasses.replace(mission, items=tuple(items[:2] + [off] + items[3:])))
    assert [m.field for m in mismatches] == ["param2", "lat_deg", "z_m"]
    assert str(mismatches[0]) == "item 2: param2: uploaded 2.0, on board 2.5"


def test_ardupilot_compares_truncated_centimetres_and_skips_home():
    mission = sample_mission(6, "ardupilot")
    items = [dataclasses.replace(it, z_m=float(round(it.z_m))) for it in mission.items]  # whole metres elsewhere
    home = dataclasses.replace(items[0], lat_deg=-35.0, lon_deg=149.0, z_m=584.0)
    wp = dataclasses.replace(items[2], z_m=65.70)
    uploaded = dataclasses.replace(mission, items=tuple([items[0], items[1], wp] + items[3:]))

    def on_board(z_m: float) -> Mission:
        return dataclasses.replace(mission, items=tuple([home, items[1], dataclasses.replace(wp, z_m=z_m)] + items[3:]))

    # ArduPlane SITL reads 65.70 back as 65.68999481 (6569 cm): that is a correct upload.
    mismatches, skipped = compare_missions(uploaded, on_board(65.68999481201172))
    assert mismatches == ()
    assert "item 0: the home position, which ArduPilot replaces" in skipped
    # Rounded (6570 cm) or one centimetre lower is not what ArduPilot stores: both are reported.
    for wrong in (65.69999694824219, 65.68):
        mismatches, _ = compare_missions(uploaded, on_board(wrong))
        assert [(m.seq, m.field) for m in mismatches] == [(2, "z_m")], wrong
    # PX4 keeps the float32: a centimetre is a difference there, and so is home.
    mismatches, _ = compare_missions(dataclasses.replace(uploaded, autopilot="px4"), on_board(65.68999481201172))
    assert {m.seq for m in mismatches} == {0, 2}


def _item(seq, command, frame, lat, lon, z, mission_type, param1=0.0, autocontinue=1):
    return MissionItem(seq=seq, frame=frame, command=command, lat_deg=lat, lon_deg=lon, z_m=z, param1=param1,
                       autocontinue=autocontinue, mission_type=mission_type)


def test_ardupilot_fence_and_rally_points_are_compared_as_arduplane_sitl_stores_them():
    # Read back from ArduPlane 4.7 SITL: autocontinue 0 everywhere, the breach return point in frame 0
    # without its altitude, a circle's radius exact, a rally point's altitude in whole metres (truncated).
    fence_up = (_item(0, 5001, 0, -35.3743732, 149.1452374, 0.0, 1, 4.0), _item(1, 5003, 0, -35.36, 149.16, 0.0, 1, 4500.25),
                _item(2, 5000, 3, -35.3622621, 149.1662374, 60.5, 1))
    fence_back = tuple(dataclasses.replace(it, autocontinue=0) for it in fence_up[:2]) + (
        dataclasses.replace(fence_up[2], frame=0, z_m=0.0, autocontinue=0),)
    rally_up = (_item(0, 5100, 3, -35.359, 149.171, 50.0, 2), _item(1, 5100, 3, -35.349, 149.186, 75.125, 2))
    rally_back = (dataclasses.replace(rally_up[0], autocontinue=0), dataclasses.replace(rally_up[1], z_m=75.0, autocontinue=0))

    def compare(up, back, autopilot="ardupilot"):
        kind = up[0].mission_type
        return compare_missions(Mission(items=up, autopilot=autopilot, mission_type=kind),
                                Mission(items=back, autopilot=autopilot, mission_type=kind))[0]

    assert compare(fence_up, fence_back) == () and compare(rally_up, rally_back) == ()
    # what ArduPilot does store is still compared
    moved = (fence_back[0], dataclasses.replace(fence_back[1], param1=4500.0), fence_back[2])
    assert [(m.seq, m.field) for m in compare(fence_up, moved)] == [(1, "param1")]
    low = (rally_back[0], dataclasses.replace(rally_back[1], z_m=74.0))
    assert [(m.seq, m.field, m.uploaded, m.on_board) for m in compare(rally_up, low)] == [(1, "z_m", 75.125, 74.0)]
    # other autopilots keep every field
    assert {m.field for m in compare(rally_up, rally_back, "px4")} == {"autocontinue", "z_m"}


def test_verify_of_fence_and_rally_on_the_fake_ardupilot_passes():
    link = SimulatedLink(FakeVehicle(ARDUPILOT, uptime_s=60.0))
    for up in ((_item(0, 5001, 0, -35.37, 149.14, 0.0, 1, 3.0), _item(1, 5001, 0, -35.33, 149.14, 0.0, 1, 3.0),
                _item(2, 5001, 0, -35.33, 149.20, 0.0, 1, 3.0), _item(3, 5000, 3, -35.36, 149.16, 60.5, 1)),
               (_item(0, 5100, 3, -35.349, 149.186, 75.125, 2),)):
        mission = Mission(items=up, autopilot="ardupilot", mission_type=up[0].mission_type)
        gcsplan.upload_mission(link, mission)
        check = gcsplan.verify_mission(link, mission)
        assert check.ok, check.message


@pytest.mark.parametrize(("z_m", "stored_cm"), [
    (65.70, 6569), (65.699, 6569), (65.705, 6570), (-3.337, -333), (0.004, 0), (-0.004, 0), (123.456789, 12345),
    (1000.019, 100001), (30.0, 3000), (2.675, 267), (600.017, 60001), (30.019, 3001), (80.01, 8001),
])
def test_ardupilot_centimetres_are_those_arduplane_sitl_stored(z_m, stored_cm):
    # Uploaded to ArduPlane 4.7 SITL and read back (../shared/sitl): truncated toward zero, in float32.
    assert ardupilot_stored_cm(z_m) == {stored_cm}


def test_arduplane_packs_waypoint_takeoff_and_loiter_params():
    lat, lon = -35.3632621, 149.1652374
    up = Mission(items=(
        MissionItem(seq=0, frame=0, command=16, lat_deg=lat, lon_deg=lon, z_m=584.0),
        MissionItem(seq=1, frame=3, command=16, param1=1.5, param2=2.3, param3=-7.7, param4=12.345, lat_deg=lat, lon_deg=lon, z_m=50),
        MissionItem(seq=2, frame=3, command=16, param2=300.0, param3=2.2, lat_deg=lat, lon_deg=lon, z_m=50),
        MissionItem(seq=3, frame=3, command=22, param1=12.34, lat_deg=lat, lon_deg=lon, z_m=30),
        MissionItem(seq=4, frame=3, command=17, param3=-75.5, lat_deg=lat, lon_deg=lon, z_m=80),
    ), autopilot="ardupilot")
    # What ArduPlane SITL returned for these params (items 1, 3, 4 measured as such).
    stored = {1: (0.0, 2.0, 255.0, 0.0), 2: (0.0, 255.0, 2.0, 0.0), 3: (12.0, 0.0, 0.0, 0.0), 4: (0.0, 0.0, -75.0, 0.0)}
    back = dataclasses.replace(up, items=tuple(
        dataclasses.replace(it, **dict(zip(("param1", "param2", "param3", "param4"), stored[it.seq], strict=True))) if it.seq in stored else it
        for it in up.items))
    assert compare_missions(up, back, vehicle_type=1)[0] == ()
    copter = compare_missions(up, back, vehicle_type=2)[0]  # no such packing known for other vehicles
    assert {(m.seq, m.field) for m in copter} == {(1, "param1"), (1, "param2"), (1, "param3"), (1, "param4"),
                                                 (2, "param2"), (2, "param3"), (3, "param1"), (4, "param3")}
    off = dataclasses.replace(back, items=back.items[:1] + (dataclasses.replace(back.items[1], param2=3.0),) + back.items[2:])
    assert [(m.seq, m.field) for m in compare_missions(up, off, vehicle_type=1)[0]] == [(1, "param2")]


def test_count_command_frame_and_nan_params():
    a = Mission(items=(MissionItem(seq=0, frame=3, command=16, param4=math.nan, lat_deg=1, lon_deg=2, z_m=3),), autopilot="px4")
    same_nan = dataclasses.replace(a, items=(dataclasses.replace(a.items[0], frame=6),))
    assert compare_missions(a, same_nan)[0] == ()
    other = dataclasses.replace(a, items=(dataclasses.replace(a.items[0], frame=0, param4=0.0), a.items[0]))
    fields = [m.field for m in compare_missions(a, other)[0]]
    assert fields == ["item count", "frame", "param4"]
    cmd = dataclasses.replace(a, items=(dataclasses.replace(a.items[0], command=17),))
    assert str(compare_missions(a, cmd)[0][0]) == "item 0: command: uploaded 16, on board 17"


def test_opaque_ids_are_compared_when_both_are_given():
    mission = sample_mission(4, "px4")
    assert compare_missions(mission, mission, opaque_id=5, on_board_opaque_id=5) == ((), ())
    mismatches, _ = compare_missions(mission, mission, opaque_id=5, on_board_opaque_id=6)
    assert str(mismatches[0]) == "opaque_id: uploaded 5, on board 6"


# -- verify against the fake vehicle -----------------------------------------------------------

def test_verify_ardupilot_altitudes_stored_in_centimetres():
    mission = sample_mission(12)
    assert any(abs(it.z_m * 100 - round(it.z_m * 100)) > 1e-3 for it in mission.items)  # some are off the cm grid
    link = SimulatedLink(FakeVehicle(ARDUPILOT, uptime_s=UP_S))
    gcsplan.upload_mission(link, mission)
    check = gcsplan.verify_mission(link, mission)
    assert check.ok, check.message
    assert check.message == "verify: 12 items match"
    back = check.download.mission
    assert back.items[0].lat_deg == -35.3632621  # the vehicle's home, not the planned one


def test_verify_is_exact_about_arbitrary_decimals_on_the_fake_ardupilot():
    # 5 % of arbitrary altitudes are more than 0.01 m above what ArduPilot stores: all must verify.
    rng = random.Random(7)
    base = sample_mission(200)
    items = [dataclasses.replace(it, z_m=round(rng.uniform(-20.0, 1500.0), rng.choice((2, 3, 6))))
             if it.command == 16 and it.seq > 0 else it for it in base.items]
    mission = dataclasses.replace(base, items=tuple(items))
    link = SimulatedLink(FakeVehicle(ARDUPILOT, uptime_s=UP_S))
    gcsplan.upload_mission(link, mission)
    check = gcsplan.verify_mission(link, mission)
    assert check.ok, check.message
    # The same mission one centimetre higher at one waypoint is not what the vehicle holds.
    wrong = list(items)
    wrong[57] = dataclasses.replace(wrong[57], z_m=wrong[57].z_m + 0.01)
    check = gcsplan.verify_mission(link, dataclasses.replace(mission, items=tuple(wrong)))
    assert [(m.seq, m.field) for m in check.mismatches] == [(57, "z_m")]


def test_verify_reports_an_item_the_vehicle_changed():
    mission = sample_mission(8)
    link = SimulatedLink(FakeVehicle(ARDUPILOT, faults=[Fault.ALTER_STORED_ITEM_2], uptime_s=UP_S))
    gcsplan.upload_mission(link, mission)
    check = gcsplan.verify_mission(link, mission)
    assert not check.ok
    assert len(check.mismatches) == 1 and check.mismatches[0].seq == 2 and check.mismatches[0].field == "z_m"
    assert check.message.startswith("verify: 1 difference: item 2: z_m: uploaded 50.7")


def test_verify_compares_px4_opaque_ids():
    mission = sample_mission(8, "px4")
    link = SimulatedLink(FakeVehicle(PX4, uptime_s=UP_S))
    result = gcsplan.upload_mission(link, mission)
    assert result.opaque_id != 0
    check = gcsplan.verify_mission(link, mission, opaque_id=result.opaque_id)
    assert check.ok and check.on_board_opaque_id == result.opaque_id and check.not_compared == ()

    link = SimulatedLink(FakeVehicle(PX4, faults=[Fault.OPAQUE_ID_CHANGED], uptime_s=UP_S))
    result = gcsplan.upload_mission(link, mission)
    check = gcsplan.verify_mission(link, mission, opaque_id=result.opaque_id)
    assert [m.field for m in check.mismatches] == ["opaque_id"]


def test_verify_of_a_partial_ardupilot_upload_shows_the_difference():
    # ArduPilot writes in place: after a refused item the vehicle holds a mix (REFERENCES.md).
    mission = sample_mission(10)
    vehicle = FakeVehicle(ARDUPILOT, preload={0: expected_wire(sample_mission(10))})
    link = SimulatedLink(vehicle)
    bad = dataclasses.replace(mission, items=tuple(dataclasses.replace(it, z_m=it.z_m + 7) if it.seq >= 1 else it for it in mission.items))
    items = list(bad.items)
    items[6] = dataclasses.replace(items[6], lat_deg=91.0)
    with pytest.raises(gcsplan.LinkError, match="refused item 6 of 10: MAV_MISSION_INVALID_PARAM5_X"):
        run_upload(link, dataclasses.replace(bad, items=tuple(items)))  # past the API's own check
    check = gcsplan.verify_mission(link, bad)
    assert not check.ok and {m.seq for m in check.mismatches} >= {6, 7, 8}


def test_a_stale_mission_error_does_not_fail_the_read_back():
    # ArduPilot answers a late copy of an uploaded item with MAV_MISSION_ERROR; it may reach gcsplan
    # after the upload, while it waits for the MISSION_COUNT of its read-back.
    mission = sample_mission(10)
    vehicle = FakeVehicle(ARDUPILOT, uptime_s=UP_S)
    link = SimulatedLink(vehicle)
    gcsplan.upload_mission(link, mission)
    stale = vehicle.mav.mission_ack_encode(255, 190, 1, 0).pack(vehicle.mav)
    link._inbox.extend(link._parser.parse_buffer(stale))
    check = gcsplan.verify_mission(link, mission)
    assert check.ok, check.message


def test_a_mission_error_repeated_for_the_repeated_request_fails_the_download():
    vehicle = FakeVehicle(ARDUPILOT, faults=[Fault.ERROR_ACK_FOR_REQUEST_1], uptime_s=UP_S,
                          preload={0: expected_wire(sample_mission(10))})
    link = SimulatedLink(vehicle)
    with pytest.raises(gcsplan.LinkError) as err:
        gcsplan.download_mission(link)
    assert str(err.value) == "download: vehicle refused to send item 1 of 10: MAV_MISSION_ERROR (1)"
    assert link.sent.count("MISSION_REQUEST_INT") == 3  # items 0 and 1, and 1 again
