"""Real pymavlink UDP links on 127.0.0.1 against the fake vehicle on a loopback port.

Ports are chosen by the OS; every wait is bounded by a short heartbeat timeout or the
protocol's own retries.
"""

from __future__ import annotations

import hashlib
import re
import socket
import time

import pytest

import gcsplan
from gcsplan import InputError, LinkError, LinkOptions, LinkTimeoutError
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, UdpVehicle, free_udp_port
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys

FAST = LinkOptions(heartbeat_timeout_s=2.0)


@pytest.mark.parametrize("profile", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])
def test_udp_round_trip_upload_verify_download_clear(profile):
    flavour = "ardupilot" if profile.home_item else "px4"
    mission = sample_mission(100, flavour)
    with UdpVehicle(FakeVehicle(profile)) as vehicle:
        with gcsplan.open_connection(vehicle.url, FAST) as link:
            assert (link.target_system, link.target_component, link.target_autopilot) == (1, 1, profile.autopilot)
            calls = []
            result = gcsplan.upload_mission(link, mission, FAST, progress=lambda d, t: calls.append((d, t)))
            assert result.item_count == 100 and result.attempts == 1 and calls[-1] == (100, 100)
            assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
            check = gcsplan.verify_mission(link, mission, FAST, opaque_id=result.opaque_id)
            assert check.ok, check.message
            assert (check.on_board_opaque_id != 0) == profile.opaque_ids
            back = gcsplan.download_mission(link, options=FAST)
            assert back.autopilot == flavour and len(back.items) == 100
            gcsplan.clear_mission(link, options=FAST)
            assert vehicle.holds(0) == ()
        assert vehicle.error is None
        # MAVLink 2 only, and gcsplan's GCS heartbeat (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) from 255/190
        assert set(vehicle.first_bytes) == {"fd"}
        assert vehicle.vehicle.gcs_heartbeats[0] == (255, 190, 6, 8)


def test_a_connection_string_is_opened_and_closed_per_call():
    mission = sample_mission(10)
    with UdpVehicle(FakeVehicle(ARDUPILOT)) as vehicle:
        result = gcsplan.upload_mission(vehicle.url, mission, FAST)
        assert result.item_count == 10
        back = gcsplan.download_mission(vehicle.url, options=FAST)
        assert len(back.items) == 10


def test_gcs_heartbeats_are_sent_while_waiting():
    with UdpVehicle(FakeVehicle(PX4)) as vehicle:
        with gcsplan.open_connection(vehicle.url, LinkOptions(heartbeat_interval_s=0.2)) as link:
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                link.receive(end - time.monotonic())
        assert len(vehicle.vehicle.gcs_heartbeats) >= 4  # one every 0.2 s


def test_udpin_listens_for_a_vehicle_that_sends_first():
    port = free_udp_port()
    with UdpVehicle(FakeVehicle(PX4), peer=("127.0.0.1", port)) as vehicle:
        with gcsplan.open_connection(f"udpin:127.0.0.1:{port}", FAST) as link:
            gcsplan.upload_mission(link, sample_mission(20, "px4"), FAST)
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(sample_mission(20, "px4")))


def test_target_system_is_selected_and_another_is_refused():
    with UdpVehicle(FakeVehicle(ARDUPILOT, system_id=7)) as vehicle:
        with gcsplan.open_connection(vehicle.url, LinkOptions(heartbeat_timeout_s=2.0, target_system=7)) as link:
            assert link.target_system == 7
            gcsplan.upload_mission(link, sample_mission(5), FAST)
        with pytest.raises(LinkTimeoutError) as err:
            gcsplan.open_connection(vehicle.url, LinkOptions(heartbeat_timeout_s=0.5, target_system=3))
        assert str(err.value) == (f"{vehicle.url}: no heartbeat from system 3 within 0.5 s; "
                                  "heard only system 7, which was not asked for")


def test_no_vehicle_times_out_with_the_reason():
    port = free_udp_port()
    with pytest.raises(LinkTimeoutError, match=rf"^udpout:127\.0\.0\.1:{port}: no heartbeat from a vehicle within 0\.3 s$"):
        gcsplan.open_connection(f"udpout:127.0.0.1:{port}", LinkOptions(heartbeat_timeout_s=0.3))


def test_lossy_udp_upload_succeeds():
    mission = sample_mission(40, "px4")
    with UdpVehicle(FakeVehicle(PX4), loss=0.1, seed=3) as vehicle:
        with gcsplan.open_connection(vehicle.url, LinkOptions(heartbeat_timeout_s=5.0)) as link:
            result = gcsplan.upload_mission(link, mission)
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
    assert result.requests + 2 * result.pushes > 40  # the losses were recovered by repeats or pushed items


# -- signing ------------------------------------------------------------------------------------

def _key_file(tmp_path, passphrase: str, raw: bool = False):
    key = hashlib.sha256(passphrase.encode()).digest()
    path = tmp_path / "signing.key"
    path.write_bytes(key) if raw else path.write_text(key.hex() + "\n")
    return path, key


