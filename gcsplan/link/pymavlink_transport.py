"""The pymavlink transport: a :class:`~gcsplan.link.connection.Connection` over any pymavlink link.

Connection strings (pymavlink's): ``udpout:HOST:PORT`` (gcsplan sends first, e.g. to a
MAVSDK or SITL ``udpin``), ``udpin:HOST:PORT`` (gcsplan listens; the vehicle sends first),
``udp:HOST:PORT`` (as udpin), ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, ``serial:DEVICE[:BAUD]``
or a device path ``DEVICE[,BAUD]`` (115200 baud unless given; pyserial, a dependency of gcsplan).
A host name that does not resolve is refused when the link is opened.

MAVLink 2 always: the connection's encoder is ``pymavlink.dialects.v20.ardupilotmega``
(a superset of common.xml), chosen explicitly, so that no ``MAVLINK20`` environment variable
is needed and no global pymavlink setting is changed.  gcsplan sends a GCS heartbeat
(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) every ``heartbeat_interval_s`` while it sends or
waits, and takes as its target the first vehicle heartbeat (any MAV_AUTOPILOT but INVALID,
so MAVSDK's GENERIC heartbeats count; not a GCS) from the system asked for.

Socket, serial and pymavlink errors are translated into :class:`~gcsplan.errors.LinkError`
here and nowhere else.
"""

from __future__ import annotations

import contextlib
import re
import socket
import time
from typing import Any

from ..errors import InputError, LinkError, LinkTimeoutError
from .options import LinkOptions

__all__ = ["PymavlinkConnection", "open_connection", "parse_connection_string", "is_vehicle_heartbeat"]

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
_SIGNING_EPOCH = 1420070400  # 2015-01-01, the origin of MAVLink 2 signing timestamps (10 us units)

_NETWORK = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_HOST_PORT = re.compile(r"^(?P<host>[^:]+|\[[^\]]+\]):(?P<port>\d+)$")


def parse_connection_string(url: str) -> tuple[str, str, int]:
    """``(kind, address, baud)`` of a connection string; :class:`InputError` if malformed.

    ``kind`` is one of udpin, udpout, udp, udpbcast, tcp, tcpin, serial; ``address`` is
    ``HOST:PORT`` or the serial device; ``baud`` matters for serial only.
    """
    if not isinstance(url, str) or not url.strip():
        raise InputError(f"connect: {url!r}: expected a connection string such as udpout:127.0.0.1:14550")
    url = url.strip()
    scheme, sep, rest = url.partition(":")
    if sep and scheme in _NETWORK:
        m = _HOST_PORT.match(rest)
        if not m or not 0 < int(m["port"]) < 65536:
            raise InputError(f"connect: {url}: expected {scheme}:HOST:PORT with a port in 1..65535")
        return scheme, rest, 0
    if sep and scheme == "serial":
        device, _, baud = rest.rpartition(":") if re.search(r":\d+$", rest) else (rest, "", "")
        return "serial", _check_device(url, device), _baud(url, baud)
    if re.match(r"^[A-Za-z][\w+.-]*:", url) and not re.match(r"^[A-Za-z]:[\\/]", url):
        raise InputError(f"connect: {url}: unknown link type {scheme!r} (udpin, udpout, udp, tcp, tcpin, serial)")
    device, _, baud = url.partition(",")
    return "serial", _check_device(url, device), _baud(url, baud)


def _check_device(url: str, device: str) -> str:
    if not device:
        raise InputError(f"connect: {url}: no serial device")
    return device


def _baud(url: str, text: str) -> int:
    if not text:
        return 115200
    if not text.isdigit() or int(text) <= 0:
        raise InputError(f"connect: {url}: baud: expected a positive integer, got {text!r}")
    return int(text)


def is_vehicle_heartbeat(msg: Any) -> bool:
    """True for the heartbeat of a vehicle's autopilot: not a GCS, not MAV_AUTOPILOT_INVALID."""
    return msg.get_type() == "HEARTBEAT" and int(msg.autopilot) != MAV_AUTOPILOT_INVALID and int(msg.type) != MAV_TYPE_GCS


