"""Validation of any mission, generated or read from a file: every violation, with its item.

:func:`validate_mission` returns one :class:`Violation` per problem found (an empty tuple
for a clean mission); it never raises for a bad mission.  Checks without a scenario:

* items: ``seq`` duplicated, out of place or missing; ``mission_type``; ``current`` and
  ``autocontinue`` 0 or 1 and at most one current item (none is what a vehicle returns for a
  mission it is not running); more items than the capacity
  (700 ArduPilot, 500 PX4 unless the scenario says ``mission.max_items``);
* frames and commands the flavour does not accept: an unknown MAV_FRAME, a position command
  outside the global frames 0/3/10 (5/6/11), PX4's lack of the terrain frame and its frame 2
  for commands without a position (DO_CHANGE_SPEED, RTL, ...), commands the autopilot's
  mission parser rejects (ArduPilot ``AP_Mission::mavlink_int_to_mission_cmd``, PX4
  ``MavlinkMissionManager::parse_mavlink_mission_item``), ArduPilot's refusal of NaN
  parameters (``AP_Mission::sanity_check_params``), infinite parameters;
* positions: latitude/longitude NaN or out of range, non-finite altitude; ArduPilot's home
  item 0 and its agreement with the mission's home position;
* DO_CHANGE_SPEED: speed type 0..3 and speed > 0 (or -1 no change, -2 default); DO_JUMP
  to an existing item.

With a scenario (its vehicle, altitude policy and terrain) also: the flavour; speeds of
DO_CHANGE_SPEED outside ``[V1, V2]`` (climb/descent speeds above the vertical limits);
and along every *leg*, the straight line between consecutive waypoint or loiter items
(NAV_WAYPOINT, LOITER_*, SPLINE_WAYPOINT; legs ending at TAKEOFF or LAND and the flight
from home are not judged), sampled every ``leg_step_m`` metres of the local frame: height
above terrain below ``clearance_m`` or above ``ceiling_m``, and the climb or descent rate
the leg needs at the commanded speed above ``max_climb_m_s`` / ``max_descent_m_s``.

Altitudes along a leg: each item's altitude is converted to AMSL from its frame (0 AMSL,
3 home altitude + z, 10 terrain + z) and interpolated linearly; a leg between two
terrain-frame items follows the terrain at the interpolated height above it, as the
autopilot flies it (with its own terrain data, which may differ from the scenario's).
The home altitude is the mission's, else ArduPilot's item 0 (frame 0), else the
scenario's ``altitude.home_amsl_m``, else the terrain at the home position or at the
scenario's start.  The commanded speed of a leg is the last DO_CHANGE_SPEED (airspeed or
ground speed) before it, else the mission's cruise speed, else the vehicle's V2.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..scenario import Autopilot, Scenario
from .items import MavCmd, MavFrame, Mission, MissionItem, canonical_frame
from .takeoff import check_takeoff

__all__ = ["Violation", "validate_mission", "format_violations", "DEFAULT_CAPACITY"]

#: Items a vehicle stores when the scenario does not say (common boards).
DEFAULT_CAPACITY = {Autopilot.ARDUPILOT: 700, Autopilot.PX4: 500}

_FLAVOUR_LABEL = {Autopilot.ARDUPILOT: "ArduPilot", Autopilot.PX4: "PX4"}

# MAV_FRAME, common.xml (all values; 13-19 reserved).
_FRAME_NAMES = {
    0: "GLOBAL",
    1: "LOCAL_NED",
    2: "MISSION",
    3: "GLOBAL_RELATIVE_ALT",
    4: "LOCAL_ENU",
    5: "GLOBAL_INT",
    6: "GLOBAL_RELATIVE_ALT_INT",
    7: "LOCAL_OFFSET_NED",
    8: "BODY_NED",
    9: "BODY_OFFSET_NED",
    10: "GLOBAL_TERRAIN_ALT",
    11: "GLOBAL_TERRAIN_ALT_INT",
    12: "BODY_FRD",
    **{k: f"RESERVED_{k}" for k in range(13, 20)},
    20: "LOCAL_FRD",
    21: "LOCAL_FLU",
}

# MAV_CMD names of the commands the flavours accept in missions (common.xml, ardupilotmega.xml).
_COMMAND_NAMES = {
    16: "NAV_WAYPOINT",
    17: "NAV_LOITER_UNLIM",
    18: "NAV_LOITER_TURNS",
    19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH",
    21: "NAV_LAND",
    22: "NAV_TAKEOFF",
    30: "NAV_CONTINUE_AND_CHANGE_ALT",
    31: "NAV_LOITER_TO_ALT",
    80: "NAV_ROI",
    82: "NAV_SPLINE_WAYPOINT",
    83: "NAV_ALTITUDE_WAIT",
    84: "NAV_VTOL_TAKEOFF",
    85: "NAV_VTOL_LAND",
    92: "NAV_GUIDED_ENABLE",
    93: "NAV_DELAY",
    94: "NAV_PAYLOAD_PLACE",
    112: "CONDITION_DELAY",
    114: "CONDITION_DISTANCE",
    115: "CONDITION_YAW",
    176: "DO_SET_MODE",
    177: "DO_JUMP",
    178: "DO_CHANGE_SPEED",
    179: "DO_SET_HOME",
    181: "DO_SET_RELAY",
    182: "DO_REPEAT_RELAY",
    183: "DO_SET_SERVO",
    184: "DO_REPEAT_SERVO",
    187: "DO_SET_ACTUATOR",
    189: "DO_LAND_START",
    191: "DO_GO_AROUND",
    194: "DO_SET_REVERSE",
    195: "DO_SET_ROI_LOCATION",
    196: "DO_SET_ROI_WPNEXT_OFFSET",
    197: "DO_SET_ROI_NONE",
    200: "DO_CONTROL_VIDEO",
    201: "DO_SET_ROI",
    202: "DO_DIGICAM_CONFIGURE",
    203: "DO_DIGICAM_CONTROL",
    204: "DO_MOUNT_CONFIGURE",
    205: "DO_MOUNT_CONTROL",
    206: "DO_SET_CAM_TRIGG_DIST",
    207: "DO_FENCE_ENABLE",
    208: "DO_PARACHUTE",
    210: "DO_INVERTED_FLIGHT",
    211: "DO_GRIPPER",
    212: "DO_AUTOTUNE_ENABLE",
    213: "NAV_SET_YAW_SPEED",
    214: "DO_SET_CAM_TRIGG_INTERVAL",
    215: "DO_SET_RESUME_REPEAT_DIST",
    222: "DO_GUIDED_LIMITS",
    223: "DO_ENGINE_CONTROL",
    260: "OBLIQUE_SURVEY",
    400: "COMPONENT_ARM_DISARM",
    530: "SET_CAMERA_MODE",
    532: "SET_CAMERA_FOCUS",
    534: "SET_CAMERA_SOURCE",
    1000: "DO_GIMBAL_MANAGER_PITCHYAW",
    1001: "DO_GIMBAL_MANAGER_CONFIGURE",
    2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE",
    2003: "DO_TRIGGER_CONTROL",
    2500: "VIDEO_START_CAPTURE",
    2501: "VIDEO_STOP_CAPTURE",
    3000: "DO_VTOL_TRANSITION",
    4501: "CONDITION_GATE",
    42600: "DO_WINCH",
}

# ArduPilot: the commands AP_Mission::mavlink_int_to_mission_cmd converts (others: UNSUPPORTED).
_ARDUPILOT_COMMANDS = frozenset(
    {16, 17, 18, 19, 20, 21, 22, 30, 31, 82, 83, 84, 85, 92, 93, 94, 112, 114, 115, 176, 177, 178, 179, 181, 182,
     183, 184, 189, 191, 194, 201, 202, 203, 205, 206, 207, 208, 210, 211, 212, 213, 215, 222, 223, 3000, 42600}
)
# ArduPilot: commands whose listed parameters (1-based) may be NaN; all others must be numbers.
_ARDUPILOT_NAN_OK = {16: {4}, 21: {4}, 22: {4}, 84: {4}, 85: {3, 4}}

# PX4: commands parse_mavlink_mission_item accepts in a global frame (0/3, 5/6) ...
_PX4_GLOBAL_COMMANDS = frozenset({16, 17, 19, 21, 22, 31, 80, 84, 85, 195, 201, 4501})
# ... and in MAV_FRAME_MISSION (2).
_PX4_MISSION_COMMANDS = frozenset(
    {20, 80, 93, 112, 114, 177, 178, 179, 187, 189, 196, 197, 200, 201, 203, 204, 205, 206, 211, 212, 214, 260,
     400, 530, 532, 534, 1000, 1001, 2000, 2001, 2003, 2500, 2501, 3000, 42600}
)

_GLOBAL_FRAMES = frozenset({int(MavFrame.GLOBAL), int(MavFrame.GLOBAL_RELATIVE_ALT), int(MavFrame.GLOBAL_TERRAIN_ALT)})
# Items whose legs are judged for clearance, ceiling and gradient: cruise, not takeoff/landing.
_LEG_COMMANDS = frozenset({16, 17, 18, 19, 31, 82})
_DO_JUMP = 177
_SPEED_TYPES = {0: "airspeed", 1: "ground speed", 2: "climb", 3: "descent"}
_ALT_EPS_M = 1e-3
_RATE_EPS = 1e-9


@dataclass(frozen=True, slots=True, kw_only=True)
class Violation:
    """One problem of a mission.

    ``seq``: the item's place in the mission (its seq when the mission is in order), or None
    for the mission as a whole; ``field``: what is wrong (``frame``, ``lat_deg``,
    ``clearance``, ...); ``message``: why, with the values.
    """

    seq: int | None
    field: str
    message: str

    def __str__(self) -> str:
        where = f"item {self.seq}: " if self.seq is not None else ""
        return f"{where}{self.field}: {self.message}"


def format_violations(violations: Iterable[Violation], source: str) -> str:
    """One line per violation, ``SOURCE: item N: FIELD: MESSAGE`` (``SOURCE: FIELD: MESSAGE``
    for the mission as a whole), joined by newlines; empty for no violations."""
    return "\n".join(f"{source}: {v}" for v in violations)


def _frame_label(frame: int) -> str:
    name = _FRAME_NAMES.get(frame)
    return f"{frame} ({name})" if name else str(frame)


def _command_label(command: int) -> str:
    name = _COMMAND_NAMES.get(command)
    return f"{command} ({name})" if name else str(command)


def _g(value: float) -> str:
    return f"{value:g}"


# --------------------------------------------------------------------------- mission level


def _check_sequence(mission: Mission) -> list[Violation]:
    out = []
    first_with: dict[int, int] = {}
    for i, item in enumerate(mission.items):
        if item.seq in first_with:
            out.append(Violation(seq=i, field="seq", message=f"duplicate seq {item.seq} (item {first_with[item.seq]} has it too)"))
            continue
        first_with[item.seq] = i
        if item.seq != i:
            out.append(Violation(seq=i, field="seq", message=f"expected {i}, got {item.seq}"))
    missing = [s for s in range(len(mission.items)) if s not in first_with]
    if missing:
        shown = ", ".join(str(s) for s in missing[:10]) + (", ..." if len(missing) > 10 else "")
        label = "seq" if len(missing) == 1 else "seqs"
        out.append(Violation(seq=None, field="seq", message=f"missing {label} {shown}"))
    return out


def _check_mission(mission: Mission, scenario: Scenario | None) -> list[Violation]:
    out = []
    flavour = mission.autopilot
    if scenario is not None and scenario.mission.autopilot is not flavour:
        out.append(
            Violation(
                seq=None,
                field="autopilot",
                message=f"the mission is for {flavour.value}, the scenario's mission.autopilot is {scenario.mission.autopilot.value}",
            )
        )
    capacity = scenario.mission.max_items if scenario is not None else DEFAULT_CAPACITY[flavour]
    if len(mission.items) > capacity:
        origin = "scenario mission.max_items" if scenario is not None else f"{_FLAVOUR_LABEL[flavour]} default"
        out.append(Violation(seq=None, field="items", message=f"{len(mission.items)} items exceed the capacity of {capacity} ({origin})"))
    if mission.has_home_item and not mission.items:
        out.append(Violation(seq=None, field="items", message="an ArduPilot mission needs the home position as item 0"))
    # No current item is what a vehicle returns for a mission it is not running (ArduPilot: every
    # item 0); two or more cannot all be where the mission starts.
    current = [i for i, item in enumerate(mission.items) if item.current == 1]
    if len(current) > 1:
        shown = ", ".join(str(i) for i in current[:10]) + (", ..." if len(current) > 10 else "")
        out.append(Violation(seq=None, field="current", message=f"{len(current)} items are current (items {shown}); at most one may be"))
    out.extend(_check_sequence(mission))
    if mission.has_home_item and mission.items:
        out.extend(_check_home(mission))
    return out


def _check_home(mission: Mission) -> list[Violation]:
    home = mission.items[0]
    if home.command != MavCmd.NAV_WAYPOINT:
        return [
            Violation(
                seq=0,
                field="command",
                message=f"ArduPilot's item 0 is the home position and must be {_command_label(16)}, got {_command_label(home.command)}",
            )
        ]
    out = []
    if (math.isfinite(mission.home_lat_deg) and abs(mission.home_lat_deg - home.lat_deg) > 0.5e-7) or (
        math.isfinite(mission.home_lon_deg) and abs(mission.home_lon_deg - home.lon_deg) > 0.5e-7
    ):
        out.append(
            Violation(
                seq=0,
                field="home",
                message=f"item 0 at ({home.lat_deg:.7f}, {home.lon_deg:.7f}) differs from the mission's home"
                f" ({mission.home_lat_deg:.7f}, {mission.home_lon_deg:.7f})",
            )
        )
    if (
        canonical_frame(home.frame) == MavFrame.GLOBAL
        and math.isfinite(mission.home_amsl_m)
        and abs(mission.home_amsl_m - home.z_m) > _ALT_EPS_M
    ):
        out.append(
            Violation(
                seq=0,
                field="home",
                message=f"item 0 at {home.z_m:.3f} m AMSL differs from the mission's home altitude {mission.home_amsl_m:.3f} m AMSL",
            )
        )
    return out


# --------------------------------------------------------------------------- item level


def _check_frame_and_command(i: int, item: MissionItem, flavour: Autopilot) -> list[Violation]:
    frame, command = item.frame, item.command
    if frame not in _FRAME_NAMES:
        return [Violation(seq=i, field="frame", message=f"unknown MAV_FRAME {frame}")]
    canonical = canonical_frame(frame)
    label = _FLAVOUR_LABEL[flavour]
    if flavour is Autopilot.ARDUPILOT:
        if command not in _ARDUPILOT_COMMANDS:
            return [Violation(seq=i, field="command", message=f"MAV_CMD {_command_label(command)} is not supported by {label}")]
        if item.has_position and canonical not in _GLOBAL_FRAMES:
            return [
                Violation(
                    seq=i,
                    field="frame",
                    message=f"MAV_CMD {_command_label(command)} has a position and needs MAV_FRAME 0, 3 or 10, got {_frame_label(frame)}",
                )
            ]
        return []
    # PX4
    if command not in _PX4_GLOBAL_COMMANDS and command not in _PX4_MISSION_COMMANDS:
        return [Violation(seq=i, field="command", message=f"MAV_CMD {_command_label(command)} is not supported by {label}")]
    if canonical == MavFrame.GLOBAL_TERRAIN_ALT:
        return [Violation(seq=i, field="frame", message=f"{label} does not support MAV_FRAME {_frame_label(frame)}")]
    if canonical in (MavFrame.GLOBAL, MavFrame.GLOBAL_RELATIVE_ALT):
        if command not in _PX4_GLOBAL_COMMANDS:
            return [
                Violation(
                    seq=i,
                    field="frame",
                    message=f"{label} needs MAV_FRAME 2 (MISSION) for MAV_CMD {_command_label(command)}, got {_frame_label(frame)}",
                )
            ]
        return []
    if canonical == MavFrame.MISSION:
        if command not in _PX4_MISSION_COMMANDS:
            return [
                Violation(
                    seq=i,
                    field="frame",
                    message=f"{label} needs MAV_FRAME 0 or 3 for MAV_CMD {_command_label(command)}, got {_frame_label(frame)}",
                )
            ]
        return []
    return [Violation(seq=i, field="frame", message=f"{label} does not support MAV_FRAME {_frame_label(frame)}")]


def _check_params(i: int, item: MissionItem, flavour: Autopilot) -> list[Violation]:
    out = []
    nan_ok = _ARDUPILOT_NAN_OK.get(item.command, set())
    for k in (1, 2, 3, 4):
        value = getattr(item, f"param{k}")
        if math.isinf(value):
            out.append(Violation(seq=i, field=f"param{k}", message=f"must be finite or NaN, got {value}"))
        elif math.isnan(value) and flavour is Autopilot.ARDUPILOT and k not in nan_ok:
            out.append(
                Violation(seq=i, field=f"param{k}", message=f"ArduPilot rejects NaN in param{k} of MAV_CMD {_command_label(item.command)}")
            )
    return out


def _check_position(i: int, item: MissionItem) -> list[Violation]:
    out = []
    for name, limit in (("lat_deg", 90.0), ("lon_deg", 180.0)):
        value = getattr(item, name)
        if math.isnan(value):
            out.append(Violation(seq=i, field=name, message="not a number (NaN)"))
        elif not -limit <= value <= limit:
            out.append(Violation(seq=i, field=name, message=f"must be within [-{limit:g}, {limit:g}] degrees, got {value!r}"))
    if not math.isfinite(item.z_m):
        out.append(Violation(seq=i, field="z_m", message=f"must be finite, got {item.z_m}"))
    return out


def _check_speed(i: int, item: MissionItem, scenario: Scenario | None) -> list[Violation]:
    kind, speed = item.param1, item.param2
    if not (math.isfinite(kind) and kind in _SPEED_TYPES):
        return [
            Violation(
                seq=i, field="param1", message=f"speed type must be 0 (airspeed), 1 (ground speed), 2 (climb) or 3 (descent), got {kind!r}"
            )
        ]
    if speed in (-1.0, -2.0):
        return []
    if not (math.isfinite(speed) and speed > 0.0):
        return [Violation(seq=i, field="param2", message=f"speed must be > 0 m/s (or -1 no change, -2 default), got {speed!r}")]
    if scenario is None:
        return []
    v = scenario.vehicle
    if kind in (0, 1) and not v.speed_min_m_s <= speed <= v.speed_max_m_s:
        return [
            Violation(
                seq=i,
                field="param2",
                message=f"{_SPEED_TYPES[int(kind)]} {_g(speed)} m/s is outside the vehicle's [{_g(v.speed_min_m_s)}, {_g(v.speed_max_m_s)}] m/s",
            )
        ]
    if kind == 2 and speed > v.max_climb_m_s:
        return [Violation(seq=i, field="param2", message=f"climb speed {_g(speed)} m/s exceeds max_climb_m_s {_g(v.max_climb_m_s)}")]
    if kind == 3 and speed > v.max_descent_m_s:
        return [Violation(seq=i, field="param2", message=f"descent speed {_g(speed)} m/s exceeds max_descent_m_s {_g(v.max_descent_m_s)}")]
    return []


def _check_jump(i: int, item: MissionItem, n: int) -> list[Violation]:
    target = item.param1
    if not (math.isfinite(target) and target.is_integer() and 0 <= target < n):
        return [Violation(seq=i, field="param1", message=f"DO_JUMP target {target!r} is not an item of the mission (0..{n - 1})")]
    return []


def _check_item(i: int, item: MissionItem, mission: Mission, scenario: Scenario | None) -> list[Violation]:
    out = []
    if item.mission_type != mission.mission_type:
        out.append(Violation(seq=i, field="mission_type", message=f"expected {mission.mission_type}, got {item.mission_type}"))
    for name in ("current", "autocontinue"):
        value = getattr(item, name)
        if value not in (0, 1):
            out.append(Violation(seq=i, field=name, message=f"must be 0 or 1, got {value}"))
    is_home = mission.has_home_item and i == 0
    if not is_home:
        out.extend(_check_frame_and_command(i, item, mission.autopilot))
    out.extend(_check_params(i, item, mission.autopilot))
    if item.has_position:
        out.extend(_check_position(i, item))
    if item.command == MavCmd.DO_CHANGE_SPEED:
        out.extend(_check_speed(i, item, scenario))
    elif item.command == _DO_JUMP:
        out.extend(_check_jump(i, item, len(mission.items)))
    return out


# --------------------------------------------------------------------------- terrain


def _home_amsl(mission: Mission, scenario: Scenario) -> float:
    if math.isfinite(mission.home_amsl_m):
        return mission.home_amsl_m
    items = mission.items
    if mission.has_home_item and items and canonical_frame(items[0].frame) == MavFrame.GLOBAL and math.isfinite(items[0].z_m):
        return items[0].z_m
    if scenario.altitude.home_amsl_m is not None:
        return scenario.altitude.home_amsl_m
    candidates = []
    lat, lon = mission.home_lat_deg, mission.home_lon_deg
    if not (math.isfinite(lat) and math.isfinite(lon)) and mission.has_home_item and items:
        lat, lon = items[0].lat_deg, items[0].lon_deg
    if math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0:
        x, y = scenario.frame.geodetic_to_enu(lat, lon)
        if math.isfinite(float(x)) and math.isfinite(float(y)):
            candidates.append((float(x), float(y)))
    candidates.append(scenario.start_xy_m)
    for xy in candidates:
        p = np.asarray(xy, dtype=float)
        if bool(scenario.terrain.contains(p)):
            return float(scenario.terrain.height_m(p))
    return math.nan


def _speeds_before(mission: Mission, fallback_m_s: float) -> list[float]:
    """The commanded horizontal speed in force when each item is reached (m/s)."""
    out = []
    speed = fallback_m_s
    for item in mission.items:
        out.append(speed)
        if item.command == MavCmd.DO_CHANGE_SPEED and item.param1 in (0.0, 1.0):
            if math.isfinite(item.param2) and item.param2 > 0.0:
                speed = item.param2
            elif item.param2 == -2.0:
                speed = fallback_m_s
    return out


@dataclass(frozen=True, slots=True)
class _Point:
    index: int
    xy: tuple[float, float]
    frame: int
    z_m: float
    amsl_m: float
    ground_m: float


def _locate(mission: Mission, scenario: Scenario) -> tuple[list[_Point], list[Violation]]:
    """Every waypoint or loiter item with a usable position, in order, with its AMSL altitude."""
    home_amsl = _home_amsl(mission, scenario)
    out: list[_Point] = []
    violations = []
    home_warned = False
    for i, item in enumerate(mission.items):
        if item.command not in _LEG_COMMANDS or (mission.has_home_item and i == 0):
            continue
        frame = canonical_frame(item.frame)
        if frame not in _GLOBAL_FRAMES or _check_position(i, item):
            continue  # reported by the item checks
        x, y = scenario.frame.geodetic_to_enu(item.lat_deg, item.lon_deg)
        xy = np.array([float(x), float(y)])
        if not (np.isfinite(xy).all() and bool(scenario.terrain.contains(xy))):
            violations.append(
                Violation(seq=i, field="terrain", message=f"({item.lat_deg:.7f}, {item.lon_deg:.7f}) is outside the terrain data")
            )
            continue
        ground = float(scenario.terrain.height_m(xy))
        if frame == MavFrame.GLOBAL:
            amsl = item.z_m
        elif frame == MavFrame.GLOBAL_TERRAIN_ALT:
            amsl = ground + item.z_m
        else:
            if not math.isfinite(home_amsl):
                if not home_warned:
                    violations.append(
                        Violation(
                            seq=None,
                            field="home_amsl_m",
                            message="unknown (not in the mission or scenario, and the home is outside the terrain data);"
                            " relative altitudes cannot be checked",
                        )
                    )
                    home_warned = True
                continue
            amsl = home_amsl + item.z_m
        out.append(_Point(index=i, xy=(float(x), float(y)), frame=frame, z_m=item.z_m, amsl_m=amsl, ground_m=ground))
    return out, violations


def _where(s_m: float, length_m: float) -> str:
    return f"at {s_m:.0f} m of {length_m:.0f} m"


def _check_leg(a: _Point, b: _Point, scenario: Scenario, step_m: float, speed_m_s: float) -> list[Violation]:
    terrain = scenario.terrain
    clearance_m, ceiling_m = scenario.altitude.clearance_m, scenario.altitude.ceiling_m
    leg = f"leg from item {a.index} to item {b.index}"
    dx, dy = b.xy[0] - a.xy[0], b.xy[1] - a.xy[1]
    length = math.hypot(dx, dy)
    n = max(2, math.ceil(length / step_m) + 1)
    s = np.linspace(0.0, 1.0, n)
    pts = np.vstack([a.xy[0] + s * dx, a.xy[1] + s * dy])
    inside = terrain.contains(pts)
    if not inside.all():
        return [Violation(seq=b.index, field="terrain", message=f"{leg} leaves the terrain data")]
    ground = terrain.height_m(pts)
    if a.frame == MavFrame.GLOBAL_TERRAIN_ALT and b.frame == MavFrame.GLOBAL_TERRAIN_ALT:
        height = a.z_m + s * (b.z_m - a.z_m)
    else:
        height = a.amsl_m + s * (b.amsl_m - a.amsl_m) - ground
    out = []
    k = int(np.argmin(height))
    low = float(height[k])
    if low < clearance_m - _ALT_EPS_M:
        where = _where(float(s[k]) * length, length)
        if low >= 0.0:
            msg = f"{leg} is {low:.1f} m above the terrain {where}, less than clearance_m {_g(clearance_m)}"
        else:
            msg = f"{leg} is {-low:.1f} m below the terrain {where} (clearance_m {_g(clearance_m)})"
        out.append(Violation(seq=b.index, field="clearance", message=msg))
    k = int(np.argmax(height))
    high = float(height[k])
    if high > ceiling_m + _ALT_EPS_M:
        where = _where(float(s[k]) * length, length)
        out.append(
            Violation(seq=b.index, field="ceiling", message=f"{leg} is {high:.1f} m above the terrain {where}, above ceiling_m {_g(ceiling_m)}")
        )
    if length > 0.0:
        dz = b.amsl_m - a.amsl_m
        rate = dz * speed_m_s / length
        v = scenario.vehicle
        if rate > v.max_climb_m_s * (1.0 + _RATE_EPS):
            out.append(
                Violation(
                    seq=b.index,
                    field="climb",
                    message=f"{leg} climbs {dz:.1f} m over {length:.0f} m: {rate:.2f} m/s at {_g(speed_m_s)} m/s,"
                    f" above max_climb_m_s {_g(v.max_climb_m_s)}",
                )
            )
        elif -rate > v.max_descent_m_s * (1.0 + _RATE_EPS):
            out.append(
                Violation(
                    seq=b.index,
                    field="descent",
                    message=f"{leg} descends {-dz:.1f} m over {length:.0f} m: {-rate:.2f} m/s at {_g(speed_m_s)} m/s,"
                    f" above max_descent_m_s {_g(v.max_descent_m_s)}",
                )
            )
    return out


def _check_lone_point(p: _Point, scenario: Scenario) -> list[Violation]:
    clearance_m, ceiling_m = scenario.altitude.clearance_m, scenario.altitude.ceiling_m
    height = p.amsl_m - p.ground_m
    if height < clearance_m - _ALT_EPS_M:
        if height >= 0.0:
            msg = f"{height:.1f} m above the terrain, less than clearance_m {_g(clearance_m)}"
        else:
            msg = f"{-height:.1f} m below the terrain (clearance_m {_g(clearance_m)})"
        return [Violation(seq=p.index, field="clearance", message=msg)]
    if height > ceiling_m + _ALT_EPS_M:
        return [Violation(seq=p.index, field="ceiling", message=f"{height:.1f} m above the terrain, above ceiling_m {_g(ceiling_m)}")]
    return []


def _interrupted(mission: Mission, a: int, b: int) -> bool:
    """True if a position command that is not a leg command (TAKEOFF, LAND, ...) lies between items a and b."""
    return any(item.has_position and item.command not in _LEG_COMMANDS for item in mission.items[a + 1 : b])


def _check_takeoff(mission: Mission, scenario: Scenario) -> list[Violation]:
    """The home and the first NAV_TAKEOFF's climb-out over the terrain (:mod:`gcsplan.mission.takeoff`)."""
    lat, lon = mission.home_lat_deg, mission.home_lon_deg
    items = mission.items
    if not (math.isfinite(lat) and math.isfinite(lon)) and mission.has_home_item and items:
        lat, lon = items[0].lat_deg, items[0].lon_deg
    home_amsl = _home_amsl(mission, scenario)
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0
            and math.isfinite(home_amsl)):
        return []
    x, y = scenario.frame.geodetic_to_enu(lat, lon)
    home = np.array([float(x), float(y)])
    if not (np.isfinite(home).all() and bool(scenario.terrain.contains(home))):
        return []
    ground = float(scenario.terrain.height_m(home))
    takeoff = next((i for i, item in enumerate(items) if item.command == 22), None)
    alt = None
    if takeoff is not None and math.isfinite(items[takeoff].z_m):
        frame = canonical_frame(items[takeoff].frame)
        z = items[takeoff].z_m
        above_home: dict[int, float] = {MavFrame.GLOBAL: z - home_amsl, MavFrame.GLOBAL_TERRAIN_ALT: ground + z - home_amsl}
        alt = above_home.get(frame, z)
    speed = scenario.vehicle.speed_min_m_s
    gradient = scenario.vehicle.max_climb_m_s / speed
    plane = scenario.vehicle.kind.takes_off_like_a_plane  # a multirotor climbs vertically
    check = check_takeoff(scenario.terrain, home, home_amsl_m=home_amsl,
                          takeoff_alt_m=alt if alt is not None and alt > 0.0 else 1.0,
                          climb_gradient=gradient if plane and alt is not None and alt > 0.0 else None)
    out = []
    if not check.home_ok:
        out.append(Violation(seq=0 if mission.has_home_item else None, field="home_amsl_m", message=check.home_reason))
    elif alt is not None and alt <= 0.0:
        out.append(Violation(seq=takeoff, field="takeoff", message=f"takes off to {alt:.1f} m above home, not above it"))
    elif not check.climb_ok:
        hx, hy = check.worst_xy_m
        wlat, wlon = (float(v) for v in scenario.frame.enu_to_geodetic(hx, hy))
        out.append(Violation(seq=takeoff, field="takeoff",
                             message=check.climb_reason(f"({wlat:.7f}, {wlon:.7f})", gradient, speed)))
    return out


