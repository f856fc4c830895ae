"""Mission items as MAVLink defines them, and a mission as gcsplan plans it.

A :class:`MissionItem` is one ``MISSION_ITEM_INT`` (common.xml): positions in WGS84 degrees
(kept as floats, exact to the message's 1e-7 degree resolution), altitude ``z_m`` in metres
in the item's frame, the seven parameters in the command's units.  A :class:`Mission` is the
ordered items of one mission type for one autopilot flavour, with the home position and, for
planned missions, each item's planned time and distance along the trajectory.  A mission
may also carry the vehicle's type and, as data (:mod:`gcsplan.geofence`), the geofence and
rally points that go with it: a ``.plan`` file holds all three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from ..geofence import FenceCircle, FencePolygon, FenceReturnPoint, GeoFence, RallyPoint
from ..scenario import AltitudeFrame, Autopilot

__all__ = [
    "MavFrame",
    "MavCmd",
    "MissionType",
    "MavAutopilot",
    "MavType",
    "GeoFence",
    "FencePolygon",
    "FenceCircle",
    "FenceReturnPoint",
    "RallyPoint",
    "MissionItem",
    "Mission",
    "FRAME_SYNONYMS",
    "canonical_frame",
    "frame_for_altitude",
    "is_position_command",
    "degrees_to_int",
    "int_to_degrees",
    "home_item",
]


class MavFrame(IntEnum):
    """MAV_FRAME values gcsplan reads and writes."""

    GLOBAL = 0                  # altitude AMSL
    MISSION = 2                 # no position (DO_ commands)
    GLOBAL_RELATIVE_ALT = 3     # altitude relative to home
    GLOBAL_INT = 5              # superseded synonym of GLOBAL
    GLOBAL_RELATIVE_ALT_INT = 6  # superseded synonym of GLOBAL_RELATIVE_ALT
    GLOBAL_TERRAIN_ALT = 10     # altitude above terrain
    GLOBAL_TERRAIN_ALT_INT = 11  # superseded synonym of GLOBAL_TERRAIN_ALT


# The _INT frame numbers are read as their plain equivalents (mavlink PR 2092).
FRAME_SYNONYMS: dict[int, MavFrame] = {
    MavFrame.GLOBAL_INT: MavFrame.GLOBAL,
    MavFrame.GLOBAL_RELATIVE_ALT_INT: MavFrame.GLOBAL_RELATIVE_ALT,
    MavFrame.GLOBAL_TERRAIN_ALT_INT: MavFrame.GLOBAL_TERRAIN_ALT,
}


class MavCmd(IntEnum):
    """MAV_CMD values gcsplan generates (others are carried through as plain ints)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: missions, fences and rally points are stored independently."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class MavAutopilot(IntEnum):
    """MAV_AUTOPILOT values of the flavours gcsplan knows (QGC ``firmwareType``)."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    PX4 = 12


class MavType(IntEnum):
    """MAV_TYPE values gcsplan names (a ``.plan``'s ``vehicleType``; any other number 0..255 is kept too)."""

    GENERIC = 0
    FIXED_WING = 1
    QUADROTOR = 2
    VTOL_FIXEDROTOR = 22  # separate lift and cruise rotors (standard VTOL, ArduPilot QuadPlane)


_POSITION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})
_RETURN_COMMANDS = frozenset({20})


def canonical_frame(frame: int) -> int:
    """The frame number to use for ``frame``: 5/6/11 become 0/3/10, others are unchanged."""
    return int(FRAME_SYNONYMS.get(frame, frame))


def frame_for_altitude(altitude: AltitudeFrame) -> MavFrame:
    """The MAV_FRAME of a scenario altitude frame: amsl 0, relative 3, terrain 10."""
    return {
        AltitudeFrame.AMSL: MavFrame.GLOBAL,
        AltitudeFrame.RELATIVE: MavFrame.GLOBAL_RELATIVE_ALT,
        AltitudeFrame.TERRAIN: MavFrame.GLOBAL_TERRAIN_ALT,
    }[AltitudeFrame(altitude)]


def is_position_command(command: int) -> bool:
    """True for commands whose x/y/z are a position (NAV_WAYPOINT, TAKEOFF, LAND, LOITER_*...)."""
    return int(command) in _POSITION_COMMANDS


def degrees_to_int(deg: float) -> int:
    """Degrees as MISSION_ITEM_INT's int32 ``x``/``y``: ``round(deg * 1e7)``."""
    return round(deg * 1e7)


def int_to_degrees(value: int) -> float:
    """MISSION_ITEM_INT's int32 ``x``/``y`` as degrees."""
    return value / 1e7


def home_item(*, lat_deg: float, lon_deg: float, amsl_m: float, current: int = 1) -> MissionItem:
    """ArduPilot's home item (seq 0) at ``lat_deg``, ``lon_deg`` (degrees), ``amsl_m`` (metres AMSL).

    The canonical form gcsplan builds, writes and reads back: NAV_WAYPOINT in frame 0,
    parameters 0, autocontinue 1 and, as Mission Planner writes it, ``current`` 1 (the
    autopilot replaces the item with its own home and ignores the flag).  MAVSDK's plan
    import builds the same item from ``plannedHomePosition`` but in frame 5 (GLOBAL_INT, a
    synonym of 0) and marks the next item current instead.
    """
    return MissionItem(
        seq=0,
        frame=int(MavFrame.GLOBAL),
        command=int(MavCmd.NAV_WAYPOINT),
        current=current,
        autocontinue=1,
        lat_deg=lat_deg,
        lon_deg=lon_deg,
        z_m=amsl_m,
    )


