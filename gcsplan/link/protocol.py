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

import dataclasses
import enum
import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from ..errors import LinkError, LinkTimeoutError
from ..mission.items import Mission, MissionItem, MissionType
from ..scenario import Autopilot
from .codec import MissionResult, item_to_message, message_to_item, opaque_id_of, result_name
from .connection import Connection
from .home import VehicleHome
from .options import LinkOptions
from .timing import RetransmitTimer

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

Progress = Callable[[int, int], None]

_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_FENCE_RETURN_POINT = 5000  # MAV_CMD_NAV_FENCE_RETURN_POINT
_FRAME_RELATIVE_ALT = 3     # MAV_FRAME_GLOBAL_RELATIVE_ALT

_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}

# A vehicle's STATUSTEXT explains an error ACK only if it follows that ACK this closely
# (ArduPilot sends it in the same loop tick, right behind the ACK) and is at least a warning.
_EXPLAIN_S = 0.25
_MAV_SEVERITY_WARNING = 4
# ArduPilot's answer to a MISSION_COUNT over capacity; "Only 0 ..." while its store is not ready.
_CAPACITY_TEXT = re.compile(r"only (\d+) items are supported", re.IGNORECASE)
# A NO_SPACE without explanation from a vehicle up for less than this is taken for "booting".
_BOOTING_UPTIME_S = 10.0
# Pause between MISSION_COUNTs to a vehicle whose mission store is not ready yet.
_NOT_READY_RETRY_S = 0.5
# After all items were sent, this many timeouts without the final ACK leave the outcome to a read-back.
_SETTLE_AFTER_TIMEOUTS = 1
# While items remain, this many timeouts without a request count as an abandoned transfer (restart).
_ABANDONED_AFTER_TIMEOUTS = 2
# A repeated item is never sent sooner than this after the last one (seconds).
_MIN_ITEM_RESEND_S = 1.5
# Floors of the retransmission timeouts (s): a download item's wait, an upload's wait before pushing.
_MIN_ITEM_WAIT_S = 0.03
_MIN_NUDGE_S = 0.05
_MAX_PUSHES = 3  # per item


def mission_type_name(mission_type: int) -> str:
    """``mission``, ``fence``, ``rally`` or ``all`` for a MAV_MISSION_TYPE."""
    return _TYPE_NAMES.get(int(mission_type), f"mission type {int(mission_type)}")


def seq_ranges(seqs: Sequence[int] | set[int]) -> str:
    """``"1..3, 7"`` for ``{1, 2, 3, 7}``: item numbers as compact ranges."""
    values = sorted(set(seqs))
    parts: list[str] = []
    i = 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        parts.append(str(values[i]) if i == j else f"{values[i]}..{values[j]}")
        i = j + 1
    return ", ".join(parts)


@dataclass(frozen=True, slots=True, kw_only=True)
class UploadResult:
    """A mission the vehicle accepted (its final ``MISSION_ACK`` was ``ACCEPTED``).

    ``mission_type``: MAV_MISSION_TYPE; ``item_count``: items sent; ``target_system``,
    ``target_component``: the vehicle; ``opaque_id``: the plan id from the final ACK (0 if the
    vehicle gives none); ``elapsed_s``: seconds on the connection's clock; ``attempts``: whole
    uploads started (1 unless the end of one was ambiguous); ``requests``: item requests
    answered, repeats included (the spec's minimum is ``item_count``); ``resends``: messages
    gcsplan repeated after a timeout; ``ignored_acks``: ``INVALID_SEQUENCE`` ACKs taken as
    noise; ``messages_sent``/``messages_received``: mission-protocol messages of the transfer;
    ``notes``: what was survived, one line each; ``pushes``: times items k and k + 1 were
    sent unasked after a few silent round trips (:attr:`LinkOptions.push_items`);
    ``vehicle_home``: the vehicle's home read before the upload (``upload_mission``'s
    ``home_check``), None if it was not read or the vehicle gave none.
    """

    mission_type: int
    item_count: int
    target_system: int
    target_component: int
    opaque_id: int
    elapsed_s: float
    attempts: int
    requests: int
    resends: int
    ignored_acks: int
    messages_sent: int
    messages_received: int
    notes: tuple[str, ...] = ()
    pushes: int = 0
    vehicle_home: VehicleHome | None = None

    @property
    def requests_per_item(self) -> float:
        """Item requests answered per item (1.0 on a perfect link)."""
        return self.requests / self.item_count if self.item_count else 0.0


