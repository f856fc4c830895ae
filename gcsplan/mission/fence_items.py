"""A geofence and rally points as the mission items an autopilot stores (MAV_MISSION_TYPE 1 and 2).

The MAVLink encoding (common.xml), as QGroundControl and MAVSDK's plan import use it:

* a polygon: one item per vertex, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) or
  _EXCLUSION (5002), frame 0 (GLOBAL), ``param1`` the polygon's vertex count, x/y the vertex;
  consecutive vertices of one polygon form it, in order;
* a circle: MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (5003) or _EXCLUSION (5004), frame 0,
  ``param1`` the radius in metres, x/y the centre;
* the return point: MAV_CMD_NAV_FENCE_RETURN_POINT (5000), frame 3, z metres above home;
* a rally point: MAV_CMD_NAV_RALLY_POINT (5100), frame 3, z metres above home.

Items are in that order (polygons, circles, return point), ``seq`` their index, ``current``
0, ``autocontinue`` 1.  :func:`geofence_from_items` and :func:`rally_points_from_items` read
such items back (a vehicle's download, say), refusing what is not a fence or rally item with
``<where>: items[k].<field>: <reason>``; the round trip is exact.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, TypeVar

from ..errors import InputError, MissionFormatError
from ..geofence import FenceCircle, FencePolygon, FenceReturnPoint, GeoFence, RallyPoint
from .items import MavCmd, MavFrame, Mission, MissionItem, MissionType, canonical_frame

__all__ = [
    "TRANSFER_TYPES",
    "fence_items",
    "fence_mission",
    "geofence_from_items",
    "rally_items",
    "rally_mission",
    "rally_points_from_items",
    "uploads_for",
    "with_downloads",
]

#: What ``upload``/``download``/``clear --type`` may name; ``auto`` (upload only): what the file holds.
TRANSFER_TYPES = ("auto", "mission", "fence", "rally", "all")

_T = TypeVar("_T")
_VERTEX = {True: MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, False: MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
_CIRCLE = {True: MavCmd.NAV_FENCE_CIRCLE_INCLUSION, False: MavCmd.NAV_FENCE_CIRCLE_EXCLUSION}


def _item(seq: int, mission_type: MissionType, command: MavCmd, frame: MavFrame, lat: float, lon: float, *,
          param1: float = 0.0, z: float = 0.0) -> MissionItem:
    return MissionItem(seq=seq, frame=int(frame), command=int(command), current=0, autocontinue=1, param1=param1,
                       lat_deg=lat, lon_deg=lon, z_m=z, mission_type=int(mission_type))


def fence_items(fence: GeoFence) -> tuple[MissionItem, ...]:
    """The MAV_MISSION_TYPE_FENCE items of ``fence``: polygon vertices, circles, return point."""
    items: list[MissionItem] = []
    fence_type = MissionType.FENCE
    for polygon in fence.polygons:
        n = float(len(polygon.vertices_deg))
        for lat, lon in polygon.vertices_deg:
            items.append(_item(len(items), fence_type, _VERTEX[polygon.inclusion], MavFrame.GLOBAL, lat, lon, param1=n))
    for circle in fence.circles:
        items.append(_item(len(items), fence_type, _CIRCLE[circle.inclusion], MavFrame.GLOBAL, circle.lat_deg, circle.lon_deg,
                           param1=circle.radius_m))
    if fence.return_point is not None:
        rp = fence.return_point
        items.append(_item(len(items), fence_type, MavCmd.NAV_FENCE_RETURN_POINT, MavFrame.GLOBAL_RELATIVE_ALT,
                           rp.lat_deg, rp.lon_deg, z=rp.alt_m))
    return tuple(items)


def rally_items(points: Sequence[RallyPoint]) -> tuple[MissionItem, ...]:
    """The MAV_MISSION_TYPE_RALLY items of ``points`` (NAV_RALLY_POINT, frame 3, altitude above home)."""
    return tuple(_item(k, MissionType.RALLY, MavCmd.NAV_RALLY_POINT, MavFrame.GLOBAL_RELATIVE_ALT, p.lat_deg, p.lon_deg, z=p.alt_m)
                 for k, p in enumerate(points))


def fence_mission(mission: Mission) -> Mission:
    """``mission``'s geofence as a Mission of type 1 (fence) for the link, same autopilot flavour."""
    return Mission(items=fence_items(mission.geofence), autopilot=mission.autopilot, mission_type=int(MissionType.FENCE))


def rally_mission(mission: Mission) -> Mission:
    """``mission``'s rally points as a Mission of type 2 (rally) for the link, same autopilot flavour."""
    return Mission(items=rally_items(mission.rally_points), autopilot=mission.autopilot, mission_type=int(MissionType.RALLY))


def _refuse(where: str, k: int, field: str, reason: str) -> MissionFormatError:
    return MissionFormatError(f"{where}: items[{k}].{field}: {reason}")


def _check_frame(where: str, k: int, item: MissionItem, expected: MavFrame) -> None:
    if canonical_frame(item.frame) != int(expected):
        raise _refuse(where, k, "frame", f"expected {int(expected)} for command {item.command}, got {item.frame}")


def _make(where: str, k: int, cls: type[_T], **fields: Any) -> _T:
    try:
        return cls(**fields)
    except ValueError as exc:
        raise _refuse(where, k, "params", str(exc)) from None


