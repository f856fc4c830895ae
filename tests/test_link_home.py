"""The vehicle's home before a mission with relative altitudes, and in PX4 downloads.

The fake vehicle answers ``MAV_CMD_REQUEST_MESSAGE(HOME_POSITION)`` once its home is set
(``Profile.home_after_s``) and sends ``GPS_RAW_INT`` with every heartbeat.  Refusals are
checked by their exact one-line message and by what the vehicle holds afterwards (nothing).
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

import gcsplan
from gcsplan.cli import main
from gcsplan.link import HomeCheck, HomeMismatchError, LinkOptions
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


def _haversine_m(lat1, lon1, lat2, lon2, radius_m=6_371_008.8):
    """An independent great-circle distance (mean Earth radius): within 0.5 % of the WGS84 geodesic."""
    p1, p2, dl = math.radians(lat1), math.radians(lat2), math.radians(lon2 - lon1)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(a))


def test_home_mismatch_names_both_positions_and_the_distance():
    mission = _planned()
    home = VehicleHome(lat_deg=47.3987419, lon_deg=8.5455938, amsl_m=488.0, source="HOME_POSITION")  # 0.001 deg north
    problem = home_mismatch(mission, home, 5.0, 50.0)
    assert problem is not None
    head, distance, tail = problem.partition(" is ")[0], problem.split(" is ")[1].split(" m from")[0], problem.split(" m from")[1]
    assert head == "home: the vehicle's home at 47.3987419, 8.5455938"
    assert tail == " the planned home at 47.3977419, 8.5455938 (more than the 50 m horizontal tolerance)"
    assert float(distance) == pytest.approx(_haversine_m(47.3977419, 8.5455938, 47.3987419, 8.5455938), rel=5e-3)
    assert home_mismatch(mission, home, 5.0, 120.0) is None
    assert home_mismatch(mission, home, 5.0) is None  # no horizontal tolerance given: altitude only
    nowhere = dataclasses.replace(mission, home_lat_deg=math.nan, home_lon_deg=math.nan)
    assert home_mismatch(nowhere, home, 5.0, 50.0) is None  # no planned position: nothing to compare


def test_upload_mission_refuses_a_vehicle_home_at_another_altitude_before_sending_any_item():
    vehicle = FakeVehicle(_profile(alt_m=530.25), uptime_s=60.0)
    link = SimulatedLink(vehicle)
    with pytest.raises(HomeMismatchError) as err:
        gcsplan.upload_mission(link, _planned())
    assert str(err.value) == ("upload: home: the vehicle's home is at 530.25 m AMSL, the mission was planned from 488.00 m "
                              "AMSL: its relative altitudes would be flown 42.25 m higher than planned (more than the 5 m "
                              "tolerance)")
    assert err.value.home.amsl_m == 530.25 and isinstance(err.value, gcsplan.LinkError)
    assert "MISSION_COUNT" not in link.sent and vehicle.holds(0) == ()


def test_upload_mission_refuses_a_vehicle_home_too_far_away():
    far = _profile()
    far = dataclasses.replace(far, home=(LAT + 20_000, LON, 488.0))  # 0.002 deg north, about 222 m
    vehicle = FakeVehicle(far, uptime_s=60.0)
    with pytest.raises(HomeMismatchError, match=r"^upload: home: the vehicle's home at 47\.3997419, 8\.5455938 is 22[0-9]\.[0-9] m "
                                                r"from the planned home at 47\.3977419, 8\.5455938 \(more than the 50 m "
                                                r"horizontal tolerance\)$"):
        gcsplan.upload_mission(SimulatedLink(vehicle), _planned())
    assert vehicle.holds(0) == ()
    result = gcsplan.upload_mission(SimulatedLink(vehicle), _planned(), home_check=HomeCheck(distance_m=300.0))
    assert result.vehicle_home is not None and result.vehicle_home.lat_deg == 47.3997419
    assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(_planned()))


def test_upload_mission_uploads_a_mismatch_when_allowed_and_notes_it():
    vehicle = FakeVehicle(_profile(alt_m=480.0), uptime_s=60.0)
    result = gcsplan.upload_mission(SimulatedLink(vehicle), _planned(), home_check=HomeCheck(allow_mismatch=True))
    assert result.notes[0].startswith("home: the vehicle's home is at 480.00 m AMSL")
    assert result.vehicle_home == VehicleHome(lat_deg=47.3977419, lon_deg=8.5455938, amsl_m=480.0, source="HOME_POSITION")
    assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(_planned()))


def test_upload_mission_asks_nothing_when_there_is_nothing_to_compare():
    # no check asked for, a mission without a planned home, a fence: no COMMAND_LONG on the link
    for mission, check in ((_planned(), None), (sample_mission(10), HomeCheck()),
                           (dataclasses.replace(sample_mission(6, mission_type=1), home_amsl_m=488.0), HomeCheck())):
        vehicle = FakeVehicle(_profile(alt_m=900.0), uptime_s=60.0)
        link = SimulatedLink(vehicle)
        result = gcsplan.upload_mission(link, mission, home_check=check)
        assert "COMMAND_LONG" not in link.sent and result.vehicle_home is None


def test_upload_mission_to_a_vehicle_without_home_goes_on_unless_a_home_is_required():
    vehicle = FakeVehicle(ARDUPILOT, uptime_s=60.0)  # home never set, no GPS fix
    options = LinkOptions(timeout_s=0.5)
    result = gcsplan.upload_mission(SimulatedLink(vehicle), _planned(), options)
    assert result.notes[0] == ("home: the vehicle reported neither HOME_POSITION nor a GPS fix: relative altitudes not "
                               "checked against its home")
    with pytest.raises(gcsplan.LinkError, match=r"^upload: home: the vehicle reported neither HOME_POSITION nor a GPS "
                                                r"fix: its home cannot be checked$"):
        gcsplan.upload_mission(SimulatedLink(vehicle), _planned(), options, home_check=HomeCheck(require_home=True))


def test_home_check_refuses_bad_values():
    with pytest.raises(ValueError, match=r"^HomeCheck: distance_m: must be a number >= 0, got -1$"):
        HomeCheck(distance_m=-1)
    with pytest.raises(gcsplan.InputError, match=r"^upload: home_check: expected a HomeCheck or None, got float$"):
        gcsplan.upload_mission(SimulatedLink(FakeVehicle(ARDUPILOT)), _planned(), home_check=5.0)


def test_cli_refuses_a_vehicle_home_too_far_away(tmp_path, capsys):
    mission = _planned()
    path = _file(tmp_path, mission)
    far = dataclasses.replace(_profile(), home=(LAT + 20_000, LON, 488.0))
    with UdpVehicle(FakeVehicle(far)) as vehicle:
        assert main(["upload", str(path), "--connect", vehicle.url]) == 1
        err = capsys.readouterr().err
        assert err.startswith("gcsplan: error: upload: home: the vehicle's home at 47.3997419, 8.5455938 is 22")
        assert err.endswith("(more than the 50 m horizontal tolerance); --allow-home-mismatch uploads anyway\n")
        assert vehicle.holds(0) == ()
        assert main(["upload", str(path), "--connect", vehicle.url, "--home-distance", "300", "--quiet"]) == 0
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
        assert main(["upload", str(path), "--connect", vehicle.url, "--home-distance", "-2"]) == 2
        assert capsys.readouterr().err == "gcsplan: error: --home-distance: must be a number >= 0, got -2.0\n"
