"""A scriptable fake vehicle: the vehicle side of the MAVLink mission protocol, bytes in, bytes out.

:class:`FakeVehicle` parses and builds real MAVLink 2 frames with pymavlink
(``pymavlink.dialects.v20.ardupilotmega``) and keeps time only through the ``now`` it is
given, so the same object runs behind an in-process link with a simulated clock
(:class:`sitl_fixtures.links.SimulatedLink`) or on a loopback UDP port
(:class:`sitl_fixtures.links.UdpVehicle`).  It never imports gcsplan: it is an independent
implementation of the vehicle side, modelled on

* ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``): home at seq 0 (written by
  the GCS, replaced by home on read), the next request sent at once as the deprecated
  ``MISSION_REQUEST`` and re-sent as ``MISSION_REQUEST_INT`` every 1 s, an
  ``INVALID_SEQUENCE`` ACK for an item it did not ask for, ``MAV_MISSION_ERROR`` for an item
  when no upload is going on, ``OPERATION_CANCELLED`` after 8 s without an item, ``NO_SPACE``
  and STATUSTEXT "Only 655 items are supported" over capacity, and the same with "Only 0
  items are supported" while its mission store is not ready (the first 2 s after boot),
  uploads written in place (not atomic), altitudes stored in whole centimetres truncated
  toward zero (float32 arithmetic, as measured on ArduPlane SITL), boot-time
  STATUSTEXT chatter, ``SYSTEM_TIME`` (its uptime) and ``GPS_RAW_INT`` with every heartbeat,
  ``HOME_POSITION`` on request once home is set;
* PX4 (``src/modules/mavlink/mavlink_mission.cpp``): no home item, out-of-sequence items
  ignored, re-requests every 0.25 s, gives up silently after 5 s, atomic uploads, frames
  0/3 (+2 for commands without a position), a repeated last item answered with ``ACCEPTED``
  again, a CRC32 of the plan as ``opaque_id``;

with the faults of QGroundControl's MockLink (``MockLinkMissionItemHandler``) and more
(:class:`Fault`), a reboot mid-upload, and what it finally holds (:meth:`FakeVehicle.holds`).
"""

from __future__ import annotations

import math
import random
import struct
import time
import zlib
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from enum import Enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "WireItem",
    "Profile",
    "ARDUPILOT",
    "ARDUPILOT_NO_TERRAIN",
    "PX4",
    "Fault",
    "FakeVehicle",
    "ACCEPTED",
    "ERROR",
    "UNSUPPORTED_FRAME",
    "NO_SPACE",
    "INVALID_PARAM5_X",
    "INVALID_PARAM6_Y",
    "INVALID_PARAM7",
    "INVALID_SEQUENCE",
    "DENIED",
    "OPERATION_CANCELLED",
]

# MAV_MISSION_RESULT
ACCEPTED = 0
ERROR = 1
UNSUPPORTED_FRAME = 2
UNSUPPORTED = 3
NO_SPACE = 4
INVALID_PARAM5_X = 10
INVALID_PARAM6_Y = 11
INVALID_PARAM7 = 12
INVALID_SEQUENCE = 13
DENIED = 14
OPERATION_CANCELLED = 15

_GLOBAL = frozenset({0, 3, 5, 6, 10, 11})
_POSITIONED = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85, 195, 5000, 5001, 5002, 5003, 5004, 5100})


@dataclass(frozen=True, slots=True)
class WireItem:
    """A ``MISSION_ITEM_INT`` exactly as it crossed the wire (floats are the float32 values)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int

    @classmethod
    def from_message(cls, msg) -> WireItem:
        """From a decoded ``MISSION_ITEM_INT`` (or ``MISSION_ITEM``: x/y degrees, scaled by 1e7)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM" and msg.frame in _GLOBAL:
            x, y = round(x * 1e7), round(y * 1e7)
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current), int(msg.autocontinue),
                   float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                   int(x), int(y), float(msg.z), int(getattr(msg, "mission_type", 0)))

    def key(self) -> tuple:
        """The fields as a tuple in which NaN compares equal to NaN (for tests)."""
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in
                     (self.seq, self.frame, self.command, self.current, self.autocontinue, self.param1, self.param2,
                      self.param3, self.param4, self.x, self.y, self.z, self.mission_type))