def _num(name: str, value: object, seq: int) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"mission item {seq}: {name}: expected a number, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionItem:
    """One mission item (``MISSION_ITEM_INT``).

    ``seq`` its index; ``frame`` a MAV_FRAME number; ``command`` a MAV_CMD number;
    ``current`` 1 for the item to start at; ``autocontinue`` 1 to go on to the next;
    ``param1``..``param4`` the command's parameters (NaN where unused is allowed);
    ``lat_deg``, ``lon_deg`` WGS84 degrees (params 5/6; 0 for items without a position);
    ``z_m`` altitude in metres in ``frame`` (param 7); ``mission_type`` a MAV_MISSION_TYPE.

    Construction checks only types; :func:`gcsplan.mission.validate` checks values, so a
    mission read from a file can hold (and report) bad items.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    z_m: float = 0.0
    mission_type: int = int(MissionType.MISSION)

    def __post_init__(self) -> None:
        for name in ("seq", "frame", "command", "current", "autocontinue", "mission_type"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"mission item: {name}: expected an integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("param1", "param2", "param3", "param4", "lat_deg", "lon_deg", "z_m"):
            object.__setattr__(self, name, _num(name, getattr(self, name), self.seq))

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """``(param1, param2, param3, param4, lat_deg, lon_deg, z_m)``, the seven MAVLink params."""
        return (self.param1, self.param2, self.param3, self.param4, self.lat_deg, self.lon_deg, self.z_m)

    @property
    def has_position(self) -> bool:
        """True if ``lat_deg``/``lon_deg``/``z_m`` are a position for this command."""
        return is_position_command(self.command)


@dataclass(frozen=True, slots=True, kw_only=True)
class Mission:
    """The items of one mission type, as an autopilot of ``autopilot``'s flavour receives them.

    ``items``: in ``seq`` order; for ArduPilot ``items[0]`` is the home item (seq 0, which the
    autopilot overwrites), for PX4 there is no home item.  ``home_lat_deg``, ``home_lon_deg``,
    ``home_amsl_m``: the planned home position (metres AMSL), the reference of frame 3.
    ``planned_time_s``, ``planned_distance_m``: for planned missions, one entry per item
    (NaN where an item has no place on the trajectory), else empty.  ``cruise_speed_m_s``:
    the planned speed (NaN if unknown).  ``notes``: warnings made while building (for reports).
    ``vehicle_type``: the vehicle's MAV_TYPE (1 fixed wing, 2 quadrotor, 22 VTOL...), None if
    unknown; ``hover_speed_m_s`` a multirotor's planned speed (a ``.plan``'s ``hoverSpeed``;
    NaN: as ``cruise_speed_m_s``).  ``geofence`` and ``rally_points``: the fence and rally points that go with the
    mission (empty: none); they are uploaded as their own mission types (1 and 2).
    """

    items: tuple[MissionItem, ...]
    autopilot: Autopilot = Autopilot.ARDUPILOT
    home_lat_deg: float = math.nan
    home_lon_deg: float = math.nan
    home_amsl_m: float = math.nan
    cruise_speed_m_s: float = math.nan
    planned_time_s: tuple[float, ...] = ()
    planned_distance_m: tuple[float, ...] = ()
    notes: tuple[str, ...] = ()
    mission_type: int = int(MissionType.MISSION)
    vehicle_type: int | None = None
    hover_speed_m_s: float = math.nan
    geofence: GeoFence = GeoFence()  # noqa: RUF009 - frozen, so one shared empty fence is safe
    rally_points: tuple[RallyPoint, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))
        object.__setattr__(self, "rally_points", tuple(self.rally_points))
        vt = self.vehicle_type
        if vt is not None and (isinstance(vt, bool) or not isinstance(vt, int) or not 0 <= vt <= 255):
            raise ValueError(f"mission: vehicle_type: expected a MAV_TYPE number 0..255 or None, got {vt!r}")
        if vt is not None:
            object.__setattr__(self, "vehicle_type", int(vt))
        if not isinstance(self.geofence, GeoFence):
            raise TypeError(f"mission: geofence: expected GeoFence, got {type(self.geofence).__name__}")
        for k, point in enumerate(self.rally_points):
            if not isinstance(point, RallyPoint):
                raise TypeError(f"mission: rally_points[{k}]: expected RallyPoint, got {type(point).__name__}")
        object.__setattr__(self, "autopilot", Autopilot(self.autopilot))
        for name in ("planned_time_s", "planned_distance_m", "notes"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name in ("planned_time_s", "planned_distance_m"):
            v = getattr(self, name)
            if v and len(v) != len(self.items):
                raise ValueError(f"mission: {name}: expected {len(self.items)} entries (one per item), got {len(v)}")
        for item in self.items:
            if not isinstance(item, MissionItem):
                raise TypeError(f"mission: items: expected MissionItem, got {type(item).__name__}")

    def __len__(self) -> int:
        return len(self.items)

    @property
    def has_home_item(self) -> bool:
        """True for ArduPilot missions, whose seq 0 is the home position."""
        return self.autopilot is Autopilot.ARDUPILOT
