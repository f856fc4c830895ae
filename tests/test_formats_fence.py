"""Geofences and rally points in mission files: golden .plan, exact round trips, reader errors,
refusals by formats that cannot hold them, and MAVSDK's plan import reading what we write."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from gcsplan.errors import MissionFormatError
from gcsplan.geofence import (
    FenceCircle,
    FencePolygon,
    FenceReturnPoint,
    GeoFence,
    RallyPoint,
)
from gcsplan.mission.formats import geojson, qgc_plan, waypoints, write_mission
from gcsplan.mission.items import MavType, Mission, MissionType, degrees_to_int

from mission_samples import assert_same_mission, px4_mission, small_mission, stripped
from test_formats_qgc_plan import mavsdk_mission_raw

GOLDEN = Path(__file__).resolve().parent / "golden"


def sample_fence() -> GeoFence:
    """An inclusion and an exclusion polygon, an inclusion and an exclusion circle, a return point."""
    return GeoFence(
        polygons=(
            FencePolygon(vertices_deg=((36.5801234, -84.2712345), (36.6201234, -84.2712345), (36.6201234, -84.2102345),
                                       (36.5801234, -84.2102345)), inclusion=True),
            FencePolygon(vertices_deg=((36.6001, -84.2401), (36.6051, -84.2351), (36.5981, -84.2331)), inclusion=False),
        ),
        circles=(
            FenceCircle(lat_deg=36.5912345, lon_deg=-84.2512345, radius_m=4500.25, inclusion=True),
            FenceCircle(lat_deg=36.6101, lon_deg=-84.2205, radius_m=150.0, inclusion=False),
        ),
        return_point=FenceReturnPoint(lat_deg=36.5922345, lon_deg=-84.2502345, alt_m=60.5),
    )


def sample_rally() -> tuple[RallyPoint, ...]:
    return (RallyPoint(lat_deg=36.5952345, lon_deg=-84.2452345, alt_m=50.0),
            RallyPoint(lat_deg=36.6054321, lon_deg=-84.2298765, alt_m=75.125))


def fenced_mission(base: Mission | None = None) -> Mission:
    """``small_mission`` (or ``base``) for a fixed-wing vehicle with the sample fence and rally points."""
    return dataclasses.replace(base or small_mission(), vehicle_type=int(MavType.FIXED_WING), geofence=sample_fence(),
                               rally_points=sample_rally())


def assert_same_extras(got: Mission, want: Mission) -> None:
    """Fence, rally points and vehicle type equal exactly (they are exact in JSON)."""
    assert got.geofence == want.geofence
    assert got.rally_points == want.rally_points
    assert got.vehicle_type == want.vehicle_type


def test_golden_fenced_plan_whole_file(tmp_path):
    want = (GOLDEN / "fenced.plan").read_text()
    assert qgc_plan.dumps(fenced_mission()) == want
    path = write_mission(fenced_mission(), tmp_path / "m.plan")
    assert path.read_text() == want
    plan = json.loads(want)
    assert plan["mission"]["vehicleType"] == 1
    assert plan["geoFence"]["polygons"][1] == {
        "version": 1, "inclusion": False, "polygon": [[36.6001, -84.2401], [36.6051, -84.2351], [36.5981, -84.2331]]}
    assert plan["geoFence"]["circles"][0] == {"version": 1, "inclusion": True,
                                              "circle": {"center": [36.5912345, -84.2512345], "radius": 4500.25}}
    assert plan["geoFence"]["breachReturn"] == [36.5922345, -84.2502345, 60.5]
    assert plan["rallyPoints"] == {"version": 2, "points": [[36.5952345, -84.2452345, 50.0], [36.6054321, -84.2298765, 75.125]]}


@pytest.mark.parametrize("base", [small_mission, px4_mission], ids=["ardupilot", "px4"])
def test_fence_and_rally_round_trip_exactly(base):
    mission = fenced_mission(base())
    got = qgc_plan.loads(qgc_plan.dumps(mission))
    assert_same_mission(got, stripped(mission), latlon_tol_deg=0.0, alt_tol_m=0.0)
    assert_same_extras(got, mission)


def test_arbitrary_fence_floats_round_trip_exactly():
    rng = np.random.default_rng(16)
    polygons = tuple(
        FencePolygon(vertices_deg=tuple(zip(rng.uniform(-90, 90, n).tolist(), rng.uniform(-180, 180, n).tolist(), strict=True)),
                     inclusion=bool(k % 2))
        for k, n in enumerate((3, 7, 40))
    )
    circles = tuple(FenceCircle(lat_deg=float(a), lon_deg=float(b), radius_m=float(r), inclusion=bool(k % 2))
                    for k, (a, b, r) in enumerate(zip(rng.uniform(-90, 90, 5), rng.uniform(-180, 180, 5), rng.uniform(1e-3, 1e6, 5), strict=True)))
    rally = tuple(RallyPoint(lat_deg=float(a), lon_deg=float(b), alt_m=float(z))
                  for a, b, z in zip(rng.uniform(-90, 90, 9), rng.uniform(-180, 180, 9), rng.uniform(-50, 3000, 9), strict=True))
    mission = dataclasses.replace(small_mission(), geofence=GeoFence(polygons=polygons, circles=circles), rally_points=rally,
                                  vehicle_type=22)
    assert_same_extras(qgc_plan.loads(qgc_plan.dumps(mission)), mission)


def test_a_plan_without_fence_reads_as_an_empty_fence():
    got = qgc_plan.loads(qgc_plan.dumps(small_mission()))
    assert got.geofence == GeoFence() and got.geofence.is_empty and got.rally_points == ()
    assert got.notes == ()


def test_vehicle_type_and_hover_speed_are_carried():
    mission = dataclasses.replace(small_mission(), vehicle_type=2, hover_speed_m_s=5.5)
    plan = json.loads(qgc_plan.dumps(mission))["mission"]
    assert (plan["vehicleType"], plan["cruiseSpeed"], plan["hoverSpeed"]) == (2, 18.5, 5.5)
    got = qgc_plan.loads(qgc_plan.dumps(mission))
    assert (got.vehicle_type, got.cruise_speed_m_s, got.hover_speed_m_s) == (2, 18.5, 5.5)
    assert json.loads(qgc_plan.dumps(mission, vehicle_type=MavType.VTOL_FIXEDROTOR))["mission"]["vehicleType"] == 22


def _fenced_plan_with(edit) -> str:
    plan = json.loads(qgc_plan.dumps(fenced_mission()))
    edit(plan)
    return json.dumps(plan)


def _put(*path_and_value):
    *path, value = path_and_value

    def edit(plan):
        node = plan
        for key in path[:-1]:
            node = node[key]
        if value is _DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value

    return edit


_DELETE = object()
_POLY = ("geoFence", "polygons")
_CIRC = ("geoFence", "circles")


@pytest.mark.parametrize(
    "edit, message",
    [
        (_put(*_POLY, 0, "polygon", [[36.6, -84.2], [36.61, -84.2]]), "m.plan: geoFence.polygons[0]: needs at least 3 vertices, got 2"),
        (_put(*_POLY, 1, "polygon", 2, [36.6, -84.2, 100.0]), "m.plan: geoFence.polygons[1].polygon[2]: expected [lat, lon], got 3 values"),
        (_put(*_POLY, 1, "polygon", 0, 0, 91.0), "m.plan: geoFence.polygons[1].polygon[0][0]: must be within [-90, 90] degrees, got 91.0"),
        (_put(*_POLY, 1, "polygon", 0, 1, None), "m.plan: geoFence.polygons[1].polygon[0][1]: expected a number, got null"),
        (_put(*_POLY, 0, "inclusion", _DELETE), "m.plan: geoFence.polygons[0].inclusion: missing"),
        (_put(*_POLY, 0, "inclusion", 1), "m.plan: geoFence.polygons[0].inclusion: expected true or false, got 1"),
        (_put(*_POLY, 0, "version", 2), "m.plan: geoFence.polygons[0].version: expected 1, got 2"),
        (_put(*_POLY, 0, "altitude", 120), ("m.plan: geoFence.polygons[0].altitude: unknown key; expected only version, inclusion, polygon"
                                            " (gcsplan would not carry it)")),
        (_put(*_POLY, {}), "m.plan: geoFence.polygons: expected an array, got an object"),
        (_put(*_CIRC, 0, "circle", "radius", 0), "m.plan: geoFence.circles[0].circle.radius: must be a number > 0 (metres), got 0"),
        (_put(*_CIRC, 1, "circle", "radius", _DELETE), "m.plan: geoFence.circles[1].circle.radius: missing"),
        (_put(*_CIRC, 0, "circle", "center", [36.6]), "m.plan: geoFence.circles[0].circle.center: expected [lat, lon], got 1 values"),
        (_put(*_CIRC, 0, "circle", "center", 1, -181), ("m.plan: geoFence.circles[0].circle.center[1]: must be within [-180, 180] degrees,"
                                                         " got -181.0")),
        (_put("geoFence", "breachReturn", [36.6, -84.2]), "m.plan: geoFence.breachReturn: expected [lat, lon, alt], got 2 values"),
        (_put("geoFence", "params", {}), ("m.plan: geoFence.params: unknown key; expected only version, polygons, circles, breachReturn"
                                          " (gcsplan would not carry it)")),
        (_put("rallyPoints", "points", 1, [36.6, -84.2]), "m.plan: rallyPoints.points[1]: expected [lat, lon, alt], got 2 values"),
        (_put("rallyPoints", "points", 0, 2, "high"), 'm.plan: rallyPoints.points[0][2]: expected a number, got "high"'),
        (_put("rallyPoints", "points", "none"), "m.plan: rallyPoints.points: expected an array, got a string"),
        (_put("mission", "vehicleType", 300), "m.plan: mission.vehicleType: expected a MAV_TYPE number 0..255, got 300"),
    ],
    ids=["two-vertices", "vertex-alt", "vertex-lat", "vertex-null", "no-inclusion", "inclusion-int", "polygon-version", "polygon-key",
         "polygons-object", "radius-zero", "no-radius", "center-short", "center-lon", "breach-short", "fence-key", "rally-short",
         "rally-alt", "rally-string", "vehicle-type"],
)
def test_fence_and_rally_reader_errors_name_the_json_path(edit, message):
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(_fenced_plan_with(edit), "m.plan")
    assert str(info.value) == message


@pytest.mark.parametrize(
    "mission, message",
    [
        (dataclasses.replace(small_mission(), geofence=sample_fence()),
         ("out.waypoints: geofence: a .waypoints file holds mission items only; the fence (2 polygons, 2 circles and a return point)"
          " would be lost")),
        (dataclasses.replace(small_mission(), geofence=GeoFence(circles=sample_fence().circles[:1])),
         "out.waypoints: geofence: a .waypoints file holds mission items only; the fence (1 circle) would be lost"),
        (dataclasses.replace(small_mission(), rally_points=sample_rally()[:1]),
         "out.waypoints: rally_points: a .waypoints file holds mission items only; the 1 rally point would be lost"),
    ],
    ids=["fence", "circle", "rally"],
)
def test_waypoints_refuse_fence_and_rally_and_leave_no_file(tmp_path, mission, message):
    target = tmp_path / "out.waypoints"
    with pytest.raises(MissionFormatError) as info:
        write_mission(mission, target)
    assert str(info.value) == message.replace("out.waypoints", str(target))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(MissionFormatError):
        waypoints.dumps(mission)


def test_geojson_carries_fence_and_rally_as_features():
    doc = json.loads(geojson.dumps(fenced_mission()))
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("fence_polygon") == 2 and kinds.count("fence_circle") == 2 and kinds.count("rally_point") == 2
    polygon = next(f for f in doc["features"] if f["properties"]["kind"] == "fence_polygon" and not f["properties"]["inclusion"])
    assert polygon["geometry"] == {"type": "Polygon", "coordinates": [[[-84.2401, 36.6001], [-84.2351, 36.6051], [-84.2331, 36.5981],
                                                                       [-84.2401, 36.6001]]]}
    circle = next(f for f in doc["features"] if f["properties"]["kind"] == "fence_circle")
    assert circle["geometry"]["coordinates"] == [-84.2512345, 36.5912345]
    assert (circle["properties"]["radius_m"], circle["properties"]["inclusion"]) == (4500.25, True)
    ret = next(f for f in doc["features"] if f["properties"]["kind"] == "fence_return_point")
    assert ret["geometry"]["coordinates"] == [-84.2502345, 36.5922345, 60.5] and ret["properties"]["alt_reference"] == "relative"
    rally = [f for f in doc["features"] if f["properties"]["kind"] == "rally_point"]
    assert [f["geometry"]["coordinates"] for f in rally] == [[-84.2452345, 36.5952345, 50.0], [-84.2298765, 36.6054321, 75.125]]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: FencePolygon(vertices_deg=((1.0, 2.0), (1.0, 3.0))), "fence polygon: vertices_deg: needs at least 3 vertices, got 2"),
        (lambda: FencePolygon(vertices_deg=((1.0, 2.0), (1.0, 3.0), (95.0, 3.0))),
         "fence polygon: vertices_deg[2]: lat_deg: must be within [-90, 90] degrees, got 95.0"),
        (lambda: FenceCircle(lat_deg=1.0, lon_deg=2.0, radius_m=-1.0), "fence circle: radius_m: must be a finite number > 0 metres, got -1.0"),
        (lambda: FenceCircle(lat_deg=1.0, lon_deg=math.nan, radius_m=1.0),
         "fence circle: lon_deg: must be within [-180, 180] degrees, got nan"),
        (lambda: RallyPoint(lat_deg=1.0, lon_deg=2.0, alt_m=math.inf), "rally point: alt_m: must be a finite number of metres, got inf"),
        (lambda: FencePolygon(vertices_deg=((1.0, 2.0), (1.0, 3.0), (2.0, 3.0)), inclusion=1),  # type: ignore[arg-type]  # an int on purpose: the check under test
         "fence polygon: inclusion: expected True or False, got 1"),
        (lambda: dataclasses.replace(small_mission(), vehicle_type=256),
         "mission: vehicle_type: expected a MAV_TYPE number 0..255 or None, got 256"),
    ],
    ids=["vertices", "vertex-lat", "radius", "nan-lon", "rally-alt", "inclusion", "vehicle-type"],
)
def test_fence_values_are_checked_at_construction(make, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        make()


# --------------------------------------------------------------------------- MAVSDK


def _want_fence_items(fence: GeoFence) -> list[tuple[int, int, float, int, int]]:
    """(command, frame, param1, x, y) as MAVSDK's import builds them: vertices, then circles."""
    out = []
    for polygon in fence.polygons:
        command = 5001 if polygon.inclusion else 5002
        out += [(command, 0, float(len(polygon.vertices_deg)), degrees_to_int(a), degrees_to_int(b)) for a, b in polygon.vertices_deg]
    for c in fence.circles:
        out.append((5003 if c.inclusion else 5004, 0, float(np.float32(c.radius_m)), degrees_to_int(c.lat_deg), degrees_to_int(c.lon_deg)))
    return out


