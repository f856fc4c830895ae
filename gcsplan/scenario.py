"""Scenario files: the TOML description of a planning problem, validated key by key.

A scenario names the local frame, the route, the threats, the vehicle, the
terrain, the altitude policy and the mission options (the README documents every
key).  :func:`load_scenario` reads a file and :func:`parse_scenario` a TOML text;
both return a :class:`Scenario` whose lengths are all metres in the local frame
(x east, y north), whatever the file's ``units``.  Every problem is reported as
one :class:`~gcsplan.errors.ScenarioError` line ``FILE: KEY: reason``, unknown
keys included, so that typos are caught.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
from pyproj import CRS
from pyproj.exceptions import CRSError

from . import demfiles
from .errors import GcsplanError, ScenarioError
from .geo import LocalFrame
from .geofence import FenceCircle, FencePolygon, FenceReturnPoint, GeoFence, RallyPoint
from .inputfiles import quote_value, read_input_bytes
from .terrain import (
    DelaunayTerrain,
    FlatTerrain,
    GridTerrain,
    Terrain,
    planning_window_m,
    seed_terrain,
)
from .threats import (
    GaussianThreat,
    ModifiedRationalThreat,
    RationalSmoothThreat,
    RationalThreat,
    Source,
    Threat,
    ThreatField,
    ThreatModel,
    coefficient_overflow,
    max_field_rate_per_s,
    peak_parameter,
    peak_rate_per_s,
)

if TYPE_CHECKING:
    from .site_threat import RangeLaw, SiteThreat

__all__ = [
    "AltitudeFrame",
    "Autopilot",
    "EndAction",
    "VehicleType",
    "Vehicle",
    "AltitudePolicy",
    "MissionOptions",
    "Scenario",
    "load_scenario",
    "parse_scenario",
]


class AltitudeFrame(StrEnum):
    """The altitude reference of mission items: AMSL, relative to home, or above terrain."""

    AMSL = "amsl"
    RELATIVE = "relative"
    TERRAIN = "terrain"


class Autopilot(StrEnum):
    """The autopilot flavour a mission is written for."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"


class EndAction(StrEnum):
    """What the vehicle does after the last waypoint."""

    LAND = "land"
    RTL = "rtl"
    LOITER = "loiter"


class VehicleType(StrEnum):
    """The kind of vehicle (``vehicle.type``): it sets a ``.plan``'s ``vehicleType`` and the takeoff."""

    FIXED_WING = "fixed_wing"
    MULTIROTOR = "multirotor"
    VTOL = "vtol"

    @property
    def mav_type(self) -> int:
        """The MAV_TYPE number: 1 fixed wing, 2 quadrotor, 22 VTOL with separate lift and cruise rotors."""
        return {"fixed_wing": 1, "multirotor": 2, "vtol": 22}[self.value]

    @property
    def takes_off_like_a_plane(self) -> bool:
        """True for fixed wing and VTOL: NAV_TAKEOFF climbs out at a pitch (its param1)."""
        return self is not VehicleType.MULTIROTOR


#: NAV_TAKEOFF's param1 for planes, degrees: the minimum pitch ArduPlane holds on the climb-out.
#: 15 is a common choice for small planes; tune it per airframe with ``mission.takeoff_pitch_deg``.
DEFAULT_TAKEOFF_PITCH_DEG = 15.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Vehicle:
    """Admissible cruise speeds (m/s), flight times (s), vertical rates (m/s) and bank limit (degrees or None).

    ``kind``: fixed wing (the default), multirotor or VTOL (:class:`VehicleType`).
    """

    speed_min_m_s: float
    speed_max_m_s: float
    flight_time_min_s: float = 0.0
    flight_time_max_s: float = math.inf
    max_climb_m_s: float = 5.0
    max_descent_m_s: float = 3.0
    max_bank_deg: float | None = None
    kind: VehicleType = VehicleType.FIXED_WING

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", VehicleType(self.kind))
        if not 0.0 < self.speed_min_m_s <= self.speed_max_m_s < math.inf:
            raise ValueError(f"speed_m_s: need 0 < V1 <= V2 < inf, got [{self.speed_min_m_s}, {self.speed_max_m_s}]")
        if not 0.0 <= self.flight_time_min_s <= self.flight_time_max_s:
            raise ValueError(
                f"flight_time_s: need 0 <= T1 <= T2, got [{self.flight_time_min_s}, {self.flight_time_max_s}]"
            )
        for name in ("max_climb_m_s", "max_descent_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be > 0, got {value}")
        if self.max_bank_deg is not None and not 0.0 < self.max_bank_deg < 90.0:
            raise ValueError(f"max_bank_deg: must be > 0 and < 90 degrees, got {self.max_bank_deg}")


@dataclass(frozen=True, slots=True, kw_only=True)
class AltitudePolicy:
    """Heights above terrain (metres) the trajectory keeps, and the mission's altitude frame.

    ``home_amsl_m`` is the home altitude (metres AMSL) used by the relative frame;
    ``None`` means the terrain height at the start.
    """

    clearance_m: float = 50.0
    ceiling_m: float = 300.0
    frame: AltitudeFrame = AltitudeFrame.RELATIVE
    home_amsl_m: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.clearance_m) and self.clearance_m >= 0.0):
            raise ValueError(f"clearance_m: must be >= 0, got {self.clearance_m}")
        if not (math.isfinite(self.ceiling_m) and self.ceiling_m > self.clearance_m):
            raise ValueError(f"ceiling_m: must be > clearance_m ({self.clearance_m}), got {self.ceiling_m}")
        object.__setattr__(self, "frame", AltitudeFrame(self.frame))


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionOptions:
    """How the trajectory becomes mission items: flavour, tolerance (m), capacity, takeoff (m), end.

    ``takeoff_pitch_deg``: NAV_TAKEOFF's param1, the minimum climb-out pitch of a plane
    (degrees; ArduPlane uses it, copters ignore it; 0 for a multirotor scenario).
    """

    autopilot: Autopilot = Autopilot.ARDUPILOT
    tolerance_m: float = 10.0
    max_items: int = 700
    takeoff_alt_m: float = 30.0
    end: EndAction = EndAction.RTL
    takeoff_pitch_deg: float = DEFAULT_TAKEOFF_PITCH_DEG

    def __post_init__(self) -> None:
        object.__setattr__(self, "autopilot", Autopilot(self.autopilot))
        object.__setattr__(self, "end", EndAction(self.end))
        if not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0.0):
            raise ValueError(f"tolerance_m: must be > 0, got {self.tolerance_m}")
        if self.max_items < 2:
            raise ValueError(f"max_items: must be >= 2, got {self.max_items}")
        if not (math.isfinite(self.takeoff_alt_m) and self.takeoff_alt_m > 0.0):
            raise ValueError(f"takeoff_alt_m: must be > 0, got {self.takeoff_alt_m}")
        if not 0.0 <= self.takeoff_pitch_deg < 90.0:
            raise ValueError(f"takeoff_pitch_deg: must be >= 0 and < 90 degrees, got {self.takeoff_pitch_deg}")

    @property
    def minimum_items(self) -> int:
        """The fewest items a mission with these options has, whatever the tolerance.

        Home (ArduPilot only), NAV_TAKEOFF, DO_CHANGE_SPEED, a waypoint at the start and one at
        the goal, and the end action: 6 for ArduPilot, 5 for PX4.
        """
        return minimum_mission_items(self.autopilot)


