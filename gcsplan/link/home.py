"""The vehicle's home: what its relative altitudes (MAV_FRAME_GLOBAL_RELATIVE_ALT) are relative to.

An autopilot flies frame-3 altitudes above the home it takes when it arms, not above the
home gcsplan planned with.  :func:`read_home` asks the vehicle for ``HOME_POSITION``
(``MAV_CMD_REQUEST_MESSAGE`` 242, or the older ``MAV_CMD_GET_HOME_POSITION`` when that is
refused) and, while no home is set (ArduPlane sets it about 10 s after boot, once its GPS
has a fix), falls back on the GPS position of ``GPS_RAW_INT`` with a 3D fix.
:func:`home_mismatch` compares it with a mission's planned home.

Units: degrees WGS84, metres above mean sea level (``HOME_POSITION.altitude`` and
``GPS_RAW_INT.alt`` are millimetres AMSL on the wire).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..mission.items import Mission, canonical_frame
from .connection import Connection
from .options import LinkOptions

__all__ = ["VehicleHome", "read_home", "home_mismatch", "uses_relative_altitudes", "DEFAULT_HOME_TOLERANCE_M"]

DEFAULT_HOME_TOLERANCE_M = 5.0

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


def home_mismatch(mission: Mission, home: VehicleHome, tolerance_m: float) -> str | None:
    """Why ``mission``'s relative altitudes would be flown off by more than ``tolerance_m`` metres, or None.

    Compares the vehicle's home altitude with the mission's planned ``home_amsl_m`` (None
    when the mission has no planned home: nothing to compare).
    """
    planned = mission.home_amsl_m
    if not math.isfinite(planned):
        return None
    offset = home.amsl_m - planned
    if abs(offset) <= tolerance_m:
        return None
    what = "home" if home.source == "HOME_POSITION" else "GPS position (no home set yet)"
    return (f"home: the vehicle's {what} is at {home.amsl_m:.2f} m AMSL, the mission was planned from "
            f"{planned:.2f} m AMSL: its relative altitudes would be flown {abs(offset):.2f} m "
            f"{'higher' if offset > 0 else 'lower'} than planned (more than the {tolerance_m:g} m tolerance)")