@dataclass(frozen=True, slots=True, kw_only=True)
class DownloadResult:
    """A mission read from a vehicle.

    ``mission``: the items (frames 5/6/11 read as 0/3/10); ``opaque_id``: the plan id from
    the vehicle's ``MISSION_COUNT`` (0 if none); ``elapsed_s``, ``requests`` (item requests
    sent, repeats included), ``resends``, ``messages_sent``, ``messages_received`` as in
    :class:`UploadResult`.
    """

    mission: Mission
    opaque_id: int
    target_system: int
    target_component: int
    elapsed_s: float
    requests: int
    resends: int
    messages_sent: int
    messages_received: int


@dataclass(frozen=True, slots=True, kw_only=True)
class ClearResult:
    """A ``MISSION_CLEAR_ALL`` the vehicle accepted, for ``mission_type`` (255: all types)."""

    mission_type: int
    target_system: int
    target_component: int
    elapsed_s: float
    resends: int


class _Phase(enum.Enum):
    COUNT_SENT = "count sent"
    ITEMS = "sending items"
    FINAL_ACK = "awaiting the final ACK"
    LIST_SENT = "request list sent"
    RECEIVING = "receiving items"
    CLEAR_SENT = "clear sent"
    DONE = "done"
    FAILED = "failed"


_R = TypeVar("_R", UploadResult, DownloadResult, ClearResult)


class _Machine(Generic[_R]):
    """What the three machines share: the deadline, the outcome (an ``_R``) and the counters."""

    def __init__(self, *, mav: Any, target_system: int, target_component: int, mission_type: int,
                 options: LinkOptions, progress: Progress | None):
        self.mav = mav
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.mission_type = int(mission_type)
        self.options = options
        self.progress = progress
        self.phase = _Phase.DONE
        self.deadline = float("inf")
        self.tries = 0
        self.resends = 0
        self.messages_sent = 0
        self.messages_received = 0
        self.ignored = 0
        self.started_at = 0.0
        self.finished_at = 0.0
        self.statustext: str | None = None
        self.vehicle_uptime_s: float | None = None
        self._closing: tuple[str, bool] | None = None
        self._error: LinkError | None = None
        self._result: _R | None = None

    @property
    def finished(self) -> bool:
        """True once the transfer succeeded or failed."""
        return self.phase in (_Phase.DONE, _Phase.FAILED)

    def result(self) -> _R:
        """The result of a finished transfer; raises its :class:`LinkError` if it failed."""
        if self._error is not None:
            raise self._error
        if self.phase is not _Phase.DONE:
            raise LinkError(f"{self._what}: transfer not finished ({self.phase.value})")
        if self._result is None:
            raise LinkError(f"{self._what}: transfer not started")
        return self._result

    @property
    def _what(self) -> str:
        raise NotImplementedError

    def _fail(self, now: float, message: str, *, timeout: bool = False, says: str | None = None) -> list[Any]:
        """Finish with an error; ``says`` is the vehicle's STATUSTEXT that explains it, if one does."""
        cls = LinkTimeoutError if timeout else LinkError
        explained = f" (vehicle says: {says!r})" if says else ""
        self._error = cls(f"{self._what}: {message}{explained}")
        self.phase = _Phase.FAILED
        self.finished_at = now
        self.deadline = float("inf")
        self._closing = None
        return []

    def _refuse(self, now: float, message: str, *, timeout: bool = False) -> list[Any]:
        """Fail after an error ACK, once the vehicle had :data:`_EXPLAIN_S` to explain it by STATUSTEXT.

        Only a text that arrives in that window with severity WARNING or worse is attached: texts
        that merely happened to come last ("EKF3 IMU1 initialised") are not the vehicle's reason.
        """
        self._closing = (message, timeout)
        self.deadline = now + _EXPLAIN_S
        return []

    def _on_text(self, msg: Any, now: float) -> list[Any]:
        text = str(msg.text).strip("\x00").strip()
        if not text:
            return []
        self.statustext = text
        severity = int(getattr(msg, "severity", 6))
        if self._closing is not None and severity <= _MAV_SEVERITY_WARNING:
            message, timeout = self._closing
            return self._fail(now, message, timeout=timeout, says=text)
        return self._on_vehicle_text(text, severity, now)

    def _on_vehicle_text(self, text: str, severity: int, now: float) -> list[Any]:
        return []

    def _wait(self, now: float, seconds: float) -> None:
        self.deadline = now + seconds

    def _sent(self, msgs: list[Any]) -> list[Any]:
        self.messages_sent += len(msgs)
        return msgs

    def accepts(self, msg: Any) -> bool:
        """True if ``msg`` belongs to this transfer's mission type (others are stale)."""
        mission_type = getattr(msg, "mission_type", None)
        if mission_type is None:
            return True
        return int(mission_type) == self.mission_type or self.mission_type == MissionType.ALL

    def on_message(self, msg: Any, now: float) -> list[Any]:
        """Feed one message from the vehicle; returns the messages to send."""
        if self.finished:
            return []
        kind = msg.get_type()
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.vehicle_uptime_s = int(boot_ms) / 1000.0
        if kind == "STATUSTEXT":
            return self._sent(self._on_text(msg, now))
        if self._closing is not None:
            return []
        if not kind.startswith("MISSION_") or kind in ("MISSION_CURRENT", "MISSION_ITEM_REACHED"):
            return []
        if not self.accepts(msg):
            self.ignored += 1
            return []
        self.messages_received += 1
        return self._sent(self._on_mission_message(kind, msg, now))

    def on_timeout(self, now: float) -> list[Any]:
        """The deadline passed without the awaited message; returns the messages to send."""
        if self.finished:
            return []
        if self._closing is not None:
            message, timeout = self._closing
            return self._fail(now, message, timeout=timeout)
        self.tries += 1
        return self._sent(self._on_timeout(now))

    def start(self, now: float) -> list[Any]:
        """Begin the transfer at ``now`` (s, the connection's clock); returns the messages to send."""
        raise NotImplementedError

    def _on_mission_message(self, kind: str, msg: Any, now: float) -> list[Any]:
        raise NotImplementedError

    def _on_timeout(self, now: float) -> list[Any]:
        raise NotImplementedError


