"""QGroundControl ``.plan`` files (JSON; QGroundControl, MAVSDK's plan import).

Layout written (keys sorted, as QGroundControl writes them)::

    {"fileType": "Plan", "version": 1, "groundStation": "gcsplan",
     "mission": {"version": 2, "firmwareType": 3 | 12, "vehicleType": MAV_TYPE,
                 "cruiseSpeed": m/s, "hoverSpeed": m/s,
                 "plannedHomePosition": [lat, lon, alt AMSL], "items": [SimpleItem, ...]},
     "geoFence": {"version": 2,
                  "polygons": [{"version": 1, "inclusion": bool, "polygon": [[lat, lon], ...]}, ...],
                  "circles": [{"version": 1, "inclusion": bool,
                               "circle": {"center": [lat, lon], "radius": m}}, ...],
                  "breachReturn": [lat, lon, alt above home]   (only if the fence has one)},
     "rallyPoints": {"version": 2, "points": [[lat, lon, alt above home], ...]}}

A SimpleItem is ``type`` "SimpleItem", ``autoContinue``, ``command``, ``doJumpId`` (its
1-based place in ``items``), ``frame``, ``params`` (the 7 MAVLink parameters, NaN as null,
lat/lon in degrees) and, for commands with a position, ``AltitudeMode`` / ``Altitude`` /
``AMSLAltAboveTerrain`` agreeing with the frame: mode 1 relative (frame 3), 2 AMSL (frame
0), 4 terrain frame (frame 10); ``Altitude`` is the item's altitude in its frame and
``AMSLAltAboveTerrain`` its altitude AMSL where the file alone determines it (null in the
terrain frame).  ``DO_JUMP``'s target (param 1) is a ``doJumpId`` in the file, a seq in the
mission, as QGroundControl has it.

Flavours: for ArduPilot, ``plannedHomePosition`` *is* the home item (seq 0), which is not
among ``items``; for PX4 it is the mission's home position.  ``geoFence`` and
``rallyPoints`` are always written (MAVSDK refuses a plan without them); they carry the
mission's :attr:`~gcsplan.mission.items.Mission.geofence` and
:attr:`~gcsplan.mission.items.Mission.rally_points` exactly (JSON numbers are written in
full).  ``vehicleType`` is the mission's ``vehicle_type`` (0, generic, if unknown).

What a plan does not record: ``current`` (reading marks ArduPilot's home item current, as
Mission Planner and gcsplan's builder do, and for PX4 the first item, as QGroundControl and
MAVSDK do), the home item's parameters (read back as :func:`~gcsplan.mission.items.home_item`),
the planned times, distances and notes.  A mission following those conventions reads back
equal to the one written.

The reader refuses a file it cannot read faithfully, naming the JSON path:
``m.plan: mission.items[3].frame: ...``.  An ``AltitudeMode`` that contradicts the frame is
an error (a terrain-frame item is never silently read as AMSL); ``AltitudeMode`` 3
("calculated above terrain", frame 0, AMSL in ``params[6]``) reads as an AMSL item with a
note.  In ``geoFence`` and ``rallyPoints`` every key is read or refused (an unknown key
would be lost): ``m.plan: geoFence.polygons[0]: needs at least 3 vertices, got 2``.
"""

from __future__ import annotations

import json
import math
import sys
from enum import IntEnum
from typing import Any

from ...errors import MissionFormatError
from ...geofence import (
    FenceCircle,
    FencePolygon,
    FenceReturnPoint,
    GeoFence,
    RallyPoint,
    latlon_problem,
)
from ...inputfiles import MAX_QUOTED_CHARS, quote_value
from ...scenario import Autopilot
from ..items import (
    MavAutopilot,
    MavFrame,
    MavType,
    Mission,
    MissionItem,
    canonical_frame,
    home_item,
    is_position_command,
)
from ._common import ALTITUDE_TOLERANCE_M, check_writable, item_problem

__all__ = ["AltitudeMode", "MavType", "dumps", "loads"]

GROUND_STATION = "gcsplan"
_DO_JUMP = 177


class AltitudeMode(IntEnum):
    """QGroundControl's ``AltitudeMode`` of a SimpleItem."""

    RELATIVE = 1
    AMSL = 2
    CALC_ABOVE_TERRAIN = 3
    TERRAIN_FRAME = 4