def minimum_mission_items(autopilot: Autopilot | str) -> int:
    """:attr:`MissionOptions.minimum_items` for ``autopilot``."""
    home = 1 if Autopilot(autopilot) is Autopilot.ARDUPILOT else 0
    return home + 1 + 1 + 2 + 1


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Scenario:
    """A validated planning problem, every length in metres of the local frame.

    ``unit_m`` is the file's length unit in metres (kept for reports);
    ``area_m`` is the optional planning area ``(x_min, x_max, y_min, y_max)``;
    ``max_length_m`` an optional upper bound on the path length (range, fuel);
    ``geofence`` and ``rally_points`` go with the mission (WGS84 degrees; empty: none).
    """

    name: str
    source: str
    frame: LocalFrame
    unit_m: float
    start_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]
    threats: ThreatField
    terrain: Terrain
    vehicle: Vehicle
    altitude: AltitudePolicy
    mission: MissionOptions
    area_m: tuple[float, float, float, float] | None = None
    max_length_m: float | None = None
    geofence: GeoFence = GeoFence()  # noqa: RUF009 - frozen, so one shared empty fence is safe
    rally_points: tuple[RallyPoint, ...] = ()

    @property
    def straight_distance_m(self) -> float:
        """Distance |AB| between start and goal, metres."""
        return math.hypot(self.goal_xy_m[0] - self.start_xy_m[0], self.goal_xy_m[1] - self.start_xy_m[1])


# --------------------------------------------------------------------------- parsing helpers


def _fmt(value: Any) -> str:
    """A value for an error line: numbers as they print, strings, arrays and tables quoted and cut."""
    if isinstance(value, (bool, int, float)):
        text = str(value).lower() if isinstance(value, bool) else str(value)
        return text if len(text) <= 60 else quote_value(value)
    return quote_value(value)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,60}")


def _key_name(name: str) -> str:
    """A key as it appears in an error line: bare keys as written, others quoted and cut (one line)."""
    return name if _BARE_KEY.fullmatch(name) else quote_value(name)


_POINT_KEYS = ("x", "y", "lat", "lon")
_ALL_THREAT_PARAMS = ("alpha", "beta", "gamma", "v", "m", "n", "a", "b", "c", "d")
#: The keys of a ``model = "site"`` threat besides ``at`` and its law's parameters (``r0`` is the radar law's).
_SITE_KEYS = ("law", "sensor_height_m", "target_height_m", "max_range", "softening", "grid_step")

#: The keys each table may hold, by its path with array indices dropped (``threats[]``).  A key
#: outside these is reported before anything else of the table (a typo would otherwise surface
#: as the correct key "missing").  The README documents every key.
_KNOWN_KEYS: dict[str, tuple[str, ...]] = {
    "": ("name", "frame", "route", "threats", "vehicle", "terrain", "altitude", "mission", "geofence",
         "rally_points"),
    "frame": ("origin", "units"),
    "frame.origin": ("lat", "lon"),
    "route": ("start", "goal", "max_length", "area"),
    "route.start": _POINT_KEYS,
    "route.goal": _POINT_KEYS,
    "route.area": ("x_min", "x_max", "y_min", "y_max"),
    "threats[]": ("model", "at", "min_distance", *_ALL_THREAT_PARAMS, "r0", *_SITE_KEYS),
    "threats[].at": _POINT_KEYS,
    "vehicle": ("speed_m_s", "flight_time_s", "max_climb_m_s", "max_descent_m_s", "max_bank_deg", "type"),
    "terrain": ("source", "method", "elevation_m", "crs", "fill_voids", "window_margin_m"),
    "altitude": ("clearance_m", "ceiling_m", "frame", "home_amsl_m"),
    "mission": ("autopilot", "tolerance_m", "max_items", "takeoff_alt_m", "end", "takeoff_pitch_deg"),
    "geofence": ("polygons", "circles", "return_point"),
    "geofence.polygons[]": ("points", "inclusion"),
    "geofence.polygons[].points[]": _POINT_KEYS,
    "geofence.circles[]": ("center", "radius", "inclusion"),
    "geofence.circles[].center": _POINT_KEYS,
    "geofence.return_point": ("at", "alt_m"),
    "geofence.return_point.at": _POINT_KEYS,
    "rally_points[]": ("at", "alt_m"),
    "rally_points[].at": _POINT_KEYS,
}


