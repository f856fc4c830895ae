"""GeoJSON (RFC 7946) of a mission for GIS tools; written only.

A FeatureCollection of

* one ``LineString`` feature (``"kind": "legs"``): the straight legs the autopilot flies,
  through every item with a position (the ArduPilot home item first), ``[lon, lat, alt]``;
* one ``Point`` feature per item with a position (``"kind": "item"``), with properties
  ``seq``, ``command``, ``frame``, ``z_m`` (altitude in the item's frame), ``alt_amsl_m``
  (null where the file alone cannot tell, e.g. in the terrain frame) and, for planned
  missions, ``planned_time_s`` and ``planned_distance_m``;
* for the mission's geofence: one ``Polygon`` feature per fence polygon
  (``"kind": "fence_polygon"``, ``inclusion``; the ring is closed by repeating the first
  vertex, vertices in the fence's order), one ``Point`` per fence circle
  (``"kind": "fence_circle"``, ``inclusion``, ``radius_m``) and its return point
  (``"kind": "fence_return_point"``); one ``Point`` per rally point (``"kind": "rally_point"``);
  these points carry their altitude above home (``"alt_reference": "relative"``);
* optionally one ``LineString`` feature (``"kind": "flown_path"``) of a dense flown path.

Altitudes are metres AMSL where the mission determines them (frames 0 and 3 with a known
home altitude): every ``legs`` vertex is then AMSL and the feature says
``"alt_reference": "amsl"``; otherwise the vertices carry each item's own altitude and
``"alt_reference": "item_frame"``.  Note that RFC 7946 asks for heights above the WGS84
ellipsoid; gcsplan has no geoid model and writes AMSL, as the properties say.  Items
without a position (DO_CHANGE_SPEED, RTL, ...) and positions of exactly (0, 0) (TAKEOFF
or LAND "here") are left out of the geometry.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...errors import MissionFormatError
from ..items import MavFrame, Mission, MissionItem, canonical_frame
from ._common import check_writable

__all__ = ["dumps"]


def _amsl(item: MissionItem, home_amsl_m: float) -> float:
    frame = canonical_frame(item.frame)
    if frame == MavFrame.GLOBAL:
        return item.z_m
    if frame == MavFrame.GLOBAL_RELATIVE_ALT and math.isfinite(home_amsl_m):
        return home_amsl_m + item.z_m
    return math.nan


def _none_if_nan(value: float) -> float | None:
    return None if math.isnan(value) else value


def _home_amsl(mission: Mission) -> float:
    if math.isfinite(mission.home_amsl_m):
        return mission.home_amsl_m
    if mission.has_home_item and mission.items and canonical_frame(mission.items[0].frame) == MavFrame.GLOBAL:
        return mission.items[0].z_m
    return math.nan


def _flown_path(path_lat_lon_alt: ArrayLike, source: str) -> list[list[float]]:
    path = np.asarray(path_lat_lon_alt, dtype=float)
    if path.ndim != 2 or path.shape[0] != 3 or path.shape[1] < 2:
        raise ValueError(f"path_lat_lon_alt: expected shape (3, n) with n >= 2, got {path.shape}")
    if not np.isfinite(path).all():
        k = int(np.argwhere(~np.isfinite(path).all(axis=0))[0, 0])
        raise MissionFormatError(f"{source}: path_lat_lon_alt[:, {k}]: must be finite, got {path[:, k].tolist()}")
    lat, lon, alt = path
    bad = (np.abs(lat) > 90.0) | (np.abs(lon) > 180.0)
    if bad.any():
        k = int(np.argmax(bad))
        raise MissionFormatError(f"{source}: path_lat_lon_alt[:, {k}]: latitude/longitude out of range, got ({lat[k]}, {lon[k]})")
    return [[float(lo), float(la), float(al)] for la, lo, al in zip(lat, lon, alt, strict=True)]


def _point_feature(kind: str, coordinates: list[float], **props: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": coordinates}, "properties": {"kind": kind, **props}}


def _fence_and_rally_features(mission: Mission) -> list[dict[str, Any]]:
    fence = mission.geofence
    features: list[dict[str, Any]] = []
    for k, polygon in enumerate(fence.polygons):
        ring = [[lon, lat] for lat, lon in polygon.vertices_deg]
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring + [ring[0]]]},
                "properties": {"kind": "fence_polygon", "index": k, "inclusion": polygon.inclusion},
            }
        )
    for k, circle in enumerate(fence.circles):
        features.append(_point_feature("fence_circle", [circle.lon_deg, circle.lat_deg], index=k, inclusion=circle.inclusion,
                                       radius_m=circle.radius_m))
    if fence.return_point is not None:
        rp = fence.return_point
        features.append(_point_feature("fence_return_point", [rp.lon_deg, rp.lat_deg, rp.alt_m], alt_reference="relative"))
    for k, point in enumerate(mission.rally_points):
        features.append(_point_feature("rally_point", [point.lon_deg, point.lat_deg, point.alt_m], index=k, alt_reference="relative"))
    return features


def dumps(mission: Mission, path_lat_lon_alt: ArrayLike | None = None, *, source: str = "mission.geojson") -> str:
    """The GeoJSON text of ``mission`` and, optionally, of a dense flown path.

    ``path_lat_lon_alt``: (3, n) array of latitudes (degrees), longitudes (degrees) and
    altitudes (metres AMSL) of the flown path, e.g. the planned trajectory.  Raises
    MissionFormatError for a mission the writers refuse (see
    :func:`~gcsplan.mission.formats.check_writable`) or a non-finite path, ValueError for a
    path of the wrong shape.
    """
    check_writable(mission, source)
    flown = None if path_lat_lon_alt is None else _flown_path(path_lat_lon_alt, source)
    home_amsl = _home_amsl(mission)
    placed = [item for item in mission.items if item.has_position and not (item.lat_deg == 0.0 and item.lon_deg == 0.0)]
    amsl = [_amsl(item, home_amsl) for item in placed]
    all_amsl = all(math.isfinite(a) for a in amsl)

    features: list[dict[str, Any]] = []
    if len(placed) >= 2:
        coords = [[item.lon_deg, item.lat_deg, a if all_amsl else item.z_m] for item, a in zip(placed, amsl, strict=True)]
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {
                    "kind": "legs",
                    "alt_reference": "amsl" if all_amsl else "item_frame",
                    "autopilot": mission.autopilot.value,
                },
            }
        )
    for item, a in zip(placed, amsl, strict=True):
        props: dict[str, Any] = {
            "kind": "item",
            "alt_reference": "amsl" if all_amsl else "item_frame",
            "seq": item.seq,
            "command": item.command,
            "frame": canonical_frame(item.frame),
            "z_m": item.z_m,
            "alt_amsl_m": _none_if_nan(a),
        }
        if mission.planned_time_s:
            props["planned_time_s"] = _none_if_nan(mission.planned_time_s[item.seq])
        if mission.planned_distance_m:
            props["planned_distance_m"] = _none_if_nan(mission.planned_distance_m[item.seq])
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [item.lon_deg, item.lat_deg, a if all_amsl else item.z_m]},
                "properties": props,
            }
        )
    features.extend(_fence_and_rally_features(mission))
    if flown is not None:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": flown},
                "properties": {"kind": "flown_path", "alt_reference": "amsl"},
            }
        )
    # One feature per line: small diffs, and still one JSON document.
    body = ",\n".join(json.dumps(f, allow_nan=False) for f in features)
    return '{"type": "FeatureCollection", "features": [\n' + body + "\n]}\n"