_MODE_OF_FRAME = {
    int(MavFrame.GLOBAL_RELATIVE_ALT): AltitudeMode.RELATIVE,
    int(MavFrame.GLOBAL): AltitudeMode.AMSL,
    int(MavFrame.GLOBAL_TERRAIN_ALT): AltitudeMode.TERRAIN_FRAME,
}
_FRAME_OF_MODE = {
    AltitudeMode.RELATIVE: int(MavFrame.GLOBAL_RELATIVE_ALT),
    AltitudeMode.AMSL: int(MavFrame.GLOBAL),
    AltitudeMode.CALC_ABOVE_TERRAIN: int(MavFrame.GLOBAL),
    AltitudeMode.TERRAIN_FRAME: int(MavFrame.GLOBAL_TERRAIN_ALT),
}
_MODE_LABEL = {
    AltitudeMode.RELATIVE: "relative",
    AltitudeMode.AMSL: "AMSL",
    AltitudeMode.CALC_ABOVE_TERRAIN: "calculated above terrain",
    AltitudeMode.TERRAIN_FRAME: "terrain frame",
}
_FRAME_LABEL = {0: "AMSL", 3: "relative", 10: "terrain"}
_FIRMWARE = {Autopilot.ARDUPILOT: MavAutopilot.ARDUPILOTMEGA, Autopilot.PX4: MavAutopilot.PX4}
_FLAVOUR = {int(v): k for k, v in _FIRMWARE.items()}


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else value


def _refuse(source: str, field: str, reason: str) -> MissionFormatError:
    return MissionFormatError(f"{source}: {field}: {reason}")


def _home_amsl(mission: Mission) -> float:
    """The home altitude AMSL: item 0's for ArduPilot (if in frame 0), else the mission's."""
    if mission.has_home_item:
        home = mission.items[0]
        if canonical_frame(home.frame) == MavFrame.GLOBAL:
            return home.z_m
    return mission.home_amsl_m


def _geofence_json(fence: GeoFence) -> dict[str, Any]:
    section: dict[str, Any] = {
        "version": 2,
        "polygons": [
            {"version": 1, "inclusion": p.inclusion, "polygon": [[lat, lon] for lat, lon in p.vertices_deg]} for p in fence.polygons
        ],
        "circles": [
            {"version": 1, "inclusion": c.inclusion, "circle": {"center": [c.lat_deg, c.lon_deg], "radius": c.radius_m}}
            for c in fence.circles
        ],
    }
    if fence.return_point is not None:
        rp = fence.return_point
        section["breachReturn"] = [rp.lat_deg, rp.lon_deg, rp.alt_m]
    return section


