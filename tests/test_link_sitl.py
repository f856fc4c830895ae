"""Upload, verify, download and clear against a real ArduPilot SITL, as a field user meets it.

Runs only when ``GCSPLAN_SITL_BINARY`` names an ArduPilot SITL executable (see
:mod:`sitl_fixtures.ardupilot_sitl`; ``.ci/run`` sets it when ``../shared/sitl/arduplane``
exists); skipped otherwise, with the reason.  One SITL runs for the whole module, started
fresh (wiped EEPROM), and the first test uploads to it straight after boot.  Every success
is checked against what the vehicle holds (read back with a download), every refusal by its
exact message.
"""

from __future__ import annotations

import dataclasses
import json
import random
from collections.abc import Iterator
from pathlib import Path

import pytest

import gcsplan
from gcsplan import LinkOptions
from gcsplan.cli import main
from gcsplan.link.home import read_home
from gcsplan.mission.formats import read_mission, write_mission
from gcsplan.mission.items import Mission, MissionItem
from gcsplan.scenario import Autopilot
from sitl_fixtures.ardupilot_sitl import ArduPilotSitl, sitl_binary

BINARY = sitl_binary()
pytestmark = pytest.mark.skipif(BINARY is None, reason="GCSPLAN_SITL_BINARY is not set (path of an ArduPilot SITL "
                                                        "binary; .ci/run sets it when ../shared/sitl/arduplane exists)")

OPTIONS = LinkOptions(heartbeat_timeout_s=60.0)
LAT0, LON0 = -35.3632621, 149.1652374  # near the SITL home (sitl_fixtures.ardupilot_sitl.HOME)
CAPACITY = 655  # ArduPlane SITL's mission capacity, home included (../shared/sitl/README.md)


@pytest.fixture(scope="module")
def sitl(tmp_path_factory) -> Iterator[ArduPilotSitl]:
    if BINARY is None:
        pytest.skip("GCSPLAN_SITL_BINARY is not set")
    with ArduPilotSitl(BINARY, tmp_path_factory.mktemp("sitl")) as vehicle:
        yield vehicle


@pytest.fixture
def link(sitl):
    try:
        with gcsplan.open_connection(sitl.url, OPTIONS) as connection:
            yield connection
    except gcsplan.LinkError as exc:
        pytest.fail(f"{exc}\n--- SITL output ---\n{sitl.log_tail()}")


def _mission(n: int, *, frame: int = 3, seed: int = 0, decimals: tuple[int, ...] = (0,)) -> Mission:
    """Home, a takeoff, ``n - 3`` waypoints in ``frame`` at altitudes with ``decimals`` digits, RTL.

    Params are those every ArduPilot vehicle stores as given (all 0 on waypoints).
    """
    rng = random.Random(seed)
    items = [MissionItem(seq=0, frame=0, command=16, lat_deg=LAT0, lon_deg=LON0, z_m=584.0),
             MissionItem(seq=1, frame=3, command=22, lat_deg=LAT0, lon_deg=LON0, z_m=30.0)]
    for seq in range(2, n - 1):
        items.append(MissionItem(seq=seq, frame=frame, command=16, lat_deg=LAT0 + rng.uniform(-0.01, 0.01),
                                 lon_deg=LON0 + rng.uniform(-0.01, 0.01),
                                 z_m=round(rng.uniform(20.0, 300.0), rng.choice(decimals))))
    items.append(MissionItem(seq=n - 1, frame=2, command=20))
    return Mission(items=tuple(items), autopilot=Autopilot.ARDUPILOT)


def _upload_and_verify(link, mission: Mission) -> None:
    result = gcsplan.upload_mission(link, mission, OPTIONS)
    assert result.item_count == len(mission.items)
    check = gcsplan.verify_mission(link, mission, OPTIONS)
    assert check.ok, check.message
    assert check.on_board_count == len(mission.items)


def test_upload_straight_after_boot(link):
    # The first test of the module: SITL started a second ago and its mission store is not ready.
    assert link.target_autopilot == 3
    _upload_and_verify(link, _mission(10, decimals=(1, 2, 3)))


