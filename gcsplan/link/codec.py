"""Mission items on the wire: :class:`MissionItem` to and from ``MISSION_ITEM_INT``.

Positions travel as int32 ``x``/``y`` = ``round(deg * 1e7)`` in the global frames and as
unscaled integers in ``MAV_FRAME_MISSION`` (params 5/6 of commands without a position,
mavlink.io "Param 5, 6 For Non-Positional Data"); ``z`` and params 1-4 are float32.
The superseded ``_INT`` frame numbers 5/6/11 are read as 0/3/10 (mavlink PR 2092) and the
plain numbers are what gcsplan sends.

``opaque_id`` (a MAVLink 2 extension of ``MISSION_COUNT`` and ``MISSION_ACK``) is newer than
the message definitions of some pymavlink releases; :func:`opaque_id_of` reads it from the
raw payload when the dialect does not decode it.
"""

from __future__ import annotations

import math
import struct
from enum import IntEnum
from typing import Any

from ..mission.items import MissionItem, canonical_frame, degrees_to_int, int_to_degrees

__all__ = [
    "MissionResult",
    "GLOBAL_FRAMES",
    "result_name",
    "item_to_message",
    "message_to_item",
    "float32",
    "opaque_id_of",
]


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT: the ``type`` of a ``MISSION_ACK``."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


# Frames whose x/y are latitude/longitude in 1e-7 degrees inside MISSION_ITEM_INT.
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})

_FLOAT32 = struct.Struct("<f")


def result_name(value: int) -> str:
    """``MAV_MISSION_NO_SPACE (4)`` for 4; ``MAV_MISSION_RESULT 99`` for an unknown value."""
    try:
        return f"MAV_MISSION_{MissionResult(value).name} ({int(value)})"
    except ValueError:
        return f"MAV_MISSION_RESULT {int(value)}"


def float32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a MAVLink float field carries it (NaN stays NaN)."""
    if math.isnan(value):
        return math.nan
    try:
        return float(_FLOAT32.unpack(_FLOAT32.pack(value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def _xy_to_int(value: float, frame: int) -> int:
    if frame in GLOBAL_FRAMES:
        return degrees_to_int(value)
    return round(value)


def item_to_message(mav: Any, item: MissionItem, target_system: int, target_component: int) -> Any:
    """The ``MISSION_ITEM_INT`` of ``item`` addressed to ``target_system``/``target_component``.

    ``mav`` is a pymavlink ``MAVLink`` object (only its ``mission_item_int_encode`` is used).
    The frame is sent as its canonical number (5/6/11 as 0/3/10).
    """
    frame = canonical_frame(item.frame)
    return mav.mission_item_int_encode(
        target_system,
        target_component,
        item.seq,
        frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        _xy_to_int(item.lat_deg, frame),
        _xy_to_int(item.lon_deg, frame),
        item.z_m,
        item.mission_type,
    )


def message_to_item(msg: Any) -> MissionItem:
    """The :class:`MissionItem` of a received ``MISSION_ITEM_INT`` (or deprecated ``MISSION_ITEM``).

    Frames 5/6/11 become 0/3/10.  ``MISSION_ITEM`` carries float degrees (float32 resolution,
    about 1 m); ``MISSION_ITEM_INT`` carries 1e-7 degree integers.
    """
    frame = canonical_frame(int(msg.frame))
    if msg.get_type() == "MISSION_ITEM":
        lat, lon = float(msg.x), float(msg.y)
    elif frame in GLOBAL_FRAMES:
        lat, lon = int_to_degrees(int(msg.x)), int_to_degrees(int(msg.y))
    else:
        lat, lon = float(msg.x), float(msg.y)
    return MissionItem(
        seq=int(msg.seq),
        frame=frame,
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        lat_deg=lat,
        lon_deg=lon,
        z_m=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
    )


# Byte offset of opaque_id in the MAVLink 2 payload (base fields, then the extensions
# mission_type and opaque_id in their XML order).
_OPAQUE_OFFSET = {"MISSION_COUNT": 5, "MISSION_ACK": 4}


def opaque_id_of(msg: Any) -> int:
    """``opaque_id`` of a ``MISSION_COUNT`` or ``MISSION_ACK`` (0 when the sender gives none)."""
    value = getattr(msg, "opaque_id", None)
    if value is not None:
        return int(value)
    offset = _OPAQUE_OFFSET.get(msg.get_type())
    if offset is None:
        return 0
    buf = msg.get_msgbuf()
    if not buf or buf[0] != 0xFD:  # MAVLink 1 has no extensions
        return 0
    payload = bytes(buf[10 : 10 + buf[1]]).ljust(offset + 4, b"\x00")
    return int(struct.unpack_from("<I", payload, offset)[0])
