"""What every mission writer checks before it produces a byte, and number formatting.

Writers refuse a mission they cannot store faithfully with a :class:`MissionFormatError`
naming the item and the value (``out.plan: item 3: lat_deg: must be within [-90, 90]
degrees, got 91.0``).  These are structural checks only; :func:`gcsplan.mission.validate.
validate_mission` judges whether a vehicle would accept and safely fly the mission.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import MissionFormatError
from ...geofence import describe_rally
from ...inputfiles import quote_value
from ..items import MavFrame, Mission, MissionItem, MissionType, canonical_frame

# Differences below these are representation noise (MISSION_ITEM_INT resolution, 1 mm).
LATLON_TOLERANCE_DEG = 0.5e-7
ALTITUDE_TOLERANCE_M = 1e-3

_GLOBAL_FRAMES = frozenset({int(MavFrame.GLOBAL), int(MavFrame.GLOBAL_RELATIVE_ALT), int(MavFrame.GLOBAL_TERRAIN_ALT)})


def format_number(value: float) -> str:
    """``value`` in the shortest positional notation that reads back to the same float.

    NaN is ``NaN`` (read by Python, Qt's ``toDouble`` and .NET alike); ``30.0`` stays ``30.0``.
    """
    if math.isnan(value):
        return "NaN"
    return np.format_float_positional(value, unique=True, trim="0")


def format_degrees(value: float) -> str:
    """Latitude or longitude with 10 decimals (1e-10 degree, well below MISSION_ITEM_INT's 1e-7)."""
    if math.isnan(value):
        return "NaN"
    return f"{value:.10f}"


def _refuse(source: str, seq: int | None, field: str, reason: str) -> MissionFormatError:
    where = f"{source}: item {seq}" if seq is not None else source
    return MissionFormatError(f"{where}: {field}: {reason}")


def item_problem(index: int, item: MissionItem) -> tuple[str, str] | None:
    """``(field, reason)`` of the first thing that keeps ``item``, at place ``index``, from being written; None if nothing.

    The structural checks of :func:`check_writable` for one item: ``seq == index``, mission
    type 0, ``current`` and ``autocontinue`` 0 or 1, frame and command >= 0, no infinite value,
    and for a position command a global frame, latitude/longitude in range and a finite altitude.
    """
    if item.seq != index:
        return "seq", f"expected {index} (items must be in seq order), got {quote_value(item.seq)}"
    if item.mission_type != int(MissionType.MISSION):
        return "mission_type", f"only mission items (0) can be written, got {quote_value(item.mission_type)}"
    for name in ("current", "autocontinue"):
        value = getattr(item, name)
        if value not in (0, 1):
            return name, f"must be 0 or 1, got {quote_value(value)}"
    if item.frame < 0:
        return "frame", f"must be >= 0, got {quote_value(item.frame)}"
    if item.command < 0:
        return "command", f"must be >= 0, got {quote_value(item.command)}"
    for name in ("param1", "param2", "param3", "param4", "lat_deg", "lon_deg", "z_m"):
        value = getattr(item, name)
        if math.isinf(value):
            return name, f"must be finite or NaN, got {value}"
    if item.has_position:
        frame = canonical_frame(item.frame)
        if frame not in _GLOBAL_FRAMES:
            return "frame", f"a position command needs MAV_FRAME 0, 3 or 10 (or 5, 6, 11), got {quote_value(item.frame)}"
        if not (-90.0 <= item.lat_deg <= 90.0):
            return "lat_deg", f"must be within [-90, 90] degrees, got {item.lat_deg}"
        if not (-180.0 <= item.lon_deg <= 180.0):
            return "lon_deg", f"must be within [-180, 180] degrees, got {item.lon_deg}"
        if not math.isfinite(item.z_m):
            return "z_m", f"must be finite, got {item.z_m}"
    return None


def _check_item(source: str, index: int, item: MissionItem) -> None:
    problem = item_problem(index, item)
    if problem is not None:
        raise _refuse(source, index, *problem)


def check_writable(mission: Mission, source: str) -> None:
    """Raise MissionFormatError unless ``mission`` can be written faithfully.

    Checks: items in seq order (``seq == index``), mission type 0, ``current`` and
    ``autocontinue`` 0 or 1, no infinite value (NaN parameters are allowed), and for
    position commands a global frame, latitude/longitude in range and a finite altitude.
    An ArduPilot mission needs its home item 0 (a position), and a home position given
    besides it must agree with it.
    """
    if mission.mission_type != int(MissionType.MISSION):
        raise _refuse(source, None, "mission_type", f"only missions (0) can be written, got {mission.mission_type}")
    for index, item in enumerate(mission.items):
        _check_item(source, index, item)
    if mission.has_home_item:
        if not mission.items:
            raise _refuse(source, None, "items", "an ArduPilot mission needs the home position as item 0")
        home = mission.items[0]
        if not home.has_position:
            raise _refuse(
                source, 0, "command", f"ArduPilot's item 0 is the home position and needs a position command, got {home.command}"
            )
        for name, item_value, tol in (
            ("home_lat_deg", home.lat_deg, LATLON_TOLERANCE_DEG),
            ("home_lon_deg", home.lon_deg, LATLON_TOLERANCE_DEG),
        ):
            value = getattr(mission, name)
            if math.isfinite(value) and abs(value - item_value) > tol:
                raise _refuse(source, None, name, f"{value!r} differs from item 0's {item_value!r} (ArduPilot's home is item 0)")
        if (
            canonical_frame(home.frame) == int(MavFrame.GLOBAL)
            and math.isfinite(mission.home_amsl_m)
            and abs(mission.home_amsl_m - home.z_m) > ALTITUDE_TOLERANCE_M
        ):
            raise _refuse(
                source, None, "home_amsl_m", f"{mission.home_amsl_m!r} differs from item 0's {home.z_m!r} m AMSL (ArduPilot's home is item 0)"
            )
    for name in ("home_lat_deg", "home_lon_deg", "home_amsl_m", "cruise_speed_m_s"):
        if math.isinf(getattr(mission, name)):
            raise _refuse(source, None, name, f"must be finite or NaN, got {getattr(mission, name)}")
    if not (math.isnan(mission.home_lat_deg) or -90.0 <= mission.home_lat_deg <= 90.0):
        raise _refuse(source, None, "home_lat_deg", f"must be within [-90, 90] degrees, got {mission.home_lat_deg}")
    if not (math.isnan(mission.home_lon_deg) or -180.0 <= mission.home_lon_deg <= 180.0):
        raise _refuse(source, None, "home_lon_deg", f"must be within [-180, 180] degrees, got {mission.home_lon_deg}")


def check_mission_only(mission: Mission, source: str, label: str) -> None:
    """Raise MissionFormatError if ``mission`` has a geofence or rally points, which a ``label`` file cannot hold.

    ``label`` names the format in the message (``.waypoints``): nothing is dropped silently.
    """
    if not mission.geofence.is_empty:
        raise MissionFormatError(
            f"{source}: geofence: a {label} file holds mission items only; the fence ({mission.geofence.describe()}) would be lost"
        )
    if mission.rally_points:
        raise MissionFormatError(
            f"{source}: rally_points: a {label} file holds mission items only; the {describe_rally(mission.rally_points)} would be lost"
        )
