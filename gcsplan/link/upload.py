"""The upload machine: ``MISSION_COUNT``, the vehicle's requests answered, its final ``MISSION_ACK``.

What it survives and how it fails is told in :mod:`gcsplan.link.protocol`.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

from ..errors import LinkError
from ..mission.items import MissionItem, MissionType
from .codec import MissionResult, item_to_message, opaque_id_of, result_name
from .machine import _EXPLAIN_S, Progress, UploadResult, _Machine, _Phase, mission_type_name, seq_ranges
from .options import LinkOptions
from .timing import RetransmitTimer

__all__ = ["UploadMachine"]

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
# Floor of the wait (RFC 6298 timeout) before items are pushed unasked (seconds).
_MIN_NUDGE_S = 0.05
_MAX_PUSHES = 3  # per item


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