class PymavlinkConnection:
    """A MAVLink 2 link to one vehicle over pymavlink (see the module docstring).

    Made by :func:`open_connection`, which has heard the vehicle's heartbeat: ``target_system``,
    ``target_component`` and ``target_autopilot`` are the vehicle's.  ``bad_signatures``
    counts messages dropped for a missing or wrong signature when signing is on.  A context
    manager: ``with open_connection(url) as link: ...`` closes the socket.
    """

    def __init__(self, url: str, options: LinkOptions = LinkOptions()):
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        kind, address, baud = parse_connection_string(url)
        if kind in _NETWORK:
            _resolve(url, address)
        self.url = url
        self.options = options
        self.target_system = 0
        self.target_component = 0
        self.target_autopilot = 0
        self.target_type = 0
        self.bad_signatures = 0
        self.bad_data = 0
        self._closed = False
        try:
            if kind == "serial":
                conn = mavutil.mavlink_connection(address, baud=baud, source_system=options.source_system,
                                                  source_component=options.source_component, autoreconnect=False)
            elif kind in ("tcp", "tcpin"):
                conn = mavutil.mavlink_connection(f"{kind}:{address}", source_system=options.source_system,
                                                  source_component=options.source_component, retries=0)
            else:
                conn = mavutil.mavlink_connection(f"{kind}:{address}", source_system=options.source_system,
                                                  source_component=options.source_component)
        except ImportError as exc:
            raise LinkError(f"{url}: cannot open: {exc.name or exc} is not installed (serial links need pyserial)") from None
        except (OSError, ValueError, IndexError) as exc:
            raise LinkError(f"{url}: cannot open: {_reason(exc)}") from None
        # MAVLink 2 encoder and parser of our own, whatever pymavlink's global dialect is.
        mav = mavlink2.MAVLink(conn, srcSystem=options.source_system, srcComponent=options.source_component)
        mav.robust_parsing = True
        if options.signing_key is not None:
            mav.signing.secret_key = options.signing_key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = options.signing_link_id
            mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH) * 100_000)
            mav.signing.allow_unsigned_callback = None  # unsigned messages are refused
        conn.mav = mav
        conn.WIRE_PROTOCOL_VERSION = "2.0"  # keep pymavlink from switching encoders
        self._conn = conn
        self._mav_error = mavlink2.MAVError
        self.mav = mav
        self._next_heartbeat = 0.0
        self._heartbeat = mav.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)

    # -- the seam -----------------------------------------------------------------
    def clock(self) -> float:
        """``time.monotonic()``, seconds."""
        return time.monotonic()

    def send(self, msg: Any) -> None:
        """Send one message (and a GCS heartbeat if one is due)."""
        self._beat()
        self._write(msg)

    def receive(self, timeout_s: float) -> Any | None:
        """The next valid message, or None after ``timeout_s`` seconds."""
        deadline = time.monotonic() + max(0.0, float(timeout_s))
        while True:
            self._beat()
            try:
                msg = self._conn.recv_msg()
            except OSError as exc:
                raise LinkError(f"{self.url}: receive failed: {_reason(exc)}") from None
            except self._mav_error:  # a frame pymavlink could not parse
                self.bad_data += 1
                continue
            if msg is not None:
                if msg.get_type() == "BAD_DATA":
                    self.bad_data += 1
                    if "signature" in str(getattr(msg, "reason", "")).lower():
                        self.bad_signatures += 1
                    continue
                return msg
            now = time.monotonic()
            if now >= deadline:
                return None
            try:
                self._conn.select(max(0.0, min(deadline, self._next_heartbeat) - now))
            except OSError as exc:
                raise LinkError(f"{self.url}: receive failed: {_reason(exc)}") from None

    def close(self) -> None:
        """Close the socket or port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self._conn.close()

    def __enter__(self) -> PymavlinkConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------
    def _write(self, msg: Any) -> None:
        if self._closed:
            raise LinkError(f"{self.url}: send failed: the connection is closed")
        try:
            self.mav.send(msg)
        except OSError as exc:
            raise LinkError(f"{self.url}: send failed: {_reason(exc)}") from None

    def _beat(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.options.heartbeat_interval_s
            self._write(self._heartbeat)

    def wait_for_vehicle(self) -> None:
        """Wait for a vehicle heartbeat and take that vehicle as the target (see :func:`open_connection`)."""
        want_system, want_component = self.options.target_system, self.options.target_component
        deadline = time.monotonic() + self.options.heartbeat_timeout_s
        heard: set[int] = set()
        while True:
            remaining = deadline - time.monotonic()
            msg = self.receive(remaining) if remaining > 0 else None
            if msg is None:
                break
            if not is_vehicle_heartbeat(msg):
                continue
            system, component = msg.get_srcSystem(), msg.get_srcComponent()
            if (want_system is None or system == want_system) and (want_component is None or component == want_component):
                self.target_system, self.target_component = system, component
                self.target_autopilot, self.target_type = int(msg.autopilot), int(msg.type)
                return
            heard.add(system)
        wanted = "a vehicle" if want_system is None else f"system {want_system}"
        if want_component is not None:
            wanted += f" component {want_component}"
        detail = ""
        if heard:
            detail = f"; heard only system {', '.join(map(str, sorted(heard)))}, which was not asked for"
        if self.bad_signatures:
            detail += f"; dropped {self.bad_signatures} messages with a missing or wrong signature"
        raise LinkTimeoutError(f"{self.url}: no heartbeat from {wanted} within {self.options.heartbeat_timeout_s:g} s{detail}")


def _resolve(url: str, address: str) -> None:
    """Refuse at once a ``HOST:PORT`` whose host name does not resolve (pymavlink would only fail on send)."""
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    try:
        socket.getaddrinfo(host, int(port), type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        why = exc.strerror if isinstance(exc, socket.gaierror) and exc.strerror else str(exc)
        raise LinkError(f"{url}: cannot open: host name {host!r} does not resolve ({why})") from None


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def open_connection(url: str, options: LinkOptions = LinkOptions()) -> PymavlinkConnection:
    """Open ``url`` (a pymavlink connection string) and wait for the vehicle's heartbeat.

    The target is the first vehicle heard, or ``options.target_system`` (and
    ``target_component``) when given: heartbeats of other systems are never taken for it.
    Raises :class:`InputError` for a malformed ``url``, :class:`LinkError` if it cannot be
    opened, :class:`LinkTimeoutError` if no heartbeat of the target arrives within
    ``options.heartbeat_timeout_s``.
    """
    conn = PymavlinkConnection(url, options)
    try:
        conn.wait_for_vehicle()
    except BaseException:
        conn.close()
        raise
    return conn
