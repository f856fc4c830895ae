"""QGC WPL 110 ``.waypoints`` files (Mission Planner, MAVProxy, QGroundControl import).

The first line is ``QGC WPL 110``; every further line is one item, 12 tab-separated fields::

    seq  current  frame  command  param1  param2  param3  param4  lat  lon  alt  autocontinue

Latitude and longitude are written with 10 decimals (the 6 of pymavlink's writer lose
MISSION_ITEM_INT's 1e-7 degree), the other numbers in the shortest form that reads back
to the same float, NaN as ``NaN``.  For ArduPilot the line with seq 0 is the home position
(the autopilot overwrites it); a PX4 mission has no home line, its seq 0 is its first item.

The file records neither the flavour nor, for PX4, the home position, nor the planned
speed, times and distances, nor the vehicle type; it holds mission items only, so a
mission with a geofence or rally points is refused rather than written without them.  :func:`loads` takes the flavour as an argument or infers it:
ArduPilot when the first item is a seq-0 NAV_WAYPOINT in frame 0 (a home line, as Mission
Planner, MAVProxy and QGroundControl write it), else PX4.  Reading, the superseded frame
numbers 5/6/11 become 0/3/10; the terrain frame stays the terrain frame.  The reader keeps
whatever values the file holds (bad ones are :mod:`~gcsplan.mission.validate`'s to report)
and refuses only what it cannot parse, as ``FILE:LINE: FIELD: reason``.
"""

from __future__ import annotations

import math
import re
from typing import Any

from ...errors import MissionFormatError
from ...inputfiles import quote_value
from ...scenario import Autopilot
from ..items import MavCmd, MavFrame, Mission, MissionItem, canonical_frame
from ._common import check_mission_only, check_writable, format_degrees, format_number, item_problem

__all__ = ["HEADER", "dumps", "loads"]

HEADER = "QGC WPL 110"

# (name, kind) of the 12 columns, in file order; names are MissionItem's fields.
_COLUMNS = (
    ("seq", int),
    ("current", int),
    ("frame", int),
    ("command", int),
    ("param1", float),
    ("param2", float),
    ("param3", float),
    ("param4", float),
    ("lat_deg", float),
    ("lon_deg", float),
    ("z_m", float),
    ("autocontinue", int),
)


def _line(item: MissionItem) -> str:
    fields = (
        str(item.seq),
        str(item.current),
        str(canonical_frame(item.frame)),
        str(item.command),
        format_number(item.param1),
        format_number(item.param2),
        format_number(item.param3),
        format_number(item.param4),
        format_degrees(item.lat_deg),
        format_degrees(item.lon_deg),
        format_number(item.z_m),
        str(item.autocontinue),
    )
    return "\t".join(fields)


def dumps(mission: Mission, *, source: str = "mission.waypoints") -> str:
    """The ``.waypoints`` text of ``mission`` (lines end in ``\\n``).

    Raises MissionFormatError (naming ``source``, the item and the value) for a mission that
    cannot be written faithfully; see :func:`~gcsplan.mission.formats.check_writable`.
    Frames are written in their canonical numbers (5/6/11 as 0/3/10).  A mission with a
    geofence or rally points is refused (the file cannot hold them), naming what would be lost.
    """
    check_writable(mission, source)
    check_mission_only(mission, source, ".waypoints")
    lines = [HEADER]
    lines.extend(_line(item) for item in mission.items)
    return "\n".join(lines) + "\n"


_INTEGER = re.compile(r"[+-]?[0-9]{1,20}")
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _parse(source: str, lineno: int, name: str, kind: type, token: str) -> int | float:
    """The number of ``token``: an ASCII integer of at most 20 digits, or a decimal number, ``nan`` or ``inf``.

    A decimal number too large for a float (``1e400``) is refused rather than read as infinity.
    """
    if kind is int:
        if not _INTEGER.fullmatch(token):
            raise MissionFormatError(f"{source}:{lineno}: {name}: expected an integer, got {quote_value(token)}")
        return int(token)
    if not _NUMBER.fullmatch(token):
        raise MissionFormatError(f"{source}:{lineno}: {name}: expected a number, got {quote_value(token)}")
    value = float(token)
    if math.isinf(value) and "n" not in token.lower():
        raise MissionFormatError(f"{source}:{lineno}: {name}: {quote_value(token)} is out of the range of a float (it would read as infinity)")
    return value


