"""The GCS side of the MAVLink mission protocol, as explicit state machines.

mavlink.io "Mission Protocol" (``mavlink/mavlink-devguide:en/services/mission.md``):

* upload: ``MISSION_COUNT`` -> ``MISSION_REQUEST_INT(seq)`` / ``MISSION_ITEM_INT(seq)`` ...
  -> ``MISSION_ACK``;
* download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT`` -> ``MISSION_REQUEST_INT`` /
  ``MISSION_ITEM_INT`` pairs -> gcsplan's ``MISSION_ACK(ACCEPTED)``;
* clear: ``MISSION_CLEAR_ALL`` -> ``MISSION_ACK``.

Each transfer is a small machine (:class:`UploadMachine`, :class:`DownloadMachine`,
:class:`ClearMachine`) with three pure transitions, ``start(now)``, ``on_message(msg, now)``
and ``on_timeout(now)``, each returning the messages to send, and a ``deadline`` on the
connection's clock.  :func:`drive` runs a machine over a
:class:`~gcsplan.link.connection.Connection`: it sends, waits until the deadline, filters
what arrives (only messages from the target system, addressed to gcsplan, of the transfer's
mission type reach the machine) and feeds the machine until it is finished.

What the upload survives, and how it fails:

* repeated and out-of-order requests are answered (any seq below the count);
* ``MISSION_REQUEST`` (deprecated) is answered with ``MISSION_ITEM_INT``;
* ``INVALID_SEQUENCE`` ACKs are noise (ArduPilot sends one for every item it did not ask
  for and carries on);
* messages of another mission type, from another system or for another GCS are ignored;
* a vehicle that stops requesting fails the upload with "vehicle did not request items N..M";
* an ``ACCEPTED`` before every item was requested is a failure (the mission on board is
  incomplete); success is only ever an ``ACCEPTED`` after all items were sent;
* an error ACK in reply to ``MISSION_COUNT`` or to a requested item is final and names the
  MAV_MISSION_RESULT and the item.  The generic ``MAV_MISSION_ERROR`` is also what ArduPilot
  and PX4 answer to an item that arrives outside a transfer (a copy the link duplicated or
  delayed), so it counts only if the vehicle then falls silent until the deadline;
* a vehicle that falls silent mid-transfer (MAVSDK abandons one after 5 unanswered
  requests; a rebooted vehicle answers a repeated item with an error) gets the whole upload
  again, at most ``LinkOptions.restarts`` times; repeated items are paced (never sooner
  than 1.5 s apart) so as not to reset the vehicle's own re-request timer;
* when no final ACK comes after every item was sent (ArduPilot does not repeat it and
  answers a repeated last item with ``MAV_MISSION_ERROR``; MAVSDK ignores it), the machine
  ends *unsettled* (:attr:`UploadMachine.unsettled`): :func:`gcsplan.link.upload_mission`
  then reads the mission back and calls it a success only if the vehicle holds it
  (:meth:`UploadMachine.settle`), else uploads again.

Items are pushed (:attr:`LinkOptions.push_items`): when the vehicle's next request does not
come within the retransmission timeout of the measured round trips
(:class:`~gcsplan.link.timing.RetransmitTimer`), items k and k + 1 are sent unasked (a
sequence-checking vehicle takes whichever it waits for and ignores the other), and the last
item again while the final ACK is awaited.  :func:`gcsplan.link.upload_mission` confirms an
upload with unasked items by a read-back unless the vehicle is ArduPilot or PX4.

Downloads wait for each item as long as the measured round trips suggest (RFC 6298, not a
fixed 250 ms), and a run of losses on one item gets more rounds of requests before failing:
the same item again (ArduPilot), or the download from ``MISSION_REQUEST_LIST`` again (other
vehicles: MAVSDK's server leaves a download after sending one item 5 times).
"""

from __future__ import annotations

from typing import Any, TypeVar