def geofence_from_items(items: Sequence[MissionItem], where: str = "fence") -> GeoFence:
    """The geofence that fence ``items`` (in seq order, e.g. a vehicle's download) encode.

    Raises MissionFormatError for an item that is not a fence item, a polygon whose vertex
    count (``param1``) is not its number of consecutive vertices, or a value out of range.
    """
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    return_point: FenceReturnPoint | None = None
    k = 0
    while k < len(items):
        item = items[k]
        if item.command in (int(c) for c in _VERTEX.values()):
            _check_frame(where, k, item, MavFrame.GLOBAL)
            count = item.param1
            if not (count == int(count) and count >= 3):
                raise _refuse(where, k, "param1", f"a polygon vertex count must be an integer >= 3, got {count!r}")
            n = int(count)
            group = items[k:k + n]
            if len(group) < n or any(g.command != item.command or g.param1 != item.param1 for g in group):
                raise _refuse(where, k, "param1", f"the polygon needs {n} consecutive vertices of command {item.command}")
            inclusion = item.command == int(MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)
            polygons.append(_make(where, k, FencePolygon, vertices_deg=tuple((g.lat_deg, g.lon_deg) for g in group),
                                  inclusion=inclusion))
            k += n
            continue
        if item.command in (int(c) for c in _CIRCLE.values()):
            _check_frame(where, k, item, MavFrame.GLOBAL)
            inclusion = item.command == int(MavCmd.NAV_FENCE_CIRCLE_INCLUSION)
            circles.append(_make(where, k, FenceCircle, lat_deg=item.lat_deg, lon_deg=item.lon_deg, radius_m=item.param1,
                                 inclusion=inclusion))
        elif item.command == int(MavCmd.NAV_FENCE_RETURN_POINT):
            _check_frame(where, k, item, MavFrame.GLOBAL_RELATIVE_ALT)
            if return_point is not None:
                raise _refuse(where, k, "command", "a second fence return point (5000)")
            return_point = _make(where, k, FenceReturnPoint, lat_deg=item.lat_deg, lon_deg=item.lon_deg, alt_m=item.z_m)
        else:
            raise _refuse(where, k, "command", f"expected a fence command (5000-5004), got {item.command}")
        k += 1
    return GeoFence(polygons=tuple(polygons), circles=tuple(circles), return_point=return_point)


def rally_points_from_items(items: Sequence[MissionItem], where: str = "rally") -> tuple[RallyPoint, ...]:
    """The rally points that rally ``items`` encode (NAV_RALLY_POINT, frame 3); MissionFormatError otherwise."""
    points = []
    for k, item in enumerate(items):
        if item.command != int(MavCmd.NAV_RALLY_POINT):
            raise _refuse(where, k, "command", f"expected NAV_RALLY_POINT (5100), got {item.command}")
        _check_frame(where, k, item, MavFrame.GLOBAL_RELATIVE_ALT)
        points.append(_make(where, k, RallyPoint, lat_deg=item.lat_deg, lon_deg=item.lon_deg, alt_m=item.z_m))
    return tuple(points)


def uploads_for(mission: Mission, kind: str, where: str = "mission") -> tuple[tuple[Mission, ...], tuple[str, ...]]:
    """``(missions to upload, notes)`` for ``upload --type kind`` of ``mission`` (read from ``where``).

    ``auto``: the mission, and its fence and rally points if it has them (what the file
    holds); ``all``: the mission, fence and rally points, an empty one uploaded as count 0 so
    that the vehicle holds exactly the file's; ``mission``, ``fence``, ``rally``: that type
    only (a notes line says which of the file's others stay off the link; asking for a fence
    or rally points the file does not hold is an InputError).  Fence and rally first, so a
    mission is never flown against an old fence.
    """
    if kind not in TRANSFER_TYPES:
        raise InputError(f"{where}: type: expected one of {', '.join(TRANSFER_TYPES)}, got {kind!r}")
    has_fence, has_rally = not mission.geofence.is_empty, bool(mission.rally_points)
    if kind == "fence" and not has_fence:
        raise InputError(f"{where}: geofence: holds no fence to upload (to clear the vehicle's, use --clear --type fence)")
    if kind == "rally" and not has_rally:
        raise InputError(f"{where}: rally_points: holds no rally points to upload (to clear the vehicle's, use --clear --type rally)")
    want_fence = kind in ("fence", "all") or (kind == "auto" and has_fence)
    want_rally = kind in ("rally", "all") or (kind == "auto" and has_rally)
    want_mission = kind in ("mission", "all", "auto")
    uploads = []
    if want_fence:
        uploads.append(fence_mission(mission))
    if want_rally:
        uploads.append(rally_mission(mission))
    if want_mission:
        uploads.append(mission)
    notes = []
    if has_fence and not want_fence:
        notes.append(f"{where}: the fence ({mission.geofence.describe()}) is not uploaded (--type {kind})")
    if has_rally and not want_rally:
        notes.append(f"{where}: the {len(mission.rally_points)} rally point(s) are not uploaded (--type {kind})")
    return tuple(uploads), tuple(notes)


def with_downloads(mission: Mission, fence: Mission | None = None, rally: Mission | None = None, where: str = "vehicle") -> Mission:
    """``mission`` (a download of type 0) with the geofence and rally points of the ``fence`` and ``rally`` downloads."""
    changes: dict[str, Any] = {}
    if fence is not None:
        changes["geofence"] = geofence_from_items(fence.items, f"{where}: fence")
    if rally is not None:
        changes["rally_points"] = rally_points_from_items(rally.items, f"{where}: rally")
    return dataclasses.replace(mission, **changes) if changes else mission
