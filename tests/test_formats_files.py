"""The format dispatcher (by extension, atomic, nothing left on failure) and the GeoJSON writer."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from gcsplan.errors import MissionFormatError
from gcsplan.mission.formats import FORMATS, check_writable, format_of, geojson, read_mission, write_mission

from mission_samples import NAN, ardupilot_mission, assert_same_mission, px4_mission, small_mission, stripped


def relative_mission():
    m = small_mission()
    items = m.items[:3] + (dataclasses.replace(m.items[3], frame=3),) + m.items[4:]
    return dataclasses.replace(m, items=items, planned_time_s=(NAN, NAN, NAN, 12.5, NAN), planned_distance_m=(NAN, NAN, NAN, 250.0, NAN))


GOLDEN_GEOJSON = (
    '{"type": "FeatureCollection", "features": [\n'
    '{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-84.2512345, 36.5912345, 412.25], [-84.2512345, 36.5912345, 442.25],'
    ' [-84.2400001, 36.6, 487.375]]}, "properties": {"kind": "legs", "alt_reference": "amsl", "autopilot": "ardupilot"}},\n'
    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [-84.2512345, 36.5912345, 412.25]}, "properties": {"kind": "item",'
    ' "alt_reference": "amsl", "seq": 0, "command": 16, "frame": 0, "z_m": 412.25, "alt_amsl_m": 412.25, "planned_time_s": null,'
    ' "planned_distance_m": null}},\n'
    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [-84.2512345, 36.5912345, 442.25]}, "properties": {"kind": "item",'
    ' "alt_reference": "amsl", "seq": 1, "command": 22, "frame": 3, "z_m": 30.0, "alt_amsl_m": 442.25, "planned_time_s": null,'
    ' "planned_distance_m": null}},\n'
    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [-84.2400001, 36.6, 487.375]}, "properties": {"kind": "item",'
    ' "alt_reference": "amsl", "seq": 3, "command": 16, "frame": 3, "z_m": 75.125, "alt_amsl_m": 487.375, "planned_time_s": 12.5,'
    ' "planned_distance_m": 250.0}},\n'
    '{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-84.2512345, 36.5912345, 412.25], [-84.2400001, 36.6, 487.375]]},'
    ' "properties": {"kind": "flown_path", "alt_reference": "amsl"}}\n'
    "]}\n"
)
PATH = [[36.5912345, 36.6], [-84.2512345, -84.2400001], [412.25, 487.375]]


def test_geojson_golden_output_whole_file(tmp_path):
    assert geojson.dumps(relative_mission(), PATH) == GOLDEN_GEOJSON
    path = write_mission(relative_mission(), tmp_path / "m.geojson", path_lat_lon_alt=np.array(PATH))
    assert path.read_text() == GOLDEN_GEOJSON
    assert [p.name for p in tmp_path.iterdir()] == ["m.geojson"]


def test_geojson_is_a_feature_collection_with_legs_items_and_altitude_reference():
    doc = json.loads(geojson.dumps(ardupilot_mission()))
    assert doc["type"] == "FeatureCollection"
    legs, *points = doc["features"]
    assert legs["geometry"]["type"] == "LineString" and legs["properties"]["kind"] == "legs"
    # one terrain-frame item: AMSL unknown without terrain, so every vertex keeps its item's altitude
    assert legs["properties"]["alt_reference"] == "item_frame"
    placed = [i for i in ardupilot_mission().items if i.has_position]
    assert legs["geometry"]["coordinates"] == [[i.lon_deg, i.lat_deg, i.z_m] for i in placed]
    assert [(p["properties"]["seq"], p["properties"]["command"], p["properties"]["frame"]) for p in points] == [
        (i.seq, i.command, i.frame) for i in placed
    ]
    assert [p["properties"]["alt_amsl_m"] for p in points] == [412.25, 452.25, 473.375, 498.75, None, 502.25]


def test_geojson_skips_positions_of_zero_zero_and_checks_the_path():
    m = px4_mission()
    here = dataclasses.replace(m, items=(dataclasses.replace(m.items[0], lat_deg=0.0, lon_deg=0.0),) + m.items[1:])
    doc = json.loads(geojson.dumps(here))
    assert [f["properties"].get("seq") for f in doc["features"]] == [None, 2, 3, 5]
    with pytest.raises(ValueError, match=r"^path_lat_lon_alt: expected shape \(3, n\) with n >= 2, got \(2, 3\)$"):
        geojson.dumps(m, np.zeros((2, 3)))
    with pytest.raises(MissionFormatError) as info:
        geojson.dumps(m, [[47.0, NAN], [8.0, 8.1], [500.0, 500.0]], source="p.geojson")
    assert str(info.value) == "p.geojson: path_lat_lon_alt[:, 1]: must be finite, got [nan, 8.1, 500.0]"
    with pytest.raises(MissionFormatError) as info:
        geojson.dumps(m, [[47.0, 91.0], [8.0, 8.1], [500.0, 500.0]], source="p.geojson")
    assert str(info.value) == "p.geojson: path_lat_lon_alt[:, 1]: latitude/longitude out of range, got (91.0, 8.1)"


def test_dispatch_by_extension(tmp_path):
    assert FORMATS == {".waypoints": "waypoints", ".plan": "plan", ".geojson": "geojson"}
    assert format_of("a/B.PLAN") == "plan"
    with pytest.raises(MissionFormatError) as info:
        format_of("m.txt")
    assert str(info.value) == "m.txt: extension: unknown mission format '.txt', expected one of .waypoints, .plan, .geojson"
    with pytest.raises(MissionFormatError) as info:
        write_mission(small_mission(), tmp_path / "mission")
    assert str(info.value) == f"{tmp_path / 'mission'}: extension: unknown mission format '(none)', expected one of .waypoints, .plan, .geojson"
    with pytest.raises(MissionFormatError) as info:
        read_mission(write_mission(small_mission(), tmp_path / "m.geojson"))
    assert str(info.value) == f"{tmp_path / 'm.geojson'}: extension: GeoJSON is written only; read a .waypoints or .plan file"
    for name in ("m.waypoints", "m.plan"):
        got = read_mission(write_mission(ardupilot_mission(), tmp_path / "sub" / name))
        want = stripped(ardupilot_mission(), cruise_speed_m_s=got.cruise_speed_m_s)
        assert_same_mission(got, want)
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["m.plan", "m.waypoints"]


@pytest.mark.parametrize("name", ["m.waypoints", "m.plan", "m.geojson"])
def test_every_writer_refuses_bad_items_and_leaves_no_file(tmp_path, name):
    bad = dataclasses.replace(small_mission(), items=small_mission().items[:3] + (
        dataclasses.replace(small_mission().items[3], lon_deg=181.0),) + small_mission().items[4:])
    with pytest.raises(MissionFormatError) as info:
        write_mission(bad, tmp_path / name)
    assert str(info.value) == f"{tmp_path / name}: item 3: lon_deg: must be within [-180, 180] degrees, got 181.0"
    assert list(tmp_path.iterdir()) == []


def test_check_writable_accepts_the_samples():
    for make in (small_mission, ardupilot_mission, px4_mission):
        check_writable(make(), "x")