@dataclass(frozen=True, slots=True, kw_only=True)
class Profile:
    """How one autopilot family runs the vehicle side of the protocol (see the module docstring)."""

    name: str
    autopilot: int                     # MAV_AUTOPILOT of the heartbeat
    home_item: bool                    # seq 0 of a mission is home
    capacity: int                      # items per mission type
    rerequest_s: float                 # repeat the current request after this silence
    abort_s: float                     # give up an upload after this long without an item
    cancel_ack: bool                   # send OPERATION_CANCELLED when giving up
    invalid_sequence_ack: bool         # ACK an unexpected item with INVALID_SEQUENCE (else ignore it)
    atomic: bool                       # keep the previous mission until an upload completes
    frames: frozenset                  # frames accepted for items with a position
    positionless_frame_2: bool         # items without a position must use frame 2
    deprecated_requests: bool          # the immediate next request is a MISSION_REQUEST
    reack_last_item: bool              # a repeated last item after completion gets ACCEPTED again
    opaque_ids: bool                   # CRC32 of the plan in MISSION_ACK/MISSION_COUNT opaque_id
    altitude_cm: bool                  # altitudes stored as whole centimetres, truncated toward zero
    capacity_text: bool = False        # STATUSTEXT "Only N items are supported" after a NO_SPACE
    store_ready_s: float = 0.0         # MISSION_COUNT answered NO_SPACE ("Only 0 items") this long after boot
    boot_texts: tuple = ()             # (seconds after boot, MAV_SEVERITY, text) sent once each
    home_after_s: float = math.inf     # home set (HOME_POSITION answered, GPS 3D fix) this long after boot
    answers_home: bool = True          # answer MAV_CMD_REQUEST_MESSAGE(HOME_POSITION) / GET_HOME_POSITION
    home: tuple = (-353632621, 1491652374, 584.0)  # lat, lon (1e-7 deg), alt m AMSL
    heartbeat_s: float = 1.0
    stores_unrequested: bool = False   # an item it did not request fills the place it waits for (MAVSDK before 2026-07)
    clears_all_types: bool = True      # MISSION_CLEAR_ALL takes MAV_MISSION_TYPE_ALL (255), else UNSUPPORTED
    packed_fence_rally: bool = False   # fence/rally read back with autocontinue 0, rally z whole metres, no return altitude


# Measured on ArduPlane 4.7 SITL (../shared/sitl/README.md): capacity 655 items including home;
# for about 2 s after boot NO_SPACE and "Only 0 items are supported"; boot chatter on the link.
ARDUPILOT = Profile(
    name="ardupilot", autopilot=3, home_item=True, capacity=655, rerequest_s=1.0, abort_s=8.0, cancel_ack=True,
    invalid_sequence_ack=True, atomic=False, frames=frozenset({0, 3, 5, 6, 10, 11}), positionless_frame_2=False,
    deprecated_requests=True, reack_last_item=False, opaque_ids=False, altitude_cm=True, capacity_text=True,
    store_ready_s=2.0, boot_texts=((1.7, 6, "ArduPilot Ready"), (1.8, 4, "Throttle failsafe off"),
                                   (2.5, 6, "EKF3 IMU1 initialised")),
    clears_all_types=False,  # ArduPlane 4.7 SITL answers MISSION_CLEAR_ALL(255) with MAV_MISSION_UNSUPPORTED
    packed_fence_rally=True,  # AC_PolyFence_loader and AP_Rally's storage, measured on ArduPlane 4.7 SITL
)
ARDUPILOT_NO_TERRAIN = replace(ARDUPILOT, name="ardupilot-no-terrain", frames=frozenset({0, 3, 5, 6}))
PX4 = Profile(
    name="px4", autopilot=12, home_item=False, capacity=500, rerequest_s=0.25, abort_s=5.0, cancel_ack=False,
    invalid_sequence_ack=False, atomic=True, frames=frozenset({0, 3, 5, 6}), positionless_frame_2=True,
    deprecated_requests=False, reack_last_item=True, opaque_ids=True, altitude_cm=False,
)
# MAVSDK's MissionRawServer before its commit fa747adf (2026-07-15) appended every MISSION_ITEM_INT
# it received, whatever its seq: an item it did not request took the place of the one it waited for.
# A generic autopilot (MAV_AUTOPILOT 0), re-requesting every 0.5 s, leaving after 5 requests.
UNCHECKED_SEQ = replace(PX4, name="unchecked-seq", autopilot=0, rerequest_s=0.5, abort_s=2.5, reack_last_item=False,
                        opaque_ids=False, stores_unrequested=True)