def _check_terrain(mission: Mission, scenario: Scenario, step_m: float) -> list[Violation]:
    points, out = _locate(mission, scenario)
    out.extend(_check_takeoff(mission, scenario))
    cruise_m_s = mission.cruise_speed_m_s
    fallback = cruise_m_s if math.isfinite(cruise_m_s) and cruise_m_s > 0 else scenario.vehicle.speed_max_m_s
    speeds = _speeds_before(mission, fallback)
    on_leg: set[int] = set()
    for a, b in itertools.pairwise(points):
        if not _interrupted(mission, a.index, b.index):
            out.extend(_check_leg(a, b, scenario, step_m, speeds[b.index]))
            on_leg.update((a.index, b.index))
    for p in points:
        if p.index not in on_leg:
            out.extend(_check_lone_point(p, scenario))
    return out


# --------------------------------------------------------------------------- entry


def validate_mission(mission: Mission, scenario: Scenario | None = None, *, leg_step_m: float = 2.0) -> tuple[Violation, ...]:
    """Every violation of ``mission`` (see the module docstring), in item order.

    ``scenario`` adds the vehicle's speed and climb limits, the altitude policy and the
    terrain; ``leg_step_m`` is the sampling step along legs in metres (> 0).  Violations of
    the mission as a whole come first (``seq`` None), then each item's in order.
    """
    if not isinstance(mission, Mission):
        raise TypeError(f"mission: expected a Mission, got {type(mission).__name__}")
    if not (math.isfinite(leg_step_m) and leg_step_m > 0.0):
        raise ValueError(f"leg_step_m: must be > 0, got {leg_step_m}")
    found = _check_mission(mission, scenario)
    for i, item in enumerate(mission.items):
        found.extend(_check_item(i, item, mission, scenario))
    if scenario is not None:
        found.extend(_check_terrain(mission, scenario, leg_step_m))
    found.sort(key=lambda v: -1 if v.seq is None else v.seq)  # stable: checks keep their order
    return tuple(found)