@pytest.mark.parametrize("base", [small_mission, px4_mission], ids=["ardupilot", "px4"])
def test_mavsdk_imports_our_fence_and_rally_points(tmp_path, base):
    mission = fenced_mission(base())
    path = write_mission(mission, tmp_path / "m.plan")
    with mavsdk_mission_raw(mission.autopilot) as mission_raw:
        imported = mission_raw.import_qgroundcontrol_mission(str(path))
    assert len(imported.mission_items) == len(mission.items)
    fence = imported.geofence_items
    assert [(i.command, i.frame, i.param1, i.x, i.y) for i in fence] == _want_fence_items(mission.geofence)
    assert [i.seq for i in fence] == list(range(len(fence)))
    assert {i.mission_type for i in fence} == {int(MissionType.FENCE)}
    rally = imported.rally_items
    assert [(i.command, i.frame, i.x, i.y, i.z, i.mission_type) for i in rally] == [
        (5100, 3, degrees_to_int(p.lat_deg), degrees_to_int(p.lon_deg), float(np.float32(p.alt_m)), int(MissionType.RALLY))
        for p in mission.rally_points
    ]
    # MAVSDK's import has no breach return point (it drops QGroundControl's breachReturn): noted, not ours to fix.
    assert all(i.command != 5000 for i in fence)