def test_arbitrary_decimals_verify_and_a_centimetre_off_does_not(link):
    mission = _mission(120, seed=1, decimals=(2, 3, 6))
    _upload_and_verify(link, mission)
    items = list(mission.items)
    items[77] = dataclasses.replace(items[77], z_m=items[77].z_m + 0.01)
    check = gcsplan.verify_mission(link, dataclasses.replace(mission, items=tuple(items)), OPTIONS)
    assert [(m.seq, m.field) for m in check.mismatches] == [(77, "z_m")]


def test_relative_and_terrain_frames(link):
    for frame in (3, 10):
        mission = _mission(12, frame=frame, seed=frame, decimals=(2,))
        _upload_and_verify(link, mission)
        back = gcsplan.download_mission(link, options=OPTIONS)
        assert [it.frame for it in back.items[2:11]] == [frame] * 9


def test_full_capacity_is_uploaded_and_verified(link):
    _upload_and_verify(link, _mission(CAPACITY, seed=2, decimals=(2, 3)))


def test_one_over_capacity_is_refused_naming_the_capacity(link):
    with pytest.raises(gcsplan.LinkError) as err:
        gcsplan.upload_mission(link, _mission(CAPACITY + 1), OPTIONS)
    assert str(err.value) == (f"upload: MISSION_COUNT {CAPACITY + 1}: too many items: the vehicle takes at most {CAPACITY} "
                              f"(MAV_MISSION_NO_SPACE (4), 'Only {CAPACITY} items are supported')")
    # The refused count left the full mission of the previous test alone.
    check = gcsplan.verify_mission(link, _mission(CAPACITY, seed=2, decimals=(2, 3)), OPTIONS)
    assert check.ok, check.message


