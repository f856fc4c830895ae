"""Options of a MAVLink link: timeouts, retries, identities and signing, as explicit values."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = ["LinkOptionError", "LinkOptions", "read_signing_key"]


class LinkOptionError(InputError):
    """A :class:`LinkOptions` value refused: ``field`` (the keyword argument), ``reason`` and the ``value`` given.

    The message names the keyword argument, ``link options: timeout_s: must be a finite number
    > 0, got -1``; the command line re-words it with the flag the user typed (``--timeout``).
    """

    def __init__(self, field: str, reason: str, value: object, *, shown: str | None = None) -> None:
        self.field = field
        self.reason = reason
        self.value = value
        #: what the message shows of the value (its repr unless told)
        self.shown = repr(value) if shown is None else shown
        super().__init__(f"link options: {field}: {reason}, got {self.shown}")


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise LinkOptionError(name, "must be a finite number > 0", value)
    return float(value)


def _count(name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise LinkOptionError(name, f"must be an integer in [{low}, {high}]", value)
    return value


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkOptions:
    """How gcsplan talks to a vehicle.

    Protocol timing (mavlink.io "Mission Protocol", Timeouts and Retries): ``timeout_s``
    (1.5 s) is the wait for a reply to ``MISSION_COUNT``, ``MISSION_REQUEST_LIST``,
    ``MISSION_CLEAR_ALL``, for the vehicle's next request during an upload (a repeated item
    is never sent sooner than 1.5 s after the last, so as not to reset the vehicle's own
    re-request timer) and for its final ``MISSION_ACK``; ``item_timeout_s`` (0.25 s) is the
    wait for the first item of a download; then the wait follows the measured round trips
    (RFC 6298's ``srtt + 4 rttvar``, within [0.03 s, max(item_timeout_s, timeout_s)], doubled
    for each repeat of a request: :class:`gcsplan.link.timing.RetransmitTimer`); each wait is
    repeated ``retries`` (5) times, resending what was last sent, before the transfer fails.
    ``push_items`` (True): when the vehicle's next request does not come within a few measured
    round trips (RFC 6298's ``srtt + 4 rttvar``, at least 0.05 s), send the last item and the
    next one unasked, so a lost request or item costs a few round trips instead of the
    vehicle's own re-request timer (ArduPilot 1 s, MAVSDK 0.5 s).  Only a vehicle that
    ignores items it did not request takes this safely: ArduPilot does (checked on SITL), so
    does PX4 (its ``mavlink_mission.cpp``) and MAVSDK's server since July 2026; for any other
    autopilot (MAV_AUTOPILOT_GENERIC, as MAVSDK's server says) an upload in which items were pushed is reported only after reading
    the mission back, and if the vehicle does not hold it exactly (a server that stores
    unrequested items, as MAVSDK's did before July 2026), it is uploaded again without
    pushing.  False never pushes.
    ``restarts`` (2): whole uploads started again when the vehicle left the transfer (two
    timeouts without a request, or an error in reply to a repeated item, as after a
    reboot), read-backs that settle an upload whose final ACK did not come (the mission on
    board is compared with the one sent: equal is success, else the upload starts again),
    and rounds of ``retries`` more requests for a download item.  ``boot_wait_s`` (15 s): how long ``MISSION_COUNT`` is
    repeated (every 0.5 s) to a vehicle whose mission store is not ready yet: ArduPilot answers
    ``MAV_MISSION_NO_SPACE`` with "Only 0 items are supported" for about 2 s after boot.  A
    NO_SPACE that names a real capacity ("Only 655 items are supported") fails at once.

    Link set-up: ``heartbeat_timeout_s`` (5 s) to hear the vehicle's first heartbeat;
    ``target_system``/``target_component``: the vehicle to talk to (None: the first vehicle
    heard; a heartbeat from another system id is never taken for it); ``source_system``
    (255) and ``source_component`` (190, MAV_COMP_ID_MISSIONPLANNER): gcsplan's own ids;
    ``heartbeat_interval_s`` (1 s) between gcsplan's GCS heartbeats; ``signing_key``: a
    32-byte MAVLink 2 signing key (:func:`read_signing_key`), None for unsigned messages;
    ``signing_link_id`` (0) the signature's link id.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    restarts: int = 2
    boot_wait_s: float = 15.0
    push_items: bool = True
    heartbeat_timeout_s: float = 5.0
    heartbeat_interval_s: float = 1.0
    target_system: int | None = None
    target_component: int | None = None
    source_system: int = 255
    source_component: int = 190
    signing_key: bytes | None = None
    signing_link_id: int = 0

    def __post_init__(self) -> None:
        for name in ("timeout_s", "item_timeout_s", "heartbeat_timeout_s", "heartbeat_interval_s", "boot_wait_s"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if not isinstance(self.push_items, bool):
            raise LinkOptionError("push_items", "must be True or False", self.push_items)
        _count("retries", self.retries, 0, 100)
        _count("restarts", self.restarts, 0, 100)
        _count("source_system", self.source_system, 1, 255)
        _count("source_component", self.source_component, 1, 255)
        _count("signing_link_id", self.signing_link_id, 0, 255)
        if self.target_system is not None:
            _count("target_system", self.target_system, 1, 255)
        if self.target_component is not None:
            _count("target_component", self.target_component, 1, 255)
        if self.signing_key is not None:
            if not isinstance(self.signing_key, (bytes, bytearray)) or len(self.signing_key) != 32:
                got = len(self.signing_key) if isinstance(self.signing_key, (bytes, bytearray)) else type(self.signing_key).__name__
                raise LinkOptionError("signing_key", "must be 32 bytes", self.signing_key, shown=str(got))
            object.__setattr__(self, "signing_key", bytes(self.signing_key))

    def __repr__(self) -> str:  # never print a secret key
        fields = ", ".join(
            f"{name}={'<32-byte key>' if name == 'signing_key' and self.signing_key else getattr(self, name)!r}"
            for name in self.__dataclass_fields__
        )
        return f"LinkOptions({fields})"


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 signing key in the file ``path``.

    The file holds either the 32 raw bytes or the key as 64 hexadecimal digits (surrounding
    white space is ignored).  MAVProxy and QGroundControl derive their keys from a passphrase
    as SHA-256(passphrase); ``hashlib.sha256(b"...").hexdigest()`` writes such a key.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = f.read(4096)
    except OSError as exc:
        raise InputError(f"{path}: signing key: cannot read: {exc.strerror or exc}") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise InputError(f"{path}: signing key: expected 32 bytes or 64 hexadecimal digits, got {len(data)} bytes")