class UploadMachine(_Machine[UploadResult]):
    """Upload ``items`` (one mission type, ``seq`` equal to the index) to the target."""

    def __init__(self, items: Sequence[MissionItem], *, mav: Any, target_system: int, target_component: int,
                 mission_type: int, options: LinkOptions = LinkOptions(), progress: Progress | None = None,
                 first_attempt: int = 1, nudge: bool = False):
        super().__init__(mav=mav, target_system=target_system, target_component=target_component,
                         mission_type=mission_type, options=options, progress=progress)
        self.items = tuple(items)
        self.count = len(self.items)
        self._count_msg = mav.mission_count_encode(self.target_system, self.target_component, self.count, self.mission_type)
        self._item_msgs = [item_to_message(mav, it, self.target_system, self.target_component) for it in self.items]
        self._max_repeats = max(100, 10 * (options.retries + 1))
        self.attempt = first_attempt - 1
        self.unsettled = False
        self.nudge = nudge  # push items unasked after a few silent round trips (sequence-checking vehicles only)
        self.pushes = 0
        self.unasked_items = 0  # items sent without a request for them: pushes and repeats after a timeout
        self._nudge_at: float | None = None
        self._nudged: Counter[int] = Counter()
        self._pushed: set[int] = set()
        self._final_pushed = False  # the last item sent again unasked while the final ACK was awaited
        self._sent_at: float | None = None
        self.rto = RetransmitTimer(initial_s=options.timeout_s / 2, floor_s=_MIN_NUDGE_S, ceiling_s=options.timeout_s / 2)
        self.requests = 0
        self.ignored_acks = 0
        self.notes: list[str] = []
        self._requested: set[int] = set()
        self._repeats: Counter[int] = Counter()
        self._last_sent: int | None = None
        self._solicited = True
        self._pending: str | None = None
        self._refusal: str | None = None
        self._silent_since = 0.0
        self._no_space_at: float | None = None
        self._not_ready_since: float | None = None
        self._capacity: tuple[int, str, float] | None = None  # (items, text, when) from "Only N items ..."
        self._paused = False

    def _forget_pending(self) -> None:
        if self._pending is not None or self._refusal is not None:
            self.notes.append("a MAV_MISSION_ERROR ACK was followed by more requests or an ACCEPTED "
                              "(a reply to a duplicated or delayed item); ignored")
        self._pending = self._refusal = None

    @property
    def _what(self) -> str:
        return "upload" if self.mission_type == MissionType.MISSION else f"upload {mission_type_name(self.mission_type)}"

    def start(self, now: float) -> list[Any]:
        """Begin the upload: send ``MISSION_COUNT``."""
        self.started_at = now
        return self._sent(self._begin(now))

    def _begin(self, now: float) -> list[Any]:
        self.attempt += 1
        self.phase = _Phase.COUNT_SENT
        self.tries = 0
        self._requested.clear()
        self._repeats.clear()
        self._last_sent = None
        self._solicited = True
        self._pending = None
        self._no_space_at, self._paused = None, False
        self._nudge_at, self._sent_at = None, None
        self._nudged.clear()
        self._pushed.clear()
        self._final_pushed = False
        self._silent_since = now
        self._wait(now, self.options.timeout_s)
        if self.progress is not None:
            self.progress(0, self.count)
        return [self._count_msg]

    def _attempts(self) -> str:
        return f" (attempt {self.attempt} of {self.options.restarts + 1})" if self.attempt > 1 else ""

    def _missing(self) -> set[int]:
        return set(range(self.count)) - self._requested

    def _restart(self, now: float, why: str) -> list[Any] | None:
        if self.attempt > self.options.restarts:
            return None
        self.notes.append(f"attempt {self.attempt}: {why}; uploading again")
        self.resends += 1
        return self._begin(now)

    def _succeed(self, now: float, opaque_id: int) -> list[Any]:
        self.phase = _Phase.DONE
        self.finished_at = now
        self.deadline = float("inf")
        if self.ignored_acks:
            self.notes.append(f"{self.ignored_acks} INVALID_SEQUENCE ACKs taken as noise")
        if self.ignored:
            self.notes.append(f"{self.ignored} messages of another mission type ignored")
        self._result = UploadResult(
            mission_type=self.mission_type, item_count=self.count, target_system=self.target_system,
            target_component=self.target_component, opaque_id=opaque_id, elapsed_s=now - self.started_at,
            attempts=self.attempt, requests=self.requests, resends=self.resends, ignored_acks=self.ignored_acks,
            messages_sent=self.messages_sent, messages_received=self.messages_received, notes=tuple(self.notes),
            pushes=self.pushes,
        )
        return []

    def _on_mission_message(self, kind: str, msg: Any, now: float) -> list[Any]:
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(int(msg.seq), now)
        if kind == "MISSION_ACK":
            return self._on_ack(int(msg.type), msg, now)
        return []

    def _on_request(self, seq: int, now: float) -> list[Any]:
        if seq >= self.count:
            self.notes.append(f"ignored a request for item {seq} of a {self.count}-item mission")
            return []
        self.requests += 1
        self._no_space_at, self._paused = None, False  # the vehicle is ready after all
        self._forget_pending()
        self._repeats[seq] += 1
        if self._repeats[seq] > self._max_repeats:
            return self._fail(now, f"vehicle requested item {seq} {self._repeats[seq]} times without moving on{self._attempts()}")
        if seq - 1 in self._pushed and seq - 1 not in self._requested:
            # a sequence-checking vehicle only moves on to seq once it stored seq - 1: the pushed copy was taken
            self._requested.add(seq - 1)
        if seq == (self._last_sent or 0) + 1 and self._solicited and self._sent_at is not None:
            self.rto.sample(now - self._sent_at)
        if seq not in self._requested:
            self._requested.add(seq)
            if self.progress is not None:
                self.progress(len(self._requested), self.count)
        self.phase = _Phase.FINAL_ACK if len(self._requested) == self.count else _Phase.ITEMS
        self._last_sent = seq
        self._solicited = True
        self._silent_since = now
        self._sent_at = now
        self.tries = 0
        self._wait(now, self.options.timeout_s)
        self._nudge_at = None
        if self.nudge and self.phase is _Phase.ITEMS and seq + 1 < self.count and self._nudged[seq] < _MAX_PUSHES:
            self._nudge_at = now + self._nudge_wait() * (1 + self._nudged[seq])
            self.deadline = min(self.deadline, self._nudge_at)
        elif self.nudge and self.phase is _Phase.FINAL_ACK and not self._final_pushed:
            self._nudge_at = now + 2.0 * self._nudge_wait()
            self.deadline = min(self.deadline, self._nudge_at)
        return [self._item_msgs[seq]]

    def _nudge_wait(self) -> float:
        """Seconds without the next request before items are pushed (:class:`RetransmitTimer`).

        ``srtt + 4 rttvar`` of the round trips from an item to the next request, within
        [0.05 s, timeout_s / 2]; ``timeout_s / 2`` until one is measured.
        """
        return self.rto.timeout_s

    def _push(self, now: float) -> list[Any]:
        """No request came within a few round trips after item k: send k again and k + 1 unasked.

        Only for vehicles that check the sequence (ArduPilot): if item k was lost it takes k
        and then k + 1; if its request for k + 1 was lost it answers k with INVALID_SEQUENCE
        (noise) and takes k + 1.  Either way the loss costs a round trip, not the vehicle's
        1 s re-request timer.  A vehicle that does not check the sequence (MAVSDK's server)
        would store k + 1 in the place of k, so :attr:`nudge` is off for it.
        """
        k = self._last_sent
        self._nudge_at = None
        self.tries -= 1  # not a timeout of the vehicle: the regular wait goes on
        self._wait(self._silent_since, self.options.timeout_s)
        if self.phase is _Phase.FINAL_ACK and self._pending is not None:
            return []  # the vehicle answered the last item with an error: that answer stands
        if k is not None and self.phase is _Phase.FINAL_ACK:
            # No final ACK within a few round trips: the last item or the ACK was lost.  The item again:
            # a vehicle still waiting for it takes it and ACKs; ArduPilot, done already, answers
            # MAV_MISSION_ERROR (settled by a read-back at once), PX4 repeats its ACK, MAVSDK ignores it
            self._final_pushed = True
            self._solicited = False
            self._sent_at = None
            self.unasked_items += 1
            return [self._item_msgs[k]]
        if k is None or k + 1 >= self.count:
            return []
        self._nudged[k] += 1
        self._sent_at = None  # the next request's delay is no clean round trip
        self._pushed.add(k + 1)
        self.pushes += 1
        self.unasked_items += 2
        if self._nudged[k] < _MAX_PUSHES:  # the push may be lost too: again, later each time
            self._nudge_at = now + self._nudge_wait() * (1 + self._nudged[k])
            self.deadline = min(self.deadline, self._nudge_at)
        return [self._item_msgs[k], self._item_msgs[k + 1]]

    def _on_ack(self, result: int, msg: Any, now: float) -> list[Any]:
        if self.count == 0 and self.phase is _Phase.COUNT_SENT:
            if result == MissionResult.ACCEPTED:
                return self._succeed(now, opaque_id_of(msg))
            return self._refuse(now, f"vehicle refused the empty mission (MISSION_COUNT 0): {result_name(result)}")
        if result == MissionResult.INVALID_SEQUENCE:
            self.ignored_acks += 1
            return []
        if result == MissionResult.ACCEPTED:
            if self.phase is _Phase.COUNT_SENT and not self._requested and self.attempt > 1:
                # a late duplicate of the previous attempt's ACK: that attempt is history
                self.notes.append("ignored an ACCEPTED that arrived before any request of a new attempt")
                return []
            missing = self._missing() - self._pushed  # a pushed last item, taken by a sequence-checking vehicle
            if not missing:
                self._forget_pending()
                return self._succeed(now, opaque_id_of(msg))
            return self._fail(now, f"vehicle sent MAV_MISSION_ACCEPTED before requesting items {seq_ranges(missing)}: "
                                   f"the mission on board is incomplete{self._attempts()}")
        if not self._solicited and self.phase is _Phase.FINAL_ACK and self._refusal is None:
            # ArduPilot answers a repeated last item with MAV_MISSION_ERROR once it has finished
            # the transfer: its final ACK was probably lost.  Only a read-back can tell.
            return self._unsettle(now, f"no final MISSION_ACK after all {self.count} items were sent; the repeated item "
                                       f"{self._last_sent} was answered with {result_name(result)}")
        if not self._solicited and self.phase is not _Phase.COUNT_SENT:
            again = self._restart(now, f"{result_name(result)} in reply to repeated item {self._last_sent}")
            if again is not None:
                return again
            if self._refusal is not None:
                return self._fail(now, self._refusal + self._attempts())
            return self._fail(now, f"vehicle answered repeated item {self._last_sent} of {self.count} with {result_name(result)}: "
                                   f"it may have left the transfer{self._attempts()}")
        if result == MissionResult.NO_SPACE and self.phase is _Phase.COUNT_SENT:
            return self._on_no_space(now)
        if self.phase is _Phase.COUNT_SENT:
            message = f"vehicle refused MISSION_COUNT {self.count}: {result_name(result)}"
        elif result == MissionResult.OPERATION_CANCELLED:
            message = f"vehicle cancelled the upload at item {self._last_sent} of {self.count}: {result_name(result)}"
        else:
            message = f"vehicle refused item {self._last_sent} of {self.count}: {result_name(result)}"
        if result == MissionResult.ERROR and self.phase is _Phase.COUNT_SENT and self.attempt > 1:
            # items of the previous attempt may still be in flight and draw errors: wait for the retries
            self._refusal = self._refusal or message
            return []
        if result == MissionResult.ERROR and self._refusal is None:
            # MAV_MISSION_ERROR is also what ArduPilot and PX4 answer to an item that arrives outside a
            # transfer, such as a copy the link duplicated or delayed.  It is taken as a refusal only if
            # no request and no ACCEPTED follows before the deadline, and a second one (with no request
            # in between) is final.
            if self._pending is None:
                self._pending = message
            return []
        return self._refuse(now, message + self._attempts())

    def _on_no_space(self, now: float) -> list[Any]:
        """NO_SPACE in reply to MISSION_COUNT: wait briefly for the vehicle to say why (see :meth:`_judge_no_space`)."""
        self._no_space_at = now
        self._wait(now, _EXPLAIN_S)
        return []

    def _on_vehicle_text(self, text: str, severity: int, now: float) -> list[Any]:
        match = _CAPACITY_TEXT.search(text)
        if match is None or self.phase is not _Phase.COUNT_SENT:
            return []
        self._capacity = (int(match.group(1)), text, now)
        if self._no_space_at is not None:
            return self._judge_no_space(now)
        return []

    def _judge_no_space(self, now: float) -> list[Any]:
        """Not ready or full: retry a vehicle whose mission store is not ready, fail at once over capacity.

        ArduPilot answers ``MISSION_COUNT`` with NO_SPACE and "Only 0 items are supported"
        for about 2 s after boot, and with "Only 655 items are supported" (its real capacity)
        when the mission is too big.  A NO_SPACE without such a text counts as "not ready"
        only from a vehicle that reports less than :data:`_BOOTING_UPTIME_S` of uptime.
        """
        capacity: int | None = None
        says: str | None = None
        refused_at = self._no_space_at if self._no_space_at is not None else now
        if self._capacity is not None and self._capacity[2] >= refused_at - _EXPLAIN_S:
            capacity, says = self._capacity[0], self._capacity[1]
        self._no_space_at = None
        no_space = result_name(MissionResult.NO_SPACE)
        if capacity is not None and capacity > 0:
            return self._fail(now, f"MISSION_COUNT {self.count}: too many items: the vehicle takes at most {capacity} "
                                   f"({no_space}, {says!r}){self._attempts()}")
        booting = self.vehicle_uptime_s is not None and self.vehicle_uptime_s < _BOOTING_UPTIME_S
        if capacity is None and not booting:
            return self._fail(now, f"vehicle refused MISSION_COUNT {self.count}: {no_space}{self._attempts()}", says=says)
        if self._not_ready_since is None:
            self._not_ready_since = now
            self.notes.append(f"the vehicle's mission store was not ready ({no_space}"
                              f"{', ' + repr(says) if says else ''}); MISSION_COUNT repeated")
        waited = now - self._not_ready_since
        if waited + _NOT_READY_RETRY_S > self.options.boot_wait_s:
            return self._fail(now, f"MISSION_COUNT {self.count}: the vehicle's mission store was still not ready after "
                                   f"{waited:.1f} s ({no_space})",
                              timeout=True, says=says)
        self._paused = True
        self._wait(now, _NOT_READY_RETRY_S)
        return []

    def _on_timeout(self, now: float) -> list[Any]:
        if self._nudge_at is not None and now >= self._nudge_at and self.phase in (_Phase.ITEMS, _Phase.FINAL_ACK):
            return self._push(now)
        self._nudge_at = None
        if self._no_space_at is not None:
            return self._judge_no_space(now)
        if self._paused:
            self._paused = False
            self.tries = 0  # the pause after "not ready" ended: this MISSION_COUNT is a new first try
            self.resends += 1
            self._wait(now, self.options.timeout_s)
            return [self._count_msg]
        if self._pending is not None:
            # The vehicle fell silent after MAV_MISSION_ERROR: remember it as the likely cause and
            # retry as after any timeout (the error may still have answered a stale copy).
            self._refusal, self._pending = self._pending, None
        retries = self.options.retries
        if self.phase is _Phase.COUNT_SENT:
            if self.tries > retries:
                if self._refusal is not None:
                    return self._fail(now, self._refusal + self._attempts())
                if self.count == 0:
                    return self._fail(now, f"no MISSION_ACK in reply to MISSION_COUNT 0 after {retries + 1} tries "
                                           f"({now - self._silent_since:.1f} s){self._attempts()}", timeout=True)
                return self._fail(now, f"vehicle did not request items 0..{self.count - 1}: no reply to MISSION_COUNT "
                                       f"after {retries + 1} tries ({now - self._silent_since:.1f} s){self._attempts()}", timeout=True)
            self.resends += 1
            self._wait(now, self.options.timeout_s)
            return [self._count_msg]
        silent = now - self._silent_since
        settle_after = 0 if self._final_pushed else min(retries, _SETTLE_AFTER_TIMEOUTS)
        if self.phase is _Phase.FINAL_ACK and self.tries > settle_after and self._refusal is None:
            return self._unsettle(now, f"no final MISSION_ACK within {silent:.1f} s after all {self.count} items were sent")
        if self.phase is _Phase.ITEMS and self.tries > min(retries, _ABANDONED_AFTER_TIMEOUTS) and self._refusal is None:
            # MAVSDK abandons a transfer silently after 5 unanswered requests 0.5 s apart; PX4 after 5 s.
            again = self._restart(now, f"vehicle stopped requesting after item {self._last_sent} ({silent:.1f} s)")
            if again is not None:
                return again
        if self.tries > retries:
            if self._refusal is not None:
                return self._fail(now, self._refusal + self._attempts())
            return self._fail(now, f"vehicle did not request items {seq_ranges(self._missing())} "
                                   f"(no request for {silent:.1f} s after item {self._last_sent}){self._attempts()}", timeout=True)
        # Repeat the last item: it, or the request that followed it, may have been lost.  Never faster
        # than _MIN_ITEM_RESEND_S: a repeated item resets the vehicle's own re-request timer (MAVSDK).
        self.resends += 1
        self._solicited = False
        self._wait(now, max(self.options.timeout_s, _MIN_ITEM_RESEND_S))
        if self._last_sent is None:
            return []
        self.unasked_items += 1
        return [self._item_msgs[self._last_sent]]

    def _unsettle(self, now: float, message: str) -> list[Any]:
        """End an upload whose outcome only a read-back can settle (see :attr:`unsettled`)."""
        self.unsettled = True
        return self._fail(now, message + self._attempts(), timeout=True)

    def settle(self, now: float, opaque_id: int, note: str) -> UploadResult:
        """Turn an unsettled upload into a success: the mission read back is the one uploaded."""
        if not self.unsettled:
            raise LinkError(f"{self._what}: only an unsettled upload can be settled")
        self.unsettled = False
        self._error = None
        self.notes.append(note)
        self._succeed(now, opaque_id)
        return self.result()