def dumps(mission: Mission, *, vehicle_type: int | None = None, source: str = "mission.plan") -> str:
    """The ``.plan`` JSON text of ``mission`` (4-space indented, ends in ``\\n``).

    ``vehicle_type`` is the plan's MAV_TYPE (1 fixed wing, 2 quadrotor, 22 VTOL, ...); None
    takes the mission's ``vehicle_type``, and 0 (generic) if that is unknown.  The mission's
    geofence and rally points are written in ``geoFence`` and ``rallyPoints``.  ``cruiseSpeed``
    is the mission's ``cruise_speed_m_s`` (null if unknown), ``hoverSpeed`` its
    ``hover_speed_m_s`` or, if that is NaN, its cruise speed.  Raises
    MissionFormatError for a mission that cannot be written faithfully: the structural
    checks of :func:`~gcsplan.mission.formats.check_writable`, and a home position (ArduPilot:
    item 0, its altitude AMSL; PX4: the mission's) that is needed for ``plannedHomePosition``.
    """
    if vehicle_type is None:
        vehicle_type = MavType.GENERIC if mission.vehicle_type is None else mission.vehicle_type
    if isinstance(vehicle_type, bool) or not isinstance(vehicle_type, int) or not 0 <= vehicle_type <= 255:
        raise ValueError(f"vehicle_type: expected a MAV_TYPE number 0..255, got {vehicle_type!r}")
    check_writable(mission, source)
    home_amsl = _home_amsl(mission)
    if mission.has_home_item:
        home = mission.items[0]
        home_lat, home_lon = home.lat_deg, home.lon_deg
        if not math.isfinite(home_amsl):
            raise _refuse(
                source, "mission.plannedHomePosition", f"needs item 0's altitude AMSL; item 0 is in frame {home.frame} and home_amsl_m is unknown"
            )
        body = mission.items[1:]
    else:
        home_lat, home_lon = mission.home_lat_deg, mission.home_lon_deg
        if not (math.isfinite(home_lat) and math.isfinite(home_lon) and math.isfinite(home_amsl)):
            raise _refuse(source, "mission.plannedHomePosition",
                          "needs the mission's home position (home_lat_deg, home_lon_deg, home_amsl_m), which is unknown")
        body = mission.items

    jump_id = {item.seq: k + 1 for k, item in enumerate(body)}
    items_json: list[dict[str, Any]] = []
    for k, item in enumerate(body):
        params = list(item.params)
        if item.command == _DO_JUMP:
            target = item.param1
            if not (math.isfinite(target) and target == int(target) and int(target) in jump_id):
                raise _refuse(source, f"item {item.seq}: param1", f"DO_JUMP target {target!r} is not an item of the plan")
            params[0] = jump_id[int(target)]
        entry: dict[str, Any] = {
            "type": "SimpleItem",
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": k + 1,
            "frame": canonical_frame(item.frame),
            "params": [_json_number(p) for p in params],
        }
        if is_position_command(item.command):
            frame = canonical_frame(item.frame)
            if frame == MavFrame.GLOBAL:
                amsl = item.z_m
            elif frame == MavFrame.GLOBAL_RELATIVE_ALT:
                amsl = home_amsl + item.z_m
            else:
                amsl = math.nan
            entry["AltitudeMode"] = int(_MODE_OF_FRAME[frame])
            entry["Altitude"] = item.z_m
            entry["AMSLAltAboveTerrain"] = _json_number(amsl)
        items_json.append(entry)

    plan = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": GROUND_STATION,
        "mission": {
            "version": 2,
            "firmwareType": int(_FIRMWARE[mission.autopilot]),
            "vehicleType": int(vehicle_type),
            "cruiseSpeed": _json_number(mission.cruise_speed_m_s),
            "hoverSpeed": _json_number(mission.cruise_speed_m_s if math.isnan(mission.hover_speed_m_s) else mission.hover_speed_m_s),
            "plannedHomePosition": [home_lat, home_lon, home_amsl],
            "items": items_json,
        },
        "geoFence": _geofence_json(mission.geofence),
        "rallyPoints": {"version": 2, "points": [[p.lat_deg, p.lon_deg, p.alt_m] for p in mission.rally_points]},
    }
    return json.dumps(plan, indent=4, sort_keys=True, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- reading


class _Reader:
    """Typed access to JSON values, raising ``SOURCE: PATH: reason``."""

    def __init__(self, source: str):
        self.source = source

    def error(self, path: str, reason: str) -> MissionFormatError:
        return _refuse(self.source, path, reason)

    def get(self, obj: dict, path: str, key: str, required: bool = True) -> Any:
        if key not in obj:
            if required:
                raise self.error(f"{path}.{key}" if path else key, "missing")
            return None
        return obj[key]

    def object(self, value: Any, path: str) -> dict:
        if not isinstance(value, dict):
            raise self.error(path, f"expected an object, got {_kind(value)}")
        return value

    def array(self, value: Any, path: str) -> list:
        if not isinstance(value, list):
            raise self.error(path, f"expected an array, got {_kind(value)}")
        return value

    def integer(self, value: Any, path: str) -> int:
        """An integer (``3`` or ``3.0``) of at most 20 digits."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected an integer, got {_show(value)}")
        if isinstance(value, float) and not value.is_integer():
            raise self.error(path, f"expected an integer, got {_show(value)}")
        if abs(value) >= 1e20:
            raise self.error(path, f"expected an integer of at most 20 digits, got {_show(value)}")
        return int(value)

    def number(self, value: Any, path: str) -> float:
        """A finite number; null is NaN (QGroundControl's convention).

        A number too large for a float (``1e400``, which JSON parses to infinity) is refused.
        """
        if value is None:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected a number or null, got {_show(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            shown = quote_value(value.text)[1:-1] if isinstance(value, _Overflow) else _show(value)
            raise self.error(path, f"{shown} is out of the range of a float")
        return number

    def version(self, obj: dict, path: str, expected: int) -> None:
        key = f"{path}.version" if path else "version"
        value = self.integer(self.get(obj, path, "version"), key)
        if value != expected:
            raise self.error(key, f"expected {expected}, got {value}")


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    return "an object"


def _show(value: Any) -> str:
    """``value`` in JSON notation for an error line, cut as :func:`gcsplan.inputfiles.quote_value` cuts."""
    try:
        text = json.dumps(value)
    except (ValueError, OverflowError):  # a float JSON cannot write, an int too long to print
        return quote_value(value)
    if len(text) <= MAX_QUOTED_CHARS:
        return text
    return f"{text[: MAX_QUOTED_CHARS - 3]}... ({len(text)} characters)"


def _read_item(r: _Reader, raw: Any, path: str) -> tuple[dict[str, Any], int | None, str | None]:
    """The MissionItem fields of a SimpleItem (without seq/current), its doJumpId, and a note."""
    obj = r.object(raw, path)
    kind = r.get(obj, path, "type")
    if kind == "ComplexItem":
        name = obj.get("complexItemType", "?")
        shown = name if isinstance(name, str) and len(name) <= 40 else _show(name)
        raise r.error(f"{path}.type", f"ComplexItem ({shown}) is not supported; save it as simple items first")
    if kind != "SimpleItem":
        raise r.error(f"{path}.type", f"expected \"SimpleItem\", got {_show(kind)}")
    auto = r.get(obj, path, "autoContinue")
    if not isinstance(auto, bool):
        raise r.error(f"{path}.autoContinue", f"expected true or false, got {_show(auto)}")
    command = r.integer(r.get(obj, path, "command"), f"{path}.command")
    frame_raw = r.integer(r.get(obj, path, "frame"), f"{path}.frame")
    frame = canonical_frame(frame_raw)
    params_raw = r.array(r.get(obj, path, "params"), f"{path}.params")
    if len(params_raw) != 7:
        raise r.error(f"{path}.params", f"expected 7 numbers, got {len(params_raw)}")
    params = [r.number(p, f"{path}.params[{i}]") for i, p in enumerate(params_raw)]
    jump = r.get(obj, path, "doJumpId", required=False)
    jump_id = None
    if jump is not None:
        jump_id = r.integer(jump, f"{path}.doJumpId")
        if jump_id <= 0:
            raise r.error(f"{path}.doJumpId", f"must be > 0, got {jump_id}")

    note = None
    alt_keys = [k for k in ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain") if k in obj]
    if alt_keys:
        missing = [k for k in ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain") if k not in obj]
        if missing:
            raise r.error(f"{path}.{missing[0]}", f"missing (required with {alt_keys[0]})")
        mode_value = r.integer(obj["AltitudeMode"], f"{path}.AltitudeMode")
        try:
            mode = AltitudeMode(mode_value)
        except ValueError:
            raise r.error(f"{path}.AltitudeMode", "expected 1 (relative), 2 (AMSL), 3 (calculated above terrain)"
                                                  f" or 4 (terrain frame), got {mode_value}") from None
        altitude = r.number(obj["Altitude"], f"{path}.Altitude")
        r.number(obj["AMSLAltAboveTerrain"], f"{path}.AMSLAltAboveTerrain")
        if _FRAME_OF_MODE[mode] != frame:
            frame_label = _FRAME_LABEL.get(frame)
            shown = f"{frame_raw} ({frame_label})" if frame_label else str(frame_raw)
            raise r.error(
                f"{path}.AltitudeMode",
                f"{int(mode)} ({_MODE_LABEL[mode]}) contradicts frame {shown}; refusing to guess which altitude is meant",
            )
        if mode is AltitudeMode.CALC_ABOVE_TERRAIN:
            note = f"{r.source}: {path}: AltitudeMode 3 (calculated above terrain) read as AMSL (frame 0), {params[6]!r} m from params[6]"
        elif not (math.isnan(altitude) and math.isnan(params[6])) and not abs(altitude - params[6]) <= ALTITUDE_TOLERANCE_M:
            raise r.error(f"{path}.Altitude", f"{altitude!r} differs from params[6] {params[6]!r}")

    fields = dict(
        frame=frame,
        command=command,
        autocontinue=int(auto),
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        lat_deg=params[4],
        lon_deg=params[5],
        z_m=params[6],
    )
    return fields, jump_id, note


def _key_path(path: str, key: str) -> str:
    """``path.key``, or ``path["key"]`` (cut) for a key that is not a short identifier."""
    if len(key) <= 40 and key.isidentifier() and key.isascii():
        return f"{path}.{key}"
    return f"{path}[{_show(key)}]"


def _only_keys(r: _Reader, obj: dict, path: str, known: tuple[str, ...]) -> None:
    for key in obj:
        if key not in known:
            raise r.error(_key_path(path, key), f"unknown key; expected only {', '.join(known)} (gcsplan would not carry it)")


def _position(r: _Reader, raw: Any, path: str, with_altitude: bool) -> tuple[float, ...]:
    """``[lat, lon]`` or ``[lat, lon, alt]``: degrees and metres, each a finite number in range."""
    shape = "[lat, lon, alt]" if with_altitude else "[lat, lon]"
    values = r.array(raw, path)
    if len(values) != (3 if with_altitude else 2):
        raise r.error(path, f"expected {shape}, got {len(values)} values")
    numbers = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise r.error(f"{path}[{i}]", f"expected a number, got {_show(v)}")
        numbers.append(r.number(v, f"{path}[{i}]"))
    problem = latlon_problem(numbers[0], numbers[1])
    if problem:
        index = 0 if problem[0] == "lat_deg" else 1
        raise r.error(f"{path}[{index}]", problem[1])
    if with_altitude and not math.isfinite(numbers[2]):
        raise r.error(f"{path}[2]", f"must be finite, got {numbers[2]!r}")
    return tuple(numbers)


def _inclusion(r: _Reader, obj: dict, path: str) -> bool:
    value = r.get(obj, path, "inclusion")
    if not isinstance(value, bool):
        raise r.error(f"{path}.inclusion", f"expected true or false, got {_show(value)}")
    return value


def _read_polygon(r: _Reader, raw: Any, path: str) -> FencePolygon:
    obj = r.object(raw, path)
    _only_keys(r, obj, path, ("version", "inclusion", "polygon"))
    r.version(obj, path, 1)
    inclusion = _inclusion(r, obj, path)
    vertices = r.array(r.get(obj, path, "polygon"), f"{path}.polygon")
    if len(vertices) < 3:
        raise r.error(path, f"needs at least 3 vertices, got {len(vertices)}")
    points = [_position(r, v, f"{path}.polygon[{k}]", with_altitude=False) for k, v in enumerate(vertices)]
    return FencePolygon(vertices_deg=tuple((lat, lon) for lat, lon in points), inclusion=inclusion)


def _read_circle(r: _Reader, raw: Any, path: str) -> FenceCircle:
    obj = r.object(raw, path)
    _only_keys(r, obj, path, ("version", "inclusion", "circle"))
    r.version(obj, path, 1)
    inclusion = _inclusion(r, obj, path)
    circle = r.object(r.get(obj, path, "circle"), f"{path}.circle")
    _only_keys(r, circle, f"{path}.circle", ("center", "radius"))
    lat, lon = _position(r, r.get(circle, f"{path}.circle", "center"), f"{path}.circle.center", with_altitude=False)
    radius = r.get(circle, f"{path}.circle", "radius")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not (abs(radius) < 1e300 and radius > 0):
        raise r.error(f"{path}.circle.radius", f"must be a number > 0 (metres), got {_show(radius)}")
    return FenceCircle(lat_deg=lat, lon_deg=lon, radius_m=float(radius), inclusion=inclusion)


def _read_geofence(r: _Reader, top: dict) -> GeoFence:
    fence = r.object(r.get(top, "", "geoFence"), "geoFence")
    r.version(fence, "geoFence", 2)
    _only_keys(r, fence, "geoFence", ("version", "polygons", "circles", "breachReturn"))
    polygons = r.array(fence.get("polygons", []), "geoFence.polygons")
    circles = r.array(fence.get("circles", []), "geoFence.circles")
    return_point = None
    if "breachReturn" in fence:
        lat, lon, alt = _position(r, fence["breachReturn"], "geoFence.breachReturn", with_altitude=True)
        return_point = FenceReturnPoint(lat_deg=lat, lon_deg=lon, alt_m=alt)
    return GeoFence(
        polygons=tuple(_read_polygon(r, p, f"geoFence.polygons[{k}]") for k, p in enumerate(polygons)),
        circles=tuple(_read_circle(r, c, f"geoFence.circles[{k}]") for k, c in enumerate(circles)),
        return_point=return_point,
    )


def _read_rally(r: _Reader, top: dict) -> tuple[RallyPoint, ...]:
    rally = r.object(r.get(top, "", "rallyPoints"), "rallyPoints")
    r.version(rally, "rallyPoints", 2)
    _only_keys(r, rally, "rallyPoints", ("version", "points"))
    points = r.array(rally.get("points", []), "rallyPoints.points")
    out = []
    for k, raw in enumerate(points):
        lat, lon, alt = _position(r, raw, f"rallyPoints.points[{k}]", with_altitude=True)
        out.append(RallyPoint(lat_deg=lat, lon_deg=lon, alt_m=alt))
    return tuple(out)


class _Overflow(float):
    """A JSON number too large for a float (``1e400``): infinity, remembering the text it was read from."""

    text: str


def _parse_float(text: str) -> float:
    value = float(text)
    if math.isinf(value):
        big = _Overflow(value)
        big.text = text
        return big
    return value


class _NotJson(ValueError):
    """``NaN``, ``Infinity`` or ``-Infinity`` in the text: Python's extension of JSON, not JSON."""


def _refuse_constant(name: str) -> Any:
    raise _NotJson(name)


def _parse_json(text: str, source: str) -> Any:
    """The JSON value of ``text`` (a leading byte-order mark skipped), or MissionFormatError naming the line."""
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_parse_float)
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"{source}:{exc.lineno}: json: {exc.msg} (column {exc.colno})") from None
    except _NotJson as exc:
        raise MissionFormatError(f"{source}: json: {exc} is not a JSON number (a .plan writes an unknown number as null)") from None
    except RecursionError:
        raise MissionFormatError(f"{source}: json: nested too deeply to be a .plan") from None
    except ValueError:  # the one other ValueError json raises: an integer longer than Python converts
        raise MissionFormatError(f"{source}: json: an integer of more than {sys.get_int_max_str_digits()} digits") from None


