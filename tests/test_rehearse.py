"""Rehearsing a mission: the figures on synthetic tracks, and real flights in ArduPlane SITL.

The figure tests (clearance, time below it, deviation from the legs) need no simulator and
compare with closed forms.  The flight tests run only when ``GCSPLAN_SITL_BINARY`` names an
ArduPilot SITL executable (``.ci/run`` sets it when ``../shared/sitl/arduplane`` exists,
with ``GCSPLAN_SITL_DEFAULTS`` its ``plane.parm``); skipped otherwise, with the reason.  They
fly a 3 km mission planned by gcsplan at 10x, check every waypoint is reached in order and
that the reported clearance is what an independent recomputation from the recorded track
gives (pyproj and the terrain's closed form, not gcsplan's frame or terrain), and that no
SITL process is left behind, errors included.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer

import gcsplan
from gcsplan.cli import main
from gcsplan.link import sitl as sitl_module
from gcsplan.mission.formats import write_mission
from gcsplan.mission.items import Mission
from gcsplan.planner import PlannerOptions
from gcsplan.rehearsal import (
    FlownTrack,
    along_track_m,
    analyse,
    clearance_minimum,
    default_time_limit_s,
    flown_clearance_m,
    leg_deviation_m,
    time_fraction_below,
)
from sitl_fixtures.ardupilot_sitl import sitl_binary

BINARY = sitl_binary()
DEFAULTS = os.environ.get("GCSPLAN_SITL_DEFAULTS") or None
needs_sitl = pytest.mark.skipif(BINARY is None, reason="GCSPLAN_SITL_BINARY is not set (path of an ArduPilot SITL "
                                                       "binary; .ci/run sets it when ../shared/sitl/arduplane exists)")

LAT0, LON0, GROUND_M = -35.363261, 149.165230, 584.0  # ArduPilot's usual SITL home


def _scenario_text(terrain: str = 'source = "flat"\nelevation_m = 584.0') -> str:
    return f"""name = "rehearsal-short"