class Fault(Enum):
    """Scripted misbehaviour.  The first group is QGroundControl MockLink's checklist."""

    # download (MockLink FailRead...)
    NO_RESPONSE_TO_REQUEST_LIST = "no response to MISSION_REQUEST_LIST"
    FIRST_REQUEST_LIST_IGNORED = "ignore the first MISSION_REQUEST_LIST only"
    NO_RESPONSE_TO_REQUEST_0 = "no response to the request for item 0"
    NO_RESPONSE_TO_REQUEST_1 = "no response to the request for item 1"
    FIRST_REQUEST_1_IGNORED = "ignore the first request for item 1 only"
    WRONG_SEQ_FOR_REQUEST_0 = "answer the request for item 0 with item 1"
    WRONG_SEQ_FOR_REQUEST_1 = "answer the request for item 1 with item 2"
    ERROR_ACK_FOR_REQUEST_0 = "error ACK instead of item 0"
    ERROR_ACK_FOR_REQUEST_1 = "error ACK instead of item 1"
    # upload (MockLink FailWrite...)
    NO_RESPONSE_TO_COUNT = "no response to MISSION_COUNT"
    FIRST_COUNT_IGNORED = "ignore the first MISSION_COUNT only"
    NO_REQUEST_AFTER_ITEM_0 = "no request for item 1 after item 0"
    FIRST_REQUEST_WRONG_SEQ = "first request asks for item 1 instead of 0"
    SECOND_REQUEST_WRONG_SEQ = "second request asks for item 2 instead of 1"
    ERROR_ACK_INSTEAD_OF_REQUEST_0 = "error ACK instead of the request for item 0"
    ERROR_ACK_INSTEAD_OF_REQUEST_1 = "error ACK instead of the request for item 1"
    NO_FINAL_ACK = "no final ACK"
    FINAL_ACK_ERROR = "final ACK with an error"
    EARLY_ACCEPT_AFTER_ITEM_3 = "ACCEPTED after item 3, the remaining requests skipped"
    # more
    DUPLICATE_REQUESTS = "every request sent twice"
    SHUFFLED_REQUESTS = "items requested in a random order"
    SPURIOUS_INVALID_SEQUENCE = "an INVALID_SEQUENCE ACK after every third item"
    STALE_OTHER_TYPE = "stale fence request and rally ACK during a mission upload"
    FOREIGN_SYSTEM_NOISE = "a request and an ACCEPTED from another system id during the upload"
    FOREIGN_GCS_NOISE = "an ACCEPTED addressed to another GCS during the upload"
    ALTER_STORED_ITEM_2 = "item 2 read back 5 m higher than uploaded"
    OPAQUE_ID_CHANGED = "download reports another opaque_id than the upload's ACK"
    DENY_CLEAR = "MISSION_CLEAR_ALL refused (ArduPilot in AUTO)"
    ABANDON_ONCE_AFTER_ITEM_4 = "leave the first upload silently after item 4 (MAVSDK after 5 lost requests)"
    ABANDON_DOWNLOAD_ONCE_AT_ITEM_5 = ("leave the first download silently at item 5 and serve no request until the next "
                                       "MISSION_REQUEST_LIST (MAVSDK's server after sending one item 5 times)")


_MOCKLINK_INDEX_FAULTS = frozenset({Fault.FIRST_REQUEST_WRONG_SEQ, Fault.SECOND_REQUEST_WRONG_SEQ})


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple
    expected: int = 0                   # next seq (sequential) or index into order
    order: list | None = None        # shuffled request order
    received: dict = field(default_factory=dict)
    last_item_at: float = 0.0
    last_request_at: float = 0.0
    silenced: bool = False
    skew_used: set = field(default_factory=set)

    def current(self) -> int:
        return self.order[self.expected] if self.order is not None else self.expected