#: MissionItem field -> its place in a SimpleItem, for messages.
_ITEM_KEY = {"param1": "params[0]", "param2": "params[1]", "param3": "params[2]", "param4": "params[3]",
             "lat_deg": "params[4]", "lon_deg": "params[5]", "z_m": "params[6]", "autocontinue": "autoContinue"}
_HOME_KEY = {"lat_deg": "[0]", "lon_deg": "[1]", "z_m": "[2]"}


def loads(text: str, source: str = "mission.plan", *, writable: bool = False) -> Mission:
    """Read a ``.plan`` JSON text; ``source`` names it in errors.

    Raises MissionFormatError ``SOURCE:LINE: json: reason`` for text that is not JSON and
    ``SOURCE: PATH: reason`` (e.g. ``m.plan: mission.items[3].frame: expected an integer,
    got "x"``) for a plan that is not one gcsplan can read faithfully: among them numbers
    that are not finite (``NaN``/``Infinity``, which are not JSON, and ``1e400``, which a
    float cannot hold; null is the unknown number).  With ``writable``, an item no writer
    could write (see :func:`~gcsplan.mission.formats.check_writable`: a position out of range,
    a position command in a local frame...) is refused too, naming its JSON path
    (``m.plan: mission.items[3].params[4]: must be within [-90, 90] degrees, got 91.0``).
    """
    r = _Reader(source)
    top = _parse_json(text, source)
    top = r.object(top, "plan")
    file_type = r.get(top, "", "fileType")
    if file_type != "Plan":
        raise r.error("fileType", f"expected \"Plan\", got {_show(file_type)}")
    r.version(top, "", 1)
    ground_station = r.get(top, "", "groundStation", required=False)
    if ground_station is not None and not isinstance(ground_station, str):
        raise r.error("groundStation", f"expected a string, got {_show(ground_station)}")
    mission = r.object(r.get(top, "", "mission"), "mission")
    r.version(mission, "mission", 2)

    firmware = r.integer(r.get(mission, "mission", "firmwareType"), "mission.firmwareType")
    if firmware not in _FLAVOUR:
        raise r.error("mission.firmwareType", f"expected 3 (ArduPilot) or 12 (PX4), got {firmware}")
    flavour = _FLAVOUR[firmware]
    vehicle_type = r.integer(r.get(mission, "mission", "vehicleType"), "mission.vehicleType")
    if not 0 <= vehicle_type <= 255:
        raise r.error("mission.vehicleType", f"expected a MAV_TYPE number 0..255, got {vehicle_type}")
    cruise = r.number(r.get(mission, "mission", "cruiseSpeed"), "mission.cruiseSpeed")
    hover = r.number(r.get(mission, "mission", "hoverSpeed"), "mission.hoverSpeed")
    home_raw = r.array(r.get(mission, "mission", "plannedHomePosition"), "mission.plannedHomePosition")
    if len(home_raw) != 3:
        raise r.error("mission.plannedHomePosition", f"expected [lat, lon, alt], got {len(home_raw)} values")
    home_lat, home_lon, home_amsl = (r.number(v, f"mission.plannedHomePosition[{i}]") for i, v in enumerate(home_raw))
    raw_items = r.array(r.get(mission, "mission", "items"), "mission.items")

    offset = 1 if flavour is Autopilot.ARDUPILOT else 0
    notes: list[str] = []
    parsed = []
    seq_of_jump_id: dict[int, int] = {}
    for k, raw in enumerate(raw_items):
        path = f"mission.items[{k}]"
        fields, jump_id, note = _read_item(r, raw, path)
        if jump_id is not None:
            if jump_id in seq_of_jump_id:
                raise r.error(f"{path}.doJumpId", f"{jump_id} is also the doJumpId of an earlier item")
            seq_of_jump_id[jump_id] = k + offset
        if note:
            notes.append(note)
        parsed.append(fields)
    for k, fields in enumerate(parsed):
        if fields["command"] == _DO_JUMP:
            target = fields["param1"]
            if not (math.isfinite(target) and target.is_integer() and int(target) in seq_of_jump_id):
                raise r.error(f"mission.items[{k}].params[0]", f"DO_JUMP target doJumpId {target!r} is not in the plan")
            fields["param1"] = float(seq_of_jump_id[int(target)])

    items: list[MissionItem] = []
    if flavour is Autopilot.ARDUPILOT:
        for i, name in enumerate(("lat", "lon", "alt")):
            if not math.isfinite((home_lat, home_lon, home_amsl)[i]):
                raise r.error(f"mission.plannedHomePosition[{i}]", f"ArduPilot's home item needs a number ({name}), got null")
        items.append(home_item(lat_deg=home_lat, lon_deg=home_lon, amsl_m=home_amsl, current=1))
    for k, fields in enumerate(parsed):
        current = 1 if (k == 0 and flavour is Autopilot.PX4) else 0
        items.append(MissionItem(seq=k + offset, current=current, **fields))
    if writable:
        for index, item in enumerate(items):
            problem = item_problem(index, item)
            if problem is not None:
                field, reason = problem
                if index < offset:
                    raise r.error(f"mission.plannedHomePosition{_HOME_KEY.get(field, '')}", reason)
                raise r.error(f"mission.items[{index - offset}].{_ITEM_KEY.get(field, field)}", reason)
    geofence = _read_geofence(r, top)
    rally_points = _read_rally(r, top)
    result = Mission(
        items=tuple(items),
        autopilot=flavour,
        home_lat_deg=home_lat,
        home_lon_deg=home_lon,
        home_amsl_m=home_amsl,
        cruise_speed_m_s=cruise,
        notes=tuple(notes),
        vehicle_type=vehicle_type,
        hover_speed_m_s=math.nan if hover == cruise or (math.isnan(hover) and math.isnan(cruise)) else hover,
        geofence=geofence,
        rally_points=rally_points,
    )
    if writable:
        check_writable(result, source)
    return result
