"""Geofences and rally points as data: where the vehicle may fly, and where it may return.

A :class:`GeoFence` is what QGroundControl's ``.plan`` ``geoFence`` section holds and what an
autopilot stores as its MAV_MISSION_TYPE_FENCE items: inclusion and exclusion polygons
(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION 5001 / _EXCLUSION 5002), inclusion and
exclusion circles (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION 5003 / _EXCLUSION 5004) and an
optional breach return point (MAV_CMD_NAV_FENCE_RETURN_POINT 5000).  A :class:`RallyPoint`
is one ``rallyPoints`` entry, an autopilot's MAV_MISSION_TYPE_RALLY item
(MAV_CMD_NAV_RALLY_POINT 5100).

Units: latitudes and longitudes in WGS84 degrees, radii in metres, altitudes in metres
relative to home (MAV_FRAME_GLOBAL_RELATIVE_ALT, 3), as QGroundControl and MAVSDK send
rally and return points.  Polygons are open rings: the last vertex joins the first.

Every value is checked at construction (ranges, finiteness, at least 3 vertices, a
positive radius) with a ``ValueError`` naming the field; readers check first and name the
place in their file.  This module sits below the scenario and the mission model so that
both can hold fences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["FenceCircle", "FencePolygon", "FenceReturnPoint", "GeoFence", "RallyPoint", "describe_rally", "latlon_problem"]


def latlon_problem(lat_deg: object, lon_deg: object) -> tuple[str, str] | None:
    """``(field, reason)`` if ``lat_deg``/``lon_deg`` are not a WGS84 position in degrees, else None."""
    for name, value, limit in (("lat_deg", lat_deg, 90.0), ("lon_deg", lon_deg, 180.0)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return name, f"expected a number, got {value!r}"
        if not -limit <= value <= limit:  # NaN fails too
            return name, f"must be within [-{limit:g}, {limit:g}] degrees, got {value!r}"
    return None


def _check_position(where: str, lat_deg: object, lon_deg: object) -> None:
    problem = latlon_problem(lat_deg, lon_deg)
    if problem:
        raise ValueError(f"{where}: {problem[0]}: {problem[1]}")


def _check_altitude(where: str, alt_m: object) -> None:
    if isinstance(alt_m, bool) or not isinstance(alt_m, (int, float)) or not math.isfinite(alt_m):
        raise ValueError(f"{where}: alt_m: must be a finite number of metres, got {alt_m!r}")


def _check_inclusion(where: str, inclusion: object) -> None:
    if not isinstance(inclusion, bool):
        raise ValueError(f"{where}: inclusion: expected True or False, got {inclusion!r}")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


@dataclass(frozen=True, slots=True, kw_only=True)
class FencePolygon:
    """A fence polygon: ``vertices_deg`` ``((lat, lon), ...)`` in degrees, at least 3, open ring.

    ``inclusion`` True: the vehicle must stay inside; False: it must stay outside.
    """

    vertices_deg: tuple[tuple[float, float], ...]
    inclusion: bool = True

    def __post_init__(self) -> None:
        vertices = tuple(tuple(v) for v in self.vertices_deg)
        _check_inclusion("fence polygon", self.inclusion)
        if len(vertices) < 3:
            raise ValueError(f"fence polygon: vertices_deg: needs at least 3 vertices, got {len(vertices)}")
        for k, vertex in enumerate(vertices):
            if len(vertex) != 2:
                raise ValueError(f"fence polygon: vertices_deg[{k}]: expected (lat, lon), got {len(vertex)} values")
            _check_position(f"fence polygon: vertices_deg[{k}]", *vertex)
        object.__setattr__(self, "vertices_deg", tuple((float(a), float(b)) for a, b in vertices))


@dataclass(frozen=True, slots=True, kw_only=True)
class FenceCircle:
    """A fence circle centred at ``lat_deg``, ``lon_deg`` (degrees), ``radius_m`` (metres, > 0).

    ``inclusion`` True: the vehicle must stay inside; False: it must stay outside.
    """

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = True

    def __post_init__(self) -> None:
        _check_inclusion("fence circle", self.inclusion)
        _check_position("fence circle", self.lat_deg, self.lon_deg)
        r = self.radius_m
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"fence circle: radius_m: must be a finite number > 0 metres, got {r!r}")
        for name in ("lat_deg", "lon_deg", "radius_m"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True, slots=True, kw_only=True)
class FenceReturnPoint:
    """Where the vehicle goes on a fence breach: ``lat_deg``, ``lon_deg`` (degrees), ``alt_m`` above home (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        _check_position("fence return point", self.lat_deg, self.lon_deg)
        _check_altitude("fence return point", self.alt_m)
        for name in ("lat_deg", "lon_deg", "alt_m"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True, slots=True, kw_only=True)
class RallyPoint:
    """A rally (safe return) point: ``lat_deg``, ``lon_deg`` (degrees), ``alt_m`` above home (m, frame 3)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        _check_position("rally point", self.lat_deg, self.lon_deg)
        _check_altitude("rally point", self.alt_m)
        for name in ("lat_deg", "lon_deg", "alt_m"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True, slots=True, kw_only=True)
class GeoFence:
    """A geofence: ``polygons`` and ``circles`` (each inclusion or exclusion) and an optional ``return_point``.

    The empty fence (the default) is no fence at all.
    """

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    return_point: FenceReturnPoint | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "polygons", tuple(self.polygons))
        object.__setattr__(self, "circles", tuple(self.circles))
        for k, p in enumerate(self.polygons):
            if not isinstance(p, FencePolygon):
                raise TypeError(f"geofence: polygons[{k}]: expected FencePolygon, got {type(p).__name__}")
        for k, c in enumerate(self.circles):
            if not isinstance(c, FenceCircle):
                raise TypeError(f"geofence: circles[{k}]: expected FenceCircle, got {type(c).__name__}")
        if self.return_point is not None and not isinstance(self.return_point, FenceReturnPoint):
            raise TypeError(f"geofence: return_point: expected FenceReturnPoint or None, got {type(self.return_point).__name__}")

    @property
    def is_empty(self) -> bool:
        """True if the fence has no polygon, no circle and no return point."""
        return not self.polygons and not self.circles and self.return_point is None

    def describe(self) -> str:
        """What the fence holds, for messages: ``2 polygons, 1 circle and a return point``."""
        parts = []
        if self.polygons:
            parts.append(_plural(len(self.polygons), "polygon"))
        if self.circles:
            parts.append(_plural(len(self.circles), "circle"))
        if self.return_point is not None:
            parts.append("a return point")
        if not parts:
            return "nothing"
        return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def describe_rally(points: tuple[RallyPoint, ...]) -> str:
    """``3 rally points``, for messages."""
    return _plural(len(points), "rally point")
