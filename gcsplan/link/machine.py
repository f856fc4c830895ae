"""What the mission-protocol machines share: their results, their phases and their base class.

Each transfer is a small machine (:class:`~gcsplan.link.upload.UploadMachine`,
:class:`~gcsplan.link.download.DownloadMachine`, :class:`ClearMachine`) with three pure
transitions, ``start(now)``, ``on_message(msg, now)`` and ``on_timeout(now)``, each returning
the messages to send, and a ``deadline`` on the connection's clock (seconds);
:func:`gcsplan.link.protocol.drive` runs one over a connection.  Outcomes are data
(:class:`UploadResult`, :class:`DownloadResult`, :class:`ClearResult`); a failed transfer
raises its :class:`~gcsplan.errors.LinkError` from ``result()``.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from ..errors import LinkError, LinkTimeoutError
from ..mission.items import Mission, MissionType
from .codec import MissionResult, result_name
from .home import VehicleHome
from .options import LinkOptions

__all__ = ["UploadResult", "DownloadResult", "ClearResult", "ClearMachine", "seq_ranges", "mission_type_name"]

Progress = Callable[[int, int], None]

_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}

# A vehicle's STATUSTEXT explains an error ACK only if it follows that ACK this closely
# (ArduPilot sends it in the same loop tick, right behind the ACK) and is at least a warning.
_EXPLAIN_S = 0.25
_MAV_SEVERITY_WARNING = 4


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
    CLOSING = "acknowledging again"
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
