"""Compare a mission as uploaded with the mission read back from the vehicle, as the vehicle stores it.

A correct upload must never be reported as different and a wrong one always, so each field
is compared with what the autopilot in hand makes of it, not within a tolerance:

* every autopilot: params 1-4 and altitudes travel as float32, latitude and longitude as
  1e-7 degree integers (one unit of slack for autopilots other than ArduPilot);
* ArduPilot (``AP_Mission``; measured on ArduPlane 4.7 SITL): latitude and longitude come
  back exactly; altitudes are stored as whole centimetres, ``int32(z * 100)`` in float32,
  truncated toward zero (65.70 comes back as 65.69, -3.337 as -3.33), so the on-board value
  must be exactly that many centimetres; the home item (seq 0, replaced by the vehicle's
  home) is not compared;
* ArduPilot's fence and rally points (``AC_PolyFence_loader``, ``AP_Rally``; measured on
  ArduPlane 4.7 SITL) keep no ``autocontinue`` (read back 0); the fence's breach return
  point keeps its latitude and longitude only (its altitude is the FENCE_RET_ALT parameter;
  read back as frame 0, altitude 0), vertices and circles have no altitude; a rally point's
  altitude is stored in whole metres, ``int16(z)``, truncated toward zero (75.125 -> 75);
* ArduPlane (ArduPilot with a fixed-wing heartbeat, MAV_TYPE 1) packs some params
  (:data:`ARDUPLANE_PARAMS`): a waypoint keeps its acceptance and pass radii as bytes and
  drops its hold time and yaw; takeoff pitch and loiter radius are whole numbers.

The ``current`` flag is not compared (on download it marks the vehicle's current item), nor
is the frame of an item without a position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..mission.items import Mission, MissionItem, MissionType, canonical_frame, is_position_command
from ..scenario import Autopilot
from .codec import GLOBAL_FRAMES, float32
from .protocol import DownloadResult

__all__ = ["ItemMismatch", "VerifyResult", "compare_missions", "ardupilot_stored_cm", "ARDUPLANE_PARAMS",
           "MAV_TYPE_FIXED_WING"]

MAV_TYPE_FIXED_WING = 1

# Fence vertices/circles, rally points and DO_SET_ROI_LOCATION carry positions too.
_POSITIONED_EXTRA = frozenset({195, 5000, 5001, 5002, 5003, 5004, 5100})


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemMismatch:
    """One difference: item ``seq`` (None for the item count or the plan id), ``field``, the two values."""

    seq: int | None
    field: str
    uploaded: object
    on_board: object

    def __str__(self) -> str:
        where = f"item {self.seq}: " if self.seq is not None else ""
        return f"{where}{self.field}: uploaded {self.uploaded!r}, on board {self.on_board!r}"


@dataclass(frozen=True, slots=True, kw_only=True)
class VerifyResult:
    """The outcome of reading a mission back (a difference is data, not an exception).

    ``ok``: no difference; ``mismatches``: every difference found; ``not_compared``: what was
    skipped and why; ``opaque_id``: the plan id the upload's ACK gave (0: none),
    ``on_board_opaque_id``: the one the download's ``MISSION_COUNT`` gave; ``download``: the
    download itself.
    """

    ok: bool
    item_count: int
    on_board_count: int
    mismatches: tuple[ItemMismatch, ...]
    not_compared: tuple[str, ...]
    opaque_id: int
    on_board_opaque_id: int
    download: DownloadResult

    @property
    def message(self) -> str:
        """One line: ``verify: 12 items match`` or ``verify: 2 differences: item 3: z_m: ...; ...``."""
        if self.ok:
            return f"verify: {self.item_count} items match"
        n = len(self.mismatches)
        shown = "; ".join(str(m) for m in self.mismatches[:5])
        more = f"; and {n - 5} more" if n > 5 else ""
        return f"verify: {n} difference{'s' if n != 1 else ''}: {shown}{more}"


def _has_position(item: MissionItem) -> bool:
    return is_position_command(item.command) or item.command in _POSITIONED_EXTRA


def _same_float(a: float, b: float, tolerance: float = 0.0) -> bool:
    a, b = float32(a), float32(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b or abs(a - b) <= tolerance


def ardupilot_stored_cm(z_m: float) -> frozenset[int]:
    """The whole centimetres ArduPilot stores for an altitude ``z_m`` (metres) sent as float32.

    ``AP_Mission`` converts ``packet.z * 100.0f`` to an int32, truncating toward zero.  The
    product is taken in float32; the double-precision product is accepted too (they differ
    only where ``z * 100`` lies within float32 rounding of a whole number).
    """
    z = float32(z_m)
    if not math.isfinite(z):
        return frozenset()
    return frozenset({math.trunc(float32(z * 100.0)), math.trunc(z * 100.0)})


def _on_board_cm(z_m: float) -> int | None:
    z = float32(z_m)
    return round(z * 100.0) if math.isfinite(z) else None


def _byte(value: float) -> float:
    # uint16 cast of the float (a negative value wraps), then capped at 255
    return float(min(255, math.trunc(value) & 0xFFFF)) if math.isfinite(value) else value


def _whole(value: float) -> float:
    return float(math.trunc(value)) if math.isfinite(value) else value


def _dropped(value: float) -> float:
    return 0.0


# (MAV_CMD, param number) -> what ArduPlane reads back for an uploaded value (measured on
# ArduPlane 4.7 SITL, ../shared/sitl): NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_TAKEOFF.
ARDUPLANE_PARAMS = {
    (16, 1): _dropped, (16, 2): _byte, (16, 3): _byte, (16, 4): _dropped,
    (17, 3): _whole,
    (22, 1): _whole,
}


def _xy(value: float, frame: int) -> int:
    return round(value * 1e7) if frame in GLOBAL_FRAMES else round(value)


def compare_items(uploaded: MissionItem, on_board: MissionItem, *, autopilot: Autopilot = Autopilot.PX4,
                  vehicle_type: int = 0) -> list[ItemMismatch]:
    """The differences between two items, each field as ``autopilot`` stores it (see the module docstring).

    ``vehicle_type``: the vehicle's MAV_TYPE (1, fixed wing, selects ArduPlane's param rules).
    """
    ardupilot = autopilot is Autopilot.ARDUPILOT
    plane = ardupilot and vehicle_type == MAV_TYPE_FIXED_WING
    seq = uploaded.seq
    out: list[ItemMismatch] = []

    def differ(field: str, a: object, b: object) -> None:
        out.append(ItemMismatch(seq=seq, field=field, uploaded=a, on_board=b))

    if uploaded.command != on_board.command:
        differ("command", uploaded.command, on_board.command)
        return out
    positioned = _has_position(uploaded)
    frame_a, frame_b = canonical_frame(uploaded.frame), canonical_frame(on_board.frame)
    fence = ardupilot and uploaded.mission_type == MissionType.FENCE
    rally = ardupilot and uploaded.mission_type == MissionType.RALLY
    if positioned and frame_a != frame_b and not fence:
        differ("frame", frame_a, frame_b)
    if uploaded.autocontinue != on_board.autocontinue and not (fence or rally):
        differ("autocontinue", uploaded.autocontinue, on_board.autocontinue)
    if uploaded.mission_type != on_board.mission_type:
        differ("mission_type", uploaded.mission_type, on_board.mission_type)
    for number, name in enumerate(("param1", "param2", "param3", "param4"), start=1):
        a, b = getattr(uploaded, name), getattr(on_board, name)
        stored = ARDUPLANE_PARAMS.get((uploaded.command, number)) if plane else None
        if not _same_float(stored(float32(a)) if stored else a, b):
            differ(name, float32(a), float32(b))
    slack = 1 if frame_a in GLOBAL_FRAMES and not ardupilot else 0
    for name in ("lat_deg", "lon_deg"):
        a, b = getattr(uploaded, name), getattr(on_board, name)
        if abs(_xy(a, frame_a) - _xy(b, frame_b)) > slack:
            differ(name, a, b)
    if fence:
        pass  # no altitude on board (see the module docstring)
    elif rally:
        if not _same_float(_whole(float32(uploaded.z_m)), on_board.z_m):
            differ("z_m", float32(uploaded.z_m), float32(on_board.z_m))
    elif ardupilot and positioned and frame_a in GLOBAL_FRAMES:
        if _on_board_cm(on_board.z_m) not in ardupilot_stored_cm(uploaded.z_m):
            differ("z_m", float32(uploaded.z_m), float32(on_board.z_m))
    elif not _same_float(uploaded.z_m, on_board.z_m):
        differ("z_m", float32(uploaded.z_m), float32(on_board.z_m))
    return out


def compare_missions(uploaded: Mission, on_board: Mission, *, autopilot: Autopilot | None = None,
                     vehicle_type: int = 0, opaque_id: int = 0,
                     on_board_opaque_id: int = 0) -> tuple[tuple[ItemMismatch, ...], tuple[str, ...]]:
    """``(mismatches, not_compared)`` between ``uploaded`` and ``on_board``.

    ``autopilot`` (default ``uploaded.autopilot``) and ``vehicle_type`` (the heartbeat's
    MAV_TYPE, 0 if unknown) pick the storage rules of the module docstring: ArduPilot skips
    the home item of a mission and compares altitudes in its truncated whole centimetres.
    The plan ids are compared when both are non-zero.
    """
    autopilot = Autopilot(autopilot if autopilot is not None else uploaded.autopilot)
    ardupilot = autopilot is Autopilot.ARDUPILOT
    mismatches: list[ItemMismatch] = []
    skipped: list[str] = []
    if len(uploaded.items) != len(on_board.items):
        mismatches.append(ItemMismatch(seq=None, field="item count", uploaded=len(uploaded.items), on_board=len(on_board.items)))
    home_item = ardupilot and uploaded.mission_type == MissionType.MISSION
    for a, b in zip(uploaded.items, on_board.items, strict=False):  # a count mismatch is reported above
        if home_item and a.seq == 0:
            skipped.append("item 0: the home position, which ArduPilot replaces")
            continue
        mismatches.extend(compare_items(a, b, autopilot=autopilot, vehicle_type=vehicle_type))
    if opaque_id and on_board_opaque_id:
        if opaque_id != on_board_opaque_id:
            mismatches.append(ItemMismatch(seq=None, field="opaque_id", uploaded=opaque_id, on_board=on_board_opaque_id))
    elif on_board_opaque_id:
        skipped.append("opaque_id: no plan id from the upload to compare with")
    else:
        skipped.append("opaque_id: the vehicle gives none")
    return tuple(mismatches), tuple(skipped)
