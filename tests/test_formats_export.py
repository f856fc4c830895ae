"""``gcsplan export``: everything carried, or a one-line refusal naming what would be lost, or an explicit --drop said on stderr."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from gcsplan.cli import main
from gcsplan.geofence import GeoFence
from gcsplan.mission.formats import qgc_plan, read_mission, waypoints

from mission_samples import small_mission

GOLDEN = Path(__file__).resolve().parent / "golden"


def _fenced_plan(tmp_path) -> Path:
    path = tmp_path / "fenced.plan"
    path.write_text((GOLDEN / "fenced.plan").read_text())
    return path


def test_plan_to_plan_carries_everything_byte_for_byte(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "copy.plan"
    assert main(["export", str(src), "--to", str(out)]) == 0
    assert out.read_text() == src.read_text()
    captured = capsys.readouterr()
    assert captured.out == f"{src}: wrote 5 items to {out}\n"
    assert captured.err == ""


def test_fence_to_waypoints_is_refused_with_what_would_be_lost(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: geofence: a .waypoints file cannot hold the fence (2 polygons, 2 circles and a return point);"
        " write a .plan, or pass --drop fence to leave it out\n"
    )
    assert main(["export", str(src), "--to", str(out), "--drop", "fence"]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: rally_points: a .waypoints file cannot hold the 2 rally points;"
        " write a .plan, or pass --drop rally to leave it out\n"
    )
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["fenced.plan"]


@pytest.mark.parametrize("flags", [["--quiet"], ["--json"], []], ids=["quiet", "json", "plain"])
def test_explicit_drop_writes_the_mission_and_says_so_on_stderr(tmp_path, capsys, flags):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out), "--drop", "fence,rally", *flags]) == 0
    mission = read_mission(src)
    assert out.read_text() == waypoints.dumps(dataclasses.replace(mission, geofence=GeoFence(), rally_points=()))
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert err[:2] == [
        f"gcsplan: note: {out}: dropped the fence (2 polygons, 2 circles and a return point) of {src} (--drop)",
        f"gcsplan: note: {out}: dropped the 2 rally points of {src} (--drop)",
    ]
    if "--quiet" in flags:
        assert len(err) == 2 and captured.out == ""
    else:
        assert err[2:] == [f"gcsplan: note: {out}: does not record the cruise speed 18.5 m/s",
                           f"gcsplan: note: {out}: does not record the vehicle type 1 (MAV_TYPE)"]
    if "--json" in flags:
        doc = json.loads(captured.out)
        assert doc["dropped"] == ["the fence (2 polygons, 2 circles and a return point)", "the 2 rally points"]
        assert doc["unrecorded"] == ["cruise speed 18.5 m/s", "vehicle type 1 (MAV_TYPE)"]


def test_drop_of_something_absent_changes_nothing(tmp_path, capsys):
    src = tmp_path / "small.plan"
    src.write_text(qgc_plan.dumps(small_mission()))
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out), "--drop", "fence", "--quiet"]) == 0
    assert out.read_text() == waypoints.dumps(small_mission())
    assert capsys.readouterr().err == ""


def test_fence_to_geojson_is_carried(tmp_path):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.geojson"
    assert main(["export", str(src), "--to", str(out), "--quiet"]) == 0
    kinds = [f["properties"]["kind"] for f in json.loads(out.read_text())["features"]]
    assert kinds.count("fence_polygon") == 2 and kinds.count("rally_point") == 2


def test_drop_names_must_be_known(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    assert main(["export", str(src), "--to", str(tmp_path / "m.waypoints"), "--drop", "fence,speed"]) == 2
    assert capsys.readouterr().err == (
        "gcsplan: error: gcsplan export: argument --drop: expected a comma-separated list of fence, rally, got 'fence,speed'\n"
    )


# --------------------------------------------------------------------------- PX4 missions to .plan: the home


def _px4_waypoints(tmp_path) -> Path:
    from mission_samples import px4_mission

    path = tmp_path / "px4.waypoints"
    path.write_text(waypoints.dumps(px4_mission()))
    return path


def test_px4_waypoints_to_plan_needs_a_home_and_says_which_options_give_it(tmp_path, capsys):
    src = _px4_waypoints(tmp_path)
    out = tmp_path / "px4.plan"
    assert main(["export", str(src), "--to", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: mission.plannedHomePosition: the mission has no home position (a PX4 file has no home item);"
        " give --scenario SCENARIO or --home LAT,LON,ALT_AMSL\n"
    )
    assert not out.exists()


def test_px4_waypoints_to_plan_with_home_and_back_is_the_same_file(tmp_path, capsys):
    from mission_samples import assert_same_mission, px4_mission, stripped

    src = _px4_waypoints(tmp_path)
    out = tmp_path / "px4.plan"
    assert main(["export", str(src), "--to", str(out), "--home", "47.3977419,8.5455938,488.0", "--quiet"]) == 0
    got = read_mission(out)
    assert (got.home_lat_deg, got.home_lon_deg, got.home_amsl_m) == (47.3977419, 8.5455938, 488.0)
    want = stripped(px4_mission(), cruise_speed_m_s=float("nan"))
    assert_same_mission(got, want, latlon_tol_deg=0.0, alt_tol_m=0.0)
    back = tmp_path / "back.waypoints"
    assert main(["export", str(out), "--to", str(back), "--quiet"]) == 0
    assert back.read_text() == src.read_text()
    assert capsys.readouterr().err == ""


def test_px4_home_from_the_scenario_is_its_start_on_the_terrain(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        'name = "px4 home"\n[frame]\norigin = { lat = 47.39, lon = 8.54 }\n'
        "[route]\nstart = { lat = 47.3977419, lon = 8.5455938 }\ngoal = { x = 2000, y = 1500 }\n"
        "[vehicle]\nspeed_m_s = [10, 15]\n[terrain]\nsource = \"flat\"\nelevation_m = 431.5\n"
    )
    src = _px4_waypoints(tmp_path)
    out = tmp_path / "px4.plan"
    assert main(["export", str(src), "--to", str(out), "--scenario", str(scenario), "--quiet"]) == 0
    got = read_mission(out)
    assert abs(got.home_lat_deg - 47.3977419) < 1e-9 and abs(got.home_lon_deg - 8.5455938) < 1e-9
    assert got.home_amsl_m == 431.5


@pytest.mark.parametrize(
    "home, message",
    [
        ("47.39,8.54", "argument --home: expected LAT,LON,ALT (degrees, degrees, metres AMSL), got '47.39,8.54'"),
        ("47.39,x,400", "argument --home: expected LAT,LON,ALT (degrees, degrees, metres AMSL), got '47.39,x,400'"),
        ("97.39,8.54,400", "argument --home: home: lat_deg: must be within [-90, 90] degrees, got 97.39"),
        ("47.39,8.54,nan", "argument --home: home: amsl_m: must be a finite number of metres, got nan"),
    ],
    ids=["two", "not-number", "lat", "nan"],
)
def test_bad_home_is_a_usage_error(tmp_path, capsys, home, message):
    src = _px4_waypoints(tmp_path)
    assert main(["export", str(src), "--to", str(tmp_path / "px4.plan"), "--home", home]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: gcsplan export: {message}\n"


def test_home_for_a_mission_that_has_one_is_refused(tmp_path, capsys):
    src = tmp_path / "small.plan"
    src.write_text(qgc_plan.dumps(small_mission()))
    out = tmp_path / "m.plan"
    assert main(["export", str(src), "--to", str(out), "--home", "36.6,-84.2,400"]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: home: the mission has its home position already; --home is for missions without one (PX4)\n"
    )
    assert not out.exists()


def _scenario_file(tmp_path, kind: str | None) -> Path:
    path = tmp_path / f"{kind or 'default'}.toml"
    vehicle_type = f'type = "{kind}"\n' if kind else ""
    path.write_text(
        'name = "vt"\n[frame]\norigin = { lat = 47.39, lon = 8.54 }\n'
        "[route]\nstart = { lat = 47.3977419, lon = 8.5455938 }\ngoal = { x = 2000, y = 1500 }\n"
        f"[vehicle]\nspeed_m_s = [10, 15]\n{vehicle_type}[terrain]\nsource = \"flat\"\nelevation_m = 488.0\n"
    )
    return path


@pytest.mark.parametrize("kind, mav_type", [(None, 1), ("fixed_wing", 1), ("multirotor", 2), ("vtol", 22)])
def test_vehicle_type_of_the_plan_follows_the_scenario(tmp_path, kind, mav_type):
    src = _px4_waypoints(tmp_path)
    out = tmp_path / "px4.plan"
    assert main(["export", str(src), "--to", str(out), "--scenario", str(_scenario_file(tmp_path, kind)), "--quiet"]) == 0
    assert json.loads(out.read_text())["mission"]["vehicleType"] == mav_type
    assert read_mission(out).vehicle_type == mav_type


def test_a_scenario_contradicting_the_plans_vehicle_type_is_refused(tmp_path, capsys):
    src = _fenced_plan(tmp_path)  # vehicleType 1
    scenario = _scenario_file(tmp_path, "multirotor")
    out = tmp_path / "m.plan"
    assert main(["export", str(src), "--to", str(out), "--scenario", str(scenario)]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: vehicleType: {scenario}: vehicle.type 'multirotor' says MAV_TYPE 2, the mission says 1;"
        " refusing to change it\n"
    )
    assert not out.exists()


def test_an_item_no_writer_can_write_is_blamed_on_the_input_file_and_line(tmp_path, capsys):
    src = tmp_path / "in.waypoints"
    src.write_text(waypoints.dumps(small_mission()).replace("36.6000000000", "91.5"))
    out = tmp_path / "out.plan"
    assert main(["export", str(src), "--to", str(out)]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: {src}:5: lat_deg: must be within [-90, 90] degrees, got 91.5\n"
    assert not out.exists()