class FakeVehicle:
    """The vehicle side of the mission protocol (see the module docstring).

    ``profile``: :data:`ARDUPILOT` or :data:`PX4` (or a variant); ``faults``: :class:`Fault`
    members; ``reboot_after_item``: go silent for ``reboot_s`` seconds right after storing
    that item (once), then come back idle; ``error_result``: the MAV_MISSION_RESULT of the
    scripted error ACKs; ``preload``: ``{mission_type: [WireItem, ...]}`` held at start;
    ``signing_key``: sign everything and drop unsigned or badly signed frames.  ``start_s``: the
    time of its first heartbeat, ``uptime_s``: how long it has been up by then (0: just booted,
    so an ArduPilot profile answers NO_SPACE for ``profile.store_ready_s``).

    Drive it with :meth:`feed` (received bytes) and :meth:`tick` (timers, at
    :meth:`next_wakeup`); both return the frames to send.  :meth:`holds` is what it stores;
    ``stats`` counts what happened; ``log`` says it in words.
    """

    def __init__(self, profile: Profile = ARDUPILOT, *, faults: Iterable[Fault] = (), system_id: int = 1,
                 component_id: int = 1, reboot_after_item: int | None = None, reboot_s: float = 2.0,
                 error_result: int = ERROR, preload: dict | None = None, signing_key: bytes | None = None,
                 seed: int = 0, start_s: float = 0.0, uptime_s: float = 0.0):
        self.profile = profile
        self.faults = frozenset(faults)
        self.system_id = system_id
        self.component_id = component_id
        self.reboot_after_item = reboot_after_item
        self.reboot_s = reboot_s
        self.error_result = error_result
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = bytes(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.allow_unsigned_callback = None
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self._foreign = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
        self._rng = random.Random(seed)
        self._store: dict[int, dict[int, WireItem]] = {0: {}, 1: {}, 2: {}}
        self._count: dict[int, int] = {0: 0, 1: 0, 2: 0}
        self._opaque: dict[int, int] = {0: 0, 1: 0, 2: 0}
        for mission_type, items in (preload or {}).items():
            self._store[mission_type] = {it.seq: it for it in items}
            self._count[mission_type] = len(items)
            self._opaque[mission_type] = self._crc(mission_type)
        self._upload: _Upload | None = None
        self._last_completed: tuple | None = None
        self._used: set = set()
        self._download_abandoned = False  # Fault.ABANDON_DOWNLOAD_ONCE_AT_ITEM_5 struck: silent until a new list request
        self._next_heartbeat = start_s
        self.booted_at = start_s - uptime_s
        self._texts_due = sorted((self.booted_at + at, severity, text) for at, severity, text in profile.boot_texts
                                 if self.booted_at + at >= start_s)
        self._down_until = -math.inf
        self._down = False
        self._rebooted = False
        self.stats: Counter = Counter()
        self.acks_sent: list[int] = []
        self.texts_sent: list[str] = []
        self.gcs_heartbeats: list[tuple] = []  # (system, component, MAV_TYPE, MAV_AUTOPILOT) heard
        self.log: list[str] = []

    # -- what it holds --------------------------------------------------------------
    def holds(self, mission_type: int = 0) -> tuple:
        """The items stored for ``mission_type``, in seq order (None where a seq was never written)."""
        store = self._store[mission_type]
        return tuple(store.get(i) for i in range(self._count[mission_type]))

    def read_item(self, mission_type: int, seq: int) -> WireItem:
        """Item ``seq`` as a download returns it (ArduPilot: home at 0, altitudes in truncated cm)."""
        p = self.profile
        if p.home_item and mission_type == 0 and seq == 0:
            lat, lon, alt = p.home
            return WireItem(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, _f32(alt), 0)
        item = self._store[mission_type][seq]
        if Fault.ALTER_STORED_ITEM_2 in self.faults and seq == 2:
            item = replace(item, z=_f32(item.z + 5.0))
        if p.altitude_cm and item.frame in _GLOBAL and item.command in _POSITIONED:
            item = replace(item, z=_stored_cm_to_m(_m_to_stored_cm(item.z)))
        if p.packed_fence_rally and mission_type == 1:
            item = replace(item, autocontinue=0)
            if item.command == 5000:  # the breach return point keeps its position only
                item = replace(item, frame=0, z=0.0)
        elif p.packed_fence_rally and mission_type == 2:
            item = replace(item, autocontinue=0, z=float(math.trunc(item.z)) if math.isfinite(item.z) else item.z)
        return item

    def _read_count(self, mission_type: int) -> int:
        n = self._count[mission_type]
        return max(n, 1) if self.profile.home_item and mission_type == 0 else n

    # -- driving it -----------------------------------------------------------------
    @property
    def down(self) -> bool:
        """True while rebooting."""
        return self._down

    def _wake(self, now: float) -> None:
        if self._down and now >= self._down_until:
            self._down = False
            self.log.append(f"{now:.3f} back from reboot")

    def announce(self, now: float) -> None:
        """Send a heartbeat at the next :meth:`tick` (a new GCS address appeared)."""
        self._next_heartbeat = min(self._next_heartbeat, now)

    def next_wakeup(self) -> float:
        """When :meth:`tick` next has something to do (heartbeat, re-request, abort, end of a reboot)."""
        t = self._next_heartbeat
        if self._texts_due and not self._down:
            t = min(t, self._texts_due[0][0])
        if self._down:
            return min(t, self._down_until)
        up = self._upload
        if up is not None and not up.silenced:
            t = min(t, up.last_request_at + self.profile.rerequest_s, up.last_item_at + self.profile.abort_s)
        return t

    def tick(self, now: float) -> list[bytes]:
        """Run the timers due at ``now``; returns frames to send."""
        out: list[bytes] = []
        self._wake(now)
        if self._down:
            self._next_heartbeat = max(self._next_heartbeat, self._down_until)
            return out
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.profile.heartbeat_s
            out.append(self._frame(self.mav.heartbeat_encode(2, self.profile.autopilot, 0, 0, 4)))
            out.append(self._frame(self.mav.system_time_encode(0, self._uptime_ms(now))))
            out.append(self._gps(now))
        while self._texts_due and now >= self._texts_due[0][0]:
            _, severity, text = self._texts_due.pop(0)
            out.append(self._text(severity, text))
        up = self._upload
        if up is not None and not up.silenced:
            if now >= up.last_item_at + self.profile.abort_s:
                self._upload = None
                self.log.append(f"{now:.3f} upload timed out at item {up.current()}")
                if self.profile.cancel_ack:
                    out.append(self._ack(up.partner, OPERATION_CANCELLED, up.mission_type))
            elif now >= up.last_request_at + self.profile.rerequest_s:
                out.extend(self._send_request(up, now, again=True))
        return out

    def feed(self, data: bytes, now: float) -> list[bytes]:
        """Take received bytes (one or more frames); returns frames to send."""
        self._wake(now)
        if self._down:
            self.stats["dropped while rebooting"] += 1
            return []
        out: list[bytes] = []
        for msg in self.mav.parse_buffer(data) or ():
            if msg.get_type() == "BAD_DATA":
                self.stats["bad frames"] += 1
                continue
            out.extend(self._handle(msg, now))
            if self._down:
                break
        return out

    # -- frames -----------------------------------------------------------------------
    def _frame(self, msg, opaque_id: int | None = None, mav=None) -> bytes:
        mav = mav or self.mav
        if opaque_id is None:
            buf = msg.pack(mav)
        else:  # append the opaque_id extension, which this pymavlink's dialect may not know
            payload = msg.unpacker.pack(*[getattr(msg, f) for f in msg.ordered_fieldnames])
            buf = msg._pack(mav, msg.crc_extra, payload + struct.pack("<I", opaque_id))
        mav.seq = (mav.seq + 1) % 256
        return buf

    def _ack(self, partner, result: int, mission_type: int, opaque_id: int | None = None, mav=None) -> bytes:
        self.acks_sent.append(result)
        self.stats["acks"] += 1
        msg = self.mav.mission_ack_encode(partner[0], partner[1], result, mission_type)
        return self._frame(msg, opaque_id if self.profile.opaque_ids else None, mav)

    def _uptime_ms(self, now: float) -> int:
        return max(0, int((now - self.booted_at) * 1000.0))

    def _text(self, severity: int, text: str) -> bytes:
        self.texts_sent.append(text)
        return self._frame(self.mav.statustext_encode(severity, text.encode()))

    def _crc(self, mission_type: int) -> int:
        crc = 0
        for i in range(self._count[mission_type]):
            it = self._store[mission_type].get(i)
            if it is not None:
                crc = zlib.crc32(repr(it.key()).encode(), crc)
        return (crc or 1) if self._count[mission_type] else 0

    def _once(self, fault: Fault) -> bool:
        if fault in self.faults and fault not in self._used:
            self._used.add(fault)
            return True
        return False

    # -- messages -----------------------------------------------------------------------
    def _handle(self, msg, now: float) -> list[bytes]:
        kind = msg.get_type()
        self.stats[kind] += 1
        if kind == "HEARTBEAT":
            if not self.gcs_heartbeats:
                self._next_heartbeat = min(self._next_heartbeat, now)  # answer a new GCS at once
            self.gcs_heartbeats.append((msg.get_srcSystem(), msg.get_srcComponent(), int(msg.type), int(msg.autopilot)))
            return []
        if kind == "COMMAND_LONG" and int(msg.target_system) in (0, self.system_id):
            return self._on_command(msg, now)
        if not kind.startswith("MISSION_"):
            return []
        if int(getattr(msg, "target_system", self.system_id)) not in (0, self.system_id):
            self.stats["addressed to another system"] += 1
            return []
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            return self._on_count(msg, partner, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, partner, now)
        if kind == "MISSION_REQUEST_LIST":
            return self._on_request_list(msg, partner)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_download_request(msg, partner, kind == "MISSION_REQUEST")
        if kind == "MISSION_CLEAR_ALL":
            return self._on_clear(msg, partner)
        return []

    def _on_count(self, msg, partner, now: float) -> list[bytes]:
        mission_type, count = int(msg.mission_type), int(msg.count)
        if Fault.NO_RESPONSE_TO_COUNT in self.faults or self._once(Fault.FIRST_COUNT_IGNORED):
            self.log.append(f"{now:.3f} MISSION_COUNT {count} ignored (fault)")
            return []
        up = self._upload
        if up is not None:
            if up.partner != partner:
                return [self._ack(partner, DENIED if not self.profile.atomic else ERROR, mission_type)]
            if self.profile.atomic and up.mission_type == mission_type and up.expected > 0:
                return [self._ack(partner, ERROR, mission_type)]  # PX4: busy, already receiving
            self._upload = None  # ArduPilot: the same GCS may restart
        if mission_type == 0 and now < self.booted_at + self.profile.store_ready_s:
            self.log.append(f"{now:.3f} MISSION_COUNT {count}: mission store not ready")
            return self._no_space(partner, mission_type, 0)
        if count > self.profile.capacity:
            self.log.append(f"{now:.3f} MISSION_COUNT {count} over capacity {self.profile.capacity}")
            return self._no_space(partner, mission_type, self.profile.capacity)
        if not self.profile.atomic:
            self._truncate(mission_type, count)
        if count == 0:
            self._store[mission_type], self._count[mission_type] = {}, 0
            self._opaque[mission_type] = 0
            return [self._ack(partner, ACCEPTED, mission_type, 0)]
        up = _Upload(mission_type=mission_type, count=count, partner=partner, last_item_at=now)
        if Fault.SHUFFLED_REQUESTS in self.faults:
            up.order = list(range(count))
            self._rng.shuffle(up.order)
        self._upload = up
        self._last_completed = None
        self.log.append(f"{now:.3f} upload of {count} items started")
        return self._send_request(up, now)

    def home_is_set(self, now: float) -> bool:
        """True once the vehicle has a home (``profile.home_after_s`` after boot)."""
        return now >= self.booted_at + self.profile.home_after_s

    def _gps(self, now: float) -> bytes:
        lat, lon, alt_m = self.profile.home
        fix = 3 if self.home_is_set(now) else 0
        return self._frame(self.mav.gps_raw_int_encode(int(now * 1e6), fix, lat if fix else 0, lon if fix else 0,
                                                       int(alt_m * 1000) if fix else 0, 65535, 65535, 0, 65535, 10))

    def _on_command(self, msg, now: float) -> list[bytes]:
        """``MAV_CMD_REQUEST_MESSAGE`` (HOME_POSITION, 242) and ``MAV_CMD_GET_HOME_POSITION``: ACK, then the home if set."""
        command = int(msg.command)
        home = (command == 512 and int(msg.param1) == 242) or command == 410
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        result = 0 if home and self.profile.answers_home else 3  # MAV_RESULT_ACCEPTED / UNSUPPORTED
        out = [self._frame(self.mav.command_ack_encode(command, result, 0, 0, partner[0], partner[1]))]
        if result == 0 and self.home_is_set(now):
            lat, lon, alt_m = self.profile.home
            self.stats["home sent"] += 1
            out.append(self._frame(self.mav.home_position_encode(lat, lon, round(alt_m * 1000), 0, 0, 0,
                                                                 [1, 0, 0, 0], 0, 0, 0)))
        return out

    def _no_space(self, partner, mission_type: int, capacity: int) -> list[bytes]:
        out = [self._ack(partner, NO_SPACE, mission_type)]
        if self.profile.capacity_text:
            out.append(self._text(4, f"Only {capacity} items are supported"))
        return out

    def _truncate(self, mission_type: int, count: int) -> None:
        store = self._store[mission_type]
        for seq in [s for s in store if s >= count]:
            del store[seq]
        self._count[mission_type] = min(self._count[mission_type], count)

    def _send_request(self, up: _Upload, now: float, again: bool = False) -> list[bytes]:
        seq = up.current()
        up.last_request_at = now
        if not again:
            if seq == 5 and self._once(Fault.ABANDON_ONCE_AFTER_ITEM_4):
                self._upload = None
                self.log.append(f"{now:.3f} upload abandoned after item 4 (fault)")
                return []
            if Fault.NO_REQUEST_AFTER_ITEM_0 in self.faults and seq == 1:
                up.silenced = True
                self.log.append(f"{now:.3f} not requesting item 1 (fault)")
                return []
            for fault, at in ((Fault.ERROR_ACK_INSTEAD_OF_REQUEST_0, 0), (Fault.ERROR_ACK_INSTEAD_OF_REQUEST_1, 1)):
                if fault in self.faults and seq == at:
                    self._upload = None
                    return [self._ack(up.partner, self.error_result, up.mission_type)]
            for fault, at in ((Fault.FIRST_REQUEST_WRONG_SEQ, 0), (Fault.SECOND_REQUEST_WRONG_SEQ, 1)):
                if fault in self.faults and seq == at and at not in up.skew_used:
                    up.skew_used.add(at)
                    seq += 1
        deprecated = self.profile.deprecated_requests and not again
        encode = self.mav.mission_request_encode if deprecated else self.mav.mission_request_int_encode
        out = [self._frame(encode(up.partner[0], up.partner[1], seq, up.mission_type))]
        self.stats["requests sent"] += 1
        if again:
            self.stats["re-requests"] += 1
        if Fault.DUPLICATE_REQUESTS in self.faults:
            out.append(self._frame(encode(up.partner[0], up.partner[1], seq, up.mission_type)))
        if not again and seq == 1 and up.mission_type == 0:
            if Fault.STALE_OTHER_TYPE in self.faults:
                out.append(self._frame(self.mav.mission_request_int_encode(up.partner[0], up.partner[1], 5, 1)))
                out.append(self._frame(self.mav.mission_ack_encode(up.partner[0], up.partner[1], ACCEPTED, 2)))
            if Fault.FOREIGN_SYSTEM_NOISE in self.faults:
                out.append(self._frame(self._foreign.mission_request_int_encode(up.partner[0], up.partner[1], 0, 0), mav=self._foreign))
                out.append(self._frame(self._foreign.mission_ack_encode(up.partner[0], up.partner[1], ACCEPTED, 0), mav=self._foreign))
            if Fault.FOREIGN_GCS_NOISE in self.faults:
                out.append(self._frame(self.mav.mission_ack_encode(254, 190, ACCEPTED, 0)))
                out.append(self._frame(self.mav.mission_ack_encode(up.partner[0], 77, ACCEPTED, 0)))
        return out

    def _check_item(self, item: WireItem) -> int:
        p = self.profile
        positioned = item.command in _POSITIONED
        if positioned or item.frame in _GLOBAL:
            if item.frame not in p.frames:
                return UNSUPPORTED_FRAME
        elif p.positionless_frame_2 and item.frame != 2:
            return UNSUPPORTED_FRAME
        if item.frame in _GLOBAL and positioned:
            if abs(item.x) > 900_000_000:
                return INVALID_PARAM5_X
            if abs(item.y) > 1_800_000_000:
                return INVALID_PARAM6_Y
            if not math.isfinite(item.z):
                return INVALID_PARAM7
        if p.positionless_frame_2 and not positioned and item.frame in _GLOBAL:
            return UNSUPPORTED_FRAME
        return ACCEPTED

    def _on_item(self, msg, partner, now: float) -> list[bytes]:
        item = WireItem.from_message(msg)
        up = self._upload
        p = self.profile
        if up is None or up.mission_type != item.mission_type:
            last = self._last_completed
            if p.reack_last_item and last == (item.mission_type, item.seq + 1):
                self.log.append(f"{now:.3f} repeated last item {item.seq}: ACK again")
                return [self._ack(partner, ACCEPTED, item.mission_type, self._opaque[item.mission_type])]
            self.stats["items outside an upload"] += 1
            return [self._ack(partner, ERROR, item.mission_type)]
        if partner != up.partner:
            return [self._ack(partner, DENIED, item.mission_type)] if not p.atomic else []
        mocklink = bool(self.faults & _MOCKLINK_INDEX_FAULTS)
        if not mocklink and item.seq != up.current():
            self.stats["unexpected items"] += 1
            if not p.stores_unrequested:
                return [self._ack(partner, INVALID_SEQUENCE, up.mission_type)] if p.invalid_sequence_ack else []
            self.log.append(f"{now:.3f} item {item.seq} stored in the place of item {up.current()} (unchecked seq)")
            item = replace(item, seq=up.current())
        result = self._check_item(item)
        if result != ACCEPTED:
            self._upload = None
            self.log.append(f"{now:.3f} item {item.seq} refused: {result}")
            return [self._ack(partner, result, up.mission_type)]
        up.received[item.seq] = item
        up.last_item_at = now
        self.stats["items stored"] += 1
        if not p.atomic:
            self._write(up.mission_type, item)
        if self.reboot_after_item == item.seq and not self._rebooted:
            self._rebooted = True
            self._reboot(now)
            return []
        up.expected += 1
        out: list[bytes] = []
        if Fault.SPURIOUS_INVALID_SEQUENCE in self.faults and item.seq % 3 == 1:
            out.append(self._ack(partner, INVALID_SEQUENCE, up.mission_type))
        if Fault.EARLY_ACCEPT_AFTER_ITEM_3 in self.faults and item.seq == 3 and up.count > 4:
            self._upload = None
            self._commit(up)
            return out + [self._ack(partner, ACCEPTED, up.mission_type, self._opaque[up.mission_type])]
        if up.expected < up.count:
            return out + self._send_request(up, now)
        self._upload = None
        if Fault.NO_FINAL_ACK in self.faults:
            self._commit(up)
            self.log.append(f"{now:.3f} upload complete, final ACK withheld (fault)")
            return out
        if Fault.FINAL_ACK_ERROR in self.faults:
            return out + [self._ack(partner, self.error_result, up.mission_type)]
        self._commit(up)
        self.stats["uploads accepted"] += 1
        self._last_completed = (up.mission_type, up.count)
        self.log.append(f"{now:.3f} upload of {up.count} items accepted")
        return out + [self._ack(partner, ACCEPTED, up.mission_type, self._opaque[up.mission_type])]

    def _write(self, mission_type: int, item: WireItem) -> None:
        store = self._store[mission_type]
        store[item.seq] = item
        self._count[mission_type] = max(self._count[mission_type], item.seq + 1)

    def _commit(self, up: _Upload) -> None:
        if self.profile.atomic:
            self._store[up.mission_type] = dict(up.received)
        self._count[up.mission_type] = up.count
        self._opaque[up.mission_type] = self._crc(up.mission_type)

    def _reboot(self, now: float) -> None:
        self.log.append(f"{now:.3f} rebooting for {self.reboot_s} s")
        self._upload = None
        self._last_completed = None
        self._down = True
        self._down_until = now + self.reboot_s
        self._next_heartbeat = self._down_until

    def _on_request_list(self, msg, partner) -> list[bytes]:
        self._used.discard(Fault.FIRST_REQUEST_1_IGNORED)  # MockLink re-arms it on every list request
        if Fault.NO_RESPONSE_TO_REQUEST_LIST in self.faults or self._once(Fault.FIRST_REQUEST_LIST_IGNORED):
            return []
        mission_type = int(msg.mission_type)
        if self._upload is not None:
            return [self._ack(partner, DENIED, mission_type)]
        self._download_abandoned = False
        opaque = self._opaque[mission_type] if self.profile.opaque_ids else None
        if opaque is not None and Fault.OPAQUE_ID_CHANGED in self.faults:
            opaque ^= 0x5A5A
        count = self.mav.mission_count_encode(partner[0], partner[1], self._read_count(mission_type), mission_type)
        return [self._frame(count, opaque)]

    def _on_download_request(self, msg, partner, deprecated: bool) -> list[bytes]:
        seq, mission_type = int(msg.seq), int(msg.mission_type)
        if self._upload is not None:
            return [self._ack(partner, DENIED, mission_type)]
        if seq == 5 and self._once(Fault.ABANDON_DOWNLOAD_ONCE_AT_ITEM_5):
            self._download_abandoned = True
            self.log.append("download abandoned at item 5 (fault)")
        if self._download_abandoned:
            return []
        if (Fault.NO_RESPONSE_TO_REQUEST_0 in self.faults and seq == 0) or (Fault.NO_RESPONSE_TO_REQUEST_1 in self.faults and seq == 1):
            return []
        if seq == 1 and Fault.FIRST_REQUEST_1_IGNORED in self.faults and Fault.FIRST_REQUEST_1_IGNORED not in self._used:
            self._used.add(Fault.FIRST_REQUEST_1_IGNORED)
            return []
        if (Fault.WRONG_SEQ_FOR_REQUEST_0 in self.faults and seq == 0) or (Fault.WRONG_SEQ_FOR_REQUEST_1 in self.faults and seq == 1):
            seq += 1
        if (Fault.ERROR_ACK_FOR_REQUEST_0 in self.faults and seq == 0) or (Fault.ERROR_ACK_FOR_REQUEST_1 in self.faults and seq == 1):
            return [self._ack(partner, self.error_result, mission_type)]
        if seq >= self._read_count(mission_type):
            return [self._ack(partner, ERROR, mission_type)]
        it = self.read_item(mission_type, seq)
        if deprecated:
            x, y = (it.x / 1e7, it.y / 1e7) if it.frame in _GLOBAL else (float(it.x), float(it.y))
            reply = self.mav.mission_item_encode(partner[0], partner[1], seq, it.frame, it.command, it.current,
                                                 it.autocontinue, it.param1, it.param2, it.param3, it.param4, x, y, it.z,
                                                 mission_type)
        else:
            reply = self.mav.mission_item_int_encode(partner[0], partner[1], seq, it.frame, it.command, it.current,
                                                     it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x,
                                                     it.y, it.z, mission_type)
        return [self._frame(reply)]

    def _on_clear(self, msg, partner) -> list[bytes]:
        mission_type = int(msg.mission_type)
        if self._upload is not None or Fault.DENY_CLEAR in self.faults:
            return [self._ack(partner, ERROR, mission_type)]
        if mission_type == 255 and not self.profile.clears_all_types:
            return [self._ack(partner, UNSUPPORTED, mission_type)]
        for t in ((0, 1, 2) if mission_type == 255 else (mission_type,)):
            self._store[t], self._count[t], self._opaque[t] = {}, 0, 0
        self._last_completed = None
        return [self._ack(partner, ACCEPTED, mission_type)]


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _m_to_stored_cm(z_m: float) -> int:
    """ArduPilot's ``int32_t(packet.z * 100.0f)``: the float32 product, truncated toward zero."""
    z = _f32(z_m)
    return math.trunc(_f32(z * 100.0)) if math.isfinite(z) else 0


def _stored_cm_to_m(cm: int) -> float:
    """ArduPilot's ``alt * 0.01f`` on download (float32 product: 6569 cm reads 65.68999481 m)."""
    return _f32(_f32(float(cm)) * _f32(0.01))
