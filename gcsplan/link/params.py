"""Reading named parameters from a vehicle (MAVLink parameter protocol, ``PARAM_REQUEST_READ``).

:func:`read_parameters` asks for each name with ``PARAM_REQUEST_READ`` (``param_index`` −1,
the name as the 16-byte ``param_id``) and collects the ``PARAM_VALUE`` replies, matched by
``param_id``, from the target system and component.  ``PARAM_VALUE`` that the vehicle sends
unasked (ArduPilot streams some after boot, and every one of them after a
``PARAM_REQUEST_LIST`` from any ground station) is taken too when it carries a wanted name.

At most ``window`` requests are outstanding at once: ArduPilot queues 20 requests and
answers about five per 100 ms, dropping what does not fit.  A request not answered within
``timeout_s`` (on the connection's :meth:`~gcsplan.link.connection.Connection.clock`) is
repeated, ``retries`` times, then the name is given up.  ArduPilot answers nothing for a name
it does not have, so an unknown name and a lost reply look alike: both are absent from the
result after the retries.  Only a vehicle that sends nothing at all during the whole read is
an error (:class:`~gcsplan.errors.LinkTimeoutError`).

Value encoding (mavlink.io "Parameter Protocol", Parameter Encoding): ``param_value`` is a
float32 on the wire for every ``param_type``.  ArduPilot converts its integer parameters to
that float (C cast, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``), so the float is the
value; PX4 copies an integer's bytes into the field (``..._ENCODE_BYTEWISE``), so the float's
bit pattern is the integer.  Both are decoded to the parameter's value as a Python float.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from typing import Any, Literal

from ..errors import InputError, LinkTimeoutError
from .connection import Connection

__all__ = ["read_parameters", "decode_param_value", "check_parameter_name", "MAV_PARAM_TYPE_NAMES"]

#: MAV_PARAM_TYPE: the type of a parameter's value (``PARAM_VALUE.param_type``).
MAV_PARAM_TYPE_NAMES = {1: "UINT8", 2: "INT8", 3: "UINT16", 4: "INT16", 5: "UINT32", 6: "INT32", 7: "UINT64",
                        8: "INT64", 9: "REAL32", 10: "REAL64"}

#: ``struct`` formats of the integer types that a bytewise encoding puts in the float's 4 bytes.
_BYTEWISE_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}

_MAV_AUTOPILOT_PX4 = 12
_PARAM_ID_BYTES = 16
_MAVLINK1_MAGIC, _MAVLINK2_MAGIC = 0xFE, 0xFD

Encoding = Literal["auto", "c_cast", "bytewise"]


def check_parameter_name(name: object, where: str = "parameters") -> str:
    """``name`` if it can be a MAVLink ``param_id`` (1–16 printable ASCII characters), else :class:`InputError`."""
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: expected a parameter name (1 to 16 ASCII characters), got {name!r}")
    if len(name) > _PARAM_ID_BYTES or not all(" " < ch <= "~" for ch in name):
        raise InputError(f"{where}: {name!r}: a parameter name is 1 to 16 printable ASCII characters without spaces")
    return name


def _raw_value_bytes(msg: Any) -> bytes:
    """The 4 bytes of ``param_value`` as they came on the wire (so a NaN bit pattern survives)."""
    buf = bytes(msg.get_msgbuf()) if hasattr(msg, "get_msgbuf") else b""
    start = {_MAVLINK2_MAGIC: 10, _MAVLINK1_MAGIC: 6}.get(buf[0] if buf else -1)
    if start is not None and len(buf) > start:
        length = buf[1]
        payload = buf[start:start + length]
        return (payload[:4] + bytes(4))[:4]  # MAVLink 2 cuts trailing zero bytes of the payload
    return struct.pack("<f", float(msg.param_value))


def decode_param_value(msg: Any, *, bytewise: bool) -> float:
    """The value carried by the ``PARAM_VALUE`` message ``msg``.

    ``bytewise`` False (ArduPilot, C cast): the float itself.  True (PX4): for the integer
    types UINT8 to INT32 the float's 4 bytes (little-endian) read as that integer; the float
    itself for REAL32 and the 64-bit types (which a float32 cannot carry bytewise).
    """
    fmt = _BYTEWISE_FORMATS.get(int(msg.param_type)) if bytewise else None
    if fmt is None:
        return float(msg.param_value)
    raw = _raw_value_bytes(msg)
    return float(struct.unpack_from(fmt, raw)[0])


def _from_target(conn: Connection, msg: Any) -> bool:
    system, component = msg.get_srcSystem(), msg.get_srcComponent()
    return (not conn.target_system or system == conn.target_system) and (
        not conn.target_component or component == conn.target_component)


def read_parameters(conn: Connection, names: Iterable[str], *, timeout_s: float = 1.0, retries: int = 3,
                    window: int = 10, silence_s: float = 3.0, encoding: Encoding = "auto") -> dict[str, float]:
    """The values of the parameters ``names`` on the vehicle of ``conn``, by name (see the module docstring).

    ``timeout_s`` (s, > 0): the wait for each request's reply before it is repeated;
    ``retries`` (>= 0): repeats of a request before its name is given up; ``window`` (>= 1):
    requests outstanding at once; ``silence_s`` (s, > 0): how long the vehicle may send nothing
    at all (a live vehicle sends a heartbeat every second) before the read fails; ``encoding``: ``"c_cast"`` (ArduPilot), ``"bytewise"``
    (PX4) or ``"auto"`` (bytewise when the heartbeat said MAV_AUTOPILOT_PX4, else C cast).

    Returns ``{name: value}`` in the order of ``names`` (repeats ignored), with the names the
    vehicle answered; a name it does not have, or whose replies were all lost, is absent.  At
    most ``len(names) * (retries + 1)`` requests are sent and the read ends after about
    ``ceil(len(names) / window) * (retries + 1) * timeout_s`` seconds after it starts (at
    least ``silence_s`` when nothing at all was heard from the vehicle by then).  Raises
    :class:`InputError` for a bad name or option, :class:`LinkTimeoutError` if no message at all
    came from the vehicle within ``silence_s``, :class:`~gcsplan.errors.LinkError` from the link.
    """
    wanted = list(dict.fromkeys(check_parameter_name(n, "read_parameters: names") for n in names))
    for name, value in (("timeout_s", timeout_s), ("silence_s", silence_s)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise InputError(f"read_parameters: {name}: must be a finite number > 0, got {value!r}")
    for name, value, low in (("retries", retries, 0), ("window", window, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InputError(f"read_parameters: {name}: must be an integer >= {low}, got {value!r}")
    if encoding not in ("auto", "c_cast", "bytewise"):
        raise InputError(f"read_parameters: encoding: expected 'auto', 'c_cast' or 'bytewise', got {encoding!r}")
    bytewise = encoding == "bytewise" or (encoding == "auto" and conn.target_autopilot == _MAV_AUTOPILOT_PX4)

    found: dict[str, float] = {}
    queue = list(wanted)               # not yet requested, in order
    pending: dict[str, list[float]] = {}  # requested: [deadline_s, requests sent]
    wanted_set = set(wanted)
    heard = False
    sent = 0
    start = conn.clock()

    def request(name: str) -> None:
        nonlocal sent
        conn.send(conn.mav.param_request_read_encode(conn.target_system, conn.target_component,
                                                     name.encode("ascii"), -1))
        sent += 1

    while queue or pending:
        while queue and len(pending) < window:
            name = queue.pop(0)
            if name in found:
                continue
            request(name)
            pending[name] = [conn.clock() + timeout_s, 1]
        if not pending:
            break
        now = conn.clock()
        for name, state in list(pending.items()):
            if now < state[0]:
                continue
            if state[1] > retries:
                del pending[name]  # unknown to the vehicle, or every reply lost
                continue
            request(name)
            state[0], state[1] = now + timeout_s, state[1] + 1
        if not pending:
            continue
        msg = conn.receive(max(0.0, min(state[0] for state in pending.values()) - conn.clock()))
        if msg is None or not _from_target(conn, msg):
            continue
        heard = True
        if msg.get_type() != "PARAM_VALUE":
            continue
        name = str(msg.param_id)
        if name in wanted_set and name not in found:
            found[name] = decode_param_value(msg, bytewise=bytewise)
            pending.pop(name, None)
    while wanted and not heard:  # the read ended quickly (unknown names, short timeouts): is the vehicle there?
        left = start + silence_s - conn.clock()
        if left <= 0:
            raise LinkTimeoutError(f"read_parameters: no message from system {conn.target_system} within "
                                   f"{conn.clock() - start:.1f} s ({sent} PARAM_REQUEST_READ sent for "
                                   f"{len(wanted)} names)")
        msg = conn.receive(left)
        heard = msg is not None and _from_target(conn, msg)
    return {name: found[name] for name in wanted if name in found}
