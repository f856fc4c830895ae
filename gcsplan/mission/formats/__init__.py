"""Mission files: pure codecs and one atomic writer.

Each format is a module with ``dumps(mission, ...) -> str`` and (except GeoJSON)
``loads(text, source=...) -> Mission``:

* :mod:`.waypoints` -- QGC WPL 110 ``.waypoints`` (Mission Planner, MAVProxy);
* :mod:`.qgc_plan` -- QGroundControl ``.plan`` JSON (QGroundControl, MAVSDK);
* :mod:`.geojson` -- GeoJSON of the legs, the items and a flown path (write only).

:func:`read_mission` and :func:`write_mission` choose the format by the file's extension.
Nothing is dropped silently: a format that cannot hold part of a mission (a ``.waypoints``
file and a geofence, say) refuses it with an error naming what would be lost, and
:func:`unrecorded` lists the planning metadata (speeds, vehicle type, ``current`` flags)
that a format does not record, for the caller to report; :func:`prepare_conversion`
(:mod:`.convert`) applies both to a conversion.
Writers check the mission (:func:`check_writable`) before producing any text and write
through :func:`gcsplan.atomicio.write_text_atomic`: a refused mission or a failed write
leaves no file behind.  Every problem is a :class:`~gcsplan.errors.MissionFormatError`
whose message names the file, the line or JSON path or item, the field and the reason.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from ...atomicio import write_text_atomic
from ...errors import MissionFormatError
from ...geofence import GeoFence, RallyPoint
from ...inputfiles import read_input_bytes
from ...scenario import Autopilot
from ..items import MavType, Mission
from . import geojson, qgc_plan, waypoints
from ._common import check_writable
from .convert import Conversion, HomePosition, prepare_conversion, unrecorded

__all__ = [
    "FORMATS",
    "MAX_MISSION_BYTES",
    "Conversion",
    "HomePosition",
    "MavType",
    "check_writable",
    "format_of",
    "geojson",
    "prepare_conversion",
    "qgc_plan",
    "read_mission",
    "unrecorded",
    "waypoints",
    "write_mission",
]

#: Largest mission file read, bytes (64 MiB): 65 535 waypoints, the most MAVLink can number, are
#: 4.5 MB as ``.waypoints`` and 38 MB as ``.plan`` (measured).
MAX_MISSION_BYTES = 64 * 1024 * 1024

#: File extension -> format name; ``geojson`` is written only.
FORMATS = {".waypoints": "waypoints", ".plan": "plan", ".geojson": "geojson"}


def format_of(path: str | os.PathLike[str]) -> str:
    """The format name of ``path`` by its extension (case-insensitive), or MissionFormatError."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        known = ", ".join(FORMATS)
        raise MissionFormatError(f"{path}: extension: unknown mission format {suffix or '(none)'!r}, expected one of {known}")
    return FORMATS[suffix]


def read_mission(path: str | os.PathLike[str], *, autopilot: Autopilot | str | None = None,
                 writable: bool = False) -> Mission:
    """Read the mission file at ``path`` (``.waypoints`` or ``.plan``).

    ``autopilot`` is the flavour of a ``.waypoints`` file (which does not record it); None
    infers it (see :func:`gcsplan.mission.formats.waypoints.loads`).  A ``.plan`` names its
    flavour and must agree with ``autopilot`` if given.  With ``writable`` the items are also
    held to what every writer needs (:func:`check_writable`), each refusal naming this file and
    the item's line or JSON path: the check to make before converting the mission to another
    file (``gcsplan export``); without it, values a vehicle would refuse are kept for
    :func:`gcsplan.mission.validate.validate_mission` to report.  Raises MissionFormatError for
    a file that is missing, a directory, unreadable, larger than :data:`MAX_MISSION_BYTES` or
    not UTF-8, naming it.
    """
    kind = format_of(path)
    if kind == "geojson":
        raise MissionFormatError(f"{path}: extension: GeoJSON is written only; read a .waypoints or .plan file")
    raw = read_input_bytes(path, what="mission file", max_bytes=MAX_MISSION_BYTES, error=MissionFormatError)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MissionFormatError(f"{path}: encoding: not UTF-8 text (byte {exc.start})") from None
    source = str(path)
    if kind == "waypoints":
        return waypoints.loads(text, source, autopilot=autopilot, writable=writable)
    mission = qgc_plan.loads(text, source, writable=writable)
    if autopilot is not None and Autopilot(autopilot) is not mission.autopilot:
        raise MissionFormatError(
            f"{path}: mission.firmwareType: the plan is for {mission.autopilot.value}, not {Autopilot(autopilot).value}"
        )
    return mission


def write_mission(
    mission: Mission,
    path: str | os.PathLike[str],
    *,
    vehicle_type: int | None = None,
    geofence: GeoFence | None = None,
    rally_points: tuple[RallyPoint, ...] | None = None,
    path_lat_lon_alt: ArrayLike | None = None,
) -> Path:
    """Write ``mission`` to ``path`` in the format of its extension, atomically; return the path.

    ``vehicle_type`` (MAV_TYPE), ``geofence`` and ``rally_points`` replace the mission's when
    given (e.g. a scenario's, :attr:`gcsplan.scenario.Scenario.geofence`); ``.plan`` records all
    three, ``.geojson`` the fence and rally points, and ``.waypoints`` refuses a fence or rally
    points (it cannot hold them).  ``path_lat_lon_alt`` ((3, n) lat, lon
    degrees, alt m AMSL: a dense flown path) by ``.geojson``.  The whole text is made (and
    the mission checked) before the file is touched.  Raises MissionFormatError for a mission
    the format cannot hold and for a failed write; neither leaves a file behind.
    """
    kind = format_of(path)
    source = str(path)
    overrides: dict[str, Any] = {}
    if vehicle_type is not None:
        overrides["vehicle_type"] = vehicle_type
    if geofence is not None:
        overrides["geofence"] = geofence
    if rally_points is not None:
        overrides["rally_points"] = tuple(rally_points)
    if overrides:
        mission = dataclasses.replace(mission, **overrides)
    if kind == "waypoints":
        text = waypoints.dumps(mission, source=source)
    elif kind == "plan":
        text = qgc_plan.dumps(mission, source=source)
    else:
        text = geojson.dumps(mission, path_lat_lon_alt, source=source)
    try:
        return write_text_atomic(path, text)
    except OSError as exc:
        raise MissionFormatError(f"{path}: cannot write: {exc.strerror or exc}") from None