# --------------------------------------------------------------------------- a scenario's fence through write_mission


def test_write_mission_takes_a_fence_rally_points_and_vehicle_type(tmp_path):
    plain = small_mission()
    path = write_mission(plain, tmp_path / "m.plan", vehicle_type=1, geofence=sample_fence(), rally_points=sample_rally())
    assert path.read_text() == (GOLDEN / "fenced.plan").read_text()
    doc = json.loads(write_mission(plain, tmp_path / "m.geojson", geofence=sample_fence(), rally_points=sample_rally()).read_text())
    assert [f["properties"]["kind"] for f in doc["features"]].count("fence_circle") == 2
    with pytest.raises(MissionFormatError, match=r"geofence: a \.waypoints file holds mission items only"):
        write_mission(plain, tmp_path / "m.waypoints", geofence=sample_fence())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.geojson", "m.plan"]


def test_a_scenarios_fence_reaches_the_plan(tmp_path):
    from test_scenario import BASE, FENCE

    from gcsplan.scenario import parse_scenario

    scenario = parse_scenario(BASE + FENCE, source="s.toml")
    path = write_mission(small_mission(), tmp_path / "m.plan", vehicle_type=scenario.vehicle.kind.mav_type,
                         geofence=scenario.geofence, rally_points=scenario.rally_points)
    got = qgc_plan.loads(path.read_text())
    assert got.geofence == scenario.geofence and got.rally_points == scenario.rally_points and got.vehicle_type == 1
    with mavsdk_mission_raw(got.autopilot) as mission_raw:
        imported = mission_raw.import_qgroundcontrol_mission(str(path))
    assert len(imported.geofence_items) == 4 + 3 + 2 and len(imported.rally_items) == 2
