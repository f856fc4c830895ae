"""The mission protocol client against the in-process fake vehicle, fault by fault.

Every scripted fault ends in one of two outcomes: success with exactly the intended mission
on board (compared with what the fake vehicle recorded, in wire form computed independently
of gcsplan's codec), or a failure whose message names the cause, with nothing claimed.
The link is simulated (:class:`sitl_fixtures.SimulatedLink`): seconds of protocol
timeouts take milliseconds.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

import gcsplan
from gcsplan import LinkError, LinkOptions, LinkTimeoutError
from gcsplan.link.protocol import run_upload
from gcsplan.mission.items import Mission
from sitl_fixtures import ARDUPILOT, ARDUPILOT_NO_TERRAIN, PX4, FakeVehicle, Fault, SimulatedLink
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys

UP_S = 60.0  # the fake booted a minute before the link: its mission store is ready

PROFILES = {"ardupilot": ARDUPILOT, "px4": PX4}


def _flavour(profile) -> str:
    return "ardupilot" if profile.home_item else "px4"


def _old_mission(profile) -> tuple:
    """A 3-item mission the vehicle holds before the test (to see what a failure leaves)."""
    return expected_wire(sample_mission(5, _flavour(profile)))[:3]


def _vehicle(profile, *faults, **kw) -> FakeVehicle:
    return FakeVehicle(profile, faults=faults, preload={0: _old_mission(profile)}, **kw, uptime_s=UP_S)


def _upload(vehicle, mission, options=LinkOptions(), progress=None, **link_kw):
    link = SimulatedLink(vehicle, **link_kw)
    return gcsplan.upload_mission(link, mission, options, progress), link


def _assert_holds_exactly(vehicle, mission):
    assert wire_keys(vehicle.holds(mission.mission_type)) == wire_keys(expected_wire(mission))


def _assert_unchanged_if_atomic(vehicle, profile):
    if profile.atomic:  # PX4 keeps the previous mission; ArduPilot writes in place (REFERENCES.md)
        assert wire_keys(vehicle.holds(0)) == wire_keys(_old_mission(profile))


# -- uploads that must succeed -------------------------------------------------------------------

@pytest.mark.parametrize("name", PROFILES)
def test_clean_upload_puts_exactly_the_mission_on_board(name):
    profile = PROFILES[name]
    mission = sample_mission(12, _flavour(profile))
    vehicle = _vehicle(profile)
    calls = []
    result, link = _upload(vehicle, mission, progress=lambda done, total: calls.append((done, total)))
    _assert_holds_exactly(vehicle, mission)
    assert result.item_count == 12 and result.attempts == 1 and result.resends == 0
    assert result.requests == 12 and result.requests_per_item == 1.0
    assert result.target_system == 1 and result.target_component == 1
    assert calls[0] == (0, 12) and calls[-1] == (12, 12)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    assert (result.opaque_id != 0) == profile.opaque_ids
    assert link.sent == ["MISSION_COUNT"] + ["MISSION_ITEM_INT"] * 12


def test_ardupilot_deprecated_requests_are_answered_with_mission_item_int():
    vehicle = _vehicle(ARDUPILOT)
    mission = sample_mission(6)
    _upload(vehicle, mission)
    assert vehicle.stats["MISSION_ITEM_INT"] == 6 and vehicle.stats["MISSION_ITEM"] == 0
    _assert_holds_exactly(vehicle, mission)


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("fault", [
    Fault.FIRST_COUNT_IGNORED,
    Fault.DUPLICATE_REQUESTS,
    Fault.SHUFFLED_REQUESTS,
    Fault.SPURIOUS_INVALID_SEQUENCE,
    Fault.STALE_OTHER_TYPE,
    Fault.FOREIGN_SYSTEM_NOISE,
    Fault.FOREIGN_GCS_NOISE,
])
def test_upload_survives(name, fault):
    profile = PROFILES[name]
    mission = sample_mission(10, _flavour(profile))
    vehicle = _vehicle(profile, fault)
    result, _ = _upload(vehicle, mission)
    _assert_holds_exactly(vehicle, mission)
    assert vehicle.stats["uploads accepted"] == 1
    if fault is Fault.FIRST_COUNT_IGNORED:
        assert result.resends == 1
    if fault is Fault.SPURIOUS_INVALID_SEQUENCE:
        assert result.ignored_acks == 3


@pytest.mark.parametrize("name", PROFILES)
def test_reboot_mid_upload_restarts_the_upload_and_succeeds(name):
    profile = PROFILES[name]
    mission = sample_mission(10, _flavour(profile))
    vehicle = _vehicle(profile, reboot_after_item=4, reboot_s=2.0)
    result, _ = _upload(vehicle, mission)
    assert any("rebooting" in line for line in vehicle.log)
    _assert_holds_exactly(vehicle, mission)
    assert result.attempts == 2
    assert "in reply to repeated item 4" in result.notes[0]


def test_lost_final_ack_on_ardupilot_is_settled_by_reading_back():
    # ArduPilot does not repeat its final ACK and answers a repeated last item with MAV_MISSION_ERROR:
    # a read-back (not a second upload) shows the vehicle holds the mission.
    mission = sample_mission(8)
    vehicle = _vehicle(ARDUPILOT)
    link = SimulatedLink(vehicle)
    original_put = link._put

    def lose_first_accepted(buf, faults, to_vehicle):
        if not to_vehicle and not getattr(link, "_dropped", False) and vehicle.stats["uploads accepted"] == 1:
            link._dropped = True
            return
        original_put(buf, faults, to_vehicle)

    link._put = lose_first_accepted
    result = gcsplan.upload_mission(link, mission)
    assert link._dropped and result.attempts == 1 and vehicle.stats["uploads accepted"] == 1
    assert result.notes[-1] == ("attempt 1: no final MISSION_ACK after all 8 items were sent; the repeated item 7 was "
                                "answered with MAV_MISSION_ERROR (1); the mission read back is the one uploaded")
    assert link.sent.count("MISSION_COUNT") == 1 and link.sent.count("MISSION_REQUEST_LIST") == 1
    _assert_holds_exactly(vehicle, mission)


@pytest.mark.parametrize("name", PROFILES)
def test_lost_final_ack_and_a_different_mission_on_board_uploads_again(name):
    # The final ACK never comes and the read-back differs (FINAL_ACK_ERROR's ACKs lost): upload again, bounded.
    profile = PROFILES[name]
    vehicle = _vehicle(profile, Fault.NO_FINAL_ACK, Fault.ALTER_STORED_ITEM_2)
    with pytest.raises(LinkTimeoutError) as err:
        _upload(vehicle, sample_mission(10, _flavour(profile)))
    assert str(err.value).startswith("upload: no final MISSION_ACK after all 10 items were sent; the repeated item 9 was "
                                     "answered with MAV_MISSION_ERROR (1) (attempt 3 of 3); read back: the mission read "
                                     "back differs (item 2: z_m: uploaded 50.74")
    assert sum(1 for line in vehicle.log if "final ACK withheld" in line) == 3


def test_lost_final_ack_on_px4_is_answered_by_a_repeated_ack():
    mission = sample_mission(8, "px4")
    vehicle = _vehicle(PX4)
    link = SimulatedLink(vehicle)
    original_put = link._put
    dropped = []

    def lose_first_ack(buf, faults, to_vehicle):
        if not to_vehicle and not dropped and vehicle.stats["uploads accepted"] == 1:
            dropped.append(buf)
            return
        original_put(buf, faults, to_vehicle)

    link._put = lose_first_ack
    result = gcsplan.upload_mission(link, mission)
    # the last item sent again a few round trips after it (not after the 1.5 s timeout): PX4 ACKs again
    assert dropped and result.attempts == 1 and result.elapsed_s < LinkOptions().timeout_s
    assert link.sent.count("MISSION_ITEM_INT") == 9
    _assert_holds_exactly(vehicle, mission)


@pytest.mark.parametrize("name", PROFILES)
def test_empty_upload_clears(name):
    profile = PROFILES[name]
    vehicle = _vehicle(profile)
    result, _ = _upload(vehicle, Mission(items=(), autopilot=_flavour(profile)))
    assert result.item_count == 0 and vehicle.holds(0) == ()


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_round_trip_independently_of_the_mission(name, mission_type):
    profile = PROFILES[name]
    vehicle = _vehicle(profile)
    link = SimulatedLink(vehicle)
    items = sample_mission(6, _flavour(profile), mission_type=mission_type)
    gcsplan.upload_mission(link, items)
    _assert_holds_exactly(vehicle, items)
    assert wire_keys(vehicle.holds(0)) == wire_keys(_old_mission(profile))  # the mission is untouched
    back = gcsplan.download_mission(link, mission_type)
    assert back.mission_type == mission_type and len(back.items) == 6
    assert gcsplan.verify_mission(link, items).ok


# -- uploads that must fail, with the cause named and nothing claimed -------------------------

UPLOAD_FAILURES = {
    Fault.NO_RESPONSE_TO_COUNT: (LinkTimeoutError, "upload: vehicle did not request items 0..9: no reply to MISSION_COUNT after 6 tries (9.0 s)"),
    Fault.NO_REQUEST_AFTER_ITEM_0: (LinkTimeoutError,
                                    "upload: vehicle did not request items 1..9 (no request for 9.0 s after item 0) (attempt 3 of 3)"),
    Fault.FIRST_REQUEST_WRONG_SEQ: (LinkError,
                                    "upload: vehicle sent MAV_MISSION_ACCEPTED before requesting items 0: the mission on board is incomplete"),
    Fault.SECOND_REQUEST_WRONG_SEQ: (LinkError,
                                     "upload: vehicle sent MAV_MISSION_ACCEPTED before requesting items 1: the mission on board is incomplete"),
    Fault.ERROR_ACK_INSTEAD_OF_REQUEST_0: (LinkError, "upload: vehicle refused MISSION_COUNT 10: MAV_MISSION_ERROR (1)"),
    Fault.ERROR_ACK_INSTEAD_OF_REQUEST_1: (LinkError, "upload: vehicle refused item 0 of 10: MAV_MISSION_ERROR (1) (attempt 3 of 3)"),
    Fault.FINAL_ACK_ERROR: (LinkError, "upload: vehicle refused item 9 of 10: MAV_MISSION_ERROR (1) (attempt 3 of 3)"),
    Fault.EARLY_ACCEPT_AFTER_ITEM_3: (LinkError,
                                      "upload: vehicle sent MAV_MISSION_ACCEPTED before requesting items 4..9: the mission on board is incomplete"),
}


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("fault", list(UPLOAD_FAILURES), ids=lambda f: f.name)
def test_upload_fails_naming_the_cause(name, fault):
    profile = PROFILES[name]
    vehicle = _vehicle(profile, fault)
    cls, message = UPLOAD_FAILURES[fault]
    if fault is Fault.NO_REQUEST_AFTER_ITEM_0:
        # ArduPilot and PX4 check the sequence, so gcsplan pushes item 1 unasked; the vehicle takes it and goes on
        result, _ = _upload(vehicle, sample_mission(10, _flavour(profile)))
        _assert_holds_exactly(vehicle, sample_mission(10, _flavour(profile)))
        assert result.attempts == 1 and result.pushes >= 1
        return
    with pytest.raises(cls) as err:
        _upload(vehicle, sample_mission(10, _flavour(profile)))
    assert str(err.value) == message
    if fault is not Fault.EARLY_ACCEPT_AFTER_ITEM_3 and not fault.name.endswith("WRONG_SEQ"):
        _assert_unchanged_if_atomic(vehicle, profile)


@pytest.mark.parametrize("name", PROFILES)
def test_a_vehicle_that_stops_requesting_fails_when_items_are_not_pushed(name):
    profile = PROFILES[name]
    vehicle = _vehicle(profile, Fault.NO_REQUEST_AFTER_ITEM_0)
    if profile.atomic:
        # PX4 still holds the silenced transfer when gcsplan starts again: "busy" is its answer
        cls, message = LinkError, "upload: vehicle refused MISSION_COUNT 10: MAV_MISSION_ERROR (1) (attempt 2 of 3)"
    else:
        cls, message = UPLOAD_FAILURES[Fault.NO_REQUEST_AFTER_ITEM_0]
    with pytest.raises(cls) as err:
        _upload(vehicle, sample_mission(10, _flavour(profile)), LinkOptions(push_items=False))
    assert str(err.value) == message
    _assert_unchanged_if_atomic(vehicle, profile)


@pytest.mark.parametrize("name", PROFILES)
def test_a_transfer_the_vehicle_abandoned_is_started_again(name):
    profile = PROFILES[name]
    mission = sample_mission(10, _flavour(profile))
    vehicle = _vehicle(profile, Fault.ABANDON_ONCE_AFTER_ITEM_4)
    result, link = _upload(vehicle, mission)
    _assert_holds_exactly(vehicle, mission)
    assert any("abandoned after item 4" in line for line in vehicle.log)
    assert result.attempts == 2 and link.sent.count("MISSION_COUNT") == 2
    # the fakes answer the repeated item 4, now outside any transfer, with MAV_MISSION_ERROR (as ArduPilot
    # and PX4 do); MAVSDK stays silent and gcsplan starts again after two timeouts without a request
    assert result.notes[0] == "attempt 1: MAV_MISSION_ERROR (1) in reply to repeated item 4; uploading again"


def test_repeated_items_are_paced_whatever_the_timeout():
    # A repeated item resets MAVSDK's own re-request timer: never repeat faster than every 1.5 s.
    vehicle = _vehicle(PX4, Fault.NO_REQUEST_AFTER_ITEM_0)
    link = SimulatedLink(vehicle)
    with pytest.raises(LinkTimeoutError):
        gcsplan.upload_mission(link, sample_mission(10, "px4"),
                               LinkOptions(timeout_s=0.2, retries=3, restarts=0, push_items=False))
    assert link.sent.count("MISSION_ITEM_INT") == 1 + 3 and link.clock() >= 0.2 + 3 * 1.5


@pytest.mark.parametrize("name", PROFILES)
def test_no_final_ack_with_the_mission_on_board_is_settled_by_reading_back(name):
    profile = PROFILES[name]
    mission = sample_mission(10, _flavour(profile))
    vehicle = _vehicle(profile, Fault.NO_FINAL_ACK)
    result, link = _upload(vehicle, mission)
    _assert_holds_exactly(vehicle, mission)
    assert result.attempts == 1 and link.sent.count("MISSION_COUNT") == 1
    assert result.notes[-1].endswith("the mission read back is the one uploaded")


def test_error_ack_result_is_named():
    vehicle = _vehicle(PX4, Fault.FINAL_ACK_ERROR, error_result=14)
    with pytest.raises(LinkError, match=r"^upload: vehicle refused item 9 of 10: MAV_MISSION_DENIED \(14\)$"):
        _upload(vehicle, sample_mission(10, "px4"))


@pytest.mark.parametrize("name", PROFILES)
def test_count_over_capacity_is_refused_with_no_space(name):
    profile = PROFILES[name]
    vehicle = _vehicle(profile)
    n = profile.capacity + 1
    with pytest.raises(LinkError) as err:
        _upload(vehicle, sample_mission(n, _flavour(profile)))
    if profile.capacity_text:  # ArduPilot names its capacity
        assert str(err.value) == (f"upload: MISSION_COUNT {n}: too many items: the vehicle takes at most {profile.capacity} "
                                  f"(MAV_MISSION_NO_SPACE (4), 'Only {profile.capacity} items are supported')")
    else:
        assert str(err.value) == f"upload: vehicle refused MISSION_COUNT {n}: MAV_MISSION_NO_SPACE (4)"
    assert wire_keys(vehicle.holds(0)) == wire_keys(_old_mission(profile))
    assert vehicle.stats["uploads accepted"] == 0 and vehicle.log[-1].endswith(f"over capacity {profile.capacity}")


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("field, value, result", [
    ("lat_deg", 95.0, "MAV_MISSION_INVALID_PARAM5_X (10)"),
    ("lon_deg", -181.0, "MAV_MISSION_INVALID_PARAM6_Y (11)"),
    ("z_m", math.inf, "MAV_MISSION_INVALID_PARAM7 (12)"),
])
def test_bad_position_is_refused_naming_item_and_result(name, field, value, result):
    profile = PROFILES[name]
    mission = sample_mission(10, _flavour(profile))
    items = list(mission.items)
    items[5] = dataclasses.replace(items[5], **{field: value})
    vehicle = _vehicle(profile)
    bad = dataclasses.replace(mission, items=tuple(items))
    link = SimulatedLink(vehicle)
    with pytest.raises(gcsplan.InputError) as err:  # the public API refuses it before sending anything
        gcsplan.upload_mission(link, bad)
    assert str(err.value).startswith(f"upload: item 5: {field}: must be ")
    assert link.sent == []
    with pytest.raises(LinkError) as err:  # and the protocol reports the vehicle's own refusal
        run_upload(SimulatedLink(vehicle), bad)
    assert str(err.value) == f"upload: vehicle refused item 5 of 10: {result}"
    _assert_unchanged_if_atomic(vehicle, profile)


@pytest.mark.parametrize("profile", [PX4, ARDUPILOT_NO_TERRAIN], ids=["px4", "ardupilot-no-terrain"])
def test_terrain_frame_is_refused_where_unsupported(profile):
    mission = sample_mission(10, _flavour(profile))
    items = list(mission.items)
    items[4] = dataclasses.replace(items[4], frame=10)
    with pytest.raises(LinkError, match=r"^upload: vehicle refused item 4 of 10: MAV_MISSION_UNSUPPORTED_FRAME \(2\)$"):
        _upload(_vehicle(profile), dataclasses.replace(mission, items=tuple(items)))


def test_terrain_frame_is_accepted_by_ardupilot_with_terrain():
    mission = sample_mission(10)
    items = list(mission.items)
    items[4] = dataclasses.replace(items[4], frame=11)  # the superseded synonym goes out as 10
    mission = dataclasses.replace(mission, items=tuple(items))
    vehicle = _vehicle(ARDUPILOT)
    _upload(vehicle, mission)
    assert vehicle.holds(0)[4].frame == 10
    _assert_holds_exactly(vehicle, mission)


def test_vehicle_that_cancels_after_its_own_timeout():
    # The uplink dies once item 5 is requested: ArduPilot re-requests it every second, then cancels after 8 s.
    vehicle = _vehicle(ARDUPILOT)
    link = SimulatedLink(vehicle)

    def cut(done, total):
        if done == 6:
            link.up.loss = 1.0

    with pytest.raises(LinkError) as err:
        gcsplan.upload_mission(link, sample_mission(10), progress=cut)
    assert str(err.value) == "upload: vehicle cancelled the upload at item 5 of 10: MAV_MISSION_OPERATION_CANCELLED (15)"


def test_px4_that_gives_up_silently():
    vehicle = _vehicle(PX4)
    link = SimulatedLink(vehicle)

    def cut(done, total):
        if done == 6:
            link.up.loss = 1.0

    with pytest.raises(LinkTimeoutError, match=r"^upload: vehicle did not request items 0\.\.9: no reply to MISSION_COUNT "
                                               r"after 6 tries \(9\.0 s\) \(attempt 2 of 3\)$"):
        gcsplan.upload_mission(link, sample_mission(10, "px4"), progress=cut)  # restarted once the vehicle fell silent
    _assert_unchanged_if_atomic(vehicle, PX4)


def test_timeouts_and_retries_are_tunable():
    vehicle = _vehicle(PX4, Fault.NO_RESPONSE_TO_COUNT)
    link = SimulatedLink(vehicle)
    with pytest.raises(LinkTimeoutError, match=r"no reply to MISSION_COUNT after 3 tries \(1\.5 s\)$"):
        gcsplan.upload_mission(link, sample_mission(10, "px4"), LinkOptions(timeout_s=0.5, retries=2))
    assert link.sent == ["MISSION_COUNT"] * 3 and link.clock() == pytest.approx(1.5)


# -- downloads ------------------------------------------------------------------------------------

def _loaded(profile, *faults, n=10):
    mission = sample_mission(n, _flavour(profile))
    return FakeVehicle(profile, faults=faults, preload={0: expected_wire(mission)}, uptime_s=UP_S), mission


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("fault", [None, Fault.FIRST_REQUEST_LIST_IGNORED, Fault.FIRST_REQUEST_1_IGNORED])
def test_download_returns_what_the_vehicle_holds(name, fault):
    profile = PROFILES[name]
    vehicle, mission = _loaded(profile, *([fault] if fault else []))
    calls = []
    back = gcsplan.download_mission(SimulatedLink(vehicle), progress=lambda d, t: calls.append((d, t)))
    assert back.autopilot == _flavour(profile) and back.mission_type == 0
    assert len(back.items) == 10 and calls[-1] == (10, 10)
    for seq, (got, sent) in enumerate(zip(back.items, mission.items, strict=True)):
        assert got.seq == seq and got.command == sent.command
        if profile.home_item and seq == 0:
            assert (got.lat_deg, got.lon_deg, got.z_m) == (-35.3632621, 149.1652374, 584.0)
            assert back.home_lat_deg == -35.3632621
        elif sent.has_position:
            assert round(got.lat_deg * 1e7) == round(sent.lat_deg * 1e7)
            assert round(got.lon_deg * 1e7) == round(sent.lon_deg * 1e7)


def test_download_reads_superseded_int_frames_as_plain_frames():
    mission = sample_mission(6)
    wire = list(expected_wire(mission))
    wire[1] = dataclasses.replace(wire[1], frame=6)
    wire[2] = dataclasses.replace(wire[2], frame=11)
    wire[4] = dataclasses.replace(wire[4], frame=5)
    vehicle = FakeVehicle(ARDUPILOT, preload={0: wire}, uptime_s=UP_S)
    back = gcsplan.download_mission(SimulatedLink(vehicle))
    assert [it.frame for it in back.items] == [0, 3, 10, 2, 0, 2]


def test_download_of_empty_ardupilot_mission_is_home_only():
    back = gcsplan.download_mission(SimulatedLink(FakeVehicle(ARDUPILOT, uptime_s=UP_S)))
    assert len(back.items) == 1 and back.items[0].command == 16


@pytest.mark.parametrize("name", PROFILES)
def test_a_download_the_vehicle_abandoned_is_started_again_from_the_list_unless_it_is_ardupilot(name):
    # MAVSDK's server leaves a download after sending one item 5 times and answers nothing until a new
    # MISSION_REQUEST_LIST.  What gcsplan does follows the vehicle's heartbeat, whatever the mission's flavour.
    profile = dataclasses.replace(PROFILES[name], autopilot=0) if name == "px4" else PROFILES[name]
    vehicle, mission = _loaded(profile, Fault.ABANDON_DOWNLOAD_ONCE_AT_ITEM_5)
    link = SimulatedLink(vehicle)
    if name == "px4":  # a generic autopilot, read as an ArduPilot-flavoured mission
        back = gcsplan.download_mission(link, autopilot="ardupilot")
        assert link.sent.count("MISSION_REQUEST_LIST") == 2
        assert [it.seq for it in back.items] == list(range(len(mission.items)))
    else:  # ArduPilot never leaves a download like that: the same item is asked for again, no new list
        with pytest.raises(LinkTimeoutError, match=r"^download: vehicle did not send item 5 of 10 after 18 requests$"):
            gcsplan.download_mission(link)
        assert link.sent.count("MISSION_REQUEST_LIST") == 1


DOWNLOAD_FAILURES = {
    Fault.NO_RESPONSE_TO_REQUEST_LIST: (LinkTimeoutError, "download: no MISSION_COUNT in reply to MISSION_REQUEST_LIST after 6 tries (9.0 s)"),
    Fault.NO_RESPONSE_TO_REQUEST_0: (LinkTimeoutError, "download: vehicle did not send item 0 of 10 after 18 requests"),
    Fault.NO_RESPONSE_TO_REQUEST_1: (LinkTimeoutError, "download: vehicle did not send item 1 of 10 after 18 requests"),
    Fault.WRONG_SEQ_FOR_REQUEST_0: (LinkTimeoutError, "download: vehicle did not send item 0 of 10 after 6 requests (it sent item 1 instead)"),
    Fault.WRONG_SEQ_FOR_REQUEST_1: (LinkTimeoutError, "download: vehicle did not send item 1 of 10 after 6 requests (it sent item 2 instead)"),
    Fault.ERROR_ACK_FOR_REQUEST_0: (LinkError, "download: vehicle refused to send item 0 of 10: MAV_MISSION_ERROR (1)"),
    Fault.ERROR_ACK_FOR_REQUEST_1: (LinkError, "download: vehicle refused to send item 1 of 10: MAV_MISSION_ERROR (1)"),
}


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("fault", list(DOWNLOAD_FAILURES), ids=lambda f: f.name)
def test_download_fails_naming_the_cause(name, fault):
    vehicle, _ = _loaded(PROFILES[name], fault)
    cls, message = DOWNLOAD_FAILURES[fault]
    if name == "px4" and fault in (Fault.NO_RESPONSE_TO_REQUEST_0, Fault.NO_RESPONSE_TO_REQUEST_1):
        # a vehicle other than ArduPilot gets two rounds of 6 requests per item, then the download again from
        # MISSION_REQUEST_LIST (twice): item 0 is asked for 4 x 6 times; item 1 6 x 6 (item 0 arrives each time)
        message = message.replace("after 18 requests", "after 24 requests" if fault is Fault.NO_RESPONSE_TO_REQUEST_0
                                  else "after 36 requests")
    with pytest.raises(cls) as err:
        gcsplan.download_mission(SimulatedLink(vehicle))
    assert str(err.value) == message


def test_download_while_ardupilot_is_receiving_is_denied():
    vehicle = _vehicle(ARDUPILOT, Fault.NO_REQUEST_AFTER_ITEM_0)
    link = SimulatedLink(vehicle)
    with pytest.raises(LinkTimeoutError):  # the bare protocol: no items pushed unasked, no restart
        run_upload(link, sample_mission(10), LinkOptions(retries=0, restarts=0))
    with pytest.raises(LinkError, match=r"^download: vehicle refused MISSION_REQUEST_LIST: MAV_MISSION_DENIED \(14\)$"):
        gcsplan.download_mission(link)


# -- clear ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", PROFILES)
def test_clear(name):
    profile = PROFILES[name]
    vehicle = _vehicle(profile)
    link = SimulatedLink(vehicle)
    fence = sample_mission(4, _flavour(profile), mission_type=1)
    gcsplan.upload_mission(link, fence)
    result = gcsplan.clear_mission(link)
    assert result.mission_type == 0 and vehicle.holds(0) == () and len(vehicle.holds(1)) == 4
    rally = sample_mission(3, _flavour(profile), mission_type=2)
    gcsplan.upload_mission(link, rally)
    gcsplan.upload_mission(link, sample_mission(5, _flavour(profile)))
    link.sent.clear()
    result = gcsplan.clear_mission(link, 255)
    assert result.mission_type == 255
    assert vehicle.holds(0) == () and vehicle.holds(1) == () and vehicle.holds(2) == ()
    if profile.clears_all_types:
        assert link.sent.count("MISSION_CLEAR_ALL") == 1
    else:  # ArduPilot refuses type 255 (MAV_MISSION_UNSUPPORTED): each type is cleared in turn
        assert link.sent.count("MISSION_CLEAR_ALL") == 4


def test_clear_refused_is_named():
    with pytest.raises(LinkError, match=r"^clear: vehicle refused MISSION_CLEAR_ALL: MAV_MISSION_ERROR \(1\)$"):
        gcsplan.clear_mission(SimulatedLink(_vehicle(ARDUPILOT, Fault.DENY_CLEAR)))


def test_clear_without_answer_times_out():
    vehicle = _vehicle(ARDUPILOT)
    link = SimulatedLink(vehicle, loss_up=1.0)
    with pytest.raises(LinkTimeoutError, match=r"^clear: no MISSION_ACK in reply to MISSION_CLEAR_ALL after 6 tries \(9\.0 s\)$"):
        gcsplan.clear_mission(link)


# -- input checks at the entry ----------------------------------------------------------------------

def test_upload_refuses_a_mission_whose_seq_is_not_its_index():
    mission = sample_mission(5)
    items = list(mission.items)
    items[3] = dataclasses.replace(items[3], seq=7)
    with pytest.raises(gcsplan.InputError, match=r"^upload: items\[3\]\.seq: expected 3, got 7$"):
        gcsplan.upload_mission(SimulatedLink(_vehicle(ARDUPILOT)), dataclasses.replace(mission, items=tuple(items)))


def test_upload_refuses_mixed_mission_types():
    mission = sample_mission(5)
    items = list(mission.items)
    items[2] = dataclasses.replace(items[2], mission_type=1)
    with pytest.raises(gcsplan.InputError, match=r"^upload: items\[2\]\.mission_type: expected 0 \(mission\), got 1$"):
        gcsplan.upload_mission(SimulatedLink(_vehicle(ARDUPILOT)), dataclasses.replace(mission, items=tuple(items)))


def test_bad_mission_type_arguments():
    link = SimulatedLink(_vehicle(ARDUPILOT))
    with pytest.raises(gcsplan.InputError, match=r"^download: mission_type: expected one of 0, 1, 2, got 255$"):
        gcsplan.download_mission(link, 255)
    with pytest.raises(gcsplan.InputError, match=r"^clear: mission_type: expected one of 0, 1, 2, 255, got 3$"):
        gcsplan.clear_mission(link, 3)


@pytest.mark.parametrize("kw, message", [
    ({"timeout_s": 0}, "link options: timeout_s: must be a finite number > 0, got 0"),
    ({"item_timeout_s": math.nan}, "link options: item_timeout_s: must be a finite number > 0, got nan"),
    ({"retries": -1}, "link options: retries: must be an integer in [0, 100], got -1"),
    ({"target_system": 0}, "link options: target_system: must be an integer in [1, 255], got 0"),
    ({"signing_key": b"short"}, "link options: signing_key: must be 32 bytes, got 5"),
])
def test_link_options_are_checked(kw, message):
    with pytest.raises(gcsplan.InputError) as err:
        LinkOptions(**kw)
    assert str(err.value) == message


def test_link_options_never_show_the_key():
    assert "secret" not in repr(LinkOptions(signing_key=b"secret".ljust(32, b"!")))


def test_results_are_frozen_and_serialisable():
    import json

    vehicle = _vehicle(PX4)
    result, _ = _upload(vehicle, sample_mission(5, "px4"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.item_count = 3
    data = json.loads(json.dumps(dataclasses.asdict(result)))
    assert data["item_count"] == 5 and data["attempts"] == 1


def test_messages_from_other_systems_never_complete_a_transfer():
    # Only system 42 answers: its ACCEPTED must not count, so the upload times out.
    vehicle = _vehicle(PX4, Fault.NO_RESPONSE_TO_COUNT)
    link = SimulatedLink(vehicle)
    foreign = FakeVehicle(PX4, system_id=42, uptime_s=UP_S)
    ack = foreign.mav.mission_ack_encode(255, 190, 0, 0)
    real_receive = link.receive
    injected = []

    def receive(timeout_s):
        if not injected:
            injected.append(True)
            return ack
        return real_receive(timeout_s)

    link.receive = receive
    with pytest.raises(LinkTimeoutError):
        gcsplan.upload_mission(link, Mission(items=(), autopilot="px4"), LinkOptions(retries=0))
