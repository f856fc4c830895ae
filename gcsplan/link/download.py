"""The download machine: ``MISSION_REQUEST_LIST``, ``MISSION_COUNT``, one request per item, gcsplan's ACK.

Waits follow the measured round trips (:class:`~gcsplan.link.timing.RetransmitTimer`); see
:mod:`gcsplan.link.protocol`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

from ..mission.items import Mission, MissionItem, MissionType
from ..scenario import Autopilot
from .codec import MissionResult, message_to_item, opaque_id_of, result_name
from .machine import DownloadResult, Progress, _Machine, _Phase, mission_type_name
from .options import LinkOptions
from .timing import RetransmitTimer

__all__ = ["DownloadMachine"]

_FENCE_RETURN_POINT = 5000  # MAV_CMD_NAV_FENCE_RETURN_POINT
_FRAME_RELATIVE_ALT = 3     # MAV_FRAME_GLOBAL_RELATIVE_ALT
# Floor of the wait (RFC 6298 timeout) for a requested item (seconds).
_MIN_ITEM_WAIT_S = 0.03
# Longest repeat interval to a vehicle other than ArduPilot: under MAVSDK's server's 0.5 s timer.
_GENERIC_MAX_BACKOFF_S = 0.4


class DownloadMachine(_Machine[DownloadResult]):
    """Download the target's items of ``mission_type``, one request at a time.

    ``autopilot``: the flavour of the mission returned (ArduPilot: item 0 is home);
    ``vehicle``: the autopilot on the link, by its heartbeat (default ``autopilot``), whose
    behaviour the recovery follows: ArduPilot serves any item it is asked for at any time, so
    a run of losses asks again for the same item; other vehicles (MAVSDK's server) get the
    download again from ``MISSION_REQUEST_LIST``.
    """

    def __init__(self, *, mav: Any, target_system: int, target_component: int, mission_type: int,
                 options: LinkOptions = LinkOptions(), progress: Progress | None = None,
                 autopilot: Autopilot = Autopilot.PX4, vehicle: Autopilot | None = None):
        super().__init__(mav=mav, target_system=target_system, target_component=target_component,
                         mission_type=mission_type, options=options, progress=progress)
        self.autopilot = Autopilot(autopilot)
        self.vehicle = self.autopilot if vehicle is None else Autopilot(vehicle)
        self.count = -1
        self.opaque_id = 0
        self.requests = 0
        self.items: list[MissionItem] = []
        self._wrong: int | None = None
        self._asked_at = 0.0           # when the current item was first requested
        self.rto = RetransmitTimer(initial_s=options.item_timeout_s, floor_s=_MIN_ITEM_WAIT_S,
                                   ceiling_s=max(options.item_timeout_s, options.timeout_s))
        self.resumes = 0
        self.relists = 0
        self._stale_error: str | None = None
        self._asked_seq = -1
        self._asks = 0                 # consecutive requests for _asked_seq
        self._asked: Counter[int] = Counter()  # requests per item, over every MISSION_REQUEST_LIST

    def _item_wait(self) -> float:
        """Seconds to wait for an item after ``self.tries`` unanswered requests (:class:`RetransmitTimer`).

        On a lossy link most of a download's time is spent waiting for items that were lost:
        a wait that follows the measured round trip (1 ms to MAVSDK, 20 ms to ArduPilot's
        50 Hz loop) instead of the spec's fixed 250 ms costs far less per loss.  Until a round
        trip is measured it is ``item_timeout_s``; then ``srtt + 4 rttvar`` within
        [0.03 s, max(item_timeout_s, timeout_s)], doubled for each repeat of the same request.
        To vehicles other than ArduPilot the doubling stops at 0.4 s (or the timeout, if longer):
        MAVSDK's server counts each 0.5 s without a request, like each item it sends again,
        against its 5 tries before it leaves the download.
        """
        wait = self.rto.backoff(self.tries)
        if self.vehicle is Autopilot.ARDUPILOT:
            return wait
        return min(wait, max(self.rto.timeout_s, _GENERIC_MAX_BACKOFF_S))

    @property
    def _what(self) -> str:
        return "download" if self.mission_type == MissionType.MISSION else f"download {mission_type_name(self.mission_type)}"

    def _request_list(self) -> Any:
        return self.mav.mission_request_list_encode(self.target_system, self.target_component, self.mission_type)

    def _request(self, seq: int) -> Any:
        self.requests += 1
        self._asks = self._asks + 1 if seq == self._asked_seq else 1
        self._asked_seq = seq
        self._asked[seq] += 1
        return self.mav.mission_request_int_encode(self.target_system, self.target_component, seq, self.mission_type)

    def start(self, now: float) -> list[Any]:
        """Begin the download: send ``MISSION_REQUEST_LIST``."""
        self.started_at = now
        self.phase = _Phase.LIST_SENT
        self.tries = 0
        self._wait(now, self.options.timeout_s)
        return self._sent([self._request_list()])

    def _finish(self, now: float) -> list[Any]:
        self.phase = _Phase.DONE
        self.finished_at = now
        self.deadline = float("inf")
        if self.vehicle is not Autopilot.ARDUPILOT and self.count > 0:
            # MAVSDK's server keeps a download open until it hears gcsplan's ACK (or for 5 x 0.5 s) and
            # queues a newer MISSION_REQUEST_LIST behind it: a lost ACK leaves a transfer that answers the
            # next download's requests.  The ACK is sent again a few round trips later, once.
            self.phase = _Phase.CLOSING
            self._wait(now, 2.0 * self.rto.timeout_s)
        items = tuple(self.items)
        if self.vehicle is Autopilot.ARDUPILOT and self.mission_type == MissionType.FENCE:
            # ArduPilot keeps a fence return point's position only (its altitude is the FENCE_RET_ALT
            # parameter) and sends it back in frame 0 with altitude 0: read as what it was, frame 3
            items = tuple(dataclasses.replace(it, frame=_FRAME_RELATIVE_ALT)
                          if it.command == _FENCE_RETURN_POINT and it.frame == 0 else it for it in items)
        home_lat_deg = home_lon_deg = home_amsl_m = math.nan  # no home item: the Mission's "unknown"
        if self.autopilot is Autopilot.ARDUPILOT and self.mission_type == MissionType.MISSION and items and items[0].frame == 0:
            home_lat_deg, home_lon_deg, home_amsl_m = items[0].lat_deg, items[0].lon_deg, items[0].z_m
        mission = Mission(items=items, autopilot=self.autopilot, mission_type=self.mission_type,
                          home_lat_deg=home_lat_deg, home_lon_deg=home_lon_deg, home_amsl_m=home_amsl_m)
        self._result = DownloadResult(
            mission=mission, opaque_id=self.opaque_id, target_system=self.target_system,
            target_component=self.target_component, elapsed_s=now - self.started_at, requests=self.requests,
            resends=self.resends, messages_sent=self.messages_sent + 1, messages_received=self.messages_received,
        )
        return [self._ack()]

    def _ack(self) -> Any:
        return self.mav.mission_ack_encode(self.target_system, self.target_component, MissionResult.ACCEPTED,
                                           self.mission_type)

    def _on_mission_message(self, kind: str, msg: Any, now: float) -> list[Any]:
        if self.phase is _Phase.CLOSING:
            return []
        if kind == "MISSION_COUNT":
            if self.phase is not _Phase.LIST_SENT:
                return []  # a duplicate, answering a repeated MISSION_REQUEST_LIST
            self.count = int(msg.count)
            self.opaque_id = opaque_id_of(msg)
            self._stale_error = None
            if self.progress is not None:
                self.progress(0, self.count)
            if self.count == 0:
                return self._finish(now)
            self.phase = _Phase.RECEIVING
            self.tries = 0
            self._asked_at = now
            out = [self._request(0)]
            self._wait(now, self._item_wait())
            return out
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self.phase is not _Phase.RECEIVING:
                return []
            seq = int(msg.seq)
            expected = len(self.items)
            if seq != expected:
                if seq > expected:
                    self._wrong = seq
                return []  # out of sequence: dropped, the expected item is requested again
            self.items.append(message_to_item(msg))
            self._stale_error = None
            self.resumes = 0  # rounds of requests are counted per item
            if self._asks == 1:  # answered at the first request: a clean round trip (Karn's rule)
                self.rto.sample(now - self._asked_at)
            if self.progress is not None:
                self.progress(len(self.items), self.count)
            if len(self.items) == self.count:
                return self._finish(now)
            self.tries = 0
            self._wrong = None
            self._asked_at = now
            out = [self._request(len(self.items))]
            self._wait(now, self._item_wait())
            return out
        if kind == "MISSION_ACK":
            result = int(msg.type)
            if result in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE):
                return []
            if self.phase is _Phase.LIST_SENT:
                message = f"vehicle refused MISSION_REQUEST_LIST: {result_name(result)}"
            else:
                message = f"vehicle refused to send item {len(self.items)} of {self.count}: {result_name(result)}"
            if result == MissionResult.ERROR and self._stale_error is None:
                # ArduPilot also answers a late copy of an uploaded item with MAV_MISSION_ERROR: final only if
                # it answers the repeated request too
                self._stale_error = message
                return []
            return self._refuse(now, message)
        return []

    def _on_timeout(self, now: float) -> list[Any]:
        if self.phase is _Phase.CLOSING:
            self.phase = _Phase.DONE
            self.deadline = float("inf")
            self.messages_sent += 1
            return [self._ack()]
        retries = self.options.retries
        if self.tries > retries and self._stale_error is not None:
            return self._fail(now, self._stale_error)
        if self.phase is _Phase.LIST_SENT:
            if self.tries > retries:
                return self._fail(now, f"no MISSION_COUNT in reply to MISSION_REQUEST_LIST after {retries + 1} tries "
                                       f"({now - self.started_at:.1f} s)", timeout=True)
            self.resends += 1
            self._wait(now, self.options.timeout_s)
            return [self._request_list()]
        seq = len(self.items)
        ardupilot = self.vehicle is Autopilot.ARDUPILOT
        if self.tries > retries and self._wrong is None and self.resumes < (self.options.restarts if ardupilot else 1):
            # A run of losses, not a vehicle that refuses: another round of requests for the same item,
            # the first paced at the full timeout.  ArduPilot serves any item it is asked for at any
            # time; MAVSDK's server, unless it has left the download (next branch).
            self.resumes += 1
            self.tries = 0
            self.resends += 1
            self._wait(now, self.options.timeout_s)
            return [self._request(seq)]
        if self.tries > retries and self._wrong is None and not ardupilot and self.relists < self.options.restarts:
            # MAVSDK's server leaves a download after sending one item 5 times and then serves no
            # request until a new MISSION_REQUEST_LIST, which starts again from item 0
            self.tries = 0
            self.resends += 1
            return self._relist(now)
        if self.tries > retries:
            instead = f" (it sent item {self._wrong} instead)" if self._wrong is not None else ""
            return self._fail(now, f"vehicle did not send item {seq} of {self.count} after {self._asked[seq]} requests{instead}",
                              timeout=True)
        self.resends += 1
        out = [self._request(seq)]
        self._wait(now, self._item_wait())
        return out

    def _relist(self, now: float) -> list[Any]:
        """Start the download again from ``MISSION_REQUEST_LIST``, forgetting the items received."""
        self.relists += 1
        self.items.clear()
        self.count = -1
        self._asked_seq, self._asks = -1, 0
        self.phase = _Phase.LIST_SENT
        self._wait(now, self.options.timeout_s)
        return [self._request_list()]