def test_cli_upload_verify_download_then_validate(sitl, tmp_path, capsys):
    mission = _mission(15, seed=3, decimals=(2, 3))
    path = tmp_path / "mission.waypoints"
    write_mission(mission, path)
    assert main(["upload", str(path), "--connect", sitl.url, "--verify", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["upload"]["item_count"] == 15 and report["verify"]["ok"] is True
    out = tmp_path / "back.waypoints"
    assert main(["download", "--connect", sitl.url, "--out", str(out), "--quiet"]) == 0
    back = read_mission(out)
    assert [it.command for it in back.items] == [it.command for it in mission.items]
    capsys.readouterr()
    status = main(["validate", str(out)])  # ArduPilot downloads have current 0 on every item: clean all the same
    assert status == 0, capsys.readouterr().out


def _home_set(link) -> float:
    """The SITL's home altitude (m AMSL), waiting (bounded) for it to be set (about 10 s after boot)."""
    for _ in range(20):
        home = read_home(link, OPTIONS)
        if home is not None and home.source == "HOME_POSITION":
            return home.amsl_m
    pytest.fail("ArduPlane SITL set no home within 20 requests")


def test_cli_checks_the_vehicle_home_before_a_relative_mission(sitl, link, tmp_path, capsys):
    home_m = _home_set(link)
    assert abs(home_m - 584.0) < 1.0  # sitl_fixtures.ardupilot_sitl.HOME
    link.close()  # the command line opens its own
    for planned_m, status in ((650.0, 1), (584.0, 0)):
        mission = _mission(10, seed=5)
        items = (dataclasses.replace(mission.items[0], z_m=planned_m),) + mission.items[1:]
        path = tmp_path / f"planned-{planned_m:g}.waypoints"
        write_mission(dataclasses.replace(mission, items=items), path)
        assert main(["upload", str(path), "--connect", sitl.url, "--json"]) == status
        captured = capsys.readouterr()
        if status:
            assert captured.err == (f"gcsplan: error: upload: home: the vehicle's home is at {home_m:.2f} m AMSL, the "
                                    f"mission was planned from 650.00 m AMSL: its relative altitudes would be flown "
                                    f"{650.0 - home_m:.2f} m lower than planned (more than the 5 m tolerance); "
                                    f"--allow-home-mismatch uploads anyway\n")
        else:
            assert json.loads(captured.out)["vehicle_home"]["amsl_m"] == home_m


def test_the_python_api_checks_the_vehicle_home_position(link):
    home_m = _home_set(link)
    home = read_home(link, OPTIONS)
    assert home is not None
    mission = _mission(8, seed=6)
    planned = dataclasses.replace(mission, home_lat_deg=home.lat_deg, home_lon_deg=home.lon_deg, home_amsl_m=home_m)
    result = gcsplan.upload_mission(link, planned, OPTIONS)
    assert result.vehicle_home is not None and result.vehicle_home.source == "HOME_POSITION"
    elsewhere = dataclasses.replace(planned, home_lat_deg=home.lat_deg + 0.003)  # about 333 m from the vehicle's
    with pytest.raises(gcsplan.link.HomeMismatchError, match=r"^upload: home: the vehicle's home at -35\.[0-9]{7}, "
                                                             r"149\.[0-9]{7} is 33[0-9]\.[0-9] m from the planned home"):
        gcsplan.upload_mission(link, elsewhere, OPTIONS)


def _near_sitl_home(source: Path, target: Path) -> None:
    """``source`` (.plan) moved so that its planned home is the SITL's: every latitude and longitude shifted alike."""
    plan = json.loads(source.read_text())
    lat_home, lon_home, _ = plan["mission"]["plannedHomePosition"]
    dlat, dlon = LAT0 - lat_home, LON0 - lon_home

    def moved(lat, lon):
        return [round(lat + dlat, 7), round(lon + dlon, 7)]

    plan["mission"]["plannedHomePosition"] = [LAT0, LON0, 584.0]
    for item in plan["mission"]["items"]:
        if item["params"][4] or item["params"][5]:
            item["params"][4:6] = moved(item["params"][4], item["params"][5])
    fence = plan["geoFence"]
    fence["breachReturn"][:2] = moved(*fence["breachReturn"][:2])
    for polygon in fence["polygons"]:
        polygon["polygon"] = [moved(*vertex) for vertex in polygon["polygon"]]
    for circle in fence["circles"]:
        circle["circle"]["center"] = moved(*circle["circle"]["center"])
    plan["rallyPoints"]["points"] = [moved(*point[:2]) + point[2:] for point in plan["rallyPoints"]["points"]]
    target.write_text(json.dumps(plan, indent=2))


def test_cli_fence_and_rally_round_trip_then_clear_all(sitl, link, tmp_path, capsys):
    _home_set(link)
    link.close()  # the command line opens its own
    source = tmp_path / "fenced.plan"
    _near_sitl_home(Path(__file__).resolve().parent / "golden" / "fenced.plan", source)
    planned = read_mission(source)
    assert main(["upload", str(source), "--connect", sitl.url, "--verify", "--quiet"]) == 0, capsys.readouterr().err
    back = tmp_path / "back.plan"
    assert main(["download", "--connect", sitl.url, "-o", str(back), "--type", "all", "--quiet"]) == 0
    got = read_mission(back)
    assert got.geofence.polygons == planned.geofence.polygons and got.geofence.circles == planned.geofence.circles
    assert [(p.lat_deg, p.lon_deg) for p in got.rally_points] == [(p.lat_deg, p.lon_deg) for p in planned.rally_points]
    assert main(["validate", str(back), "--quiet"]) == 0, capsys.readouterr().out
    # ArduPlane refuses MISSION_CLEAR_ALL for all types (MAV_MISSION_UNSUPPORTED): each is cleared in turn
    assert main(["upload", "--clear", "--type", "all", "--connect", sitl.url, "--quiet"]) == 0, capsys.readouterr().err
    with gcsplan.open_connection(sitl.url, OPTIONS) as again:
        assert [len(gcsplan.download_mission(again, t, OPTIONS).items) for t in (1, 2)] == [0, 0]
        left = gcsplan.download_mission(again, 0, OPTIONS).items
        assert len(left) <= 1 and all(it.seq == 0 and it.command == 16 for it in left)  # at most home, once it is set


def test_clear_leaves_only_home(link):
    _upload_and_verify(link, _mission(8, seed=4))
    gcsplan.clear_mission(link, options=OPTIONS)
    back = gcsplan.download_mission(link, options=OPTIONS)
    assert back.items == ()  # ArduPlane answers MISSION_COUNT 0 after a clear, home included
