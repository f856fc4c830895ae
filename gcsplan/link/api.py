"""The link's public functions: upload, download, clear and verify a mission.

Each takes either an open :class:`~gcsplan.link.connection.Connection` (used as it is and
left open) or a pymavlink connection string, which is opened with ``options``, used for the
one transfer and closed.  To upload and verify over one link, open it once::

    with gcsplan.open_connection("udpout:127.0.0.1:14550", options) as link:
        result = gcsplan.upload_mission(link, mission, options)
        check = gcsplan.verify_mission(link, mission, options, opaque_id=result.opaque_id)
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Union

from ..errors import InputError, LinkError
from ..mission.items import Mission, MissionItem, MissionType, canonical_frame, is_position_command
from ..scenario import Autopilot
from .codec import GLOBAL_FRAMES, MissionResult
from .connection import Connection
from .home import DEFAULT_HOME_CHECK, HomeCheck, check_vehicle_home
from .options import LinkOptions
from .protocol import (
    ClearMachine,
    ClearResult,
    UploadMachine,
    UploadResult,
    autopilot_of,
    drive,
    mission_type_name,
    run_clear,
    run_download,
)
from .pymavlink_transport import open_connection
from .verify import VerifyResult, compare_missions

__all__ = ["upload_mission", "download_mission", "clear_mission", "verify_mission", "check_mission"]

Progress = Callable[[int, int], None]
ConnectionOrUrl = Union[Connection, str, "os.PathLike[str]"]


@contextmanager
def _connected(connection_or_url: ConnectionOrUrl, options: LinkOptions) -> Iterator[Connection]:
    if isinstance(connection_or_url, (str, os.PathLike)):
        link = open_connection(os.fspath(connection_or_url), options)
        try:
            yield link
        finally:
            link.close()
    else:
        yield connection_or_url


def _check_type(where: str, mission_type: object, allowed: tuple[int, ...]) -> int:
    if isinstance(mission_type, bool) or not isinstance(mission_type, int) or int(mission_type) not in allowed:
        raise InputError(f"{where}: mission_type: expected one of {', '.join(map(str, allowed))}, got {mission_type!r}")
    return int(mission_type)


_FLOAT32_MAX = 3.4028234663852886e38
_CHECKS_SEQUENCE = frozenset({3, 12})  # MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4
_DIFFERS = "the mission read back differs"
_INT32 = (-(2**31), 2**31 - 1)
_UINT_FIELDS = (("frame", 255), ("command", 65535), ("current", 255), ("autocontinue", 255))


def _wire_problem(item: MissionItem) -> tuple[str, str] | None:
    """``(field, reason)`` if ``item`` cannot travel as a ``MISSION_ITEM_INT`` an autopilot would take, else None."""
    for name, high in _UINT_FIELDS:
        value = getattr(item, name)
        if not 0 <= value <= high:
            return name, f"must be in 0..{high}, got {value}"
    positioned = is_position_command(item.command)
    for name in ("param1", "param2", "param3", "param4", "z_m"):
        value = getattr(item, name)
        if math.isnan(value):
            if name == "z_m" and positioned:
                return name, "not a number (NaN)"
        elif not abs(value) <= _FLOAT32_MAX:
            return name, f"must be a finite float32, got {value!r}"
    global_frame = canonical_frame(item.frame) in GLOBAL_FRAMES
    for name, limit in (("lat_deg", 90.0), ("lon_deg", 180.0)):
        value = getattr(item, name)
        if math.isnan(value):
            return name, "not a number (NaN)"
        if global_frame and not abs(value) <= limit:
            return name, f"must be in [-{limit:g}, {limit:g}] degrees, got {value!r}"
        if not global_frame and not _INT32[0] <= value <= _INT32[1]:
            return name, f"must fit an int32 (frame {item.frame} carries it unscaled), got {value!r}"
    return None


def check_mission(mission: object, where: str = "upload") -> Mission:
    """``mission`` if every item can go on the link as it is; else :class:`InputError`, one line.

    Checked before any byte is sent: one mission type, ``seq`` equal to the index, at most
    65535 items, integer fields in their wire ranges, no NaN or infinite latitude, longitude
    or altitude of a position (latitude within ±90°, longitude within ±180° in the global
    frames), params within float32 (NaN allowed where unused).  ``where`` starts the message,
    e.g. ``mission.waypoints: item 3: lat_deg: not a number (NaN)``.
    """
    if not isinstance(mission, Mission):
        raise InputError(f"{where}: mission: expected a Mission, got {type(mission).__name__}")
    _check_type(where, mission.mission_type, (0, 1, 2))
    if len(mission.items) > 65535:
        raise InputError(f"{where}: items: MISSION_COUNT holds at most 65535 items, got {len(mission.items)}")
    for i, item in enumerate(mission.items):
        if item.seq != i:
            raise InputError(f"{where}: items[{i}].seq: expected {i}, got {item.seq}")
        if item.mission_type != mission.mission_type:
            raise InputError(f"{where}: items[{i}].mission_type: expected {mission.mission_type} "
                             f"({mission_type_name(mission.mission_type)}), got {item.mission_type}")
        problem = _wire_problem(item)
        if problem is not None:
            raise InputError(f"{where}: item {i}: {problem[0]}: {problem[1]}")
    return mission




def upload_mission(connection_or_url: ConnectionOrUrl, mission: Mission, options: LinkOptions = LinkOptions(),
                   progress: Progress | None = None, *, home_check: HomeCheck | None = DEFAULT_HOME_CHECK) -> UploadResult:
    """Upload ``mission`` (of its ``mission_type``) and return once the vehicle ACCEPTED it.

    ``progress(done, total)`` is called as items are requested.  Raises :class:`InputError`,
    before anything is sent, for a mission :func:`check_mission` refuses,
    :class:`LinkError` when the vehicle refuses (the message names the MAV_MISSION_RESULT and
    the item) or breaks the protocol, :class:`LinkTimeoutError` when it stops answering.
    Success is never reported without the vehicle's final ``MISSION_ACK(ACCEPTED)``.

    ``home_check``: a mission with relative altitudes (frame 3) and a planned home is flown
    above the home the vehicle takes, so its home is read first (``HOME_POSITION``, or its
    GPS fix while no home is set) and compared: by default (:class:`HomeCheck`) a home more
    than 5 m higher or lower, or more than 50 m away, raises :class:`HomeMismatchError`
    before any item is sent (``HomeCheck(allow_mismatch=True)`` uploads anyway and notes it).
    A vehicle that reports no home is uploaded to, noted (``HomeCheck(require_home=True)``
    refuses).  None skips the check.  The home read is ``UploadResult.vehicle_home``.
    """
    mission = check_mission(mission, "upload")
    if home_check is not None and not isinstance(home_check, HomeCheck):
        raise InputError(f"upload: home_check: expected a HomeCheck or None, got {type(home_check).__name__}")
    with _connected(connection_or_url, options) as link:
        home, note = (None, None) if home_check is None else check_vehicle_home(link, mission, options, home_check)
        result = _upload_settled(link, mission, options, progress)
    if home is None and note is None:
        return result
    return dataclasses.replace(result, vehicle_home=home, notes=(note,) + result.notes if note else result.notes)


def _read_back(link: Connection, mission: Mission, options: LinkOptions,
               tries: int = 1) -> tuple[int | None, str]:
    """``(opaque_id, "")`` if the vehicle holds ``mission`` as it stores it, else ``(None, why not)``.

    A download that fails (a link error, not a difference) is tried again, ``tries`` times in all.
    """
    for attempt in range(1, tries + 1):
        try:
            download = run_download(link, mission.mission_type, options, None, mission.autopilot)
            break
        except LinkError as exc:
            if attempt == tries:
                return None, str(exc)
    mismatches, _ = compare_missions(mission, download.mission, autopilot=autopilot_of(link),
                                     vehicle_type=int(getattr(link, "target_type", 0)))
    if mismatches:
        return None, f"{_DIFFERS} ({mismatches[0]})"
    return download.opaque_id, ""


def _upload_settled(link: Connection, mission: Mission, options: LinkOptions,
                    progress: Progress | None) -> UploadResult:
    """Upload; when the end is ambiguous (no final ACK), read the mission back before uploading again.

    A lost final ACK costs a read-back instead of a whole second upload (MAVSDK ignores a
    repeated last item, ArduPilot answers it with MAV_MISSION_ERROR).  An upload in which
    items were pushed unasked (``options.push_items``) to a vehicle other than ArduPilot is
    also read back: success only if the vehicle holds exactly the mission, else it is uploaded
    again without pushing.  Attempts, read-backs included, are bounded by ``options.restarts``.
    """
    first_attempt = 1
    push = options.push_items
    # ArduPilot (measured on SITL) and PX4 (mavlink_mission.cpp) ignore an item they did not request
    checks_seq = int(getattr(link, "target_autopilot", 0)) in _CHECKS_SEQUENCE
    notes: tuple[str, ...] = ()
    while True:
        machine = UploadMachine(mission.items, mav=link.mav, target_system=link.target_system,
                                target_component=link.target_component, mission_type=mission.mission_type,
                                options=options, progress=progress, first_attempt=first_attempt, nudge=push)
        try:
            result = drive(link, machine)
            if not machine.unasked_items or checks_seq:
                return dataclasses.replace(result, notes=notes + result.notes) if notes else result
            # Items went unasked (pushed, or repeated after a timeout) to a vehicle that may store an
            # item it did not request in the wrong place: success only if it holds exactly the mission.
            opaque_id, why = _read_back(link, mission, options, tries=1 + options.restarts)
            if opaque_id is not None:
                note = f"{machine.unasked_items} items sent unasked; the mission read back is the one uploaded"
                return dataclasses.replace(result, notes=notes + result.notes + (note,),
                                           elapsed_s=link.clock() - machine.started_at)
            if machine.attempt > options.restarts:
                of = f" (attempt {machine.attempt} of {options.restarts + 1})" if machine.attempt > 1 else ""
                raise LinkError(f"upload: {machine.unasked_items} items were sent unasked and the read-back failed: "
                                f"{why}{of}")
            differs = why.startswith(_DIFFERS)
            notes += (f"attempt {machine.attempt}: items were sent unasked and the read-back failed "
                      f"({why}); uploading again{' without pushing' if differs else ''}"),
            push = push and not differs  # a vehicle that stored an unasked item wrongly gets none again
            first_attempt = machine.attempt + 1
        except LinkError as exc:
            if not machine.unsettled:
                if not (machine.pushes and not checks_seq and push and machine.attempt <= options.restarts):
                    raise
                # the pushed items may be what went wrong (an early ACCEPTED, a refusal): once more without
                notes += (f"attempt {machine.attempt}: {str(exc).removeprefix('upload: ')} after items were pushed "
                          f"unasked; uploading again without pushing"),
                push = False
                first_attempt = machine.attempt + 1
                continue
            opaque_id, why = _read_back(link, mission, options)
            if opaque_id is not None:
                return machine.settle(link.clock(), opaque_id, f"attempt {machine.attempt}: {str(exc).removeprefix('upload: ')}; "
                                                               f"the mission read back is the one uploaded")
            if machine.attempt > options.restarts:
                raise type(exc)(f"{exc}; read back: {why}") from None
            if machine.pushes and not checks_seq:
                push = False  # the pushed items may be what the vehicle holds wrongly
            first_attempt = machine.attempt + 1


def download_mission(connection_or_url: ConnectionOrUrl, mission_type: int = MissionType.MISSION,
                     options: LinkOptions = LinkOptions(), progress: Progress | None = None, *,
                     autopilot: Autopilot | None = None) -> Mission:
    """The vehicle's items of ``mission_type`` (0 mission, 1 fence, 2 rally) as a :class:`Mission`.

    ``autopilot`` (default: from the vehicle's heartbeat, ArduPilot for MAV_AUTOPILOT 3 and
    PX4 otherwise) is the returned mission's flavour; for ArduPilot item 0 is the vehicle's
    home, also put in ``home_lat_deg``/``home_lon_deg``/``home_amsl_m``.
    """
    mission_type = _check_type("download", mission_type, (0, 1, 2))
    with _connected(connection_or_url, options) as link:
        return run_download(link, mission_type, options, progress, autopilot).mission


def clear_mission(connection_or_url: ConnectionOrUrl, mission_type: int = MissionType.MISSION,
                  options: LinkOptions = LinkOptions()) -> ClearResult:
    """Clear the vehicle's items of ``mission_type`` (255: all types) with ``MISSION_CLEAR_ALL``.

    ArduPilot answers ``MISSION_CLEAR_ALL`` for all types (255) with ``MAV_MISSION_UNSUPPORTED``
    (measured on ArduPlane 4.7 SITL): the mission, fence and rally points are then cleared one
    type after the other, and the result's ``elapsed_s`` and ``resends`` are their sums.
    """
    mission_type = _check_type("clear", mission_type, (0, 1, 2, 255))
    with _connected(connection_or_url, options) as link:
        if mission_type != MissionType.ALL:
            return run_clear(link, mission_type, options)
        machine = ClearMachine(mav=link.mav, target_system=link.target_system, target_component=link.target_component,
                               mission_type=mission_type, options=options, progress=None)
        try:
            return drive(link, machine)
        except LinkError:
            if machine.refused_with != MissionResult.UNSUPPORTED:
                raise
        each = [run_clear(link, t, options) for t in (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)]
        return ClearResult(mission_type=mission_type, target_system=link.target_system,
                           target_component=link.target_component, elapsed_s=machine.finished_at - machine.started_at
                           + sum(r.elapsed_s for r in each), resends=machine.resends + sum(r.resends for r in each))


def verify_mission(connection_or_url: ConnectionOrUrl, mission: Mission, options: LinkOptions = LinkOptions(),
                   progress: Progress | None = None, *, opaque_id: int = 0) -> VerifyResult:
    """Download the vehicle's items of ``mission.mission_type`` and compare them with ``mission``.

    Differences are returned as data (``VerifyResult.ok``, ``.mismatches``); tolerances are
    the storage rules of :func:`~gcsplan.link.verify.compare_missions` for the autopilot in
    hand (the vehicle's heartbeat: ArduPilot for MAV_AUTOPILOT 3, exact float32 otherwise, as
    for MAVSDK's GENERIC server) and its MAV_TYPE.
    ``opaque_id``: the plan id of the upload (``UploadResult.opaque_id``), compared with the
    vehicle's when both are non-zero.
    """
    mission = check_mission(mission, "verify")
    with _connected(connection_or_url, options) as link:
        download = run_download(link, mission.mission_type, options, progress, mission.autopilot)
        vehicle_type = int(getattr(link, "target_type", 0))
        storage = autopilot_of(link) if hasattr(link, "target_autopilot") else mission.autopilot
    mismatches, not_compared = compare_missions(mission, download.mission, autopilot=storage, vehicle_type=vehicle_type,
                                                opaque_id=opaque_id, on_board_opaque_id=download.opaque_id)
    return VerifyResult(ok=not mismatches, item_count=len(mission.items), on_board_count=len(download.mission.items),
                        mismatches=mismatches, not_compared=not_compared, opaque_id=opaque_id,
                        on_board_opaque_id=download.opaque_id, download=download)
