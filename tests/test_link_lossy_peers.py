"""Real peers behind a lossy UDP proxy: MAVSDK's mission server and, when given, ArduPlane SITL.

:class:`sitl_fixtures.proxy.LossyUdpProxy` drops 10 % of the datagrams each way (seeded).
A success must leave exactly the mission on the peer: MAVSDK's own report of what it
received, or ArduPlane's mission read back with the loss switched off.  Sizes are small to
keep the suite fast; ``bench/bench_link.py --only lossy`` measures 200 items.
"""

from __future__ import annotations

import random
from collections.abc import Iterator

import pytest

import gcsplan
from gcsplan import Autopilot, LinkOptions
from gcsplan.mission.items import Mission, MissionItem
from sitl_fixtures import ARDUPILOT, FakeVehicle, UdpVehicle
from sitl_fixtures.ardupilot_sitl import ArduPilotSitl, sitl_binary
from sitl_fixtures.links import free_udp_port
from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason
from sitl_fixtures.missions import expected_wire, wire_keys
from sitl_fixtures.proxy import LossyUdpProxy

LOSS = 0.10


def _mission(n: int, seed: int) -> Mission:
    rng = random.Random(seed)
    lat0, lon0 = -35.3632621, 149.1652374
    items = [MissionItem(seq=0, frame=0, command=16, lat_deg=lat0, lon_deg=lon0, z_m=584.0)]
    items += [MissionItem(seq=i, frame=3, command=16, lat_deg=lat0 + rng.uniform(-0.01, 0.01),
                          lon_deg=lon0 + rng.uniform(-0.01, 0.01), z_m=round(rng.uniform(20, 300), 3)) for i in range(1, n)]
    return Mission(items=tuple(items), autopilot=Autopilot.ARDUPILOT)


def test_fake_vehicle_behind_the_proxy():
    with UdpVehicle(FakeVehicle(ARDUPILOT)) as vehicle, \
            LossyUdpProxy(("127.0.0.1", vehicle.port), loss=LOSS, seed=3) as proxy, \
            gcsplan.open_connection(f"udpout:127.0.0.1:{proxy.front_port}") as link:
        for seed in range(1):
            mission = _mission(20, seed)
            gcsplan.upload_mission(link, mission)
            assert gcsplan.verify_mission(link, mission).ok
            assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
        assert proxy.dropped["to back"] > 0 and proxy.dropped["to front"] > 0 and proxy.error is None


def test_mavsdk_behind_the_proxy():
    reason = mavsdk_unavailable_reason()
    if reason:
        pytest.skip(reason)
    with MavsdkMissionServer() as server, LossyUdpProxy(("127.0.0.1", server.port), loss=LOSS, seed=4) as proxy, \
            gcsplan.open_connection(f"udpout:127.0.0.1:{proxy.front_port}") as link:
        for seed in range(2):
            mission = _mission(30, 100 + seed)
            gcsplan.upload_mission(link, mission)
            check = gcsplan.verify_mission(link, mission)
            assert check.ok, check.message
            assert server.wait_for_mission(seed + 1, timeout_s=5.0)
            _result, items = server.incoming[-1]
            assert [it[:13] for it in items] == [tuple(w.key()) for w in expected_wire(mission)]
        assert proxy.dropped["to back"] > 0 and proxy.dropped["to front"] > 0


@pytest.fixture(scope="module")
def lossy_sitl(tmp_path_factory) -> Iterator[tuple]:
    binary = sitl_binary()
    if binary is None:
        pytest.skip("GCSPLAN_SITL_BINARY is not set (path of an ArduPilot SITL binary; .ci/run sets it "
                    "when ../shared/sitl/arduplane exists)")
    gcs_port = free_udp_port()
    with (
        LossyUdpProxy(("127.0.0.1", gcs_port), loss=0.0, seed=5) as proxy,
        ArduPilotSitl(binary, tmp_path_factory.mktemp("lossy-sitl"), port=proxy.front_port),
        gcsplan.open_connection(f"udpin:127.0.0.1:{gcs_port}", LinkOptions(heartbeat_timeout_s=60.0)) as link,
    ):
        yield proxy, link


def test_arduplane_behind_the_proxy(lossy_sitl):
    proxy, link = lossy_sitl
    for seed in range(1):
        mission = _mission(30, 200 + seed)
        proxy.loss.update({"to back": LOSS, "to front": LOSS})
        gcsplan.upload_mission(link, mission)
        assert gcsplan.verify_mission(link, mission).ok
        proxy.loss.update({"to back": 0.0, "to front": 0.0})
        check = gcsplan.verify_mission(link, mission)  # what ArduPlane holds, read over a clean link
        assert check.ok, check.message
    assert proxy.dropped["to back"] > 0 and proxy.dropped["to front"] > 0
