"""A geofence and rally points as MAV_MISSION_TYPE 1 and 2 items: the encoding, exact round trips,
the same items as MAVSDK's plan import makes, and an upload to MAVSDK's mission server read back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gcsplan
from gcsplan.errors import MissionFormatError
from gcsplan.geofence import GeoFence
from gcsplan.mission.fence_items import (
    fence_items,
    fence_mission,
    geofence_from_items,
    rally_items,
    rally_mission,
    rally_points_from_items,
)
from gcsplan.mission.formats import write_mission
from gcsplan.mission.items import MissionItem, degrees_to_int

from mission_samples import px4_mission
from test_formats_fence import fenced_mission, sample_fence, sample_rally
from test_formats_qgc_plan import mavsdk_mission_raw


def _rows(items):
    return [(i.seq, i.command, i.frame, i.param1, i.lat_deg, i.lon_deg, i.z_m, i.current, i.autocontinue, i.mission_type) for i in items]


def test_fence_items_encode_polygons_circles_and_the_return_point():
    f = sample_fence()
    p0, p1 = f.polygons
    want = [(k, 5001, 0, 4.0, a, b, 0.0, 0, 1, 1) for k, (a, b) in enumerate(p0.vertices_deg)]
    want += [(4 + k, 5002, 0, 3.0, a, b, 0.0, 0, 1, 1) for k, (a, b) in enumerate(p1.vertices_deg)]
    want += [(7, 5003, 0, 4500.25, 36.5912345, -84.2512345, 0.0, 0, 1, 1), (8, 5004, 0, 150.0, 36.6101, -84.2205, 0.0, 0, 1, 1),
             (9, 5000, 3, 0.0, 36.5922345, -84.2502345, 60.5, 0, 1, 1)]
    assert _rows(fence_items(f)) == want
    assert _rows(rally_items(sample_rally())) == [(0, 5100, 3, 0.0, 36.5952345, -84.2452345, 50.0, 0, 1, 2),
                                                  (1, 5100, 3, 0.0, 36.6054321, -84.2298765, 75.125, 0, 1, 2)]
    assert fence_items(GeoFence()) == () and rally_items(()) == ()


def test_items_read_back_to_the_same_fence_and_rally_points():
    assert geofence_from_items(fence_items(sample_fence())) == sample_fence()
    assert rally_points_from_items(rally_items(sample_rally())) == sample_rally()
    m = fenced_mission(px4_mission())
    fm, rm = fence_mission(m), rally_mission(m)
    assert (fm.mission_type, rm.mission_type, fm.autopilot, rm.autopilot) == (1, 2, m.autopilot, m.autopilot)


def _bad(items, k, **changes):
    items = list(items)
    items[k] = dataclasses.replace(items[k], **changes)
    return items


@pytest.mark.parametrize(
    "items, message",
    [
        (_bad(fence_items(sample_fence()), 2, param1=3.0), "fence: items[0].param1: the polygon needs 4 consecutive vertices of command 5001"),
        (_bad(fence_items(sample_fence()), 0, param1=2.0), "fence: items[0].param1: a polygon vertex count must be an integer >= 3, got 2.0"),
        (fence_items(sample_fence())[:6], "fence: items[4].param1: the polygon needs 3 consecutive vertices of command 5002"),
        (_bad(fence_items(sample_fence()), 7, frame=3), "fence: items[7].frame: expected 0 for command 5003, got 3"),
        (_bad(fence_items(sample_fence()), 8, param1=0.0),
         "fence: items[8].params: fence circle: radius_m: must be a finite number > 0 metres, got 0.0"),
        (_bad(fence_items(sample_fence()), 9, command=16), "fence: items[9].command: expected a fence command (5000-5004), got 16"),
        (list(fence_items(sample_fence())) + [fence_items(sample_fence())[9]], "fence: items[10].command: a second fence return point (5000)"),
    ],
    ids=["short-polygon", "count-2", "truncated", "circle-frame", "radius", "command", "two-returns"],
)
def test_bad_fence_items_are_refused_naming_the_item(items, message):
    with pytest.raises(MissionFormatError) as info:
        geofence_from_items(items)
    assert str(info.value) == message


def test_bad_rally_items_are_refused():
    items = rally_items(sample_rally())
    with pytest.raises(MissionFormatError, match=r"^rally: items\[1\]\.command: expected NAV_RALLY_POINT \(5100\), got 16$"):
        rally_points_from_items(_bad(items, 1, command=16))
    with pytest.raises(MissionFormatError, match=r"^rally: items\[0\]\.frame: expected 3 for command 5100, got 0$"):
        rally_points_from_items(_bad(items, 0, frame=0))


def test_our_fence_items_are_those_mavsdk_imports_from_our_plan(tmp_path):
    # MAVSDK's import knows no return point: compare a fence without one.
    mission = dataclasses.replace(fenced_mission(), geofence=dataclasses.replace(sample_fence(), return_point=None))
    path = write_mission(mission, tmp_path / "m.plan")
    with mavsdk_mission_raw(mission.autopilot) as mission_raw:
        imported = mission_raw.import_qgroundcontrol_mission(str(path))
    f32 = np.float32
    for ours, theirs in ((fence_items(mission.geofence), imported.geofence_items), (rally_items(mission.rally_points), imported.rally_items)):
        assert [(i.seq, i.command, i.frame, float(f32(i.param1)), degrees_to_int(i.lat_deg), degrees_to_int(i.lon_deg), float(f32(i.z_m)),
                 i.mission_type) for i in ours] == [
            (t.seq, t.command, t.frame, t.param1, t.x, t.y, t.z, t.mission_type) for t in theirs]


def test_fence_and_rally_upload_to_mavsdks_server_and_read_back_exactly():
    from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason

    reason = mavsdk_unavailable_reason()
    if reason:
        pytest.skip(reason)
    options = gcsplan.LinkOptions(heartbeat_timeout_s=5.0)
    mission = fenced_mission(px4_mission())
    with MavsdkMissionServer() as server, gcsplan.open_connection(server.url, options) as link:
        for upload, decode, want in ((fence_mission(mission), geofence_from_items, mission.geofence),
                                     (rally_mission(mission), rally_points_from_items, mission.rally_points)):
            gcsplan.upload_mission(link, upload, options)
            check = gcsplan.verify_mission(link, upload, options)
            assert check.ok, check.message
            back = gcsplan.download_mission(link, upload.mission_type, options)
            assert all(isinstance(i, MissionItem) and i.mission_type == upload.mission_type for i in back.items)
            assert decode(back.items) == want  # every value is exact in MISSION_ITEM_INT (7 decimals, float32-exact)


# --------------------------------------------------------------------------- what upload/download --type would transfer


def test_uploads_for_each_type():
    from gcsplan.mission.fence_items import uploads_for

    fenced = fenced_mission(px4_mission())
    plain = px4_mission()
    types = lambda uploads: [u.mission_type for u in uploads]  # noqa: E731
    assert types(uploads_for(fenced, "auto")[0]) == [1, 2, 0] and uploads_for(fenced, "auto")[1] == ()
    assert types(uploads_for(plain, "auto")[0]) == [0]
    all_plain, _ = uploads_for(plain, "all")
    assert types(all_plain) == [1, 2, 0] and all_plain[0].items == () and all_plain[1].items == ()  # count 0 clears
    uploads, notes = uploads_for(fenced, "mission", "m.plan")
    assert types(uploads) == [0]
    assert notes == ("m.plan: the fence (2 polygons, 2 circles and a return point) is not uploaded (--type mission)",
                     "m.plan: the 2 rally point(s) are not uploaded (--type mission)")
    assert types(uploads_for(fenced, "fence")[0]) == [1] and types(uploads_for(fenced, "rally")[0]) == [2]
    with pytest.raises(gcsplan.InputError, match=r"^m.waypoints: geofence: holds no fence to upload"):
        uploads_for(plain, "fence", "m.waypoints")
    with pytest.raises(gcsplan.InputError, match=r"^m: type: expected one of auto, mission, fence, rally, all, got 'x'$"):
        uploads_for(plain, "x", "m")


def test_with_downloads_puts_the_fence_and_rally_points_back_on_the_mission():
    from gcsplan.mission.fence_items import with_downloads

    m = fenced_mission(px4_mission())
    bare = dataclasses.replace(m, geofence=GeoFence(), rally_points=())
    got = with_downloads(bare, fence_mission(m), rally_mission(m))
    assert got.geofence == m.geofence and got.rally_points == m.rally_points and got.items == m.items
    assert with_downloads(bare) is bare
