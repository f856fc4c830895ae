"""A vehicle that has just booted: "not ready" is not "full", and only a vehicle's own explanation is quoted.

ArduPilot answers ``MISSION_COUNT`` with ``MAV_MISSION_NO_SPACE`` and STATUSTEXT "Only 0
items are supported" for about 2 s after boot (measured on ArduPlane SITL, the fake's
ARDUPILOT profile does the same), and with "Only 655 items are supported" when the mission
is really too big.  Every success is checked against what the fake vehicle stores.
"""

from __future__ import annotations

import dataclasses

import pytest

import gcsplan
from gcsplan import LinkError, LinkOptions, LinkTimeoutError
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, Fault, SimulatedLink
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys


def _upload(vehicle: FakeVehicle, mission, options: LinkOptions = LinkOptions(), **kw):
    link = SimulatedLink(vehicle, **kw)
    return gcsplan.upload_mission(link, mission, options), link


def test_upload_straight_after_boot_waits_for_the_mission_store():
    vehicle = FakeVehicle(ARDUPILOT)  # just booted
    mission = sample_mission(20)
    result, _link = _upload(vehicle, mission)
    assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
    assert any(line.endswith("mission store not ready") for line in vehicle.log)
    assert vehicle.texts_sent.count("Only 0 items are supported") >= 1
    assert result.attempts == 1 and result.elapsed_s >= ARDUPILOT.store_ready_s
    assert result.notes[0] == ("the vehicle's mission store was not ready (MAV_MISSION_NO_SPACE (4), "
                               "'Only 0 items are supported'); MISSION_COUNT repeated")


def test_upload_straight_after_boot_through_loss():
    for seed in range(20):
        vehicle = FakeVehicle(ARDUPILOT, seed=seed)
        mission = sample_mission(30)
        _upload(vehicle, mission, loss=0.1, seed=seed)
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission)), seed


def test_a_store_that_never_gets_ready_fails_after_the_boot_wait():
    vehicle = FakeVehicle(dataclasses.replace(ARDUPILOT, store_ready_s=1000.0))
    with pytest.raises(LinkTimeoutError) as err:
        _upload(vehicle, sample_mission(10), LinkOptions(boot_wait_s=4.0))
    assert str(err.value).startswith("upload: MISSION_COUNT 10: the vehicle's mission store was still not ready after 3.")
    assert str(err.value).endswith(" s (MAV_MISSION_NO_SPACE (4)) (vehicle says: 'Only 0 items are supported')")
    assert vehicle.holds(0) == ()


def test_no_space_without_text_from_a_booting_vehicle_is_retried():
    # A vehicle that gives no reason: its uptime (SYSTEM_TIME.time_boot_ms) says it is booting.
    vehicle = FakeVehicle(dataclasses.replace(ARDUPILOT, capacity_text=False))
    mission = sample_mission(12)
    _upload(vehicle, mission)
    assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))


def test_no_space_without_text_from_a_vehicle_up_for_long_fails_at_once():
    vehicle = FakeVehicle(dataclasses.replace(PX4, capacity=10), uptime_s=600.0)
    with pytest.raises(LinkError) as err:
        _upload(vehicle, sample_mission(11, "px4"))
    assert str(err.value) == "upload: vehicle refused MISSION_COUNT 11: MAV_MISSION_NO_SPACE (4)"
    assert sum(1 for line in vehicle.log if "over capacity" in line) == 1  # asked once


def test_too_big_right_after_boot_names_the_capacity():
    vehicle = FakeVehicle(ARDUPILOT)  # "Only 0" first, then "Only 655" once ready
    with pytest.raises(LinkError) as err:
        _upload(vehicle, sample_mission(656))
    assert str(err.value) == ("upload: MISSION_COUNT 656: too many items: the vehicle takes at most 655 "
                              "(MAV_MISSION_NO_SPACE (4), 'Only 655 items are supported')")
    assert vehicle.holds(0) == ()


def test_full_capacity_is_accepted():
    vehicle = FakeVehicle(ARDUPILOT, uptime_s=60.0)
    mission = sample_mission(655)
    _upload(vehicle, mission)
    assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))


def test_boot_chatter_is_not_quoted_in_a_timeout():
    # The vehicle ignores MISSION_COUNT while it says "EKF3 IMU1 initialised": no reason of its.
    vehicle = FakeVehicle(ARDUPILOT, faults=[Fault.NO_RESPONSE_TO_COUNT], uptime_s=1.0)
    with pytest.raises(LinkTimeoutError) as err:
        _upload(vehicle, sample_mission(10))
    assert "EKF3 IMU1 initialised" in vehicle.texts_sent
    assert "vehicle says" not in str(err.value)
    assert str(err.value).startswith("upload: vehicle did not request items 0..9: no reply to MISSION_COUNT after 6 tries")


def test_info_text_after_an_error_ack_is_not_its_reason():
    profile = dataclasses.replace(ARDUPILOT, boot_texts=((3.0, 6, "Flight plan received"),))
    vehicle = FakeVehicle(profile, faults=[Fault.ERROR_ACK_INSTEAD_OF_REQUEST_1], error_result=14, uptime_s=2.9)
    with pytest.raises(LinkError) as err:
        _upload(vehicle, sample_mission(10))
    assert str(err.value) == "upload: vehicle refused item 0 of 10: MAV_MISSION_DENIED (14)"
