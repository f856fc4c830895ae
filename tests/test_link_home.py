"""The vehicle's home before a mission with relative altitudes, and in PX4 downloads.

The fake vehicle answers ``MAV_CMD_REQUEST_MESSAGE(HOME_POSITION)`` once its home is set
(``Profile.home_after_s``) and sends ``GPS_RAW_INT`` with every heartbeat.  Refusals are
checked by their exact one-line message and by what the vehicle holds afterwards (nothing).
"""

from __future__ import annotations

import dataclasses
import json

from gcsplan.cli import main
from gcsplan.link import LinkOptions
from gcsplan.link.home import VehicleHome, home_mismatch, read_home, uses_relative_altitudes
from gcsplan.mission.formats import read_mission, write_mission
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, SimulatedLink, UdpVehicle
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys

LAT, LON = 473977419, 85455938  # the sample missions' area, 1e-7 degrees


def _planned(n: int = 10):
    """A sample ArduPilot mission planned from its home item (488 m AMSL), as a .waypoints file reads."""
    return dataclasses.replace(sample_mission(n), home_lat_deg=47.3977419, home_lon_deg=8.5455938, home_amsl_m=488.0)


def _profile(base=ARDUPILOT, alt_m: float = 488.0, **kw):
    return dataclasses.replace(base, home=(LAT, LON, alt_m), home_after_s=0.0, **kw)


def test_read_home_asks_for_home_position():
    link = SimulatedLink(FakeVehicle(_profile(alt_m=612.345), uptime_s=60.0))
    home = read_home(link)
    assert home == VehicleHome(lat_deg=47.3977419, lon_deg=8.5455938, amsl_m=612.345, source="HOME_POSITION")
    assert link.sent.count("COMMAND_LONG") == 1


def test_read_home_falls_back_on_the_gps_fix_when_home_requests_are_refused():
    link = SimulatedLink(FakeVehicle(_profile(alt_m=500.0, answers_home=False), uptime_s=60.0))
    home = read_home(link)
    assert home is not None and (home.amsl_m, home.source) == (500.0, "GPS_RAW_INT")
    assert link.sent.count("COMMAND_LONG") == 2  # REQUEST_MESSAGE refused, then GET_HOME_POSITION


def test_read_home_of_a_vehicle_without_home_or_fix_is_none_within_two_timeouts():
    link = SimulatedLink(FakeVehicle(ARDUPILOT, uptime_s=60.0))  # home never set
    assert read_home(link, LinkOptions(timeout_s=0.5)) is None
    assert link.clock() <= 1.0 + 0.01


def test_home_mismatch_names_both_altitudes():
    mission = _planned()
    assert uses_relative_altitudes(mission) and not uses_relative_altitudes(sample_mission(5, mission_type=1))
    home = VehicleHome(lat_deg=47.3977419, lon_deg=8.5455938, amsl_m=512.5, source="HOME_POSITION")
    assert home_mismatch(mission, home, 5.0) == (
        "home: the vehicle's home is at 512.50 m AMSL, the mission was planned from 488.00 m AMSL: its relative "
        "altitudes would be flown 24.50 m higher than planned (more than the 5 m tolerance)")
    assert home_mismatch(mission, home, 25.0) is None
    assert home_mismatch(dataclasses.replace(mission, home_amsl_m=float("nan")), home, 5.0) is None


def _file(tmp_path, mission):
    path = tmp_path / "m.waypoints"
    write_mission(mission, path)
    assert read_mission(path).home_amsl_m == mission.home_amsl_m
    return path


def test_cli_refuses_a_relative_mission_planned_from_another_home(tmp_path, capsys):
    mission = _planned()
    path = _file(tmp_path, mission)
    with UdpVehicle(FakeVehicle(_profile(alt_m=530.25))) as vehicle:
        assert main(["upload", str(path), "--connect", vehicle.url]) == 1
        assert vehicle.holds(0) == ()
        err = capsys.readouterr().err
        assert err == ("gcsplan: error: upload: home: the vehicle's home is at 530.25 m AMSL, the mission was planned "
                       "from 488.00 m AMSL: its relative altitudes would be flown 42.25 m higher than planned (more "
                       "than the 5 m tolerance); --allow-home-mismatch uploads anyway\n")
        assert main(["upload", str(path), "--connect", vehicle.url, "--home-tolerance", "50", "--quiet"]) == 0
        assert capsys.readouterr().err == ""
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))


def test_cli_uploads_a_mismatch_when_allowed_and_reports_the_home_in_json(tmp_path, capsys):
    mission = _planned()
    path = _file(tmp_path, mission)
    with UdpVehicle(FakeVehicle(_profile(alt_m=480.0))) as vehicle:
        assert main(["upload", str(path), "--connect", vehicle.url, "--allow-home-mismatch", "--json"]) == 0
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
    captured = capsys.readouterr()
    assert captured.err.startswith("gcsplan: warning: upload: home: the vehicle's home is at 480.00 m AMSL")
    assert captured.err.endswith("; uploading as --allow-home-mismatch asks\n")
    report = json.loads(captured.out)
    assert report["vehicle_home"] == {"lat_deg": 47.3977419, "lon_deg": 8.5455938, "amsl_m": 480.0,
                                      "source": "HOME_POSITION"}


def test_cli_px4_download_takes_the_home_from_home_position(tmp_path, capsys):
    mission = sample_mission(8, "px4")
    vehicle = FakeVehicle(_profile(PX4, alt_m=433.5), preload={0: expected_wire(mission)})
    with UdpVehicle(vehicle) as udp:
        out = tmp_path / "back.plan"
        assert main(["download", "--connect", udp.url, "--out", str(out), "--json"]) == 0, capsys.readouterr().err
    plan = json.loads(out.read_text())
    assert plan["mission"]["plannedHomePosition"] == [47.3977419, 8.5455938, 433.5]
    assert json.loads(capsys.readouterr().out)["vehicle_home"]["source"] == "HOME_POSITION"
    assert len(plan["mission"]["items"]) == 8
