"""Compare a mission as uploaded with the mission read back from the vehicle.

Tolerances are those of the wire and of the autopilots' storage: latitude and longitude to
one unit of ``MISSION_ITEM_INT`` (1e-7 degree), params 1-4 and altitudes as float32, and
for ArduPilot altitudes to 1 cm (AP_Mission stores them as integer centimetres) with the
home item (seq 0 of a mission, replaced by the vehicle's home) not compared.  The
``current`` flag is not compared (on download it marks the vehicle's current item), nor is
the frame of an item without a position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from ..mission.items import Mission, MissionItem, MissionType, canonical_frame, is_position_command
from ..scenario import Autopilot
from .codec import GLOBAL_FRAMES, float32
from .protocol import DownloadResult

__all__ = ["ItemMismatch", "VerifyResult", "compare_missions", "ARDUPILOT_ALTITUDE_TOLERANCE_M"]

ARDUPILOT_ALTITUDE_TOLERANCE_M = 0.01

# Fence vertices/circles, rally points and DO_SET_ROI_LOCATION carry positions too.
_POSITIONED_EXTRA = frozenset({195, 5000, 5001, 5002, 5003, 5004, 5100})


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemMismatch:
    """One difference: item ``seq`` (None for the item count or the plan id), ``field``, the two values."""

    seq: Optional[int]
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


def _xy(value: float, frame: int) -> int:
    return int(round(value * 1e7)) if frame in GLOBAL_FRAMES else int(round(value))


def compare_items(uploaded: MissionItem, on_board: MissionItem, *, altitude_tolerance_m: float = 0.0) -> list[ItemMismatch]:
    """The differences between two items (see the module docstring for the tolerances)."""
    seq = uploaded.seq
    out: list[ItemMismatch] = []

    def differ(field: str, a: object, b: object) -> None:
        out.append(ItemMismatch(seq=seq, field=field, uploaded=a, on_board=b))

    if uploaded.command != on_board.command:
        differ("command", uploaded.command, on_board.command)
        return out
    positioned = _has_position(uploaded)
    frame_a, frame_b = canonical_frame(uploaded.frame), canonical_frame(on_board.frame)
    if positioned and frame_a != frame_b:
        differ("frame", frame_a, frame_b)
    if uploaded.autocontinue != on_board.autocontinue:
        differ("autocontinue", uploaded.autocontinue, on_board.autocontinue)
    if uploaded.mission_type != on_board.mission_type:
        differ("mission_type", uploaded.mission_type, on_board.mission_type)
    for name in ("param1", "param2", "param3", "param4"):
        a, b = getattr(uploaded, name), getattr(on_board, name)
        if not _same_float(a, b):
            differ(name, float32(a), float32(b))
    for name in ("lat_deg", "lon_deg"):
        a, b = getattr(uploaded, name), getattr(on_board, name)
        if abs(_xy(a, frame_a) - _xy(b, frame_b)) > (1 if frame_a in GLOBAL_FRAMES else 0):
            differ(name, a, b)
    if not _same_float(uploaded.z_m, on_board.z_m, altitude_tolerance_m if positioned else 0.0):
        differ("z_m", float32(uploaded.z_m), float32(on_board.z_m))
    return out


def compare_missions(uploaded: Mission, on_board: Mission, *, autopilot: Optional[Autopilot] = None,
                     opaque_id: int = 0, on_board_opaque_id: int = 0) -> tuple[tuple[ItemMismatch, ...], tuple[str, ...]]:
    """``(mismatches, not_compared)`` between ``uploaded`` and ``on_board``.

    ``autopilot`` (default ``uploaded.autopilot``) picks the tolerances: ArduPilot skips the
    home item of a mission and allows 1 cm in altitude.  The plan ids are compared when both
    are non-zero.
    """
    autopilot = Autopilot(autopilot if autopilot is not None else uploaded.autopilot)
    ardupilot = autopilot is Autopilot.ARDUPILOT
    mismatches: list[ItemMismatch] = []
    skipped: list[str] = []
    if len(uploaded.items) != len(on_board.items):
        mismatches.append(ItemMismatch(seq=None, field="item count", uploaded=len(uploaded.items), on_board=len(on_board.items)))
    home_item = ardupilot and uploaded.mission_type == MissionType.MISSION
    for a, b in zip(uploaded.items, on_board.items):
        if home_item and a.seq == 0:
            skipped.append("item 0: the home position, which ArduPilot replaces")
            continue
        mismatches.extend(compare_items(a, b, altitude_tolerance_m=ARDUPILOT_ALTITUDE_TOLERANCE_M if ardupilot else 0.0))
    if opaque_id and on_board_opaque_id:
        if opaque_id != on_board_opaque_id:
            mismatches.append(ItemMismatch(seq=None, field="opaque_id", uploaded=opaque_id, on_board=on_board_opaque_id))
    elif on_board_opaque_id:
        skipped.append("opaque_id: no plan id from the upload to compare with")
    else:
        skipped.append("opaque_id: the vehicle gives none")
    return tuple(mismatches), tuple(skipped)
