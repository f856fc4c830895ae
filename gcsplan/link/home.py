"""The vehicle's home: what its relative altitudes (MAV_FRAME_GLOBAL_RELATIVE_ALT) are relative to.

An autopilot flies frame-3 altitudes above the home it takes when it arms, not above the
home gcsplan planned with.  :func:`read_home` asks the vehicle for ``HOME_POSITION``
(``MAV_CMD_REQUEST_MESSAGE`` 242, or the older ``MAV_CMD_GET_HOME_POSITION`` when that is
refused) and, while no home is set (ArduPlane sets it about 10 s after boot, once its GPS
has a fix), falls back on the GPS position of ``GPS_RAW_INT`` with a 3D fix.
:func:`home_mismatch` compares it with a mission's planned home (altitude, and horizontal
distance on the WGS84 ellipsoid); :func:`check_vehicle_home` does both before an upload, as
:func:`gcsplan.upload_mission` (its ``home_check``, a :class:`HomeCheck`) and ``gcsplan
upload`` do.

Units: degrees WGS84, metres above mean sea level (``HOME_POSITION.altitude`` and
``GPS_RAW_INT.alt`` are millimetres AMSL on the wire), horizontal distances in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import LinkError
from ..mission.items import Mission, canonical_frame
from .connection import Connection
from .options import LinkOptions

__all__ = [
    "VehicleHome",
    "HomeCheck",
    "HomeMismatchError",
    "read_home",
    "home_mismatch",
    "check_vehicle_home",
    "uses_relative_altitudes",
    "DEFAULT_HOME_TOLERANCE_M",
    "DEFAULT_HOME_DISTANCE_M",
    "DEFAULT_HOME_CHECK",
]

DEFAULT_HOME_TOLERANCE_M = 5.0
DEFAULT_HOME_DISTANCE_M = 50.0

_MAV_CMD_GET_HOME_POSITION = 410
_MAV_CMD_REQUEST_MESSAGE = 512
_MSG_ID_HOME_POSITION = 242
_MAV_RESULT_ACCEPTED = 0
_GPS_FIX_3D = 3
_FRAME_RELATIVE = 3


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleHome:
    """Where the vehicle's relative altitudes start: ``lat_deg``, ``lon_deg``, ``amsl_m`` (metres AMSL).

    ``source``: ``"HOME_POSITION"`` (the vehicle's home) or ``"GPS_RAW_INT"`` (its GPS
    position: no home is set yet, it will be taken there or where the vehicle arms).
    """

    lat_deg: float
    lon_deg: float
    amsl_m: float
    source: str


class HomeMismatchError(LinkError):
    """The vehicle's home is not the one the mission was planned from (altitude or position).

    ``home``: the vehicle's :class:`VehicleHome`; ``reason``: the one-line comparison (the
    message without its ``upload:`` prefix and hint).
    """

    def __init__(self, message: str, *, home: VehicleHome, reason: str) -> None:
        super().__init__(message)
        self.home = home
        self.reason = reason


@dataclass(frozen=True, slots=True, kw_only=True)
class HomeCheck:
    """How an upload compares the vehicle's home with the mission's planned home.

    Only missions (not fences or rally points) with an item in MAV_FRAME_GLOBAL_RELATIVE_ALT
    and a planned home (``Mission.home_amsl_m``, and for the distance its latitude and
    longitude) are checked; the vehicle is asked for its home first (:func:`read_home`, at
    most ``2 * LinkOptions.timeout_s``).

    ``altitude_tolerance_m`` (5 m): the largest difference of home altitudes, which shifts
    every relative altitude flown; ``distance_m`` (50 m): the largest horizontal distance
    between the two homes (a vehicle armed elsewhere takes off, and returns, elsewhere);
    ``allow_mismatch`` (False): upload anyway, the difference noted in
    ``UploadResult.notes``; ``require_home`` (False): refuse when the vehicle reports
    neither a home nor a GPS fix (by default the upload goes on, noted).
    """

    altitude_tolerance_m: float = DEFAULT_HOME_TOLERANCE_M
    distance_m: float = DEFAULT_HOME_DISTANCE_M
    allow_mismatch: bool = False
    require_home: bool = False

    def __post_init__(self) -> None:
        for name in ("altitude_tolerance_m", "distance_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0.0:
                raise ValueError(f"HomeCheck: {name}: must be a number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("allow_mismatch", "require_home"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"HomeCheck: {name}: must be True or False, got {getattr(self, name)!r}")


#: The check :func:`gcsplan.upload_mission` makes unless told otherwise.
DEFAULT_HOME_CHECK = HomeCheck()


def uses_relative_altitudes(mission: Mission) -> bool:
    """True if an item of ``mission`` (a mission, not a fence or rally) has its altitude relative to home."""
    return mission.mission_type == 0 and any(canonical_frame(it.frame) == _FRAME_RELATIVE for it in mission.items)


def _request(connection: Connection, command: int, param1: float) -> None:
    mav = connection.mav
    connection.send(mav.command_long_encode(connection.target_system, connection.target_component, command, 0,
                                            param1, 0, 0, 0, 0, 0, 0))


def _from_target(msg: Any, connection: Connection) -> bool:
    return bool(msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == connection.target_system)


def read_home(connection: Connection, options: LinkOptions = LinkOptions()) -> VehicleHome | None:
    """The vehicle's home, its GPS position if no home is set, or None if it gives neither.

    Waits at most ``2 * options.timeout_s`` seconds (the request is repeated once after
    ``options.timeout_s``): less once ``HOME_POSITION`` arrives, or once the vehicle has
    refused both home requests and sent a GPS fix.
    """
    start = connection.clock()
    deadline = start + 2 * options.timeout_s
    _request(connection, _MAV_CMD_REQUEST_MESSAGE, _MSG_ID_HOME_POSITION)
    repeat_at = start + options.timeout_s
    refused: set[int] = set()
    gps: VehicleHome | None = None
    while True:
        now = connection.clock()
        if now >= deadline or (len(refused) == 2 and gps is not None):
            return gps
        if now >= repeat_at:
            repeat_at = float("inf")
            _request(connection, _MAV_CMD_REQUEST_MESSAGE, _MSG_ID_HOME_POSITION)
        msg = connection.receive(min(deadline, repeat_at) - now)
        if msg is None or not _from_target(msg, connection):
            continue
        kind = msg.get_type()
        if kind == "HOME_POSITION":
            return VehicleHome(lat_deg=int(msg.latitude) / 1e7, lon_deg=int(msg.longitude) / 1e7,
                               amsl_m=int(msg.altitude) / 1000.0, source="HOME_POSITION")
        if kind == "GPS_RAW_INT" and int(msg.fix_type) >= _GPS_FIX_3D:
            gps = VehicleHome(lat_deg=int(msg.lat) / 1e7, lon_deg=int(msg.lon) / 1e7, amsl_m=int(msg.alt) / 1000.0,
                              source="GPS_RAW_INT")
        elif kind == "COMMAND_ACK" and int(msg.result) != _MAV_RESULT_ACCEPTED:
            command = int(msg.command)
            if command in (_MAV_CMD_REQUEST_MESSAGE, _MAV_CMD_GET_HOME_POSITION) and command not in refused:
                refused.add(command)
                if command == _MAV_CMD_REQUEST_MESSAGE:
                    _request(connection, _MAV_CMD_GET_HOME_POSITION, 0)


def home_distance_m(mission: Mission, home: VehicleHome) -> float:
    """Horizontal distance (metres, WGS84 geodesic) from ``mission``'s planned home to ``home``; NaN if either is unknown."""
    coords = (mission.home_lat_deg, mission.home_lon_deg, home.lat_deg, home.lon_deg)
    if not all(math.isfinite(v) for v in coords):
        return math.nan
    from ..geo import geodesic_distance_m  # pyproj only when a position is compared

    return float(geodesic_distance_m(*coords))


