"""The limits an ArduPlane autopilot flies a mission with, read from the vehicle or a parameter file.

A mission is flown by the autopilot's controllers, not by the planner's model: ArduPlane's
TECS climbs at most ``TECS_CLMB_MAX`` and sinks at most ``TECS_SINK_MAX`` (m/s), pitches
within ``TECS_PITCH_MAX``/``TECS_PITCH_MIN`` in automatic modes (``PTCH_LIM_MAX_DEG``/
``PTCH_LIM_MIN_DEG`` when those are 0), holds its airspeed in ``[AIRSPEED_MIN,
AIRSPEED_MAX]``, banks at most ``ROLL_LIMIT_DEG`` and takes a waypoint as reached within
``WP_RADIUS``.  :class:`AutopilotLimits` holds them in SI units (m, m/s, s, degrees), with
where they came from and which were not given (ArduPlane's default taken).

Sources: :func:`fetch_autopilot_limits` over a MAVLink link (:func:`gcsplan.link.params.read_parameters`),
:func:`limits_from_parm_file` from a parameter file (:func:`read_parm_file`: ArduPilot/MAVProxy
``NAME VALUE``, Mission Planner ``NAME,VALUE``, QGroundControl ``SYSID COMPID NAME VALUE TYPE``),
:func:`limits_from_parameters` from any ``{name: value}``.  Each limit has its current name and
the one older firmware used, some in other units (``TRIM_ARSPD_CM`` in cm/s, ``LIM_ROLL_CD``,
``LIM_PITCH_MAX``/``LIM_PITCH_MIN`` in centidegrees; ``GLIDE_SLOPE_MIN``/``GLIDE_SLOPE_THR`` became
``ALT_SLOPE_MIN``/``ALT_SLOPE_MAXHGT`` in ArduPilot PR 29087, 2025).

:func:`compare_with_scenario` lists each limit of a scenario's :class:`~gcsplan.scenario.Vehicle`
that the autopilot will not fly (:class:`LimitMismatch`, one line each);
:func:`capped_vehicle` gives the vehicle with those limits brought within the autopilot's.
The scenario's speeds are taken as airspeeds (gcsplan plans in still air).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .errors import InfeasibleError, InputError, LinkError
from .inputfiles import quote_value, read_input_bytes
from .scenario import Vehicle, VehicleType

if TYPE_CHECKING:
    from .link.connection import Connection
    from .link.options import LinkOptions

__all__ = [
    "ARDUPLANE_DEFAULTS",
    "AutopilotLimits",
    "LimitMismatch",
    "STANDARD_GRAVITY_M_S2",
    "capped_vehicle",
    "compare_with_scenario",
    "fetch_autopilot_limits",
    "limits_from_parameters",
    "limits_from_parm_file",
    "parameter_names",
    "read_parm_file",
]

#: Standard gravity, m/s² (the value ArduPilot's ``GRAVITY_MSS`` uses).
STANDARD_GRAVITY_M_S2 = 9.80665

_MAV_AUTOPILOT_ARDUPILOTMEGA = 3

#: Largest parameter file read, bytes: a full ArduPlane dump is about 40 kB.
MAX_PARM_FILE_BYTES = 4 * 1024 * 1024

#: ArduPlane's firmware defaults of the parameters below, read from ArduPlane V4.7.0-dev SITL
#: (../shared/sitl/arduplane, commit 2598e9d4) started with ``-w`` and no ``--defaults``;
#: tests/test_link_params_sitl.py reads them again from that SITL and compares.
ARDUPLANE_DEFAULTS: Mapping[str, float] = {
    "TECS_CLMB_MAX": 5.0,
    "TECS_SINK_MAX": 5.0,
    "TECS_SINK_MIN": 2.0,
    "TECS_HDEM_TCONST": 3.0,
    "TECS_TIME_CONST": 5.0,
    "TECS_PITCH_MAX": 15.0,
    "TECS_PITCH_MIN": 0.0,
    "AIRSPEED_CRUISE": 12.0,
    "AIRSPEED_MIN": 9.0,
    "AIRSPEED_MAX": 22.0,
    "ROLL_LIMIT_DEG": 45.0,
    "PTCH_LIM_MAX_DEG": 20.0,
    "PTCH_LIM_MIN_DEG": -25.0,
    "WP_RADIUS": 90.0,
    "ALT_SLOPE_MIN": 15.0,
    "ALT_SLOPE_MAXHGT": 5.0,
}


def _positive(v: float) -> str | None:
    return None if v > 0.0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if v >= 0.0 else "must be >= 0"


def _bank(v: float) -> str | None:
    return None if 0.0 < v < 90.0 else "must be > 0 and < 90 degrees"


def _pitch_up(v: float) -> str | None:
    return None if 0.0 < v <= 90.0 else "must be > 0 and <= 90 degrees"


def _pitch_down(v: float) -> str | None:
    return None if -90.0 <= v < 0.0 else "must be >= -90 and < 0 degrees"


def _tecs_pitch_up(v: float) -> str | None:
    return None if 0.0 <= v <= 90.0 else "must be in [0, 90] degrees (0: PTCH_LIM_MAX_DEG applies)"


def _tecs_pitch_down(v: float) -> str | None:
    return None if -90.0 <= v <= 0.0 else "must be in [-90, 0] degrees (0: PTCH_LIM_MIN_DEG applies)"


@dataclass(frozen=True, slots=True)
class _Spec:
    """One limit: its field, its current ArduPlane name, an older name and the factor to SI of the older."""

    field: str
    name: str
    old_name: str | None
    old_scale: float
    check: Callable[[float], str | None]


_SPECS: tuple[_Spec, ...] = (
    _Spec("climb_max_m_s", "TECS_CLMB_MAX", None, 1.0, _positive),
    _Spec("sink_max_m_s", "TECS_SINK_MAX", None, 1.0, _positive),
    _Spec("sink_min_m_s", "TECS_SINK_MIN", None, 1.0, _non_negative),
    _Spec("height_demand_time_constant_s", "TECS_HDEM_TCONST", None, 1.0, _positive),
    _Spec("tecs_time_constant_s", "TECS_TIME_CONST", None, 1.0, _positive),
    _Spec("tecs_pitch_max_deg", "TECS_PITCH_MAX", None, 1.0, _tecs_pitch_up),
    _Spec("tecs_pitch_min_deg", "TECS_PITCH_MIN", None, 1.0, _tecs_pitch_down),
    _Spec("airspeed_cruise_m_s", "AIRSPEED_CRUISE", "TRIM_ARSPD_CM", 0.01, _positive),
    _Spec("airspeed_min_m_s", "AIRSPEED_MIN", "ARSPD_FBW_MIN", 1.0, _positive),
    _Spec("airspeed_max_m_s", "AIRSPEED_MAX", "ARSPD_FBW_MAX", 1.0, _positive),
    _Spec("roll_limit_deg", "ROLL_LIMIT_DEG", "LIM_ROLL_CD", 0.01, _bank),
    _Spec("pitch_max_deg", "PTCH_LIM_MAX_DEG", "LIM_PITCH_MAX", 0.01, _pitch_up),
    _Spec("pitch_min_deg", "PTCH_LIM_MIN_DEG", "LIM_PITCH_MIN", 0.01, _pitch_down),
    _Spec("wp_radius_m", "WP_RADIUS", None, 1.0, _non_negative),
    _Spec("glide_slope_min_m", "ALT_SLOPE_MIN", "GLIDE_SLOPE_MIN", 1.0, _non_negative),
    _Spec("glide_slope_threshold_m", "ALT_SLOPE_MAXHGT", "GLIDE_SLOPE_THR", 1.0, _non_negative),
)


def parameter_names(*, old: bool = False) -> tuple[str, ...]:
    """The ArduPlane parameters :class:`AutopilotLimits` is made of: current names, or (``old``) the older ones."""
    if old:
        return tuple(s.old_name for s in _SPECS if s.old_name is not None)
    return tuple(s.name for s in _SPECS)


@dataclass(frozen=True, slots=True, kw_only=True)
class AutopilotLimits:
    """ArduPlane's limits that shape the flown path, in SI units (see the module docstring).

    TECS: ``climb_max_m_s`` (TECS_CLMB_MAX), ``sink_max_m_s`` (TECS_SINK_MAX), ``sink_min_m_s``
    (TECS_SINK_MIN, the sink rate at idle throttle and cruise speed), ``height_demand_time_constant_s``
    (TECS_HDEM_TCONST, the lag of the height demand), ``tecs_time_constant_s`` (TECS_TIME_CONST, the
    height and speed control loop), ``tecs_pitch_max_deg``/``tecs_pitch_min_deg`` (TECS_PITCH_MAX/MIN,
    0 = the pitch limits below apply).  Airspeeds, m/s: ``airspeed_cruise_m_s`` (AIRSPEED_CRUISE),
    ``airspeed_min_m_s`` (AIRSPEED_MIN), ``airspeed_max_m_s`` (AIRSPEED_MAX).  Attitude, degrees:
    ``roll_limit_deg`` (ROLL_LIMIT_DEG), ``pitch_max_deg``/``pitch_min_deg`` (PTCH_LIM_MAX_DEG/
    PTCH_LIM_MIN_DEG, nose down negative).  Navigation, m: ``wp_radius_m`` (WP_RADIUS),
    ``glide_slope_min_m`` (ALT_SLOPE_MIN: a smaller altitude change between waypoints is demanded at
    once, not spread over the leg), ``glide_slope_threshold_m`` (ALT_SLOPE_MAXHGT: the slope is
    re-planned from the current altitude when the plane is that far above it while climbing).

    ``source``: where they came from (a connection string, a file name); ``assumed``: the
    current names of the parameters the source did not give, for which :data:`ARDUPLANE_DEFAULTS`
    was taken.  Bad values raise :class:`InputError` naming the source, the field and the parameter.
    """

    climb_max_m_s: float
    sink_max_m_s: float
    sink_min_m_s: float
    height_demand_time_constant_s: float
    tecs_time_constant_s: float
    tecs_pitch_max_deg: float
    tecs_pitch_min_deg: float
    airspeed_cruise_m_s: float
    airspeed_min_m_s: float
    airspeed_max_m_s: float
    roll_limit_deg: float
    pitch_max_deg: float
    pitch_min_deg: float
    wp_radius_m: float
    glide_slope_min_m: float
    glide_slope_threshold_m: float
    source: str
    assumed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for spec in _SPECS:
            value = getattr(self, spec.field)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"{self.source}: {spec.field} ({spec.name}): must be a finite number, got "
                                 f"{quote_value(value)}")
            reason = spec.check(float(value))
            if reason is not None:
                raise InputError(f"{self.source}: {spec.field} ({spec.name}): {reason}, got {value!r}")
            object.__setattr__(self, spec.field, float(value))
        if self.airspeed_min_m_s > self.airspeed_max_m_s:
            raise InputError(f"{self.source}: airspeed_min_m_s (AIRSPEED_MIN): must be <= airspeed_max_m_s "
                             f"(AIRSPEED_MAX, {self.airspeed_max_m_s:g}), got {self.airspeed_min_m_s:g}")
        object.__setattr__(self, "assumed", tuple(self.assumed))

    @property
    def auto_pitch_max_deg(self) -> float:
        """The largest nose-up pitch in AUTO, degrees: TECS_PITCH_MAX, or PTCH_LIM_MAX_DEG when that is 0."""
        return self.tecs_pitch_max_deg if self.tecs_pitch_max_deg > 0.0 else self.pitch_max_deg

    @property
    def auto_pitch_min_deg(self) -> float:
        """The largest nose-down pitch in AUTO, degrees (negative): TECS_PITCH_MIN, or PTCH_LIM_MIN_DEG when 0."""
        return self.tecs_pitch_min_deg if self.tecs_pitch_min_deg < 0.0 else self.pitch_min_deg

    def turn_radius_m(self, speed_m_s: float) -> float:
        """The radius of a level, coordinated turn at ``speed_m_s`` (m/s) and the roll limit, m: V²/(g·tan φ)."""
        if isinstance(speed_m_s, bool) or not isinstance(speed_m_s, (int, float)) or not (
                math.isfinite(speed_m_s) and speed_m_s > 0):
            raise InputError(f"turn_radius_m: speed_m_s: must be a finite number > 0, got {quote_value(speed_m_s)}")
        return float(speed_m_s) ** 2 / (STANDARD_GRAVITY_M_S2 * math.tan(math.radians(self.roll_limit_deg)))


def _finite_value(values: Mapping[str, float], name: str, source: str) -> float:
    value = values[name]
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number):
        raise InputError(f"{source}: {name}: must be a finite number, got {quote_value(value)}")
    return number


def limits_from_parameters(values: Mapping[str, float], source: str) -> AutopilotLimits:
    """:class:`AutopilotLimits` from ArduPlane parameter values by name (in the parameters' own units).

    Each limit is taken from its current name, else from its older name (converted to SI:
    cm/s and centidegrees divided by 100), else from :data:`ARDUPLANE_DEFAULTS` and its
    current name recorded in ``assumed``.  Other names in ``values`` are ignored.
    :class:`InputError` names ``source`` and the parameter for a value that is not finite or
    out of range.
    """
    fields: dict[str, Any] = {}
    assumed: list[str] = []
    for spec in _SPECS:
        if spec.name in values:
            name, scale = spec.name, 1.0
        elif spec.old_name is not None and spec.old_name in values:
            name, scale = spec.old_name, spec.old_scale
        else:
            fields[spec.field] = ARDUPLANE_DEFAULTS[spec.name]
            assumed.append(spec.name)
            continue
        value = _finite_value(values, name, source) * scale
        reason = spec.check(value)
        if reason is not None:
            shown = f"{values[name]!r}" if scale == 1.0 else f"{values[name]!r} ({value:g} in SI units)"
            raise InputError(f"{source}: {name}: {reason}, got {shown}")
        fields[spec.field] = value
    return AutopilotLimits(**fields, source=source, assumed=tuple(assumed))


_PARM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")
_QGC_FIELDS = 5


def _parse_number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}: value: expected a number, got {quote_value(text)}") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: value: must be finite, got {quote_value(text)}")
    return value


def read_parm_file(path: str | os.PathLike[str]) -> dict[str, float]:
    """The parameters in the parameter file ``path``, ``{name: value}`` in the parameters' own units.

    One parameter a line, as ArduPilot's ``--defaults`` files and MAVProxy write them (``NAME
    VALUE``, any spaces or tabs), as Mission Planner's ``.param`` (``NAME,VALUE``), or as
    QGroundControl's ``.params`` (``SYSID COMPID NAME VALUE TYPE``, tab-separated).  ``#`` starts
    a comment, to the end of the line; blank lines are skipped; a trailing ``@READONLY`` (ArduPilot's
    mark of a default users cannot change) is ignored.  A name given twice keeps its
    last value, as ArduPilot does.  Names are ArduPilot's: an upper-case letter, then upper-case
    letters, digits and ``_``, at most 16 characters.  A bad line is an :class:`InputError`
    ``FILE:LINE: field: reason``; an unreadable file one naming the file.
    """
    name = os.fspath(path)
    data = read_input_bytes(path, what="parameter file", max_bytes=MAX_PARM_FILE_BYTES)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        at = data[: exc.start].count(b"\n") + 1
        raise InputError(f"{name}:{at}: not UTF-8 text (byte 0x{data[exc.start]:02x}); not a parameter file") from None
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        where = f"{name}:{number}"
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")] if "," in line else line.split()
        if len(fields) == 3 and fields[2].upper() == "@READONLY":  # ArduPilot's defaults: a value users cannot change
            fields = fields[:2]
        if len(fields) == _QGC_FIELDS and fields[0].isdigit() and fields[1].isdigit():
            fields = fields[2:4]
        if len(fields) != 2 or not all(fields):
            raise InputError(f"{where}: expected NAME VALUE or NAME,VALUE, got {quote_value(raw.strip())}")
        key, value_text = fields
        if not _PARM_NAME.match(key):
            raise InputError(f"{where}: name: expected an ArduPilot parameter name (an upper-case letter, then "
                             f"upper-case letters, digits, _; at most 16 characters), got {quote_value(key)}")
        values[key] = _parse_number(value_text, f"{where}: {key}")
    return values


def limits_from_parm_file(path: str | os.PathLike[str]) -> AutopilotLimits:
    """:class:`AutopilotLimits` from the parameter file ``path`` (:func:`read_parm_file`); ``source`` is its name."""
    return limits_from_parameters(read_parm_file(path), os.fspath(path))


def fetch_autopilot_limits(conn_or_url: Connection | str, *, options: LinkOptions | None = None,
                           timeout_s: float = 1.0, retries: int = 3) -> AutopilotLimits:
    """:class:`AutopilotLimits` read from the vehicle over MAVLink (:func:`~gcsplan.link.params.read_parameters`).

    ``conn_or_url``: an open connection, or a connection string opened (with ``options``,
    default :class:`~gcsplan.link.options.LinkOptions`) and closed here.  The current names
    are read first, then the older names of the limits the vehicle did not have (older
    firmware); a limit under neither name is assumed at ArduPlane's default.  ``timeout_s``
    and ``retries`` are each request's (see :func:`read_parameters`).  ``source`` is the
    connection string.  Raises :class:`~gcsplan.errors.LinkError` from the link, for a vehicle
    whose heartbeat is not ArduPilot's or that has none of the parameters (not a plane), and
    :class:`~gcsplan.errors.LinkTimeoutError` when the vehicle sends nothing.
    """
    from .link.options import LinkOptions
    from .link.params import read_parameters
    from .link.pymavlink_transport import open_connection

    if isinstance(conn_or_url, str):
        with open_connection(conn_or_url, options or LinkOptions()) as opened:
            return fetch_autopilot_limits(opened, timeout_s=timeout_s, retries=retries)
    link = conn_or_url
    source = str(getattr(link, "url", "link"))
    if link.target_autopilot not in (0, _MAV_AUTOPILOT_ARDUPILOTMEGA):
        raise LinkError(f"{source}: the vehicle's heartbeat says MAV_AUTOPILOT {link.target_autopilot}, not ArduPilot (3); "
                        f"gcsplan reads ArduPlane's limits only")
    values = read_parameters(link, parameter_names(), timeout_s=timeout_s, retries=retries)
    older = [s.old_name for s in _SPECS if s.old_name is not None and s.name not in values]
    if older:
        values.update(read_parameters(link, older, timeout_s=timeout_s, retries=retries))
    if not values:
        raise LinkError(f"{source}: the vehicle answered none of ArduPlane's {len(_SPECS)} limit parameters "
                        f"(TECS_CLMB_MAX, ...): not an ArduPlane?")
    return limits_from_parameters(values, source)


@dataclass(frozen=True, slots=True, kw_only=True)
class LimitMismatch:
    """A scenario limit the autopilot will not fly.

    ``key``: the scenario key (``vehicle.max_climb_m_s``, ``vehicle.speed_m_s[1]``);
    ``parameter``: the ArduPlane parameter that limits it; ``scenario_value`` (None: not set,
    i.e. unlimited) and ``autopilot_value``: the two values in the scenario key's units;
    ``message``: one line saying so.
    """

    key: str
    parameter: str
    scenario_value: float | None
    autopilot_value: float
    message: str


def _check_plane(vehicle: Vehicle) -> None:
    if vehicle.kind is VehicleType.MULTIROTOR:
        raise InputError("autopilot limits: vehicle.type: ArduPlane's limits apply to a 'fixed_wing' or 'vtol' "
                         "vehicle, not 'multirotor'")


def _whence(limits: AutopilotLimits, *names: str) -> str:
    """`` (SOURCE)``, or, for a limit the source did not give, `` (ArduPlane's default; not in SOURCE)``."""
    if any(name in limits.assumed for name in names):
        return f" (ArduPlane's default; not in {limits.source})"
    return f" ({limits.source})"


def compare_with_scenario(limits: AutopilotLimits, vehicle: Vehicle) -> list[LimitMismatch]:
    """The limits of the scenario's ``vehicle`` that exceed the autopilot's ``limits``, one :class:`LimitMismatch` each.

    In this order: ``vehicle.speed_m_s[0]`` below AIRSPEED_MIN, ``vehicle.speed_m_s[1]`` above
    AIRSPEED_MAX, ``vehicle.max_climb_m_s`` above TECS_CLMB_MAX, ``vehicle.max_descent_m_s``
    above TECS_SINK_MAX, ``vehicle.max_bank_deg`` above ROLL_LIMIT_DEG or not set (the planner
    then assumes any turn can be flown).  Each message ends with where the autopilot's value
    came from, or says it is ArduPlane's default when the source did not give it.  An empty
    list: the scenario is flown as planned.  :class:`InputError` for a multirotor vehicle.

    The pitch limits are not compared: V·sin(pitch limit) is no bound on the climb flown.
    Measured in ArduPlane SITL (plane.parm, 10x speed-up, the best climb over 5 s on a leg
    asking for 260 m in 600 m): at 22 m/s with TECS_PITCH_MAX 10 deg, 4.85 m/s (V sin 10° =
    3.82); with the default 15 deg, 4.86 m/s at 22 m/s and 4.63 m/s at 15 m/s (V sin 15° =
    3.88); with TECS_CLMB_MAX 8 and TECS_PITCH_MAX 25, 7.73 m/s.  TECS_CLMB_MAX binds, and
    TECS_SINK_MAX likewise (180 m down in 600 m at 22 m/s: 5.04 m/s with TECS_SINK_MAX 5,
    3.02 m/s with 3).
    """
    _check_plane(vehicle)
    out: list[LimitMismatch] = []
    # (scenario key, its value, parameter, the autopilot's value, True when the scenario's must not be lower)
    bounds = (
        ("vehicle.speed_m_s[0]", vehicle.speed_min_m_s, "AIRSPEED_MIN", limits.airspeed_min_m_s, True),
        ("vehicle.speed_m_s[1]", vehicle.speed_max_m_s, "AIRSPEED_MAX", limits.airspeed_max_m_s, False),
        ("vehicle.max_climb_m_s", vehicle.max_climb_m_s, "TECS_CLMB_MAX", limits.climb_max_m_s, False),
        ("vehicle.max_descent_m_s", vehicle.max_descent_m_s, "TECS_SINK_MAX", limits.sink_max_m_s, False),
    )
    for key, value, parameter, bound, is_minimum in bounds:
        if (value < bound) if is_minimum else (value > bound):
            side = "below" if is_minimum else "above"
            out.append(LimitMismatch(
                key=key, parameter=parameter, scenario_value=value, autopilot_value=bound,
                message=f"{key} {value:g} m/s is {side} the autopilot's {parameter} {bound:g} m/s"
                        f"{_whence(limits, parameter)}"))
    bank = vehicle.max_bank_deg
    if bank is None or bank > limits.roll_limit_deg:
        radius = limits.turn_radius_m(vehicle.speed_max_m_s)
        said = ("is not set (any turn), but the autopilot banks at most" if bank is None
                else f"{bank:g} deg is above the autopilot's")
        out.append(LimitMismatch(
            key="vehicle.max_bank_deg", parameter="ROLL_LIMIT_DEG", scenario_value=bank,
            autopilot_value=limits.roll_limit_deg,
            message=f"vehicle.max_bank_deg {said} ROLL_LIMIT_DEG {limits.roll_limit_deg:g} deg (a turn radius of "
                    f"{radius:.0f} m at speed_m_s[1] {vehicle.speed_max_m_s:g} m/s){_whence(limits, 'ROLL_LIMIT_DEG')}"))
    return out


def capped_vehicle(limits: AutopilotLimits, vehicle: Vehicle) -> Vehicle:
    """The scenario's ``vehicle`` with each limit :func:`compare_with_scenario` reports brought within the autopilot's.

    The speed range is cut to ``[AIRSPEED_MIN, AIRSPEED_MAX]``, the climb and descent rates
    to TECS_CLMB_MAX and TECS_SINK_MAX, the bank limit to ROLL_LIMIT_DEG;
    other fields are kept.  A vehicle already within the limits is returned unchanged.
    :class:`InfeasibleError` when the scenario's speed range lies outside the autopilot's.
    """
    _check_plane(vehicle)
    low = max(vehicle.speed_min_m_s, limits.airspeed_min_m_s)
    high = min(vehicle.speed_max_m_s, limits.airspeed_max_m_s)
    if low > high:
        raise InfeasibleError(
            f"vehicle.speed_m_s: [{vehicle.speed_min_m_s:g}, {vehicle.speed_max_m_s:g}] m/s lies outside the "
            f"autopilot's airspeed range [{limits.airspeed_min_m_s:g}, {limits.airspeed_max_m_s:g}] m/s "
            f"(AIRSPEED_MIN, AIRSPEED_MAX; {limits.source})")
    bank = limits.roll_limit_deg if vehicle.max_bank_deg is None else min(vehicle.max_bank_deg, limits.roll_limit_deg)
    capped = dataclasses.replace(vehicle, speed_min_m_s=low, speed_max_m_s=high,
                                 max_climb_m_s=min(vehicle.max_climb_m_s, limits.climb_max_m_s),
                                 max_descent_m_s=min(vehicle.max_descent_m_s, limits.sink_max_m_s), max_bank_deg=bank)
    return vehicle if capped == vehicle else capped
