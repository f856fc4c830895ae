"""gcsplan against an independent implementation of the vehicle side: MAVSDK's MissionRawServer.

``mavsdk`` 4.x is the native MAVSDK library behind ctypes (no ``mavsdk_server`` process):
a ``Mavsdk`` configured as an AUTOPILOT component, listening on ``udpin://127.0.0.1:PORT``,
with ``MissionRawServer`` on its server component (:mod:`sitl_fixtures.mavsdk_peer`).  It
sends GENERIC heartbeats, and only once gcsplan's heartbeat reached it.  gcsplan talks to it
over real pymavlink UDP (``udpout:127.0.0.1:PORT``).

REFERENCES.md says MAVSDK's server accepts items without checking their sequence; that was
so until its commit fa747adf (2026-07-15, "ignore duplicate/out-of-order mission items on the
server"), which the installed library has: an item it did not request is ignored (it only
refreshes the server's 0.5 s re-request timer).  gcsplan's pushed items rely on that, and
:func:`test_the_installed_server_ignores_items_it_did_not_request` checks it on the wire.  It
is the oracle for the happy path: what MAVSDK reports receiving must be exactly the wire form
of the mission, computed independently of gcsplan's codec, and reading it back must match.
"""

from __future__ import annotations

import math
import time

import pytest

import gcsplan
from gcsplan import LinkOptions
from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason
from sitl_fixtures.missions import expected_wire, sample_mission

_REASON = mavsdk_unavailable_reason()
pytestmark = pytest.mark.skipif(_REASON is not None, reason=_REASON or "")

OPTIONS = LinkOptions(heartbeat_timeout_s=5.0)


def _key(values):
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in values)


@pytest.fixture
def server():
    with MavsdkMissionServer() as peer:
        yield peer


def test_upload_to_mavsdk_download_back_and_compare(server):
    mission = sample_mission(25, "px4")
    with gcsplan.open_connection(server.url, OPTIONS) as link:
        # MAVSDK's vehicle: system 1, component 1, MAV_AUTOPILOT_GENERIC, MAV_TYPE_GENERIC
        assert (link.target_system, link.target_component, link.target_autopilot, link.target_type) == (1, 1, 0, 0)
        result = gcsplan.upload_mission(link, mission, OPTIONS)
        assert result.item_count == 25 and result.attempts == 1 and result.requests == 25
        assert server.wait_for_mission(1, timeout_s=5.0)
        status, received = server.incoming[0]
        assert status == "SUCCESS"
        assert [_key(i) for i in received] == [w.key() for w in expected_wire(mission)]

        back = gcsplan.download_mission(link, options=OPTIONS)
        assert back.autopilot == "px4"  # GENERIC: no home item
        check = gcsplan.verify_mission(link, mission, OPTIONS, opaque_id=result.opaque_id)
        assert check.ok, check.message
        assert check.on_board_count == 25 and check.download.requests == 25
        for sent, got in zip(mission.items, back.items, strict=True):
            assert (got.seq, got.frame, got.command, got.autocontinue) == (sent.seq, sent.frame, sent.command, sent.autocontinue)
            assert round(got.lat_deg * 1e7) == round(sent.lat_deg * 1e7)
            assert round(got.lon_deg * 1e7) == round(sent.lon_deg * 1e7)


def test_fence_and_clear_on_mavsdk(server):
    fence = sample_mission(5, "px4", mission_type=1)
    with gcsplan.open_connection(server.url, OPTIONS) as link:
        gcsplan.upload_mission(link, sample_mission(6, "px4"), OPTIONS)
        gcsplan.upload_mission(link, fence, OPTIONS)
        assert gcsplan.verify_mission(link, fence, OPTIONS).ok
        gcsplan.clear_mission(link, options=OPTIONS)
        assert gcsplan.download_mission(link, options=OPTIONS).items == ()
        end = time.monotonic() + 2.0
        while server.clears == 0 and time.monotonic() < end:
            time.sleep(0.01)
        assert server.clears == 1


def test_1000_items_uploaded_and_verified_quickly(server):
    mission = sample_mission(1000, "px4")
    with gcsplan.open_connection(server.url, OPTIONS) as link:
        start = time.monotonic()
        result = gcsplan.upload_mission(link, mission, OPTIONS)
        check = gcsplan.verify_mission(link, mission, OPTIONS)
        elapsed = time.monotonic() - start
    assert check.ok and result.requests == 1000
    assert elapsed < 2.0  # the target, on loopback without loss


def test_the_installed_server_ignores_items_it_did_not_request(server):
    # Raw pymavlink, no gcsplan: MISSION_COUNT 3; while item 0 is awaited send item 1, then item 0
    # twice.  A sequence-checking server stores 0, 1, 2 and asks for each exactly once.
    from pymavlink import mavutil

    def item(mav, seq):
        return mav.mission_item_int_encode(1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, -353600000 - seq, 1491650000, 50.0 + seq, 0)

    conn = mavutil.mavlink_connection(server.url, source_system=255, source_component=190)
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0) is not None
        conn.mav.send(conn.mav.mission_count_encode(1, 1, 3, 0))
        requests, deadline, pushed = [], time.monotonic() + 5.0, False
        while time.monotonic() < deadline:
            msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                assert msg.type == 0
                break
            requests.append(msg.seq)
            if msg.seq == 0 and not pushed:
                pushed = True
                conn.mav.send(item(conn.mav, 1))  # not requested: must be ignored
                time.sleep(0.05)
                conn.mav.send(item(conn.mav, 0))
                conn.mav.send(item(conn.mav, 0))  # a duplicate: must be ignored
            elif msg.seq in (1, 2):
                conn.mav.send(item(conn.mav, msg.seq))
        assert requests == [0, 1, 2]
        assert server.wait_for_mission(1, timeout_s=2.0)
        status, received = server.incoming[-1]
        assert status == "SUCCESS" and [(i[0], i[9]) for i in received] == [(s, -353600000 - s) for s in range(3)]
    finally:
        conn.close()