def home_mismatch(mission: Mission, home: VehicleHome, tolerance_m: float,
                  distance_m: float = math.inf) -> str | None:
    """Why ``mission`` would not be flown as planned from the vehicle's ``home``, in one line, or None.

    Compares the vehicle's home altitude with the mission's planned ``home_amsl_m`` (more
    than ``tolerance_m`` metres apart: every relative altitude is off by the difference),
    then the horizontal distance between the two homes (more than ``distance_m`` metres).
    A planned value that is unknown (NaN) is not compared.
    """
    what = "home" if home.source == "HOME_POSITION" else "GPS position (no home set yet)"
    planned = mission.home_amsl_m
    if math.isfinite(planned):
        offset = home.amsl_m - planned
        if abs(offset) > tolerance_m:
            return (f"home: the vehicle's {what} is at {home.amsl_m:.2f} m AMSL, the mission was planned from "
                    f"{planned:.2f} m AMSL: its relative altitudes would be flown {abs(offset):.2f} m "
                    f"{'higher' if offset > 0 else 'lower'} than planned (more than the {tolerance_m:g} m tolerance)")
    distance = home_distance_m(mission, home)
    if distance > distance_m:
        return (f"home: the vehicle's {what} at {home.lat_deg:.7f}, {home.lon_deg:.7f} is {distance:.1f} m from the "
                f"planned home at {mission.home_lat_deg:.7f}, {mission.home_lon_deg:.7f} (more than the "
                f"{distance_m:g} m horizontal tolerance)")
    return None


def check_vehicle_home(connection: Connection, mission: Mission, options: LinkOptions = LinkOptions(),
                       check: HomeCheck | None = None, *, hint: str = "",
                       without_plan: bool = False) -> tuple[VehicleHome | None, str | None]:
    """Read the vehicle's home before uploading ``mission`` and compare it with the planned one.

    Returns ``(home, note)``: ``home`` is the vehicle's :class:`VehicleHome` (None when the
    mission needs no check, or the vehicle gave neither a home nor a GPS fix), ``note`` a
    line for the user when the upload goes on without a check or despite a difference (None
    otherwise).  Raises :class:`HomeMismatchError` for a difference ``check`` does not allow,
    and :class:`~gcsplan.errors.LinkError` when ``check.require_home`` and the vehicle gave
    no home.  ``hint`` is appended to those messages (the CLI names its flag).
    Nothing is asked of the vehicle for a mission without relative altitudes, nor for one
    without a planned home unless ``without_plan`` (the CLI reports the vehicle's home anyway).
    """
    check = DEFAULT_HOME_CHECK if check is None else check
    planned = (mission.home_amsl_m, mission.home_lat_deg, mission.home_lon_deg)
    if not uses_relative_altitudes(mission) or not (without_plan or any(math.isfinite(v) for v in planned)):
        return None, None
    home = read_home(connection, options)
    if home is None:
        unchecked = "home: the vehicle reported neither HOME_POSITION nor a GPS fix"
        if check.require_home:
            raise LinkError(f"upload: {unchecked}: its home cannot be checked{hint}")
        return None, f"{unchecked}: relative altitudes not checked against its home"
    problem = home_mismatch(mission, home, check.altitude_tolerance_m, check.distance_m)
    if problem is None:
        return home, None
    if not check.allow_mismatch:
        raise HomeMismatchError(f"upload: {problem}{hint}", home=home, reason=problem)
    return home, problem
