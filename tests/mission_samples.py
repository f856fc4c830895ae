"""Sample missions and scenarios shared by the format and validation tests."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gcsplan.geo import LocalFrame
from gcsplan.mission.items import MavCmd, Mission, MissionItem, home_item
from gcsplan.scenario import AltitudeFrame, AltitudePolicy, Autopilot, EndAction, MissionOptions, Scenario, Vehicle
from gcsplan.terrain import GridTerrain
from gcsplan.threats import ThreatField

ORIGIN_LAT, ORIGIN_LON = 36.59, -84.25
FRAME = LocalFrame(origin_lat_deg=ORIGIN_LAT, origin_lon_deg=ORIGIN_LON)
NAN = math.nan


def small_mission() -> Mission:
    """Home, takeoff, speed, one terrain-frame waypoint, RTL (the golden files' mission)."""
    items = (
        home_item(lat_deg=36.5912345, lon_deg=-84.2512345, amsl_m=412.25),
        MissionItem(seq=1, frame=3, command=22, lat_deg=36.5912345, lon_deg=-84.2512345, z_m=30.0),
        MissionItem(seq=2, frame=2, command=178, param1=1.0, param2=18.5, param3=-1.0),
        MissionItem(seq=3, frame=10, command=16, param4=NAN, lat_deg=36.6, lon_deg=-84.2400001, z_m=75.125),
        MissionItem(seq=4, frame=2, command=20),
    )
    return Mission(items=items, home_lat_deg=36.5912345, home_lon_deg=-84.2512345, home_amsl_m=412.25, cruise_speed_m_s=18.5)


def ardupilot_mission() -> Mission:
    """Home, takeoff, speed, waypoints in frames 3, 0 and 10, a loiter, a DO_JUMP and RTL."""
    items = (
        home_item(lat_deg=36.5912345, lon_deg=-84.2512345, amsl_m=412.25),
        MissionItem(seq=1, frame=3, command=MavCmd.NAV_TAKEOFF, param1=15.0, lat_deg=36.5912345, lon_deg=-84.2512345, z_m=40.0),
        MissionItem(seq=2, frame=2, command=MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=19.73, param3=-1.0),
        MissionItem(seq=3, frame=3, command=MavCmd.NAV_WAYPOINT, param4=NAN, lat_deg=36.5987654, lon_deg=-84.2398765, z_m=61.125),
        MissionItem(seq=4, frame=0, command=MavCmd.NAV_WAYPOINT, lat_deg=36.6012345, lon_deg=-84.2301234, z_m=498.75),
        MissionItem(seq=5, frame=10, command=MavCmd.NAV_WAYPOINT, lat_deg=-0.0000001, lon_deg=179.9999999, z_m=80.0),
        MissionItem(seq=6, frame=3, command=19, param1=30.0, param3=-75.0, lat_deg=36.61, lon_deg=-84.22, z_m=90.0),
        MissionItem(seq=7, frame=2, command=177, param1=3.0, param2=2.0),
        MissionItem(seq=8, frame=2, command=MavCmd.NAV_RETURN_TO_LAUNCH),
    )
    return Mission(
        items=items,
        autopilot=Autopilot.ARDUPILOT,
        home_lat_deg=36.5912345,
        home_lon_deg=-84.2512345,
        home_amsl_m=412.25,
        cruise_speed_m_s=19.73,
    )


def px4_mission() -> Mission:
    """Takeoff (current), speed, waypoints in frames 3 and 0, a DO_JUMP and a landing."""
    items = (
        MissionItem(seq=0, frame=3, command=MavCmd.NAV_TAKEOFF, current=1, param4=NAN, lat_deg=47.3977419, lon_deg=8.5455938, z_m=25.0),
        MissionItem(seq=1, frame=2, command=MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=12.5, param3=-1.0),
        MissionItem(seq=2, frame=3, command=MavCmd.NAV_WAYPOINT, param2=2.0, param4=NAN, lat_deg=47.3985, lon_deg=8.5466, z_m=30.5),
        MissionItem(seq=3, frame=0, command=MavCmd.NAV_WAYPOINT, param4=NAN, lat_deg=47.3991234, lon_deg=8.5471234, z_m=520.875),
        MissionItem(seq=4, frame=2, command=177, param1=2.0, param2=1.0),
        MissionItem(seq=5, frame=3, command=MavCmd.NAV_LAND, param4=NAN, lat_deg=47.3977419, lon_deg=8.5455938, z_m=0.0),
    )
    return Mission(
        items=items,
        autopilot=Autopilot.PX4,
        home_lat_deg=47.3977419,
        home_lon_deg=8.5455938,
        home_amsl_m=488.0,
        cruise_speed_m_s=12.5,
    )


def stripped(mission: Mission, **changes) -> Mission:
    """``mission`` without what no file records (planned times, distances, notes), plus ``changes``."""
    return dataclasses.replace(mission, planned_time_s=(), planned_distance_m=(), notes=(), **changes)


def _same(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def assert_same_mission(got: Mission, want: Mission, *, latlon_tol_deg: float = 1e-7, alt_tol_m: float = 1e-3) -> None:
    """Missions equal field by field: lat/lon to ``latlon_tol_deg``, altitudes to ``alt_tol_m``,
    parameters exactly (NaN equals NaN)."""
    assert got.autopilot is want.autopilot
    assert got.mission_type == want.mission_type
    assert len(got.items) == len(want.items), (len(got.items), len(want.items))
    for g, w in zip(got.items, want.items, strict=True):
        for name in ("seq", "frame", "command", "current", "autocontinue", "mission_type"):
            assert getattr(g, name) == getattr(w, name), (w.seq, name, getattr(g, name), getattr(w, name))
        for name in ("param1", "param2", "param3", "param4"):
            assert _same(getattr(g, name), getattr(w, name), 0.0), (w.seq, name, getattr(g, name), getattr(w, name))
        for name in ("lat_deg", "lon_deg"):
            assert _same(getattr(g, name), getattr(w, name), latlon_tol_deg), (w.seq, name, getattr(g, name), getattr(w, name))
        assert _same(g.z_m, w.z_m, alt_tol_m), (w.seq, "z_m", g.z_m, w.z_m)
    for name, tol in (("home_lat_deg", latlon_tol_deg), ("home_lon_deg", latlon_tol_deg), ("home_amsl_m", alt_tol_m), ("cruise_speed_m_s", 0.0)):
        assert _same(getattr(got, name), getattr(want, name), tol), (name, getattr(got, name), getattr(want, name))
    assert got.planned_time_s == want.planned_time_s
    assert got.planned_distance_m == want.planned_distance_m
    assert got.notes == want.notes


# --------------------------------------------------------------------------- scenarios


def grid_terrain(heights) -> GridTerrain:
    """A 6 km square grid, 20 m step, ``heights(x, y)`` metres AMSL."""
    x = np.linspace(-3000.0, 3000.0, 301)
    y = np.linspace(-3000.0, 3000.0, 301)
    return GridTerrain(x_m=x, y_m=y, heights_m=heights(x[None, :], y[:, None]) * np.ones((y.size, x.size)))


def ridge_heights(x, y):
    """200 m plain with a sharp ridge along x = 0: 450 m at its crest, 120 m wide at its foot."""
    return 200.0 + 250.0 * np.clip(1.0 - np.abs(x) / 60.0, 0.0, None) + 0.0 * y


def hill_heights(x, y):
    """A gentle hill: 300 m plain, 60 m hill of 800 m radius at (500, -300)."""
    return 300.0 + 60.0 * np.exp(-((x - 500.0) ** 2 + (y + 300.0) ** 2) / 800.0**2)


def scenario(terrain: GridTerrain, *, autopilot: Autopilot = Autopilot.ARDUPILOT, frame: AltitudeFrame = AltitudeFrame.RELATIVE,
             clearance_m: float = 50.0, ceiling_m: float = 300.0, max_items: int = 700, speed=(15.0, 25.0),
             max_climb_m_s: float = 5.0, max_descent_m_s: float = 3.0, home_amsl_m: float | None = None) -> Scenario:
    """A scenario over ``terrain`` from (-2500, -2000) to (2500, 2000), no threats."""
    return Scenario(
        name="test",
        source="test.toml",
        frame=FRAME,
        unit_m=1.0,
        start_xy_m=(-2500.0, -2000.0),
        goal_xy_m=(2500.0, 2000.0),
        threats=ThreatField(()),
        terrain=terrain,
        vehicle=Vehicle(speed_min_m_s=speed[0], speed_max_m_s=speed[1], max_climb_m_s=max_climb_m_s, max_descent_m_s=max_descent_m_s),
        altitude=AltitudePolicy(clearance_m=clearance_m, ceiling_m=ceiling_m, frame=frame, home_amsl_m=home_amsl_m),
        mission=MissionOptions(autopilot=autopilot, tolerance_m=10.0, max_items=max_items, takeoff_alt_m=30.0, end=EndAction.RTL),
    )


@dataclass(frozen=True)
class Track:
    """A stand-in trajectory for the mission builder: stations (3, n) at constant speed."""

    xyz_m: np.ndarray
    speed_m_s: float = 20.0

    @property
    def distance_m(self):
        return np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(self.xyz_m, axis=1), axis=0))))

    @property
    def t_s(self):
        return self.distance_m / self.speed_m_s


def terrain_following_track(sc: Scenario, *, height_m: float = 80.0, n: int = 1201, speed_m_s: float = 20.0) -> Track:
    """A curved track from the scenario's start to its goal, ``height_m`` above a smoothed terrain."""
    s = np.linspace(0.0, 1.0, n)
    (x0, y0), (x1, y1) = sc.start_xy_m, sc.goal_xy_m
    x = x0 + s * (x1 - x0)
    y = y0 + s * (y1 - y0) + 600.0 * np.sin(np.pi * s)
    ground = sc.terrain.height_m(np.vstack([x, y]))
    # A running maximum over +-150 m keeps the track smooth and above the terrain in between.
    step = np.hypot(x1 - x0, y1 - y0) / (n - 1)
    w = max(1, int(150.0 / step))
    padded = np.pad(ground, w, mode="edge")
    smooth = np.array([padded[k : k + 2 * w + 1].max() for k in range(n)])
    return Track(xyz_m=np.vstack([x, y, smooth + height_m]), speed_m_s=speed_m_s)