[frame]
origin = {{ lat = {LAT0}, lon = {LON0} }}
units = "m"
[route]
start = {{ x = -1500.0, y = -300.0 }}
goal = {{ x = 1500.0, y = 300.0 }}
[[threats]]
model = "rational_smooth"
at = {{ x = 0.0, y = -150.0 }}
a = 2.0
b = 1.0
c = 1.0
d = 1.0
n = 1
[vehicle]
speed_m_s = [18.0, 25.0]
flight_time_s = [0.0, 200.0]
max_climb_m_s = 4.0
max_descent_m_s = 3.0
[terrain]
{terrain}
[altitude]
clearance_m = 50.0
ceiling_m = 300.0
frame = "relative"
[mission]
autopilot = "ardupilot"
tolerance_m = 10.0
takeoff_alt_m = 40.0
end = "rtl"
"""


def _ridge_m(x_m: np.ndarray) -> np.ndarray:
    """An 80 m ridge across the route, north-south at x = 200 m (m AMSL)."""
    return GROUND_M + 80.0 * np.exp(-((np.asarray(x_m, dtype=float) - 200.0) / 400.0) ** 2)


def _ridge_scenario(tmp_path: Path) -> gcsplan.Scenario:
    flat = gcsplan.parse_scenario(_scenario_text(), source="short.toml", base_dir=tmp_path)
    ridge = gcsplan.FunctionTerrain(func=lambda x, y: _ridge_m(x), extent_m=(-6000.0, 6000.0, -6000.0, 6000.0),
                                    name="ridge")
    return dataclasses.replace(flat, terrain=ridge)


def _plan(scenario: gcsplan.Scenario) -> Mission:
    return gcsplan.plan_mission(scenario, planner_options=PlannerOptions(sweep_points=0)).built.mission


# -- the figures, without a simulator ------------------------------------------------------------------------------

def test_along_track_and_clearance_closed_forms():
    xy = np.array([[0.0, 3.0, 3.0, 0.0], [0.0, 4.0, 8.0, 8.0]])
    np.testing.assert_allclose(along_track_m(xy), [0.0, 5.0, 9.0, 12.0])
    np.testing.assert_allclose(flown_clearance_m([100.0, 90.0], [40.0, np.nan]), [60.0, np.nan])
    with pytest.raises(ValueError, match=r"xy_m: expected shape \(2, n\), got \(3, 4\)"):
        along_track_m(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"terrain_m: expected shape \(2,\), got \(3,\)"):
        flown_clearance_m([1.0, 2.0], [1.0, 2.0, 3.0])


def test_clearance_minimum_is_taken_only_where_masked():
    c = np.array([5.0, 70.0, 40.0, 55.0, np.nan])
    mask = np.array([False, True, True, True, True])  # the 5 m at takeoff does not count
    low = clearance_minimum(c, mask, distance_m=[0.0, 10.0, 20.0, 30.0, 40.0], time_s=[0.0, 1.0, 2.0, 3.0, 4.0],
                            amsl_m=[10.0, 100.0, 90.0, 95.0, 99.0])
    assert (low.index, low.clearance_m, low.distance_m, low.time_s, low.amsl_m, low.terrain_m) == (2, 40.0, 20.0, 2.0,
                                                                                                    90.0, 50.0)
    assert clearance_minimum(c, np.zeros(5, bool), distance_m=np.zeros(5), time_s=np.zeros(5), amsl_m=np.zeros(5)) is None


def test_time_fraction_below_weighs_each_sample_by_its_interval():
    t = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    c = np.array([10.0, 70.0, 40.0, 80.0, 0.0])
    # Past the first sample: intervals 2 s (70 m), 3 s (40 m: below), 4 s (80 m); the last sample weighs nothing.
    assert time_fraction_below(t, c, 60.0, t >= 1.0) == pytest.approx(3.0 / 9.0)
    assert time_fraction_below(t, c, 60.0, np.zeros(5, bool)) == 0.0


def test_leg_deviation_against_a_climbing_leg():
    plan = np.array([[0.0, 100.0, 100.0], [0.0, 0.0, 100.0], [500.0, 600.0, 600.0]])
    xy = np.array([[50.0, 150.0, 110.0, -20.0, 5.0], [3.0, -4.0, 50.0, 0.0, 5.0]])
    amsl = np.array([540.0, 600.0, 610.0, 500.0, 0.0])
    leg = np.array([1, 1, 2, 1, 0])
    h, v, p = leg_deviation_m(xy, amsl, leg, plan)
    # On leg 0->1 the plan climbs linearly from 500 to 600 m; beyond its end the sample is measured to the end.
    np.testing.assert_allclose(h[:4], [3.0, math.hypot(50.0, 4.0), 10.0, 20.0])
    np.testing.assert_allclose(p[:4], [550.0, 600.0, 600.0, 500.0])
    np.testing.assert_allclose(v[:4], [-10.0, 0.0, 10.0, 0.0])
    assert np.isnan(h[4]) and np.isnan(v[4]) and np.isnan(p[4])  # no leg ends at the first position


def test_analyse_a_synthetic_track_over_a_ridge(tmp_path):
    scenario = _ridge_scenario(tmp_path)
    mission = _plan(scenario)
    waypoints = [it.seq for it in mission.items if it.command == 16 and it.seq > 0]
    # A track along the x axis at a constant 650 m AMSL: over the ridge (664 m at x = 200) it is below ground.
    x = np.linspace(-1500.0, 1500.0, 301)
    lat, lon = scenario.frame.enu_to_geodetic(x, np.zeros_like(x))
    t = np.arange(301, dtype=float)
    track = FlownTrack(time_s=t, lat_deg=lat, lon_deg=lon, amsl_m=np.full(301, 650.0), relative_alt_m=np.full(301, 66.0),
                       target_seq=np.full(301, waypoints[-1]))
    result = analyse(mission, scenario, track, reached=tuple(waypoints), reached_times_s=(10.0,) * len(waypoints))
    assert result.all_reached
    expected = 650.0 - _ridge_m(x)
    np.testing.assert_allclose(result.clearance_m, expected, atol=1e-6)
    assert result.minimum.index == 170 and result.minimum.clearance_m == pytest.approx(650.0 - 664.0, abs=1e-6)
    assert result.minimum.distance_m == pytest.approx(1700.0, abs=0.5)
    past = t >= 10.0
    below = (expected < 50.0)[:-1] & past[:-1]
    assert result.fraction_below == pytest.approx(below.sum() / past[:-1].sum())
    summary = result.summary()
    assert summary["minimum_clearance"]["clearance_m"] == pytest.approx(-14.0, abs=1e-3)
    json.dumps(summary)  # JSON-ready


def test_analyse_says_when_the_track_leaves_the_terrain(tmp_path):
    scenario = _ridge_scenario(tmp_path)
    mission = _plan(scenario)
    lat, lon = scenario.frame.enu_to_geodetic(np.array([0.0, 9000.0]), np.zeros(2))
    track = FlownTrack(time_s=[0.0, 1.0], lat_deg=lat, lon_deg=lon, amsl_m=[700.0, 700.0], relative_alt_m=[0.0, 0.0],
                       target_seq=[3, 3])
    result = analyse(mission, scenario, track, reached=(), reached_times_s=())
    assert not result.all_reached and result.minimum is None
    assert np.isnan(result.clearance_m[1])
    assert result.notes == ("1 of 2 flown samples are outside the scenario's terrain data: their clearance is unknown",)


def test_a_mission_without_home_is_refused_before_anything_starts(tmp_path):
    scenario = _ridge_scenario(tmp_path)
    mission = dataclasses.replace(_plan(scenario), home_lat_deg=math.nan)
    with pytest.raises(gcsplan.InputError) as err:
        gcsplan.rehearse_mission(mission, scenario, sitl="/nonexistent/arduplane")
    assert str(err.value).startswith("rehearse: mission: home: the mission has no home position")


def test_cli_missing_binary_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "short.toml").write_text(_scenario_text())
    mission = _plan(gcsplan.load_scenario(tmp_path / "short.toml"))
    write_mission(mission, tmp_path / "m.waypoints")
    status = main(["rehearse", str(tmp_path / "m.waypoints"), "--scenario", str(tmp_path / "short.toml"),
                   "--sitl", str(tmp_path / "no-such-arduplane")])
    err = capsys.readouterr().err
    assert status == 2
    assert err == (f"gcsplan: error: rehearse: sitl: {tmp_path / 'no-such-arduplane'}: no such file (the ArduPilot "
                   f"SITL executable, e.g. build/sitl/bin/arduplane)\n")


def test_cli_mission_without_home_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "short.toml").write_text(_scenario_text())
    write_mission(_plan(gcsplan.load_scenario(tmp_path / "short.toml")), tmp_path / "m.plan")
    plan = json.loads((tmp_path / "m.plan").read_text())
    del plan["mission"]["plannedHomePosition"]
    (tmp_path / "nohome.plan").write_text(json.dumps(plan))
    status = main(["rehearse", str(tmp_path / "nohome.plan"), "--scenario", str(tmp_path / "short.toml"),
                   "--sitl", str(tmp_path / "no-such-arduplane")])
    assert status == 2
    assert capsys.readouterr().err == f"gcsplan: error: {tmp_path / 'nohome.plan'}: mission.plannedHomePosition: missing\n"


def test_a_px4_mission_is_refused(tmp_path):
    scenario = _ridge_scenario(tmp_path)
    mission = dataclasses.replace(_plan(scenario), autopilot="px4")
    with pytest.raises(gcsplan.InputError, match=r"^rehearse: mission: autopilot: ArduPilot SITL flies ArduPilot missions"):
        gcsplan.rehearse_mission(mission, scenario, sitl="/nonexistent/arduplane")


def test_a_simulator_that_exits_at_once_is_one_line_exit_1(tmp_path, capsys, started):
    fake = tmp_path / "arduplane"
    fake.write_text("#!/bin/sh\necho 'cannot open eeprom.bin'\nexit 3\n")
    fake.chmod(0o755)
    (tmp_path / "short.toml").write_text(_scenario_text())
    write_mission(_plan(gcsplan.load_scenario(tmp_path / "short.toml")), tmp_path / "m.waypoints")
    status = main(["rehearse", str(tmp_path / "m.waypoints"), "--scenario", str(tmp_path / "short.toml"),
                   "--sitl", str(fake)])
    assert status == 1
    assert capsys.readouterr().err == ("gcsplan: error: rehearse: sitl: exited with status 3 before its first heartbeat "
                                       "(cannot open eeprom.bin)\n")
    assert len(started) == 1


def test_default_time_limit_follows_the_planned_time(tmp_path):
    scenario = _ridge_scenario(tmp_path)
    mission = _plan(scenario)
    planned = max(t for t in mission.planned_time_s if math.isfinite(t))
    assert default_time_limit_s(mission, scenario, 10.0) == pytest.approx(60.0 + 2.0 * planned / 10.0)


# -- real flights in ArduPlane SITL ---------------------------------------------------------------------------------

@pytest.fixture
def started(monkeypatch):
    """Every SitlProcess the run starts, to check afterwards that none is left running."""
    processes: list[sitl_module.SitlProcess] = []

    class Recorded(sitl_module.SitlProcess):
        def start(self):
            processes.append(self)
            return super().start()

    monkeypatch.setattr(sitl_module, "SitlProcess", Recorded)
    yield processes
    for p in processes:
        assert p.process is not None and p.process.poll() is not None, f"SITL pid {p.pid} still running"


@pytest.fixture(scope="module")
def ridge_flight(tmp_path_factory):
    """The short mission over the ridge, flown once for the module."""
    if BINARY is None:
        pytest.skip("GCSPLAN_SITL_BINARY is not set")
    tmp = tmp_path_factory.mktemp("ridge")
    scenario = _ridge_scenario(tmp)
    mission = _plan(scenario)
    result = gcsplan.rehearse_mission(mission, scenario, sitl=BINARY, defaults=DEFAULTS, speedup=10.0)
    return mission, scenario, result


@needs_sitl
def test_every_waypoint_is_reached_in_order(ridge_flight):
    mission, _, result = ridge_flight
    waypoints = [it.seq for it in mission.items[1:] if it.command == 16]
    assert result.waypoints == tuple(waypoints)
    assert [s for s in result.reached if s in waypoints] == waypoints
    assert result.all_reached
    assert result.flight_time_s > 0 and len(result.track) > 100


@needs_sitl
def test_reported_clearance_equals_an_independent_recomputation(ridge_flight):
    _, _, result = ridge_flight
    track = result.track
    # The local frame rebuilt with pyproj from the scenario's origin, and the ridge's closed form.
    to_local = Transformer.from_crs("EPSG:4326", f"+proj=tmerc +lat_0={LAT0} +lon_0={LON0} +k_0=1 +x_0=0 +y_0=0 "
                                                 f"+ellps=WGS84 +units=m", always_xy=True)
    x, _ = to_local.transform(np.asarray(track.lon_deg), np.asarray(track.lat_deg))
    clearance = np.asarray(track.amsl_m) - _ridge_m(x)
    first = result.reached_times_s[result.reached.index(result.waypoints[0])]
    past = np.asarray(track.time_s) >= first
    assert result.minimum.clearance_m == pytest.approx(clearance[past].min(), abs=1e-3)
    assert result.minimum.index == int(np.flatnonzero(past)[np.argmin(clearance[past])])
    dt = np.diff(track.time_s)
    use = past[:-1]
    assert result.fraction_below == pytest.approx(dt[use & (clearance[:-1] < 50.0)].sum() / dt[use].sum(), abs=1e-9)
    # The flight itself: over the ridge, not into it, and on its legs.
    assert 0.0 < result.minimum.clearance_m < 150.0
    assert np.nanmedian(result.horizontal_m) < 30.0


@needs_sitl
def test_cli_flies_prints_json_and_plots_leaving_no_sitl(tmp_path, capsys, started):
    (tmp_path / "short.toml").write_text(_scenario_text())
    mission = _plan(gcsplan.load_scenario(tmp_path / "short.toml"))
    write_mission(mission, tmp_path / "m.waypoints")
    argv = ["rehearse", str(tmp_path / "m.waypoints"), "--scenario", str(tmp_path / "short.toml"), "--sitl", BINARY,
            "--speedup", "10", "--json", "--plot", str(tmp_path / "profile.png")]
    if DEFAULTS:
        argv += ["--defaults", DEFAULTS]
    assert main(argv) == 0, capsys.readouterr().err
    report = json.loads(capsys.readouterr().out)
    assert report["all_reached"] is True
    assert report["waypoints"] == [it.seq for it in mission.items[1:] if it.command == 16]
    low = report["minimum_clearance"]
    assert low["clearance_m"] == pytest.approx(low["amsl_m"] - GROUND_M, abs=2e-3)  # flat ground at 584 m
    assert report["wall_time_s"] > 0 and report["flight_time_s"] > 0 and report["speedup"] == 10.0
    assert (tmp_path / "profile.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(started) == 1


@needs_sitl
def test_cli_time_limit_is_one_line_exit_1_leaving_no_sitl(tmp_path, capsys, started):
    (tmp_path / "short.toml").write_text(_scenario_text())
    write_mission(_plan(gcsplan.load_scenario(tmp_path / "short.toml")), tmp_path / "m.waypoints")
    argv = ["rehearse", str(tmp_path / "m.waypoints"), "--scenario", str(tmp_path / "short.toml"), "--sitl", BINARY,
            "--time-limit", "8", "--plot", str(tmp_path / "profile.png")]
    if DEFAULTS:
        argv += ["--defaults", DEFAULTS]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("gcsplan: error: rehearse: time limit: ") and captured.err.count("\n") == 1
    assert "within the 8 s wall-time limit" in captured.err
    assert not (tmp_path / "profile.png").exists()
    assert len(started) == 1