class _Table:
    """One TOML table being read: tracks its key path and which keys were used.

    Keys the table may not hold (:data:`_KNOWN_KEYS`) are refused as soon as it is opened,
    with the closest known key as a suggestion.
    """

    def __init__(self, source: str, path: str, data: Any):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise self.error_at(path, f"must be a table, got {_type_name(data)}")
        self.data = data
        self.used: set[str] = set()
        self.known = _KNOWN_KEYS.get(re.sub(r"\[\d+\]", "[]", path))
        if self.known is not None:
            for k in data:
                if k not in self.known:
                    raise self.unknown(k, self.known)

    def key(self, name: str) -> str:
        name = _key_name(name)
        return f"{self.path}.{name}" if self.path else name

    def unknown(self, name: str, known: tuple[str, ...]) -> ScenarioError:
        """The error for the unknown key ``name``, naming the closest of ``known`` if one is close."""
        close: list[str] = []
        if 0 < len(name) <= 100:
            # A key cut short (alt for alt_m, max_climb for max_climb_m_s) before difflib's nearest.
            close = [k for k in known if k.startswith(name) and len(name) >= 2]
            close = close or difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        if close:
            hint = f"; did you mean {self.key(close[0])}?"
        elif known is _POINT_KEYS:
            hint = "; a point is { x = ..., y = ... } or { lat = ..., lon = ... }"
        else:
            hint = ""
        return self.error(name, f"unknown key{hint}")

    def error_at(self, key: str, reason: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {reason}")

    def error(self, name: str, reason: str) -> ScenarioError:
        return self.error_at(self.key(name), reason)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ..., required: bool = False) -> Any:
        if name not in self.data:
            if required or default is ...:
                raise self.error(name, "missing")
            return default
        self.used.add(name)
        return self.data[name]

    @overload
    def table(self, name: str, required: Literal[True]) -> _Table: ...
    @overload
    def table(self, name: str, required: bool = False) -> _Table | None: ...

    def table(self, name: str, required: bool = False) -> _Table | None:
        """The sub-table ``name``: ``None`` when it is absent, unless ``required`` (then "missing")."""
        if name not in self.data:
            if required:
                raise self.error(name, "missing")
            return None
        return _Table(self.source, self.key(name), self.raw(name))

    def number(self, name: str, default: Any = ..., *, check: Callable[[float], str | None] | None = None) -> float:
        value = self.raw(name, default)
        return self._number(self.key(name), value, check)

    def _number(self, key: str, value: Any, check: Callable[[float], str | None] | None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error_at(key, f"must be a number, got {_fmt(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond a double
            raise self.error_at(key, f"must be a finite number, got {_fmt(value)}") from None
        if math.isnan(value):
            raise self.error_at(key, "must be a number, got nan")
        if check is not None:
            reason = check(value)
            if reason:
                raise self.error_at(key, f"{reason}, got {_fmt(value)}")
        return value

    def integer(self, name: str, default: Any = ..., *, minimum: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {_fmt(value)}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {_fmt(value)}")
        return value

    def string(self, name: str, default: Any = ..., *, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {_fmt(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(repr(c) for c in choices)}, got {_fmt(value)}")
        return value

    def pair(self, name: str, default: Any = ..., *, check: Callable[[float], str | None] | None = None) -> tuple[float, float]:
        value = self.raw(name, default)
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.error(name, f"must be a list of two numbers, got {_fmt(value)}")
        lo = self._number(f"{self.key(name)}[0]", value[0], check)
        hi = self._number(f"{self.key(name)}[1]", value[1], check)
        if lo > hi:
            raise self.error(name, f"first value must not exceed the second, got [{_fmt(lo)}, {_fmt(hi)}]")
        return lo, hi

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            raise self.unknown(unknown[0], tuple(sorted(self.used)))


def _type_name(value: Any) -> str:
    """The TOML name of a value's type, for "must be a table, got ..." lines."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {_fmt(value)}"
    if isinstance(value, str):
        return f"the string {_fmt(value)}"
    if isinstance(value, list):
        return "an array"
    return type(value).__name__


def _positive(v: float) -> str | None:
    return None if math.isfinite(v) and v > 0.0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if math.isfinite(v) and v >= 0.0 else "must be >= 0"


def _finite(v: float) -> str | None:
    return None if math.isfinite(v) else "must be finite"


def _bank_angle(v: float) -> str | None:
    return None if 0.0 < v < 90.0 else "must be > 0 and < 90 degrees"


def _non_negative_or_inf(v: float) -> str | None:
    return None if v >= 0.0 else "must be >= 0"


_UNITS = {"m": 1.0, "km": 1000.0}

#: The range of ``frame.units`` (metres per unit): threat widths are given per unit squared, so
#: the unit's square must be a normal double, sqrt(2.2e-308) .. sqrt(1.8e308) m.
_UNIT_RANGE_M = (math.sqrt(float(np.finfo(float).tiny)), math.sqrt(float(np.finfo(float).max)))


def _unit_length(v: float) -> str | None:
    lo, hi = _UNIT_RANGE_M
    return None if lo <= v <= hi else f"must be within [{lo:.3g}, {hi:.3g}] metres per unit (its square must be a double)"


def _point(parent: _Table, name: str, frame: LocalFrame, unit_m: float) -> tuple[float, float]:
    """The required point ``{x, y}`` in frame units or ``{lat, lon}`` in degrees, returned in metres."""
    t = parent.table(name, required=True)
    if t.has("lat") or t.has("lon"):
        lat = t.number("lat", check=lambda v: None if -90.0 <= v <= 90.0 else "must be within [-90, 90] degrees")
        lon = t.number("lon", check=lambda v: None if -180.0 <= v <= 180.0 else "must be within [-180, 180] degrees")
        t.finish()
        east, north = frame.geodetic_to_enu(lat, lon)
        return float(east), float(north)
    if not (t.has("x") or t.has("y")):
        raise parent.error(name, "must be { x = ..., y = ... } or { lat = ..., lon = ... }")
    x = _length_m(t, "x", unit_m, _finite)
    y = _length_m(t, "y", unit_m, _finite)
    t.finish()
    if name in ("start", "goal"):
        _check_mappable(parent, name, frame, x, y)
    return x, y


def _check_mappable(parent: _Table, name: str, frame: LocalFrame, x: float, y: float) -> None:
    """Refuse a start or goal ``(x, y)`` (metres) that the local frame cannot map to a mission position.

    The mission needs its latitude and longitude: they must be finite, and the round trip back
    to the frame must land within a MISSION_ITEM_INT's resolution (:func:`_item_resolution_m`);
    the transverse Mercator frame breaks down some 10 000 km from its origin.
    """
    with np.errstate(all="ignore"):
        lat, lon = (float(v) for v in frame.enu_to_geodetic(x, y))
        back = frame.geodetic_to_enu(lat, lon) if math.isfinite(lat) and math.isfinite(lon) else (math.inf, math.inf)
    miss = math.hypot(float(back[0]) - x, float(back[1]) - y)
    if not miss <= _item_resolution_m(frame):
        raise parent.error(name, f"({x:.6g}, {y:.6g}) m is too far from frame.origin for the local frame: it has no"
                                 " latitude and longitude a mission item can hold")


def _length_m(t: _Table, name: str, unit_m: float, check: Callable[[float], str | None],
              default: Any = ...) -> float:
    """The length ``name`` of ``t`` in frame units, converted to metres and checked finite there."""
    value = t.number(name, default, check=check)
    metres = value * unit_m
    if not math.isfinite(metres):
        raise t.error(name, f"{_fmt(value)} frame units ({_fmt(unit_m)} m each) is beyond the range of a double in metres")
    return metres


_THREAT_PARAMS = {
    ThreatModel.GAUSSIAN: ("alpha", "beta", "gamma"),
    ThreatModel.RATIONAL: ("alpha", "v", "m"),
    ThreatModel.MODIFIED_RATIONAL: ("alpha", "v", "m", "n"),
    ThreatModel.RATIONAL_SMOOTH: ("a", "b", "c", "d", "n"),
}


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _SiteSpec:
    """A ``model = "site"`` table, read and checked before the terrain it is built on (metres)."""

    table: _Table
    law: RangeLaw
    x_m: float
    y_m: float
    sensor_height_m: float
    target_height_m: float | None
    judged_where_flown: bool
    max_range_m: float
    softening_m: float | None
    grid_step_m: float | None


#: The laws of a site: the radial models by their names, and the radar law.
_SITE_LAWS = ("gaussian", "rational", "modified_rational", "rational_smooth", "radar")
#: A site's grid has at most this many nodes a side (4097^2 doubles: 134 MB per array).
_MAX_SITE_NODES = 4097
#: A site's grid step when neither ``grid_step`` nor a grid terrain sets it, metres (SRTM's 1 arc-second).
_DEFAULT_SITE_STEP_M = 30.0


def _threat(t: _Table, frame: LocalFrame, unit_m: float, default_min_distance: float) -> Threat | _SiteSpec:
    model_name = t.string("model", choices=tuple(m.value for m in ThreatModel))
    model = ThreatModel(model_name)
    x_m, y_m = _point(t, "at", frame, unit_m)
    if model is ThreatModel.SITE:
        return _site_spec(t, unit_m, default_min_distance, x_m, y_m)
    for k in t.data:
        if k in _SITE_KEYS or k == "r0":
            raise t.error(k, f"only for model 'site', not {model.value!r}")
    return _radial(t, model, model, unit_m, default_min_distance, x_m, y_m)


def _radial(t: _Table, model: ThreatModel, named: ThreatModel, unit_m: float, default_min_distance: float,
            x_m: float, y_m: float) -> Threat:
    """A radial model's source at ``(x_m, y_m)`` metres from its parameters in ``t`` (``named`` in messages)."""
    # Parameters are in frame units: build the source in units, then scale it to metres.
    params = _THREAT_PARAMS[model]
    what = f"model {model.value!r}" if named is model else f"law {model.value!r}"
    for k in t.data:
        if (k in _ALL_THREAT_PARAMS or k == "r0") and k not in params:
            raise t.error(k, f"not a parameter of {what} (it takes {', '.join(params)})")
    p = {name: t.number(name, check=_positive) for name in params}
    rational = model in (ThreatModel.RATIONAL, ThreatModel.MODIFIED_RATIONAL)
    rho0 = t.number("min_distance", default_min_distance, check=_positive) if rational else default_min_distance
    if named is model:
        t.finish()
    x_u, y_u = x_m / unit_m, y_m / unit_m
    try:
        if model is ThreatModel.GAUSSIAN:
            threat: Threat = GaussianThreat(x_m=x_u, y_m=y_u, **p)
        elif model is ThreatModel.RATIONAL_SMOOTH:
            threat = RationalSmoothThreat(x_m=x_u, y_m=y_u, **p)
        else:
            cls = RationalThreat if model is ThreatModel.RATIONAL else ModifiedRationalThreat
            threat = cls(x_m=x_u, y_m=y_u, min_distance_m=rho0, **p)
        threat = threat.scaled(unit_m)
        reason = coefficient_overflow(threat)
    except ValueError as exc:
        reason = str(exc)
    if reason is not None:
        # The threats' messages name their fields ("c: ..."); the file names them as the README does.
        name, _, why = reason.partition(": ")
        key = {"x_m": "at", "y_m": "at", "min_distance_m": "min_distance"}.get(name, name)
        units = "" if unit_m == 1.0 else f" (lengths in metres: frame.units is {_fmt(unit_m)} m)"
        raise t.error(key, f"{why}{units}")
    return threat


def _site_spec(t: _Table, unit_m: float, default_min_distance: float, x_m: float, y_m: float) -> _SiteSpec:
    """``model = "site"``: its law (built like a radial model, centred on the site) and its keys, metres."""
    from .site_threat import RadarLaw  # line-of-sight sites (scipy.ndimage) only for scenarios that have them

    law_name = t.string("law", choices=_SITE_LAWS)
    law: RangeLaw
    if law_name == "radar":
        for k in t.data:
            if (k in _ALL_THREAT_PARAMS or k == "min_distance") and k != "a":
                raise t.error(k, "not a parameter of law 'radar' (it takes a, r0)")
        a = t.number("a", check=_positive)
        r0 = _length_m(t, "r0", unit_m, _positive)
        law = RadarLaw(a=a, r0_m=r0)
    else:
        if t.has("r0"):
            raise t.error("r0", f"not a parameter of law {law_name!r} (it takes {', '.join(_THREAT_PARAMS[ThreatModel(law_name)])})")
        law = _radial(t, ThreatModel(law_name), ThreatModel.SITE, unit_m, default_min_distance, x_m, y_m)
        # The site is where its law is centred (scaling to metres may move it by an ulp).
        x_m, y_m = law.x_m, law.y_m
    spec = _SiteSpec(
        table=t, law=law, x_m=x_m, y_m=y_m,
        sensor_height_m=t.number("sensor_height_m", check=_non_negative),
        target_height_m=_target_height(t),
        judged_where_flown=t.has("target_height_m") and t.data["target_height_m"] == _FLOWN,
        max_range_m=_length_m(t, "max_range", unit_m, _positive),
        softening_m=_length_m(t, "softening", unit_m, _positive) if t.has("softening") else None,
        grid_step_m=_length_m(t, "grid_step", unit_m, _positive) if t.has("grid_step") else None,
    )
    t.finish()
    return spec


#: ``target_height_m = "flown"``: judged first at the clearance, then where the trajectory flies (the pipeline).
_FLOWN = "flown"


def _target_height(t: _Table) -> float | None:
    """A site's ``target_height_m``: metres >= 0, ``None`` when absent or ``"flown"`` (the clearance first)."""
    if not t.has("target_height_m"):
        return None
    value = t.raw("target_height_m")
    if isinstance(value, str):
        if value != _FLOWN:
            raise t.error("target_height_m", f'must be a number >= 0 or "{_FLOWN}", got {_fmt(value)}')
        return None
    return t.number("target_height_m", check=_non_negative)


def _site_step_m(spec: _SiteSpec, terrain: Terrain) -> float:
    """The step (metres) of a site's grid: ``grid_step``, else a grid terrain's own, else 30 m; at most ``max_range / 50``."""
    if spec.grid_step_m is not None:
        return spec.grid_step_m
    step = _DEFAULT_SITE_STEP_M
    if isinstance(terrain, GridTerrain):
        step = min(float(terrain.x_m[1] - terrain.x_m[0]), float(terrain.y_m[1] - terrain.y_m[0]))
    return min(step, spec.max_range_m / 50.0)


def _site(spec: _SiteSpec, terrain: Terrain, clearance_m: float, unit_m: float) -> SiteThreat:
    """Build a site on the terrain sampled at the nodes of a grid over its range, cut to the data.

    The grid's nodes are ``x0 + k step`` (and likewise in y) for the integers ``k`` that cover
    ``[x_m - max_range, x_m + max_range]``, kept inside the terrain's extent, with ``x0`` a grid
    terrain's first node (else 0): every site of one step shares a lattice.  The site threat is
    zero beyond the nodes.  A node without data
    (a void) within the range is refused, naming ``max_range``.
    """
    from .site_threat import SiteThreat

    t = spec.table
    sx, sy = spec.x_m, spec.y_m
    if not bool(terrain.contains(np.array([sx, sy]))):
        raise t.error("at", f"({sx:.1f}, {sy:.1f}) m lies outside the terrain data")
    step = _site_step_m(spec, terrain)
    rng = spec.max_range_m
    # One lattice for every site (a grid terrain's own nodes, else multiples of the step from the
    # frame's origin), so that the field sums the sites of one step into one spline.
    ox, oy = (float(terrain.x_m[0]), float(terrain.y_m[0])) if isinstance(terrain, GridTerrain) else (0.0, 0.0)
    kx = np.arange(math.floor((sx - rng - ox) / step), math.ceil((sx + rng - ox) / step) + 1, dtype=float)
    ky = np.arange(math.floor((sy - rng - oy) / step), math.ceil((sy + rng - oy) / step) + 1, dtype=float)
    side = max(kx.size, ky.size)
    if side > _MAX_SITE_NODES:
        key = "grid_step" if spec.grid_step_m is not None else "max_range"
        raise t.error(key, f"a grid of step {step / unit_m:.6g} over max_range {rng / unit_m:.6g} (frame units) would have"
                           f" {side} nodes a side, more than {_MAX_SITE_NODES}: raise grid_step or lower max_range")
    xs, ys = ox + step * kx, oy + step * ky
    extent = terrain.extent_m
    if extent is not None:
        xs = xs[(xs >= extent[0]) & (xs <= extent[1])]
        ys = ys[(ys >= extent[2]) & (ys <= extent[3])]
    if xs.size < 2 or ys.size < 2:
        raise t.error("at", f"({sx:.1f}, {sy:.1f}) m is within one grid step ({step:.6g} m) of the terrain's edge on both sides")
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()])
    nodes = None
    if isinstance(terrain, GridTerrain) and step == float(terrain.x_m[1] - terrain.x_m[0]) == float(terrain.y_m[1] - terrain.y_m[0]):
        # The site's lattice is the grid's own nodes: their heights are the grid's samples (voids NaN),
        # no interpolation (on a 15 km range over a 30 m grid, 1e6 nodes, 0.16 s a site).
        i0 = int(np.rint((xs[0] - terrain.x_m[0]) / step))
        j0 = int(np.rint((ys[0] - terrain.y_m[0]) / step))
        nodes = terrain.heights_m[j0 : j0 + ys.size, i0 : i0 + xs.size].ravel()
        ok = ~np.isnan(nodes)
    else:
        ok = terrain.contains(pts)
    if not ok.all():
        near = ~ok & (np.hypot(pts[0] - sx, pts[1] - sy) <= rng + 2.0 * step)
        if near.any():
            i = int(np.argmax(near))
            raise t.error("max_range", f"the terrain has no data (a void) at {int(near.sum())} of the site's grid nodes within"
                                       f" range, first at ({pts[0, i]:.1f}, {pts[1, i]:.1f}) m: fill the voids"
                                       " (terrain.fill_voids) or lower max_range")
    if nodes is not None:
        heights = nodes.copy()
    else:
        heights = np.full(pts.shape[1], np.nan)
        heights[ok] = terrain.height_m(pts[:, ok])
    # Nodes beyond the range are never on a line of sight: any height will do.
    heights[~ok] = float(np.min(heights[ok]))
    target = clearance_m if spec.target_height_m is None else spec.target_height_m
    try:
        return SiteThreat(x_m=sx, y_m=sy, law=spec.law, sensor_height_m=spec.sensor_height_m, target_height_m=target,
                          max_range_m=rng, grid_x_m=xs, grid_y_m=ys, grid_heights_m=heights.reshape(ys.size, xs.size),
                          softening_m=spec.softening_m, judged_where_flown=spec.judged_where_flown)
    except ValueError as exc:
        name, _, why = str(exc).partition(": ")
        key = {"max_range_m": "max_range", "softening_m": "softening", "x_m, y_m": "at"}.get(name, name)
        units = "" if unit_m == 1.0 else f" (lengths in metres: frame.units is {_fmt(unit_m)} m)"
        raise t.error(key, f"{why}{units}") from None


def _terrain(t: _Table | None, base_dir: Path, frame: LocalFrame, unit_m: float, *, start: tuple[float, float],
             goal: tuple[float, float], max_length_m: float | None, area_m: tuple[float, float, float, float] | None,
             vehicle: Vehicle, sites_m: tuple[tuple[float, float], ...] = ()) -> Terrain:
    """``[terrain]``: flat, the seed relief, CSV points, or gridded files read through GDAL by the window.

    A gridded source (one file GDAL opens, a directory of tiles, a list of files, a
    ``.vrt``) is read only over the planning window: the bounding box of the
    ellipse a path of the longest admissible length can reach (``route.max_length``
    or ``V2 T2``, else three times ``max(|AB|, V1 T1)``, the planner's default
    search limit), cut to ``route.area``, widened by ``window_margin_m``, and grown to hold the
    line-of-sight sites ``sites_m`` (metres), so that the terrain between a site and the
    route is read.
    """
    if t is None:
        return FlatTerrain(elevation_m=0.0)
    raw_source = t.raw("source", "flat")
    method = t.string("method", "bilinear", choices=("bilinear", "triangles"))
    if isinstance(raw_source, list):
        if not raw_source or not all(isinstance(v, str) for v in raw_source):
            raise t.error("source", f"a list of files must hold at least one file name (strings), got {_fmt(raw_source)}")
        sources = [str(v) for v in raw_source]
    elif isinstance(raw_source, str):
        sources = [raw_source]
    else:
        raise t.error("source", f"must be a string or a list of file names, got {_fmt(raw_source)}")
    source = sources[0]
    if len(sources) == 1 and source == "flat":
        elevation = t.number("elevation_m", 0.0, check=_finite)
        t.finish()
        return FlatTerrain(elevation_m=elevation)
    keyword = len(sources) == 1 and source == "seed"
    named = [] if keyword else [(s, Path(s) if Path(s).is_absolute() else base_dir / s) for s in sources]
    paths = [path for _s, path in named]
    for s, path in named:
        try:
            path.stat()
        except FileNotFoundError:
            pass
        except (OSError, ValueError) as exc:  # a name too long, a NUL byte: no file can have it
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise t.error("source", f"not a usable file name ({reason}): {_fmt(s)}") from None
        if not path.exists() and not path.suffix:
            raise t.error("source", f"must be 'flat', 'seed', a file GDAL reads, a .csv file, a directory or a list of files, got {_fmt(s)}")
    if t.has("elevation_m"):
        raise t.error("elevation_m", f"only for source = 'flat', not {_fmt(source)}")
    if keyword:
        t.finish()
        return seed_terrain(unit_m)
    for s, path in named:
        if not path.exists():
            raise t.error("source", f"no such file: {_fmt(s)}")
    if len(paths) == 1 and paths[0].suffix.lower() == ".csv":  # the reader says what is wrong with it
        t.finish()
        return _terrain_points(t, paths[0], frame, unit_m)
    if any(p.suffix.lower() == ".csv" for p in paths):
        raise t.error("source", "CSV points cannot be mixed with gridded files")

    crs_key = t.string("crs") if t.has("crs") else None
    fill = t.raw("fill_voids", False)
    if not isinstance(fill, bool):
        raise t.error("fill_voids", f"must be true or false, got {_fmt(fill)}")
    margin_given = t.number("window_margin_m", check=_non_negative) if t.has("window_margin_m") else None
    t.finish()
    from . import rasters  # GDAL's reader only for scenarios on gridded DEM files

    assumed = None
    if crs_key is not None and crs_key != "local":
        try:
            assumed = CRS.from_epsg(4326) if crs_key == "geographic" else CRS.from_user_input(crs_key)
        except CRSError:
            raise t.error("crs", f"must be 'geographic', 'local' or a CRS pyproj knows (e.g. 'EPSG:32616'),"
                                 f" got {_fmt(crs_key)}") from None
    elif crs_key is None:
        assumed = CRS.from_epsg(4326)  # undeclared grids are in degrees, as .asc files were before
    files: list[Path] = []
    for path in paths:
        files.extend(rasters.source_paths(path))
    dem = rasters.open_dem(tuple(files), crs=assumed)
    if crs_key is not None and dem.declared:
        same = dem.crs is not None and assumed is not None and dem.crs.equals(assumed, ignore_axis_order=True)
        if not same:
            raise t.error("crs", f"{_fmt(crs_key)} contradicts the CRS {dem.crs.name if dem.crs else '?'!r} the file declares"
                                 " (terrain.crs is for files that declare none)")
    length = _window_length_m(start, goal, max_length_m, vehicle)
    margin = max(2000.0, 0.1 * length) if margin_given is None else margin_given
    window_m = planning_window_m(start, goal, length, area_m, margin)
    for sx, sy in sites_m:
        window_m = (min(window_m[0], sx - margin), max(window_m[1], sx + margin),
                    min(window_m[2], sy - margin), max(window_m[3], sy + margin))
    grid = rasters.read_window(dem, rasters.source_window(dem, frame, window_m, unit_m))
    if fill:
        grid = rasters.fill_voids(grid)
    else:
        rasters.check_voids(grid, frame, unit_m)
    if dem.ellipsoidal:
        grid = rasters.to_geoid_heights(grid)
    return rasters.grid_terrain(grid, frame, unit_m=unit_m, method=method)


def _window_length_m(start: tuple[float, float], goal: tuple[float, float], max_length_m: float | None,
                     vehicle: Vehicle) -> float:
    """The longest path the planner may consider (metres): what bounds the terrain window."""
    bound = vehicle.speed_max_m_s * vehicle.flight_time_max_s
    if max_length_m is not None:
        bound = min(bound, max_length_m)
    chord = math.hypot(goal[0] - start[0], goal[1] - start[1])
    if not math.isfinite(bound):
        bound = 3.0 * max(chord, vehicle.speed_min_m_s * vehicle.flight_time_min_s)
    return max(bound, chord)


#: The longest path (metres) the planner and the terrain window may consider: the window's and
#: the search box's ellipse squares it, so its square must be a double (sqrt(1.8e308) = 1.34e154 m).
_MAX_PATH_M = math.sqrt(float(np.finfo(float).max))


def _check_longest_path(vt: _Table, rt: _Table, longest_m: float, start: tuple[float, float], goal: tuple[float, float],
                        max_length_m: float | None, vehicle: Vehicle) -> None:
    """Refuse limits whose longest path (:func:`_window_length_m`, metres) is beyond :data:`_MAX_PATH_M`.

    The key named is the one that sets that length: ``route.max_length``, the longest flight
    time (``V2 T2``), or, with neither, the route itself (three times ``max(|AB|, V1 T1)``).
    """
    if longest_m <= _MAX_PATH_M:
        return
    reason = f"makes the longest path {longest_m:.3g} m, beyond {_MAX_PATH_M:.3g} m (its square must be a double)"
    if max_length_m is not None and longest_m <= max_length_m:
        raise rt.error("max_length", reason)
    if math.isfinite(vehicle.flight_time_max_s):
        raise vt.error_at("vehicle.flight_time_s[1]", f"with vehicle.speed_m_s[1] = {_fmt(vehicle.speed_max_m_s)}, {reason}")
    if vehicle.speed_min_m_s * vehicle.flight_time_min_s > math.hypot(goal[0] - start[0], goal[1] - start[1]):
        raise vt.error_at("vehicle.flight_time_s[0]", f"with vehicle.speed_m_s[0] = {_fmt(vehicle.speed_min_m_s)}, {reason}")
    chord = math.hypot(goal[0] - start[0], goal[1] - start[1])
    raise rt.error("goal", f"is {chord:.3g} m from route.start: with no route.max_length or longest flight time the"
                           f" planner searches paths up to three times that, {longest_m:.3g} m, beyond {_MAX_PATH_M:.3g} m"
                           " (its square must be a double)")


def _law_peak(s: Threat | _SiteSpec) -> tuple[float, str]:
    """A source's peak rate (per second; a site's law's, which its field never exceeds) and the parameter scaling it."""
    if not isinstance(s, _SiteSpec):
        return peak_rate_per_s(s), peak_parameter(s)
    from .site_threat import RadarLaw

    if isinstance(s.law, RadarLaw):
        return s.law.a, "a"
    return peak_rate_per_s(s.law), peak_parameter(s.law)


def _check_rates(tables: list[_Table], sources: list[Threat | _SiteSpec], length_m: float) -> None:
    """Refuse a field whose peak rate the planner cannot sum without overflow.

    ``tables`` are the ``[[threats]]`` tables of ``sources``; ``length_m`` the longest
    path the planner considers (metres).  The bound is :func:`~gcsplan.threats.max_field_rate_per_s`;
    the field never exceeds the sum of its sources' peaks, so that sum is held to it.  The
    strongest source is named, with the largest value of its rate parameter that fits.
    """
    if not sources:
        return
    peaks = [_law_peak(s)[0] for s in sources]
    total = math.fsum(peaks) if all(math.isfinite(p) for p in peaks) else math.inf
    bound = max_field_rate_per_s(length_m)
    if total <= bound:
        return
    i = max(range(len(peaks)), key=lambda k: peaks[k])
    name = _law_peak(sources[i])[1]
    value = float(tables[i].data[name])
    room = bound - (total - peaks[i]) if math.isfinite(total) else 0.0
    limit = f"must be <= {value * (room / peaks[i]):.3g} for this scenario" if room > 0.0 and math.isfinite(peaks[i]) else "is too large"
    raise tables[i].error(name, f"{limit}, got {_fmt(value)}: the field's peak rate ({total:.3g} /s) must stay below"
                                f" {bound:.3g} /s, beyond which the planner's line integrals over paths of up to"
                                f" {length_m:.6g} m overflow a double")


def _terrain_points(t: _Table, path: Path, frame: LocalFrame, unit_m: float) -> Terrain:
    """CSV points ``x,y,h`` or ``lat,lon,h`` as a Delaunay terrain."""
    try:
        pts = demfiles.read_height_csv(path)
        if pts.kind is demfiles.HeightsKind.LATLON:
            x, y = frame.geodetic_to_enu(pts.a, pts.b)
        else:
            x, y = pts.a * unit_m, pts.b * unit_m
        return DelaunayTerrain(xy_m=np.vstack([x, y]), heights_m=pts.heights_m)
    except GcsplanError:
        raise
    except ValueError as exc:
        name = path.name if path.name.isprintable() and len(path.name) <= 60 else quote_value(path.name)
        raise t.error("source", f"{name}: {' '.join(str(exc).split())}") from None


def _geo_position(t: _Table, frame: LocalFrame, unit_m: float) -> tuple[float, float]:
    """A point table ``{x, y}`` (frame units) or ``{lat, lon}`` (degrees, kept exactly) as ``(lat, lon)`` degrees."""
    if t.has("lat") or t.has("lon"):
        lat = t.number("lat", check=lambda v: None if -90.0 <= v <= 90.0 else "must be within [-90, 90] degrees")
        lon = t.number("lon", check=lambda v: None if -180.0 <= v <= 180.0 else "must be within [-180, 180] degrees")
        t.finish()
        return lat, lon
    if not (t.has("x") or t.has("y")):
        raise t.error_at(t.path, "must be { x = ..., y = ... } or { lat = ..., lon = ... }")
    x = _length_m(t, "x", unit_m, _finite)
    y = _length_m(t, "y", unit_m, _finite)
    t.finish()
    lat_a, lon_a = frame.enu_to_geodetic(x, y)
    if not (math.isfinite(float(lat_a)) and math.isfinite(float(lon_a))):
        raise t.error_at(t.path, f"({_fmt(x)}, {_fmt(y)}) m has no latitude and longitude in the local frame")
    return float(lat_a), float(lon_a)


def _required_table(parent: _Table, name: str) -> _Table:
    if not parent.has(name):
        raise parent.error(name, "missing")
    return _Table(parent.source, parent.key(name), parent.raw(name))


def _array_of_tables(parent: _Table, name: str) -> list[_Table]:
    raw = parent.raw(name, [])
    if not isinstance(raw, list):
        raise parent.error(name, f"must be an array of tables ([[{parent.key(name)}]])")
    return [_Table(parent.source, f"{parent.key(name)}[{k}]", item) for k, item in enumerate(raw)]


def _inclusion(t: _Table) -> bool:
    value = t.raw("inclusion", True)
    if not isinstance(value, bool):
        raise t.error("inclusion", f"must be true (stay inside) or false (stay outside), got {_fmt(value)}")
    return value


def _geofence(t: _Table | None, frame: LocalFrame, unit_m: float) -> GeoFence:
    """``[geofence]``: ``[[geofence.polygons]]`` (``points``, ``inclusion``), ``[[geofence.circles]]``
    (``center``, ``radius`` in frame units, ``inclusion``) and ``geofence.return_point`` (``at``, ``alt_m``)."""
    if t is None:
        return GeoFence()
    polygons = []
    for pt in _array_of_tables(t, "polygons"):
        raw_points = pt.raw("points", required=True)
        if not isinstance(raw_points, list):
            raise pt.error("points", f"must be an array of points, got {_fmt(raw_points)}")
        if len(raw_points) < 3:
            raise pt.error("points", f"needs at least 3 vertices, got {len(raw_points)}")
        vertices = tuple(_geo_position(_Table(t.source, f"{pt.key('points')}[{k}]", v), frame, unit_m) for k, v in enumerate(raw_points))
        inclusion = _inclusion(pt)
        pt.finish()
        polygons.append(FencePolygon(vertices_deg=vertices, inclusion=inclusion))
    circles = []
    for ct in _array_of_tables(t, "circles"):
        lat, lon = _geo_position(_required_table(ct, "center"), frame, unit_m)
        radius_m = _length_m(ct, "radius", unit_m, _positive)
        inclusion = _inclusion(ct)
        ct.finish()
        circles.append(FenceCircle(lat_deg=lat, lon_deg=lon, radius_m=radius_m, inclusion=inclusion))
    return_point = None
    rt = t.table("return_point")
    if rt is not None:
        lat, lon = _geo_position(_required_table(rt, "at"), frame, unit_m)
        return_point = FenceReturnPoint(lat_deg=lat, lon_deg=lon, alt_m=rt.number("alt_m", check=_finite))
        rt.finish()
    t.finish()
    return GeoFence(polygons=tuple(polygons), circles=tuple(circles), return_point=return_point)


def _rally_points(top: _Table, frame: LocalFrame, unit_m: float) -> tuple[RallyPoint, ...]:
    """``[[rally_points]]``: ``at`` (a point) and ``alt_m`` (metres above home)."""
    points = []
    for rt in _array_of_tables(top, "rally_points"):
        lat, lon = _geo_position(_required_table(rt, "at"), frame, unit_m)
        points.append(RallyPoint(lat_deg=lat, lon_deg=lon, alt_m=rt.number("alt_m", check=_finite)))
        rt.finish()
    return tuple(points)


def _item_resolution_m(frame: LocalFrame) -> float:
    """Metres of 1e-7 degree of latitude at the frame's origin: the step of a MISSION_ITEM_INT position.

    A mission tolerance below it cannot be kept once the items are uploaded (and a tolerance
    of 1e-60 m made the legs' terrain checks sample without end).
    """
    _x, y = frame.geodetic_to_enu(frame.origin_lat_deg + 1e-7, frame.origin_lon_deg)
    return abs(float(y))


def _at_least(low: float, unit: str) -> Callable[[float], str | None]:
    def check(v: float) -> str | None:
        return None if math.isfinite(v) and v >= low else f"must be >= {low:.3g} {unit}"
    return check


_ITEMS_NEEDED = {
    Autopilot.ARDUPILOT: "home, takeoff, speed change, a waypoint at the start and at the goal, the end action",
    Autopilot.PX4: "takeoff, speed change, a waypoint at the start and at the goal, the end action",
}


def parse_scenario(text: str, *, source: str = "<scenario>", base_dir: str | Path = ".") -> Scenario:
    """Validate a scenario TOML ``text``; ``source`` names it in errors, ``base_dir`` resolves terrain paths."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: toml: {exc}") from None
    top = _Table(source, "", data)
    name = top.string("name")

    ft = top.table("frame", required=True)
    origin = ft.table("origin", required=True)
    lat0 = origin.number("lat", check=lambda v: None if -89.0 <= v <= 89.0 else "must be within [-89, 89] degrees")
    lon0 = origin.number("lon", check=lambda v: None if -180.0 <= v <= 180.0 else "must be within [-180, 180] degrees")
    origin.finish()
    units = ft.raw("units", "m")
    if isinstance(units, str):
        if units not in _UNITS:
            raise ft.error("units", f"must be 'm', 'km' or metres per unit as a number, got {_fmt(units)}")
        unit_m = _UNITS[units]
    else:
        unit_m = ft._number(ft.key("units"), units, _unit_length)
    ft.finish()
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)

    rt = top.table("route", required=True)
    start = _point(rt, "start", frame, unit_m)
    goal = _point(rt, "goal", frame, unit_m)
    max_length_m = _length_m(rt, "max_length", unit_m, _positive) if rt.has("max_length") else None
    area = None
    at = rt.table("area")
    if at is not None:
        x_min, x_max = _length_m(at, "x_min", unit_m, _finite), _length_m(at, "x_max", unit_m, _finite)
        y_min, y_max = _length_m(at, "y_min", unit_m, _finite), _length_m(at, "y_max", unit_m, _finite)
        at.finish()
        if not (x_min < x_max and y_min < y_max):
            raise rt.error("area", "needs x_min < x_max and y_min < y_max")
        area = (x_min, x_max, y_min, y_max)
        for label, (px, py) in (("start", start), ("goal", goal)):
            if not (area[0] <= px <= area[1] and area[2] <= py <= area[3]):
                raise rt.error(label, "lies outside route.area")
    rt.finish()
    distance = math.hypot(goal[0] - start[0], goal[1] - start[1])
    if not math.isfinite(distance):
        raise rt.error("goal", "its distance from route.start is beyond the range of a double in metres")
    if distance == 0.0:
        raise rt.error("goal", "coincides with route.start")
    if max_length_m is not None and max_length_m < distance:
        raise rt.error(
            "max_length", f"{max_length_m / unit_m:g} is shorter than the straight distance {distance / unit_m:g} from start to goal"
        )

    raw_threats = top.raw("threats", [])
    if not isinstance(raw_threats, list):
        raise top.error("threats", "must be an array of tables ([[threats]])")
    threat_tables = [_Table(source, f"threats[{i}]", item) for i, item in enumerate(raw_threats)]
    specs = [_threat(t, frame, unit_m, 0.01 * distance / unit_m) for t in threat_tables]
    sites_m = tuple((s.x_m, s.y_m) for s in specs if isinstance(s, _SiteSpec))

    vt = top.table("vehicle", required=True)
    v1, v2 = vt.pair("speed_m_s", check=_positive)
    t1, t2 = vt.pair("flight_time_s", (0.0, math.inf), check=_non_negative_or_inf)
    if not math.isfinite(t1):
        raise vt.error_at("vehicle.flight_time_s[0]", "must be finite (the shortest flight time; inf is for the longest), got inf")
    vehicle = Vehicle(
        speed_min_m_s=v1,
        speed_max_m_s=v2,
        flight_time_min_s=t1,
        flight_time_max_s=t2,
        max_climb_m_s=vt.number("max_climb_m_s", 5.0, check=_positive),
        max_descent_m_s=vt.number("max_descent_m_s", 3.0, check=_positive),
        max_bank_deg=vt.number("max_bank_deg", check=_bank_angle) if vt.has("max_bank_deg") else None,
        kind=VehicleType(vt.string("type", VehicleType.FIXED_WING.value, choices=tuple(k.value for k in VehicleType))),
    )
    vt.finish()
    longest_m = _window_length_m(start, goal, max_length_m, vehicle)
    _check_longest_path(vt, rt, longest_m, start, goal, max_length_m, vehicle)
    _check_rates(threat_tables, specs, longest_m)

    base = Path(base_dir)
    terrain = _terrain(top.table("terrain"), base, frame, unit_m, start=start, goal=goal, max_length_m=max_length_m,
                       area_m=area, vehicle=vehicle, sites_m=sites_m)
    ends = np.array([[start[0], goal[0]], [start[1], goal[1]]])
    inside = terrain.contains(ends)
    for label, (px, py), ok in zip(("start", "goal"), (start, goal), inside, strict=True):
        if not ok:
            raise rt.error(label, f"({px:.1f}, {py:.1f}) m lies outside the terrain data")

    alt = top.table("altitude")
    if alt is None:
        altitude = AltitudePolicy()
    else:
        clearance = alt.number("clearance_m", 50.0, check=_non_negative)
        ceiling = alt.number("ceiling_m", 300.0, check=_positive)
        if ceiling <= clearance:
            raise alt.error("ceiling_m", f"must be > clearance_m ({_fmt(clearance)}), got {_fmt(ceiling)}")
        altitude = AltitudePolicy(
            clearance_m=clearance,
            ceiling_m=ceiling,
            frame=AltitudeFrame(alt.string("frame", "relative", choices=tuple(f.value for f in AltitudeFrame))),
            home_amsl_m=alt.number("home_amsl_m", None, check=_finite) if alt.has("home_amsl_m") else None,
        )
        alt.finish()
    sources: list[Source] = [
        _site(s, terrain, altitude.clearance_m, unit_m) if isinstance(s, _SiteSpec) else s for s in specs
    ]
    threats = ThreatField(tuple(sources))

    mt = top.table("mission")
    plane = vehicle.kind.takes_off_like_a_plane
    if mt is None:
        mission = MissionOptions(takeoff_pitch_deg=DEFAULT_TAKEOFF_PITCH_DEG if plane else 0.0)
    else:
        if mt.has("takeoff_pitch_deg") and not plane:
            raise mt.error("takeoff_pitch_deg", f"only for vehicle.type 'fixed_wing' or 'vtol' (a multirotor climbs vertically),"
                                                f" not {vehicle.kind.value!r}")
        autopilot = Autopilot(mt.string("autopilot", "ardupilot", choices=tuple(a.value for a in Autopilot)))
        fewest = minimum_mission_items(autopilot)
        max_items = mt.integer("max_items", 700)
        if max_items < fewest:
            raise mt.error("max_items", f"must be >= {fewest} for this mission ({_ITEMS_NEEDED[autopilot]}), got {_fmt(max_items)}")
        mission = MissionOptions(
            autopilot=autopilot,
            tolerance_m=mt.number("tolerance_m", 10.0, check=_at_least(_item_resolution_m(frame), "m, the position"
                                  " resolution of a MISSION_ITEM_INT (1e-7 degree of latitude here)")),
            max_items=max_items,
            takeoff_alt_m=mt.number("takeoff_alt_m", 30.0, check=_positive),
            end=EndAction(mt.string("end", "rtl", choices=tuple(e.value for e in EndAction))),
            takeoff_pitch_deg=mt.number("takeoff_pitch_deg", DEFAULT_TAKEOFF_PITCH_DEG,
                                        check=lambda v: None if 0.0 <= v < 90.0 else "must be >= 0 and < 90 degrees")
            if plane else 0.0,
        )
        mt.finish()
    geofence = _geofence(top.table("geofence"), frame, unit_m)
    rally_points = _rally_points(top, frame, unit_m)
    top.finish()

    return Scenario(
        name=name,
        source=source,
        frame=frame,
        unit_m=unit_m,
        start_xy_m=start,
        goal_xy_m=goal,
        threats=threats,
        terrain=terrain,
        vehicle=vehicle,
        altitude=altitude,
        mission=mission,
        area_m=area,
        max_length_m=max_length_m,
        geofence=geofence,
        rally_points=rally_points,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate the scenario file at ``path`` (terrain paths are relative to it)."""
    p = Path(path)
    raw = read_input_bytes(p, what="scenario", error=ScenarioError)
    try:
        # utf-8-sig: a byte-order mark (Windows editors write one) is not a TOML syntax error.
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: encoding: not UTF-8 text (byte {exc.start})") from None
    return parse_scenario(text, source=str(path), base_dir=p.parent)