from ..mission.items import Mission, MissionType
from ..scenario import Autopilot
from .connection import Connection
from .download import DownloadMachine
from .machine import (
    ClearMachine,
    ClearResult,
    DownloadResult,
    Progress,
    UploadResult,
    _Machine,
    mission_type_name,
    seq_ranges,
)
from .options import LinkOptions
from .upload import UploadMachine

__all__ = [
    "UploadResult",
    "DownloadResult",
    "ClearResult",
    "UploadMachine",
    "DownloadMachine",
    "ClearMachine",
    "drive",
    "run_upload",
    "run_download",
    "run_clear",
    "seq_ranges",
    "mission_type_name",
]

_MAV_AUTOPILOT_ARDUPILOTMEGA = 3

_R = TypeVar("_R", UploadResult, DownloadResult, ClearResult)


def _for_us(msg: Any, target_system: int, own_system: int, own_component: int) -> bool:
    if msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != target_system:
        return False
    ts = getattr(msg, "target_system", None)
    if ts is not None and int(ts) not in (0, own_system):
        return False
    tc = getattr(msg, "target_component", None)
    return tc is None or int(tc) in (0, own_component)


def drive(connection: Connection, machine: _Machine[_R]) -> _R:
    """Run ``machine`` over ``connection`` until it finishes; its result, or its :class:`LinkError`.

    Only messages from ``connection.target_system`` addressed to gcsplan (``target_system``
    and ``target_component`` 0 or gcsplan's own) reach the machine.
    """
    own_system, own_component = int(connection.mav.srcSystem), int(connection.mav.srcComponent)
    for msg in machine.start(connection.clock()):
        connection.send(msg)
    while not machine.finished:
        now = connection.clock()
        if now >= machine.deadline:
            out = machine.on_timeout(now)
        else:
            msg = connection.receive(machine.deadline - now)
            if msg is None or not _for_us(msg, machine.target_system, own_system, own_component):
                continue
            out = machine.on_message(msg, connection.clock())
        for msg in out:
            connection.send(msg)
    return machine.result()


def run_upload(connection: Connection, mission: Mission, options: LinkOptions = LinkOptions(),
               progress: Progress | None = None) -> UploadResult:
    """Upload ``mission`` (already checked) over an open connection."""
    machine = UploadMachine(mission.items, mav=connection.mav, target_system=connection.target_system,
                            target_component=connection.target_component, mission_type=mission.mission_type,
                            options=options, progress=progress)
    return drive(connection, machine)


def autopilot_of(connection: Connection) -> Autopilot:
    """The mission flavour of the connected vehicle: ArduPilot for MAV_AUTOPILOT 3, else PX4 (no home item)."""
    return Autopilot.ARDUPILOT if int(getattr(connection, "target_autopilot", 0)) == _MAV_AUTOPILOT_ARDUPILOTMEGA else Autopilot.PX4


def run_download(connection: Connection, mission_type: int = MissionType.MISSION, options: LinkOptions = LinkOptions(),
                 progress: Progress | None = None, autopilot: Autopilot | None = None) -> DownloadResult:
    """Download the items of ``mission_type`` over an open connection.

    ``autopilot``: the flavour of the returned mission (default: the vehicle's, by its
    heartbeat); the recovery from losses always follows the vehicle's heartbeat.
    """
    vehicle = autopilot_of(connection)
    machine = DownloadMachine(mav=connection.mav, target_system=connection.target_system,
                              target_component=connection.target_component, mission_type=mission_type,
                              options=options, progress=progress,
                              autopilot=autopilot if autopilot is not None else vehicle, vehicle=vehicle)
    return drive(connection, machine)


def run_clear(connection: Connection, mission_type: int = MissionType.MISSION,
              options: LinkOptions = LinkOptions()) -> ClearResult:
    """Clear the items of ``mission_type`` (255: all) over an open connection."""
    machine = ClearMachine(mav=connection.mav, target_system=connection.target_system,
                           target_component=connection.target_component, mission_type=mission_type,
                           options=options, progress=None)
    return drive(connection, machine)