class DownloadMachine(_Machine[DownloadResult]):
    """Download the target's items of ``mission_type``, one request at a time."""

    def __init__(self, *, mav: Any, target_system: int, target_component: int, mission_type: int,
                 options: LinkOptions = LinkOptions(), progress: Progress | None = None,
                 autopilot: Autopilot = Autopilot.PX4):
        super().__init__(mav=mav, target_system=target_system, target_component=target_component,
                         mission_type=mission_type, options=options, progress=progress)
        self.autopilot = Autopilot(autopilot)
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
        """
        return self.rto.backoff(self.tries)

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
        items = tuple(self.items)
        if self.autopilot is Autopilot.ARDUPILOT and self.mission_type == MissionType.FENCE:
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
        return [self.mav.mission_ack_encode(self.target_system, self.target_component, MissionResult.ACCEPTED, self.mission_type)]

    def _on_mission_message(self, kind: str, msg: Any, now: float) -> list[Any]:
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
        if self.tries > retries and self.resumes < self.options.restarts and self._wrong is None:
            self.resumes += 1
            self.tries = 0
            self.resends += 1
            if self.autopilot is Autopilot.ARDUPILOT:
                # a run of losses, not a vehicle that refuses: ArduPilot serves any item it is asked
                # for, so ask again for the same one, paced at the full timeout
                self._wait(now, self.options.timeout_s)
                return [self._request(seq)]
            # MAVSDK's server leaves a download after sending one item 5 times and then serves
            # no request until a new MISSION_REQUEST_LIST, which starts again from item 0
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


class ClearMachine(_Machine[ClearResult]):
    """Clear the target's items of ``mission_type`` (255: every type) with ``MISSION_CLEAR_ALL``.

    ``refused_with``: the MAV_MISSION_RESULT of the vehicle's refusal, None unless it refused.
    """

    refused_with: int | None = None

    @property
    def _what(self) -> str:
        return "clear" if self.mission_type == MissionType.MISSION else f"clear {mission_type_name(self.mission_type)}"

    def _clear(self) -> Any:
        return self.mav.mission_clear_all_encode(self.target_system, self.target_component, self.mission_type)

    def start(self, now: float) -> list[Any]:
        """Send ``MISSION_CLEAR_ALL``."""
        self.started_at = now
        self.phase = _Phase.CLEAR_SENT
        self.tries = 0
        self._wait(now, self.options.timeout_s)
        return self._sent([self._clear()])

    def _on_mission_message(self, kind: str, msg: Any, now: float) -> list[Any]:
        if kind != "MISSION_ACK":
            return []
        result = int(msg.type)
        if result == MissionResult.ACCEPTED:
            self.phase = _Phase.DONE
            self.finished_at = now
            self.deadline = float("inf")
            self._result = ClearResult(mission_type=self.mission_type, target_system=self.target_system,
                                       target_component=self.target_component, elapsed_s=now - self.started_at,
                                       resends=self.resends)
            return []
        if result == MissionResult.INVALID_SEQUENCE:
            return []  # left over from an upload
        self.refused_with = result
        return self._refuse(now, f"vehicle refused MISSION_CLEAR_ALL: {result_name(result)}")

    def _on_timeout(self, now: float) -> list[Any]:
        if self.tries > self.options.retries:
            return self._fail(now, f"no MISSION_ACK in reply to MISSION_CLEAR_ALL after {self.options.retries + 1} tries "
                                   f"({now - self.started_at:.1f} s)", timeout=True)
        self.resends += 1
        self._wait(now, self.options.timeout_s)
        return [self._clear()]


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
    """Download the items of ``mission_type`` over an open connection."""
    machine = DownloadMachine(mav=connection.mav, target_system=connection.target_system,
                              target_component=connection.target_component, mission_type=mission_type,
                              options=options, progress=progress,
                              autopilot=autopilot if autopilot is not None else autopilot_of(connection))
    return drive(connection, machine)


def run_clear(connection: Connection, mission_type: int = MissionType.MISSION,
              options: LinkOptions = LinkOptions()) -> ClearResult:
    """Clear the items of ``mission_type`` (255: all) over an open connection."""
    machine = ClearMachine(mav=connection.mav, target_system=connection.target_system,
                           target_component=connection.target_component, mission_type=mission_type,
                           options=options, progress=None)
    return drive(connection, machine)