def _lines(text: str) -> list[str]:
    """The lines of ``text`` split at ``\\n``, ``\\r\\n`` or ``\\r`` only, so that line numbers are an editor's."""
    lines = re.split(r"\r\n|\r|\n", text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _looks_like_home(item: MissionItem) -> bool:
    return item.seq == 0 and item.command == MavCmd.NAV_WAYPOINT and canonical_frame(item.frame) == MavFrame.GLOBAL


def loads(text: str, source: str = "mission.waypoints", *, autopilot: Autopilot | str | None = None,
          writable: bool = False) -> Mission:
    """Read a ``.waypoints`` text; ``source`` names it in errors.

    ``autopilot`` is the flavour the file was written for; None infers it (ArduPilot if the
    first item is a seq-0 NAV_WAYPOINT in frame 0, else PX4).  For ArduPilot the home
    position is item 0's (its altitude only if item 0 is in frame 0); a PX4 file has none
    (NaN).  Blank lines are skipped; a leading byte-order mark and CRLF line ends are read.
    Raises MissionFormatError ``FILE:LINE: FIELD: reason`` for a wrong header, a line without
    exactly 12 fields, a field that is not a number (integers in ASCII digits, at most 20 of them;
    ``nan`` and ``inf`` are numbers) or a number too large for a float.  With ``writable``, an
    item no writer could write (see :func:`~gcsplan.mission.formats.check_writable`: seq out
    of order, a position out of range, an infinite value...) is refused too, naming its line;
    without it such values are kept for :mod:`~gcsplan.mission.validate` to report.
    """
    lines = _lines(text[1:] if text.startswith("\ufeff") else text)
    if not lines:
        raise MissionFormatError(f"{source}:1: header: expected {HEADER!r}, got an empty file")
    header = lines[0].strip()
    if header != HEADER:
        raise MissionFormatError(f"{source}:1: header: expected {HEADER!r}, got {quote_value(header)}")
    items: list[MissionItem] = []
    line_of: list[int] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        tokens = raw.split()
        if len(tokens) != len(_COLUMNS):
            raise MissionFormatError(f"{source}:{lineno}: fields: expected {len(_COLUMNS)} tab-separated fields, got {len(tokens)}")
        values: dict[str, Any] = {name: _parse(source, lineno, name, kind, token) for (name, kind), token in zip(_COLUMNS, tokens, strict=True)}
        values["frame"] = canonical_frame(values["frame"])
        items.append(MissionItem(**values))
        line_of.append(lineno)
    if writable:
        for index, (item, lineno) in enumerate(zip(items, line_of, strict=True)):
            problem = item_problem(index, item)
            if problem is not None:
                raise MissionFormatError(f"{source}:{lineno}: {problem[0]}: {problem[1]}")

    if autopilot is None:
        flavour = Autopilot.ARDUPILOT if items and _looks_like_home(items[0]) else Autopilot.PX4
    else:
        try:
            flavour = Autopilot(autopilot)
        except ValueError:
            raise ValueError(f"autopilot: expected 'ardupilot' or 'px4', got {quote_value(autopilot)}") from None

    home_lat = home_lon = home_amsl = math.nan
    if flavour is Autopilot.ARDUPILOT and items:
        home = items[0]
        home_lat, home_lon = home.lat_deg, home.lon_deg
        if canonical_frame(home.frame) == MavFrame.GLOBAL:
            home_amsl = home.z_m
    mission = Mission(items=tuple(items), autopilot=flavour, home_lat_deg=home_lat, home_lon_deg=home_lon, home_amsl_m=home_amsl)
    if writable:
        check_writable(mission, source)
    return mission
