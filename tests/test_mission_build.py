"""Trajectory -> mission items: error-bounded legs, clearance along legs, frames, flavours."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcsplan import load_scenario
from gcsplan.errors import InfeasibleError, PlanningError
from gcsplan.geo import LocalFrame
from gcsplan.mission.build import POSITION_ERROR_M, build_mission, simplify_trajectory
from gcsplan.mission.formats import waypoints
from gcsplan.mission.items import MavCmd, MavFrame
from gcsplan.mission.validate import validate_mission
from gcsplan.pipeline import plan_mission
from gcsplan.scenario import AltitudeFrame, AltitudePolicy, Autopilot, EndAction, MissionOptions
from gcsplan.terrain import FlatTerrain, GridTerrain
from gcsplan.threats import ThreatField
from gcsplan.trajectory import TrajectoryOptions, lift_path

from mission_samples import Track  # a stand-in trajectory: stations at constant speed

ROOT = Path(__file__).resolve().parent.parent

FRAME = LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.3)


def arc(radius_m=1000.0, angle_rad=math.pi, n=4001, z=100.0):
    a = np.linspace(0.0, angle_rad, n)
    return np.vstack((radius_m * np.cos(a), radius_m * np.sin(a), np.full(n, z)))


def ridge(height_m=200.0, width_m=300.0):
    x = np.linspace(-3000.0, 3000.0, 601)
    y = np.linspace(-3000.0, 3000.0, 601)
    h = height_m * np.exp(-((x[None, :] / width_m) ** 2)) * np.ones((y.size, 1))
    return GridTerrain(x_m=x, y_m=y, heights_m=h)


def leg_report(xyz, simp, terrain, step_m=1.0):
    """Independent check: deviation of every station from the flown legs, clearance along them."""
    legs = simp.xyz_m
    worst_h = worst_v = 0.0
    for k in range(legs.shape[1] - 1):
        i, j = simp.indices[k], simp.indices[k + 1]
        a, b = legs[:, k], legs[:, k + 1]
        d = b[:2] - a[:2]
        pts = xyz[:, i : j + 1]
        u = np.clip(((pts[0] - a[0]) * d[0] + (pts[1] - a[1]) * d[1]) / (d @ d), 0.0, 1.0)
        worst_h = max(worst_h, float(np.max(np.hypot(pts[0] - a[0] - u * d[0], pts[1] - a[1] - u * d[1]))))
        worst_v = max(worst_v, float(np.max(np.abs(a[2] + u * (b[2] - a[2]) - pts[2]))))
    clear = math.inf
    for k in range(legs.shape[1] - 1):
        a, b = legs[:, k], legs[:, k + 1]
        n = int(np.hypot(*(b[:2] - a[:2])) / step_m) + 2
        t = np.linspace(0.0, 1.0, n)
        p = a[:, None] + t * (b - a)[:, None]
        clear = min(clear, float(np.min(p[2] - terrain.height_m(p[:2]))))
    return worst_h, worst_v, clear


def test_straight_level_track_is_one_leg():
    xyz = np.vstack((np.linspace(0, 5000, 501), np.linspace(0, 2000, 501), np.full(501, 80.0)))
    simp = simplify_trajectory(xyz, FlatTerrain(elevation_m=0.0), clearance_m=50.0, tolerance_m=1.0)
    assert simp.indices.tolist() == [0, 500]
    assert simp.max_horizontal_deviation_m < 1e-9 and simp.max_vertical_deviation_m < 1e-9
    assert simp.min_leg_clearance_m == pytest.approx(80.0)


@pytest.mark.parametrize("tol", [1.0, 5.0, 20.0])
def test_arc_needs_about_the_chord_count_the_sagitta_allows(tol):
    # A chord of a circle of radius R deviates by its sagitta R (1 - cos(θ/2)); the fewest legs
    # for an arc of angle Φ is ceil(Φ / θ_max) with θ_max = 2 acos(1 - tol/R).
    r, phi = 1000.0, math.pi
    xyz = arc(r, phi)
    simp = simplify_trajectory(xyz, FlatTerrain(elevation_m=0.0), clearance_m=50.0, tolerance_m=tol)
    fewest = math.ceil(phi / (2.0 * math.acos(1.0 - tol / r)))
    legs = simp.indices.size - 1
    assert fewest <= legs <= fewest + 1
    h, v, _ = leg_report(xyz, simp, FlatTerrain(elevation_m=0.0))
    assert h <= tol + 1e-6 and simp.max_horizontal_deviation_m == pytest.approx(h, abs=1e-6)
    assert v < 1e-9


def test_legs_over_a_ridge_keep_the_clearance_between_items():
    # A track at exactly the clearance over a ridge: chords between items would cut into the
    # ridge's convex top, so items are added or raised (within the vertical tolerance).
    terrain = ridge()
    n = 3001
    x = np.linspace(-2500.0, 2500.0, n)
    xy = np.vstack((x, np.zeros(n)))
    xyz = np.vstack((xy, terrain.height_m(xy) + 60.0))
    tol = 10.0
    simp = simplify_trajectory(xyz, terrain, clearance_m=60.0, tolerance_m=tol, check_step_m=2.0)
    h, v, clear = leg_report(xyz, simp, terrain, step_m=0.5)
    assert clear >= 60.0 - 0.05
    assert v <= tol + 1e-6 and h <= tol + 1e-6
    assert simp.min_leg_clearance_m >= 60.0 - 1e-6
    assert 3 < simp.indices.size < 60
    # Items are never below the trajectory, at most the tolerance above it.
    lift = simp.xyz_m[2] - xyz[2, simp.indices]
    assert np.all(lift >= -1e-9) and np.all(lift <= tol + 1e-6)


def test_a_track_dipping_below_clearance_between_samples_is_refused():
    terrain = ridge(height_m=300.0, width_m=100.0)
    xy = np.vstack((np.array([-2000.0, 2000.0]), np.zeros(2)))
    xyz = np.vstack((xy, np.array([100.0, 100.0])))
    with pytest.raises(PlanningError) as info:
        simplify_trajectory(xyz, terrain, clearance_m=50.0, tolerance_m=5.0)
    assert str(info.value) == (
        "mission: no leg from station 0 at -2000.0, 0.0 m keeps 50 m above the terrain within 5 m:"
        " the trajectory is too close to the terrain between its samples")


def opts(**kw):
    base = dict(autopilot=Autopilot.ARDUPILOT, tolerance_m=5.0, max_items=700, takeoff_alt_m=30.0, end=EndAction.RTL)
    base.update(kw)
    return MissionOptions(**base)


def build(frame=AltitudeFrame.RELATIVE, terrain=None, home=None, **kw):
    terrain = terrain or GridTerrain(x_m=np.linspace(-2000, 2000, 41), y_m=np.linspace(-2000, 2000, 41),
                                     heights_m=300.0 + 0.02 * np.linspace(-2000, 2000, 41)[None, :] * np.ones((41, 1)))
    track = Track(arc(1000.0, math.pi / 2, 801, z=0.0))
    xyz = np.array(track.xyz_m)
    xyz[2] = terrain.height_m(xyz[:2]) + 80.0
    track = Track(xyz)
    policy = AltitudePolicy(clearance_m=50.0, ceiling_m=300.0, frame=frame, home_amsl_m=home)
    return track, terrain, build_mission(track, terrain, FRAME, altitude=policy, options=opts(**kw))


def test_ardupilot_mission_layout_and_relative_altitudes():
    track, terrain, built = build()
    m = built.mission
    items = m.items
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == MavCmd.NAV_WAYPOINT and items[0].frame == MavFrame.GLOBAL and items[0].current == 1
    assert sum(it.current for it in items) == 1
    home = float(terrain.height_m(track.xyz_m[:2, 0]))
    assert m.home_amsl_m == pytest.approx(home) and items[0].z_m == pytest.approx(home)
    assert items[1].command == MavCmd.NAV_TAKEOFF and items[1].z_m == pytest.approx(30.0)
    speed = items[2]
    assert (speed.command, speed.frame, speed.param1, speed.param2, speed.param3) == (178, 2, 1.0, 20.0, -1.0)
    wps = [it for it in items[3:] if it.command == MavCmd.NAV_WAYPOINT]
    simp = built.simplification
    assert len(wps) == simp.indices.size
    assert all(it.frame == MavFrame.GLOBAL_RELATIVE_ALT for it in wps)
    assert np.allclose([it.z_m for it in wps], simp.xyz_m[2] - home, atol=1e-9)
    lat, _lon = FRAME.enu_to_geodetic(simp.xyz_m[0], simp.xyz_m[1])
    assert np.allclose([it.lat_deg for it in wps], lat, atol=1e-12)
    assert items[-1].command == MavCmd.NAV_RETURN_TO_LAUNCH and items[-1].frame == MavFrame.MISSION
    # Planned time and distance of each waypoint come from the trajectory.
    t = np.array(m.planned_time_s[3:-1])
    assert np.allclose(t, track.t_s[simp.indices])
    assert math.isnan(m.planned_time_s[0])


def test_amsl_and_terrain_frames_convert_from_the_amsl_trajectory():
    _, terrain, amsl = build(frame=AltitudeFrame.AMSL)
    _, _, agl = build(frame=AltitudeFrame.TERRAIN)
    wa = [it for it in amsl.mission.items[3:] if it.command == 16]
    wt = [it for it in agl.mission.items[3:] if it.command == 16]
    assert all(it.frame == 0 for it in wa) and all(it.frame == 10 for it in wt)
    xy = amsl.simplification.xyz_m[:2]
    assert np.allclose([it.z_m for it in wa], amsl.simplification.xyz_m[2])
    assert np.allclose([it.z_m for it in wt], amsl.simplification.xyz_m[2] - terrain.height_m(xy))
    assert any("terrain frame" in note for note in agl.mission.notes)
    assert not amsl.mission.notes


def test_px4_has_no_home_item_and_no_terrain_frame():
    _, _, built = build(frame=AltitudeFrame.TERRAIN, autopilot=Autopilot.PX4)
    items = built.mission.items
    assert items[0].command == MavCmd.NAV_TAKEOFF and items[0].current == 1 and items[0].seq == 0
    assert built.altitude_frame is AltitudeFrame.AMSL
    assert all(it.frame in (0, 2) for it in items)
    assert built.mission.notes == ("PX4 has no terrain frame (MAV_FRAME 10): altitudes converted to AMSL (frame 0)",)


def test_home_altitude_from_the_scenario_is_the_relative_reference():
    _, _, built = build(home=250.0)
    wp = built.mission.items[3]
    assert built.mission.home_amsl_m == 250.0 and built.mission.items[0].z_m == 250.0
    assert wp.z_m == pytest.approx(built.simplification.xyz_m[2, 0] - 250.0)


@pytest.mark.parametrize("end, command", [(EndAction.LAND, MavCmd.NAV_LAND), (EndAction.LOITER, MavCmd.NAV_LOITER_UNLIM)])
def test_end_actions_at_the_goal(end, command):
    track, terrain, built = build(end=end)
    last = built.mission.items[-1]
    assert last.command == command
    wp = built.mission.items[-2]
    assert (last.lat_deg, last.lon_deg) == (wp.lat_deg, wp.lon_deg)
    if end is EndAction.LAND:
        home = built.mission.home_amsl_m
        assert last.z_m == pytest.approx(float(terrain.height_m(track.xyz_m[:2, -1])) - home)


def test_capacity_is_enforced_with_a_clear_message():
    _track, _terrain, built = build()
    needed = len(built.mission.items)
    assert needed > 7
    with pytest.raises(InfeasibleError) as info:
        build(max_items=7)
    assert str(info.value) == (
        f"mission.max_items: the mission needs {needed} items at mission.tolerance_m = 5 m, more than the capacity"
        " of 7; allow a larger mission.tolerance_m or mission.max_items")


@pytest.mark.parametrize("autopilot, fewest", [(Autopilot.ARDUPILOT, 6), (Autopilot.PX4, 5)])
def test_a_capacity_below_any_mission_names_the_minimum_not_the_tolerance(autopilot, fewest):
    # Home (ArduPilot), takeoff, speed change, start and goal waypoints, end: no tolerance makes fewer.
    with pytest.raises(InfeasibleError) as info:
        build(max_items=2, autopilot=autopilot, tolerance_m=1e6)
    assert str(info.value) == (
        f"mission.max_items: must be >= {fewest} for this mission (home on ArduPilot, takeoff, speed change,"
        " a waypoint at the start and at the goal, the end action), got 2")
    assert isinstance(info.value, ValueError)  # an InfeasibleError: exit 2 on the command line
    # With a huge tolerance the mission has exactly that many items.
    _track, _terrain, built = build(max_items=fewest, autopilot=autopilot, tolerance_m=1e6)
    assert len(built.mission.items) == fewest


# --------------------------------------------------------------------------- planned scenarios


SCENARIOS = {
    # Item counts measured: 32, 32 and 13 (home, takeoff, speed, waypoints, RTL).
    "ridge-valley": (ROOT / "examples" / "ridge-valley.toml", 36),
    "demo": (ROOT / "gcsplan" / "data" / "demo.toml", 36),
    "seed-example": (ROOT / "examples" / "seed-example.toml", 15),
}


@pytest.fixture(scope="module")
def planned():
    """Each scenario planned once through the whole pipeline."""
    cache = {}

    def get(name):
        if name not in cache:
            scenario = load_scenario(SCENARIOS[name][0])
            cache[name] = (scenario, plan_mission(scenario))
        return cache[name]

    return get


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_planned_missions_pass_the_validator_with_few_items(name, planned):
    scenario, result = planned(name)
    mission = result.built.mission
    assert validate_mission(mission, scenario) == ()
    # The .waypoints file rounds positions to 1e-10 degree; the legs keep their limits through it.
    assert validate_mission(waypoints.loads(waypoints.dumps(mission)), scenario) == ()
    assert len(mission.items) <= SCENARIOS[name][1]
    simp = result.built.simplification
    tol = scenario.mission.tolerance_m
    assert simp.max_horizontal_deviation_m <= tol + 1e-6 and simp.max_vertical_deviation_m <= tol + 1e-6


def steep_ridge():
    """Flanks at exactly the climb gradient 4/25 and the descent gradient 3/25 of a vehicle at
    25 m/s, with a ripple across them that the bilinear cells bend between stations."""
    x = np.arange(-2000.0, 4000.0 + 1, 25.0)
    y = np.arange(-1000.0, 1000.0 + 1, 25.0)
    gx, gy = np.meshgrid(x, y)
    h = 0.16 * np.clip(gx, 0.0, 1500.0) - 0.12 * np.clip(gx - 2000.0, 0.0, 2000.0)
    h = h + 8.0 * np.sin(gy / 90.0) * np.sin(gx / 70.0)
    return GridTerrain(x_m=x, y_m=y, heights_m=h)


@pytest.mark.parametrize("lookahead", [True, False])
@pytest.mark.parametrize("smoothing", ["none", "spline"])
def test_a_climb_at_the_gradient_limit_over_a_flank_as_steep_does_not_dead_end(smoothing, lookahead):
    # A trajectory climbing at exactly the limit over terrain rising as steeply left no leg
    # after the farthest one (its item at the edge of the band); lift_path now keeps the
    # slopes a hair inside the limits and the clearance between stations, so the next station
    # is always reachable.
    terrain = steep_ridge()
    path = np.array([[-1500.0, 3500.0], [-600.0, 700.0]])
    traj = lift_path(path, terrain, speed_m_s=25.0, clearance_m=60.0, ceiling_m=400.0, max_climb_m_s=4.0,
                     max_descent_m_s=3.0, threats=ThreatField(()), options=TrajectoryOptions(smoothing=smoothing))
    c, d = traj.climb_gradient_limit, traj.descent_gradient_limit
    grad = np.diff(traj.xyz_m[2]) / np.diff(traj.horizontal_distance_m)
    assert grad.max() == pytest.approx(c, rel=2e-4) and -grad.min() == pytest.approx(d, rel=2e-4)
    tol = 10.0
    simp = simplify_trajectory(traj.xyz_m, terrain, clearance_m=60.0, tolerance_m=tol, ceiling_m=400.0,
                               max_climb_gradient=c, max_descent_gradient=d, lookahead=lookahead)
    h, v, clear = leg_report(traj.xyz_m, simp, terrain, step_m=0.1)
    assert h <= tol + 1e-6 and v <= tol + 1e-6
    # Checked every 0.5 m: a kink of the terrain at a cell's edge between samples takes a few mm.
    assert clear >= 60.0 - 5e-3
    legs = simp.xyz_m
    run = np.hypot(*np.diff(legs[:2], axis=1)) - 2.0 * POSITION_ERROR_M
    slope = np.diff(legs[2]) / run  # at the limit to the last bits of the subtraction
    assert slope.max() <= c * (1 + 1e-12) and -slope.min() <= d * (1 + 1e-12)
    assert simp.indices.size <= 14


def test_legs_keep_the_gradient_limits_the_trajectory_has(planned):
    # Items raised to clear the terrain steepen the legs when nothing stops them.
    scenario, result = planned("ridge-valley")
    traj = result.trajectory
    c, d = traj.climb_gradient_limit, traj.descent_gradient_limit
    kw = dict(clearance_m=scenario.altitude.clearance_m, tolerance_m=scenario.mission.tolerance_m)
    free = simplify_trajectory(traj.xyz_m, scenario.terrain, **kw)
    bound = simplify_trajectory(traj.xyz_m, scenario.terrain, max_climb_gradient=c, max_descent_gradient=d, **kw)

    def slopes(s):
        return np.diff(s.xyz_m[2]) / np.hypot(*np.diff(s.xyz_m[:2], axis=1))

    assert slopes(free).max() > c or -slopes(free).min() > d
    assert slopes(bound).max() <= c * (1 + 1e-12) and -slopes(bound).min() <= d * (1 + 1e-12)


def test_build_mission_reads_the_trajectorys_gradient_limits():
    terrain = steep_ridge()
    traj = lift_path(np.array([[-1500.0, 3500.0], [-600.0, 700.0]]), terrain, speed_m_s=25.0, clearance_m=60.0,
                     ceiling_m=400.0, max_climb_m_s=4.0, max_descent_m_s=3.0, threats=ThreatField(()))
    policy = AltitudePolicy(clearance_m=60.0, ceiling_m=400.0, frame=AltitudeFrame.AMSL)
    built = build_mission(traj, terrain, FRAME, altitude=policy, options=opts(tolerance_m=10.0))
    wps = [it for it in built.mission.items if it.command == MavCmd.NAV_WAYPOINT and it.frame == MavFrame.GLOBAL][1:]
    x, y = FRAME.geodetic_to_enu(np.array([it.lat_deg for it in wps]), np.array([it.lon_deg for it in wps]))
    rate = np.diff([it.z_m for it in wps]) * 25.0 / np.hypot(np.diff(x), np.diff(y))
    assert rate.max() <= 4.0 and -rate.min() <= 3.0
