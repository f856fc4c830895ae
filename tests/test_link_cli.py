"""The link's edge as a user meets it on the command line: bad files, bad host names, serial ports.

Each refusal is one line on stderr with exit status 2 (bad input) or 1 (link), and nothing
goes on the link before the mission has been checked.
"""

from __future__ import annotations

import os
import socket
import sys
import tomllib
from pathlib import Path

import pytest

from gcsplan.cli import main
from gcsplan.mission.formats import write_mission
from sitl_fixtures import ARDUPILOT, FakeVehicle, UdpVehicle
from sitl_fixtures.links import PtyVehicle
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys

ROOT = Path(__file__).resolve().parent.parent


def _waypoints(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "mission.waypoints"
    path.write_text("QGC WPL 110\n" + "".join(line.replace(" ", "\t") + "\n" for line in lines))
    return path


@pytest.mark.parametrize(("line", "complaint"), [
    ("1 0 3 16 0 0 0 0 nan 149.16 50 1", "item 1: lat_deg: not a number (NaN)"),
    ("1 0 3 16 0 0 0 0 -35.36 190.5 50 1", "item 1: lon_deg: must be in [-180, 180] degrees, got 190.5"),
    ("1 0 3 16 0 0 0 0 -35.36 149.16 inf 1", "item 1: z_m: must be a finite float32, got inf"),
    ("1 0 3 16 0 0 0 0 -35.36 149.16 1e39 1", "item 1: z_m: must be a finite float32, got 1e+39"),
])
def test_a_bad_item_is_refused_before_any_byte_goes_on_the_link(tmp_path, capsys, line, complaint):
    path = _waypoints(tmp_path, ["0 1 0 16 0 0 0 0 -35.36 149.16 584 1", line])
    with UdpVehicle(FakeVehicle(ARDUPILOT)) as vehicle:
        assert main(["upload", str(path), "--connect", vehicle.url]) == 2
        assert vehicle.datagrams_in == 0
    assert capsys.readouterr().err == f"gcsplan: error: {path}: {complaint}\n"


def test_a_host_name_that_does_not_resolve_is_reported_at_once(tmp_path, capsys, monkeypatch):
    def no_such_host(host, *args, **kwargs):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", no_such_host)  # no DNS query leaves the machine
    path = tmp_path / "m.waypoints"
    write_mission(sample_mission(5), path)
    assert main(["upload", str(path), "--connect", "udpout:gcs-radio.invalid:14550"]) == 1
    assert capsys.readouterr().err == ("gcsplan: error: udpout:gcs-radio.invalid:14550: cannot open: host name "
                                       "'gcs-radio.invalid' does not resolve (Name or service not known)\n")


def test_pyserial_is_a_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert any(dep.split(">")[0].split("=")[0].strip().lower() == "pyserial" for dep in project["dependencies"])


@pytest.mark.skipif(not hasattr(os, "openpty") or sys.platform == "win32", reason="needs a POSIX pseudo-terminal")
@pytest.mark.parametrize("form", ["serial:{device}:57600", "{device},57600"])
def test_upload_and_verify_over_a_serial_port(tmp_path, capsys, form):
    mission = sample_mission(12)
    path = tmp_path / "m.waypoints"
    write_mission(mission, path)
    with PtyVehicle(FakeVehicle(ARDUPILOT)) as vehicle:
        url = form.format(device=vehicle.device)
        assert main(["upload", str(path), "--connect", url, "--verify", "--quiet"]) == 0, capsys.readouterr().err
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))
        assert vehicle.error is None


def test_upload_and_download_carry_a_plans_fence_and_rally_points(tmp_path, capsys):
    from gcsplan.mission.formats import read_mission

    source = Path(__file__).resolve().parent / "golden" / "fenced.plan"
    planned = read_mission(source)
    assert not planned.geofence.is_empty and planned.rally_points
    with UdpVehicle(FakeVehicle(ARDUPILOT, uptime_s=60.0)) as vehicle:
        assert main(["upload", str(source), "--connect", vehicle.url, "--verify", "--quiet"]) == 0
        # what the vehicle holds: the mission, and the fence and rally items (uploaded first)
        assert len(vehicle.holds(0)) == len(planned.items)
        assert len(vehicle.holds(1)) > 0 and len(vehicle.holds(2)) == len(planned.rally_points)
        back = tmp_path / "back.plan"
        assert main(["download", "--connect", vehicle.url, "-o", str(back), "--type", "all", "--quiet"]) == 0
        assert main(["validate", str(back), "--quiet"]) == 0, capsys.readouterr().err  # a download validates clean
        got = read_mission(back)
        assert got.geofence.polygons == planned.geofence.polygons
        assert got.geofence.circles == planned.geofence.circles
        assert [(p.lat_deg, p.lon_deg) for p in got.rally_points] == [(p.lat_deg, p.lon_deg) for p in planned.rally_points]
        # --type mission leaves the fence on the vehicle alone and says what stayed off the link
        capsys.readouterr()
        assert main(["upload", str(source), "--connect", vehicle.url, "--type", "mission"]) == 0
        assert "gcsplan: note: " in capsys.readouterr().err
        assert main(["upload", "--clear", "--type", "all", "--connect", vehicle.url, "--quiet"]) == 0
        assert vehicle.holds(0) == () and vehicle.holds(1) == () and vehicle.holds(2) == ()


@pytest.mark.parametrize(("flags", "line"), [
    (["--timeout", "-1"], "--timeout: must be a finite number > 0, got -1.0"),
    (["--timeout", "nan"], "--timeout: must be a finite number > 0, got nan"),
    (["--timeout", "1e-323"], "--timeout: must be a number whose sixth (the item timeout) is > 0, got 1e-323"),
    (["--retries", "101"], "--retries: must be an integer in [0, 100], got 101"),
    (["--target-system", "0"], "--target-system: must be an integer in [1, 255], got 0"),
    (["--boot-wait", "inf"], "--boot-wait: must be a finite number > 0, got inf"),
])
@pytest.mark.parametrize("command", [["upload", "--clear"], ["download", "--out", "m.plan"]])
def test_a_bad_link_option_names_the_flag_the_user_typed(tmp_path, capsys, monkeypatch, command, flags, line):
    monkeypatch.chdir(tmp_path)
    with UdpVehicle(FakeVehicle(ARDUPILOT)) as vehicle:
        assert main([*command, "--connect", vehicle.url, *flags]) == 2
        assert vehicle.datagrams_in == 0  # refused before the link is opened
    assert capsys.readouterr().err == f"gcsplan: error: {line}\n"
    assert list(tmp_path.iterdir()) == []


def test_the_python_api_names_the_keyword_argument():
    from gcsplan.link import LinkOptions
    from gcsplan.link.options import LinkOptionError

    with pytest.raises(LinkOptionError) as info:
        LinkOptions(timeout_s=-1)
    assert str(info.value) == "link options: timeout_s: must be a finite number > 0, got -1"
    assert (info.value.field, info.value.reason, info.value.value) == ("timeout_s", "must be a finite number > 0", -1)
    with pytest.raises(LinkOptionError, match=r"^link options: signing_key: must be 32 bytes, got 5$"):
        LinkOptions(signing_key=b"short")