@pytest.mark.parametrize("raw", [False, True], ids=["hex", "raw"])
def test_signed_link_to_a_vehicle_that_requires_signing(tmp_path, raw):
    path, key = _key_file(tmp_path, "gcsplan test", raw)
    assert gcsplan.read_signing_key(path) == key
    options = LinkOptions(heartbeat_timeout_s=2.0, signing_key=gcsplan.read_signing_key(path))
    mission = sample_mission(20)
    fake = FakeVehicle(ARDUPILOT, signing_key=key)
    with UdpVehicle(fake) as vehicle:
        with gcsplan.open_connection(vehicle.url, options) as link:
            gcsplan.upload_mission(link, mission, options)
            assert gcsplan.verify_mission(link, mission, options).ok
            assert link.bad_signatures == 0
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
        assert fake.stats["bad frames"] == 0


def test_unsigned_gcs_is_ignored_by_a_vehicle_that_requires_signing():
    fake = FakeVehicle(ARDUPILOT, signing_key=hashlib.sha256(b"k").digest())
    options = LinkOptions(heartbeat_timeout_s=2.0, timeout_s=0.2, retries=1)
    with (
        UdpVehicle(fake) as vehicle,
        gcsplan.open_connection(vehicle.url, options) as link,  # its signed heartbeats are readable
        pytest.raises(LinkTimeoutError, match="no reply to MISSION_COUNT after 2 tries"),
    ):
        gcsplan.upload_mission(link, sample_mission(5), options)
    assert fake.stats["bad frames"] > 0 and fake.stats["uploads accepted"] == 0


def test_wrong_key_drops_the_vehicles_messages_and_says_so():
    fake = FakeVehicle(ARDUPILOT, signing_key=hashlib.sha256(b"right").digest())
    options = LinkOptions(heartbeat_timeout_s=1.5, signing_key=hashlib.sha256(b"wrong").digest())
    with UdpVehicle(fake) as vehicle, pytest.raises(LinkTimeoutError) as err:
        gcsplan.open_connection(vehicle.url, options)
    assert re.search(r"no heartbeat from a vehicle within 1\.5 s; dropped \d+ messages with a missing or wrong signature$",
                     str(err.value))


def test_signing_key_file_errors(tmp_path):
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    with pytest.raises(InputError, match=r"bad\.key: signing key: expected 32 bytes or 64 hexadecimal digits, got 10 bytes$"):
        gcsplan.read_signing_key(bad)
    with pytest.raises(InputError, match=r"missing\.key: signing key: cannot read: No such file or directory$"):
        gcsplan.read_signing_key(tmp_path / "missing.key")


# -- connection strings and errors at the transport edge ----------------------------------------

@pytest.mark.parametrize("url, message", [
    ("udpout:127.0.0.1", "connect: udpout:127.0.0.1: expected udpout:HOST:PORT with a port in 1..65535"),
    ("udpin:0.0.0.0:70000", "connect: udpin:0.0.0.0:70000: expected udpin:HOST:PORT with a port in 1..65535"),
    ("carrier-pigeon:12", "connect: carrier-pigeon:12: unknown link type 'carrier-pigeon' (udpin, udpout, udp, tcp, tcpin, serial)"),
    ("", "connect: '': expected a connection string such as udpout:127.0.0.1:14550"),
    ("/dev/ttyUSB0,fast", "connect: /dev/ttyUSB0,fast: baud: expected a positive integer, got 'fast'"),
])
def test_malformed_connection_strings(url, message):
    with pytest.raises(InputError) as err:
        gcsplan.open_connection(url)
    assert str(err.value) == message


def test_connection_string_forms():
    from gcsplan.link.pymavlink_transport import parse_connection_string

    assert parse_connection_string("udpout:127.0.0.1:14550") == ("udpout", "127.0.0.1:14550", 0)
    assert parse_connection_string("tcp:localhost:5760") == ("tcp", "localhost:5760", 0)
    assert parse_connection_string("serial:/dev/ttyACM0:57600") == ("serial", "/dev/ttyACM0", 57600)
    assert parse_connection_string("/dev/ttyUSB0,921600") == ("serial", "/dev/ttyUSB0", 921600)
    assert parse_connection_string("/dev/ttyUSB0") == ("serial", "/dev/ttyUSB0", 115200)


def test_tcp_refused_is_a_link_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connections are refused
        with pytest.raises(LinkError, match=rf"^tcp:127\.0\.0\.1:{port}: cannot open: .*refused"):
            gcsplan.open_connection(f"tcp:127.0.0.1:{port}", LinkOptions(heartbeat_timeout_s=0.2))


def test_serial_failure_is_a_link_error(tmp_path):
    with pytest.raises(LinkError, match=r"^serial:.*nonexistent.*: cannot open: "):
        gcsplan.open_connection(f"serial:{tmp_path}/nonexistent-tty:57600", LinkOptions(heartbeat_timeout_s=0.2))


def test_receive_after_close_is_a_link_error():
    with UdpVehicle(FakeVehicle(PX4)) as vehicle:
        link = gcsplan.open_connection(vehicle.url, FAST)
        link.close()
        with pytest.raises(LinkError, match="the connection is closed"):
            link.send(link.mav.mission_request_list_encode(1, 1, 0))
