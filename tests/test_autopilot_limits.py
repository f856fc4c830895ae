"""The autopilot's limits: parameter files, parameter values to limits, scenario comparison, reading over a link.

The link tests run :func:`gcsplan.link.params.read_parameters` against :class:`ParamVehicle`,
an in-process vehicle on a simulated clock that answers the parameter protocol the way
ArduPilot does (a queue of 20 requests, five replies per 100 ms, nothing for an unknown
name); every frame goes through pymavlink's encoder and parser both ways.  What the vehicle
received (requests per name) is checked as well as what the reader returned.  The same
against the real ArduPlane SITL is in ``tests/test_link_params_sitl.py``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
import struct
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcsplan.autopilot_limits import (
    ARDUPLANE_DEFAULTS,
    STANDARD_GRAVITY_M_S2,
    AutopilotLimits,
    LimitMismatch,
    capped_vehicle,
    compare_with_scenario,
    fetch_autopilot_limits,
    limits_from_parameters,
    limits_from_parm_file,
    parameter_names,
    read_parm_file,
)
from gcsplan.errors import InfeasibleError, InputError, LinkError, LinkTimeoutError
from gcsplan.link.params import decode_param_value, read_parameters
from gcsplan.scenario import Vehicle, VehicleType

# ArduPilot's plane.parm: the one .ci/run names (GCSPLAN_SITL_DEFAULTS), else next to the repository.
PLANE_PARM = Path(os.environ.get("GCSPLAN_SITL_DEFAULTS")
                  or Path(__file__).resolve().parents[1].parent / "shared" / "sitl" / "plane.parm")

REAL32, INT8, INT16, INT32, UINT8 = 9, 2, 4, 6, 1


# ----------------------------------------------------------------------------- a vehicle
class ParamVehicle:
    """An ArduPilot-like parameter server behind gcsplan's connection seam, on a simulated clock.

    ``params``: ``{name: (value, MAV_PARAM_TYPE)}``; ``bytewise``: encode integers as PX4 does;
    ``lose_first``: ``{name: n}`` drops the first n requests for that name; ``stream``: names
    sent unasked at ``stream_at_s``; ``silent``: sends nothing at all; ``autopilot``: the
    heartbeat's MAV_AUTOPILOT; ``foreign``: names also answered by system 2 with the value 999;
    ``heartbeat_at_s``: its first heartbeat (then one a second).
    """

    QUEUE = 20
    REPLIES_PER_TICK = 5
    TICK_S = 0.1

    def __init__(self, params: dict[str, tuple[float, int]], *, bytewise: bool = False,
                 lose_first: dict[str, int] | None = None, stream: tuple[str, ...] = (), stream_at_s: float = 0.05,
                 silent: bool = False, autopilot: int = 3, foreign: tuple[str, ...] = (), heartbeat_at_s: float = 0.0):
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self._other = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
        self._to_vehicle = mavlink2.MAVLink(None)
        self._to_gcs = mavlink2.MAVLink(None)
        self.target_system, self.target_component, self.target_autopilot = 1, 1, autopilot
        self.url = "fake:vehicle"
        self.params = dict(params)
        self.bytewise = bytewise
        self.lose_first = dict(lose_first or {})
        self.silent = silent
        self.foreign = foreign
        self.t = 0.0
        self.requests: Counter[str] = Counter()
        self.dropped = 0
        self._queue: list[str] = []
        self._outbox: list[tuple[float, bytes]] = []
        self._next_tick = self.TICK_S
        self._next_heartbeat = heartbeat_at_s
        for name in stream:
            self._outbox.append((stream_at_s, self._value_frame(self._vehicle, name, *self.params[name])))

    def _value_frame(self, mav: Any, name: str, value: float, kind: int) -> bytes:
        raw = None
        if self.bytewise and kind in (UINT8, INT8, INT16, INT32):
            raw = struct.pack("<i" if value < 0 else "<I", int(value))
            value = struct.unpack("<f", raw)[0]
        frame = bytearray(mav.param_value_encode(name.encode(), value, kind, len(self.params), 65535).pack(mav))
        if raw is not None:  # the exact bytes, as a C memcpy puts them (a float round trip quietens NaNs)
            frame[10:14] = raw
            n = frame[1]
            crc = mavlink2.x25crc(bytes(frame[1:10 + n]))
            crc.accumulate(bytes([mavlink2.MAVLink_param_value_message.crc_extra]))
            frame[10 + n:12 + n] = struct.pack("<H", crc.crc)
        return bytes(frame)

    def send(self, msg: Any) -> None:
        for m in self._to_vehicle.parse_buffer(msg.pack(self.mav)) or []:
            if m.get_type() != "PARAM_REQUEST_READ" or (m.target_system, m.target_component) != (1, 1):
                continue
            assert m.param_index == -1
            name = m.param_id
            self.requests[name] += 1
            if self.requests[name] <= self.lose_first.get(name, 0):
                continue
            if len(self._queue) >= self.QUEUE:
                self.dropped += 1
                continue
            self._queue.append(name)

    def _vehicle_event(self) -> None:
        """The vehicle's next scheduled event: a parameter tick (five replies) or a heartbeat."""
        if self._next_heartbeat < self._next_tick:
            hb = self._vehicle.heartbeat_encode(1, self.target_autopilot, 0, 0, 4)
            self._outbox.append((self._next_heartbeat, bytes(hb.pack(self._vehicle))))
            self._next_heartbeat += 1.0
        else:
            for _ in range(self.REPLIES_PER_TICK):
                if not self._queue:
                    break
                name = self._queue.pop(0)
                if name in self.foreign:
                    self._outbox.append((self._next_tick, self._value_frame(self._other, name, 999.0, REAL32)))
                if name in self.params:
                    self._outbox.append((self._next_tick + 0.001,
                                         self._value_frame(self._vehicle, name, *self.params[name])))
            self._next_tick += self.TICK_S
        self._outbox.sort(key=lambda item: item[0])

    def receive(self, timeout_s: float) -> Any | None:
        deadline = self.t + timeout_s
        while True:
            event = min(self._next_tick, self._next_heartbeat)
            due = self._outbox[0][0] if self._outbox else math.inf
            if due <= event and due <= deadline:
                at, frame = self._outbox.pop(0)
                self.t = max(self.t, at)
                if self.silent:
                    continue
                return self._to_gcs.parse_buffer(frame)[0]
            if event > deadline:
                self.t = deadline
                return None
            self._vehicle_event()

    def clock(self) -> float:
        return self.t

    def close(self) -> None:
        pass


ARDUPLANE_4_7 = {name: (value, INT16 if name in ("AIRSPEED_MIN", "AIRSPEED_MAX", "WP_RADIUS", "ALT_SLOPE_MIN")
                        else INT8 if name in ("TECS_PITCH_MAX", "TECS_PITCH_MIN") else REAL32)
                 for name, value in ARDUPLANE_DEFAULTS.items()}


# ----------------------------------------------------------------------------- read_parameters
def test_every_name_read_once_with_its_value():
    vehicle = ParamVehicle(ARDUPLANE_4_7)
    got = read_parameters(vehicle, parameter_names())
    assert got == dict(ARDUPLANE_DEFAULTS)
    assert list(got) == list(parameter_names())
    assert all(isinstance(v, float) for v in got.values())
    assert vehicle.requests == Counter(parameter_names())  # a window of 10 fits ArduPilot's queue: nothing repeated
    # 16 names at five replies per 100 ms: four ticks of the vehicle.
    assert vehicle.t == pytest.approx(0.4, abs=0.01)


def test_unknown_name_is_absent_after_its_retries_and_bounds_the_time():
    vehicle = ParamVehicle(ARDUPLANE_4_7)
    got = read_parameters(vehicle, ["WP_RADIUS", "NO_SUCH_PARAM", "LIM_ROLL_CD"], timeout_s=0.5, retries=2)
    assert got == {"WP_RADIUS": 90.0}
    assert vehicle.requests == Counter({"WP_RADIUS": 1, "NO_SUCH_PARAM": 3, "LIM_ROLL_CD": 3})
    assert vehicle.t == pytest.approx(3 * 0.5, abs=0.02)  # (retries + 1) timeouts, the names in parallel


def test_lost_requests_are_repeated_up_to_retries():
    vehicle = ParamVehicle(ARDUPLANE_4_7, lose_first={"TECS_CLMB_MAX": 3, "ROLL_LIMIT_DEG": 4})
    got = read_parameters(vehicle, ["TECS_CLMB_MAX", "ROLL_LIMIT_DEG"], timeout_s=0.3, retries=3)
    assert got == {"TECS_CLMB_MAX": 5.0}  # answered on the 4th request; the 5th for ROLL_LIMIT_DEG was never sent
    assert vehicle.requests == Counter({"TECS_CLMB_MAX": 4, "ROLL_LIMIT_DEG": 4})


def test_a_window_larger_than_the_vehicle_queue_loses_requests_and_recovers():
    many = {f"P{i:02d}": (float(i), REAL32) for i in range(30)}
    vehicle = ParamVehicle(many)
    got = read_parameters(vehicle, list(many), window=30, timeout_s=0.5)
    assert got == {name: value for name, (value, _) in many.items()}
    assert vehicle.dropped == 10
    assert sum(vehicle.requests.values()) == 40


def test_values_sent_unasked_are_used():
    vehicle = ParamVehicle(ARDUPLANE_4_7, stream=("WP_RADIUS", "TECS_SINK_MAX"))
    got = read_parameters(vehicle, ["TECS_CLMB_MAX", "WP_RADIUS", "TECS_SINK_MAX"], window=1)
    assert got == {"TECS_CLMB_MAX": 5.0, "WP_RADIUS": 90.0, "TECS_SINK_MAX": 5.0}
    assert vehicle.requests == Counter({"TECS_CLMB_MAX": 1})


def test_another_system_answering_the_same_name_is_ignored():
    vehicle = ParamVehicle(ARDUPLANE_4_7, foreign=("WP_RADIUS",))
    assert read_parameters(vehicle, ["WP_RADIUS"]) == {"WP_RADIUS": 90.0}


def test_repeated_names_are_read_once():
    vehicle = ParamVehicle(ARDUPLANE_4_7)
    assert read_parameters(vehicle, ["WP_RADIUS", "WP_RADIUS"]) == {"WP_RADIUS": 90.0}
    assert vehicle.requests == Counter({"WP_RADIUS": 1})


def test_a_silent_vehicle_is_a_timeout():
    vehicle = ParamVehicle(ARDUPLANE_4_7, silent=True)
    with pytest.raises(LinkTimeoutError) as err:
        read_parameters(vehicle, ["WP_RADIUS", "TECS_CLMB_MAX"], timeout_s=0.5, retries=1)
    assert str(err.value) == ("read_parameters: no message from system 1 within 3.0 s "
                              "(4 PARAM_REQUEST_READ sent for 2 names)")
    assert vehicle.requests == Counter({"WP_RADIUS": 2, "TECS_CLMB_MAX": 2})


def test_a_quiet_vehicle_without_the_names_is_waited_for_not_a_timeout():
    # Only a heartbeat, 1.5 s after the read starts; the read itself is over after 0.2 s.
    vehicle = ParamVehicle(ARDUPLANE_4_7, heartbeat_at_s=1.5)
    assert read_parameters(vehicle, ["NO_SUCH_PARAM"], timeout_s=0.1, retries=1) == {}
    assert vehicle.t == pytest.approx(1.5)


def test_no_names_sends_nothing():
    vehicle = ParamVehicle(ARDUPLANE_4_7, silent=True)
    assert read_parameters(vehicle, []) == {}
    assert vehicle.t == 0.0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"names": ["A" * 17]}, ("read_parameters: names: 'AAAAAAAAAAAAAAAAA': a parameter name is 1 to 16 printable "
                            "ASCII characters without spaces")),
    ({"names": ["WP RADIUS"]}, ("read_parameters: names: 'WP RADIUS': a parameter name is 1 to 16 printable ASCII "
                               "characters without spaces")),
    ({"names": [""]}, "read_parameters: names: expected a parameter name (1 to 16 ASCII characters), got ''"),
    ({"names": [7]}, "read_parameters: names: expected a parameter name (1 to 16 ASCII characters), got 7"),
    ({"timeout_s": 0}, "read_parameters: timeout_s: must be a finite number > 0, got 0"),
    ({"silence_s": math.inf}, "read_parameters: silence_s: must be a finite number > 0, got inf"),
    ({"retries": -1}, "read_parameters: retries: must be an integer >= 0, got -1"),
    ({"window": 0}, "read_parameters: window: must be an integer >= 1, got 0"),
    ({"encoding": "utf8"}, "read_parameters: encoding: expected 'auto', 'c_cast' or 'bytewise', got 'utf8'"),
])
def test_bad_arguments(kwargs, message):
    args: dict[str, Any] = {"names": ["WP_RADIUS"], **kwargs}
    with pytest.raises(InputError) as err:
        read_parameters(ParamVehicle(ARDUPLANE_4_7), **args)
    assert str(err.value) == message


def test_exactly_16_characters_is_a_name():
    vehicle = ParamVehicle({"ABCDEFGHIJKLMNOP": (3.0, REAL32)})
    assert read_parameters(vehicle, ["ABCDEFGHIJKLMNOP"]) == {"ABCDEFGHIJKLMNOP": 3.0}


def test_c_cast_integers_are_their_float():
    vehicle = ParamVehicle({"AIRSPEED_MIN": (9.0, INT16), "TECS_PITCH_MIN": (-5.0, INT8), "BIG": (16777216.0, INT32)})
    assert read_parameters(vehicle, ["AIRSPEED_MIN", "TECS_PITCH_MIN", "BIG"]) == {
        "AIRSPEED_MIN": 9.0, "TECS_PITCH_MIN": -5.0, "BIG": 16777216.0}


def test_bytewise_integers_are_their_bit_pattern():
    # PX4's encoding; -1 and -4194305 are NaN bit patterns, 0x7F800001 a signalling NaN that a float round trip changes.
    params = {"NAV_RCL_ACT": (-1.0, INT32), "SNAN_LOW": (-4194305.0, INT32), "SNAN": (float(0x7F800001), INT32),
              "SMALL": (1000000.0, INT32), "U8": (200.0, UINT8), "FW_T_CLMB_MAX": (5.5, REAL32)}
    vehicle = ParamVehicle(params, bytewise=True, autopilot=12)
    assert read_parameters(vehicle, list(params)) == {name: value for name, (value, _) in params.items()}
    # The same frames read as ArduPilot's encoding give the floats, not the integers.
    vehicle = ParamVehicle({"SMALL": (1000000.0, INT32)}, bytewise=True, autopilot=12)
    got = read_parameters(vehicle, ["SMALL"], encoding="c_cast")
    assert got["SMALL"] == pytest.approx(1.401298464324817e-39)


def test_decode_without_a_wire_buffer_uses_the_float():
    msg = mavlink2.MAVLink_param_value_message(b"X", struct.unpack("<f", struct.pack("<i", 42))[0], INT32, 1, 0)
    assert decode_param_value(msg, bytewise=True) == 42.0
    assert decode_param_value(msg, bytewise=False) == struct.unpack("<f", struct.pack("<i", 42))[0]


# ----------------------------------------------------------------------------- fetch_autopilot_limits
def test_fetch_reads_the_current_names():
    vehicle = ParamVehicle({**ARDUPLANE_4_7, "ROLL_LIMIT_DEG": (60.0, REAL32), "AIRSPEED_CRUISE": (20.0, REAL32)})
    limits = fetch_autopilot_limits(vehicle)
    assert limits.roll_limit_deg == 60.0 and limits.airspeed_cruise_m_s == 20.0
    assert limits.source == "fake:vehicle" and limits.assumed == ()
    assert set(vehicle.requests) == set(parameter_names())  # no older name asked for


def test_fetch_falls_back_on_older_names_in_their_units():
    old = {"TECS_CLMB_MAX": (4.0, REAL32), "TRIM_ARSPD_CM": (1500.0, INT32), "ARSPD_FBW_MIN": (11.0, INT8),
           "ARSPD_FBW_MAX": (25.0, INT8), "LIM_ROLL_CD": (5000.0, INT16), "LIM_PITCH_MAX": (2000.0, INT16),
           "LIM_PITCH_MIN": (-2500.0, INT16), "WP_RADIUS": (60.0, INT16), "GLIDE_SLOPE_MIN": (10.0, INT16),
           "GLIDE_SLOPE_THR": (3.0, REAL32)}
    vehicle = ParamVehicle(old)
    limits = fetch_autopilot_limits(vehicle, timeout_s=0.2, retries=1)
    assert (limits.climb_max_m_s, limits.airspeed_cruise_m_s, limits.airspeed_min_m_s, limits.airspeed_max_m_s,
            limits.roll_limit_deg, limits.pitch_max_deg, limits.pitch_min_deg, limits.wp_radius_m,
            limits.glide_slope_min_m, limits.glide_slope_threshold_m) == (4.0, 15.0, 11.0, 25.0, 50.0, 20.0, -25.0,
                                                                          60.0, 10.0, 3.0)
    assert limits.assumed == ("TECS_SINK_MAX", "TECS_SINK_MIN", "TECS_HDEM_TCONST", "TECS_TIME_CONST",
                              "TECS_PITCH_MAX", "TECS_PITCH_MIN")
    assert limits.sink_max_m_s == ARDUPLANE_DEFAULTS["TECS_SINK_MAX"]


def test_fetch_refuses_px4_and_a_vehicle_without_the_parameters():
    with pytest.raises(LinkError) as err:
        fetch_autopilot_limits(ParamVehicle(ARDUPLANE_4_7, autopilot=12))
    assert str(err.value) == ("fake:vehicle: the vehicle's heartbeat says MAV_AUTOPILOT 12, not ArduPilot (3); "
                              "gcsplan reads ArduPlane's limits only")
    with pytest.raises(LinkError) as err:
        fetch_autopilot_limits(ParamVehicle({"FRAME_CLASS": (1.0, INT8)}), timeout_s=0.1, retries=0)
    assert str(err.value) == ("fake:vehicle: the vehicle answered none of ArduPlane's 16 limit parameters "
                              "(TECS_CLMB_MAX, ...): not an ArduPlane?")


# ----------------------------------------------------------------------------- parameter files
def _write(tmp_path: Path, text: str | bytes, name: str = "vehicle.parm") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def test_parm_formats_comments_and_blank_lines(tmp_path):
    text = ("# ArduPilot defaults\n"
            "WP_RADIUS       50\n"
            "LOG_BITMASK\t65535\n"
            "\n"
            "AIRSPEED_CRUISE,22.5\n"
            "ROLL_LIMIT_DEG , 55 \n"
            "TECS_CLMB_MAX 4.0  # trailing comment\n"
            "1\t1\tPTCH_LIM_MIN_DEG\t-20.0\t9\n"
            "SERIAL0_BAUD 115 @READONLY\n"
            "   \n"
            "WP_RADIUS 60\n")
    assert read_parm_file(_write(tmp_path, text)) == {
        "WP_RADIUS": 60.0, "LOG_BITMASK": 65535.0, "AIRSPEED_CRUISE": 22.5, "ROLL_LIMIT_DEG": 55.0,
        "TECS_CLMB_MAX": 4.0, "PTCH_LIM_MIN_DEG": -20.0, "SERIAL0_BAUD": 115.0}


def test_parm_with_bom_and_crlf(tmp_path):
    path = _write(tmp_path, b"\xef\xbb\xbfWP_RADIUS,50\r\nAIRSPEED_MIN,10\r\n", "mp.param")
    assert read_parm_file(path) == {"WP_RADIUS": 50.0, "AIRSPEED_MIN": 10.0}


def test_empty_parm_gives_all_defaults(tmp_path):
    limits = limits_from_parm_file(_write(tmp_path, "# nothing\n"))
    assert limits.assumed == parameter_names()
    given = limits_from_parameters(ARDUPLANE_DEFAULTS, limits.source)
    assert given.assumed == ()
    assert dataclasses.replace(given, assumed=parameter_names()) == limits


@pytest.mark.parametrize(("text", "message"), [
    ("WP_RADIUS 50\nFOO\n", "{p}:2: expected NAME VALUE or NAME,VALUE, got 'FOO'"),
    ("WP_RADIUS 50 60\n", "{p}:1: expected NAME VALUE or NAME,VALUE, got 'WP_RADIUS 50 60'"),
    ("WP_RADIUS,\n", "{p}:1: expected NAME VALUE or NAME,VALUE, got 'WP_RADIUS,'"),
    ("\n\nWP_RADIUS fifty\n", "{p}:3: WP_RADIUS: value: expected a number, got 'fifty'"),
    ("WP_RADIUS nan\n", "{p}:1: WP_RADIUS: value: must be finite, got 'nan'"),
    ("wp_radius 50\n", ("{p}:1: name: expected an ArduPilot parameter name (an upper-case letter, then upper-case "
                       "letters, digits, _; at most 16 characters), got 'wp_radius'")),
    ("ABCDEFGHIJKLMNOPQ 1\n", ("{p}:1: name: expected an ArduPilot parameter name (an upper-case letter, then "
                              "upper-case letters, digits, _; at most 16 characters), got 'ABCDEFGHIJKLMNOPQ'")),
    (b"WP_RADIUS 50\nX\xff 1\n", "{p}:2: not UTF-8 text (byte 0xff); not a parameter file"),
])
def test_parm_errors_name_file_and_line(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        read_parm_file(path)
    assert str(err.value) == message.format(p=path)


def test_parm_file_errors(tmp_path):
    with pytest.raises(InputError) as err:
        read_parm_file(tmp_path / "missing.parm")
    assert str(err.value) == f"{tmp_path / 'missing.parm'}: no such parameter file"
    with pytest.raises(InputError) as err:
        read_parm_file(tmp_path)
    assert str(err.value) == f"{tmp_path}: is a directory, not a parameter file"


@pytest.mark.skipif(not PLANE_PARM.is_file(), reason=f"{PLANE_PARM} (ArduPilot's plane.parm) is not there")
def test_arduplanes_own_defaults_file():
    values = read_parm_file(PLANE_PARM)
    lines = [ln for ln in PLANE_PARM.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(values) == len(lines)
    assert values["WP_RADIUS"] == 50.0 and values["AIRSPEED_CRUISE"] == 22.0 and values["LOG_BITMASK"] == 65535.0
    limits = limits_from_parm_file(PLANE_PARM)
    assert (limits.airspeed_min_m_s, limits.airspeed_cruise_m_s, limits.airspeed_max_m_s) == (10.0, 22.0, 30.0)
    assert (limits.roll_limit_deg, limits.pitch_max_deg, limits.pitch_min_deg) == (65.0, 25.0, -20.0)
    assert limits.assumed == ("TECS_CLMB_MAX", "TECS_SINK_MAX", "TECS_SINK_MIN", "TECS_HDEM_TCONST", "TECS_TIME_CONST",
                              "TECS_PITCH_MAX", "TECS_PITCH_MIN", "ALT_SLOPE_MIN", "ALT_SLOPE_MAXHGT")
    assert limits.source == str(PLANE_PARM)


# ----------------------------------------------------------------------------- limits_from_parameters
def test_current_names_win_over_older_ones():
    limits = limits_from_parameters({"ROLL_LIMIT_DEG": 50.0, "LIM_ROLL_CD": 3000.0, "TRIM_ARSPD_CM": 1800.0}, "x")
    assert limits.roll_limit_deg == 50.0 and limits.airspeed_cruise_m_s == 18.0
    assert "ROLL_LIMIT_DEG" not in limits.assumed and "AIRSPEED_CRUISE" not in limits.assumed
    assert "AIRSPEED_MIN" in limits.assumed


def test_limits_are_floats_and_other_names_ignored():
    limits = limits_from_parameters({"WP_RADIUS": 80, "SERVO1_MIN": 1000}, "x")
    assert limits.wp_radius_m == 80.0 and isinstance(limits.wp_radius_m, float)


@pytest.mark.parametrize(("values", "message"), [
    ({"ROLL_LIMIT_DEG": 95.0}, "src: ROLL_LIMIT_DEG: must be > 0 and < 90 degrees, got 95.0"),
    ({"LIM_ROLL_CD": 9500.0}, "src: LIM_ROLL_CD: must be > 0 and < 90 degrees, got 9500.0 (95 in SI units)"),
    ({"TECS_CLMB_MAX": 0.0}, "src: TECS_CLMB_MAX: must be > 0, got 0.0"),
    ({"TECS_SINK_MAX": math.nan}, "src: TECS_SINK_MAX: must be a finite number, got nan"),
    ({"WP_RADIUS": "far"}, "src: WP_RADIUS: must be a finite number, got 'far'"),
    ({"PTCH_LIM_MIN_DEG": 5.0}, "src: PTCH_LIM_MIN_DEG: must be >= -90 and < 0 degrees, got 5.0"),
    ({"TECS_PITCH_MAX": -1.0}, "src: TECS_PITCH_MAX: must be in [0, 90] degrees (0: PTCH_LIM_MAX_DEG applies), got -1.0"),
    ({"AIRSPEED_MIN": 30.0}, ("src: airspeed_min_m_s (AIRSPEED_MIN): must be <= airspeed_max_m_s (AIRSPEED_MAX, 22), "
                             "got 30")),
])
def test_bad_values(values, message):
    with pytest.raises(InputError) as err:
        limits_from_parameters(values, "src")
    assert str(err.value) == message


def test_direct_construction_is_checked():
    good = limits_from_parameters({}, "x")
    with pytest.raises(InputError) as err:
        dataclasses.replace(good, roll_limit_deg=0.0)
    assert str(err.value) == "x: roll_limit_deg (ROLL_LIMIT_DEG): must be > 0 and < 90 degrees, got 0.0"


def test_turn_radius_closed_form():
    limits = limits_from_parameters({"ROLL_LIMIT_DEG": 45.0}, "x")
    assert limits.turn_radius_m(20.0) == pytest.approx(400.0 / STANDARD_GRAVITY_M_S2, rel=1e-12)  # tan 45 = 1
    steep = limits_from_parameters({"ROLL_LIMIT_DEG": 60.0}, "x")
    # Centripetal acceleration V²/r equals g·tan(bank) in a level coordinated turn.
    r = steep.turn_radius_m(25.0)
    assert 25.0**2 / r == pytest.approx(STANDARD_GRAVITY_M_S2 * math.sqrt(3.0), rel=1e-12)
    with pytest.raises(InputError) as err:
        steep.turn_radius_m(0.0)
    assert str(err.value) == "turn_radius_m: speed_m_s: must be a finite number > 0, got 0.0"


def test_auto_pitch_limits():
    limits = limits_from_parameters({}, "x")
    assert (limits.auto_pitch_max_deg, limits.auto_pitch_min_deg) == (15.0, -25.0)  # TECS_PITCH_MAX 15, MIN 0
    flat = limits_from_parameters({"TECS_PITCH_MAX": 0.0, "TECS_PITCH_MIN": -10.0}, "x")
    assert (flat.auto_pitch_max_deg, flat.auto_pitch_min_deg) == (20.0, -10.0)


# ----------------------------------------------------------------------------- scenario comparison
PLANE = limits_from_parameters({"AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "TECS_CLMB_MAX": 5.0,
                                "TECS_SINK_MAX": 4.0, "ROLL_LIMIT_DEG": 45.0, "TECS_PITCH_MAX": 20.0,
                                "TECS_PITCH_MIN": -15.0}, "plane.parm")


def _vehicle(**kw: Any) -> Vehicle:
    base: dict[str, Any] = {"speed_min_m_s": 18.0, "speed_max_m_s": 25.0, "max_climb_m_s": 4.0,
                            "max_descent_m_s": 3.0, "max_bank_deg": 30.0}
    return Vehicle(**{**base, **kw})


def test_a_vehicle_within_the_limits_has_no_mismatch_and_is_kept():
    vehicle = _vehicle()
    assert compare_with_scenario(PLANE, vehicle) == []
    assert capped_vehicle(PLANE, vehicle) is vehicle


def test_each_mismatch_with_its_message():
    vehicle = _vehicle(speed_min_m_s=8.0, speed_max_m_s=35.0, max_climb_m_s=6.0, max_descent_m_s=5.0, max_bank_deg=60.0)
    found = compare_with_scenario(PLANE, vehicle)
    assert [(m.key, m.parameter, m.scenario_value, m.autopilot_value) for m in found] == [
        ("vehicle.speed_m_s[0]", "AIRSPEED_MIN", 8.0, 10.0),
        ("vehicle.speed_m_s[1]", "AIRSPEED_MAX", 35.0, 30.0),
        ("vehicle.max_climb_m_s", "TECS_CLMB_MAX", 6.0, 5.0),
        ("vehicle.max_descent_m_s", "TECS_SINK_MAX", 5.0, 4.0),
        ("vehicle.max_bank_deg", "ROLL_LIMIT_DEG", 60.0, 45.0),
    ]
    radius = 35.0**2 / STANDARD_GRAVITY_M_S2
    assert [m.message for m in found] == [
        "vehicle.speed_m_s[0] 8 m/s is below the autopilot's AIRSPEED_MIN 10 m/s (plane.parm)",
        "vehicle.speed_m_s[1] 35 m/s is above the autopilot's AIRSPEED_MAX 30 m/s (plane.parm)",
        "vehicle.max_climb_m_s 6 m/s is above the autopilot's TECS_CLMB_MAX 5 m/s (plane.parm)",
        "vehicle.max_descent_m_s 5 m/s is above the autopilot's TECS_SINK_MAX 4 m/s (plane.parm)",
        (f"vehicle.max_bank_deg 60 deg is above the autopilot's ROLL_LIMIT_DEG 45 deg (a turn radius of {radius:.0f} m "
        "at speed_m_s[1] 35 m/s) (plane.parm)"),
    ]
    assert all(isinstance(m, LimitMismatch) for m in found)


def test_the_pitch_limits_are_not_compared():
    # A 10 deg TECS_PITCH_MAX at 18 m/s would allow only 18 sin 10° = 3.1 m/s if the flight path followed the pitch;
    # ArduPlane SITL climbs at TECS_CLMB_MAX regardless (see compare_with_scenario).
    shallow = dataclasses.replace(PLANE, tecs_pitch_max_deg=10.0, tecs_pitch_min_deg=-5.0)
    assert compare_with_scenario(shallow, _vehicle(max_climb_m_s=5.0, max_descent_m_s=4.0)) == []


def test_a_limit_the_source_did_not_give_is_said_to_be_the_default():
    limits = limits_from_parameters({"AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0}, "my.parm")
    found = compare_with_scenario(limits, _vehicle(max_climb_m_s=6.0, max_bank_deg=50.0))
    assert [m.message for m in found] == [
        "vehicle.max_climb_m_s 6 m/s is above the autopilot's TECS_CLMB_MAX 5 m/s (ArduPlane's default; not in my.parm)",
        ("vehicle.max_bank_deg 50 deg is above the autopilot's ROLL_LIMIT_DEG 45 deg (a turn radius of 64 m at "
        "speed_m_s[1] 25 m/s) (ArduPlane's default; not in my.parm)"),
    ]


def test_an_unset_bank_limit_is_reported():
    found = compare_with_scenario(PLANE, _vehicle(max_bank_deg=None))
    assert [(m.key, m.scenario_value) for m in found] == [("vehicle.max_bank_deg", None)]
    assert found[0].message == ("vehicle.max_bank_deg is not set (any turn), but the autopilot banks at most "
                                "ROLL_LIMIT_DEG 45 deg "
                                f"(a turn radius of {25.0**2 / STANDARD_GRAVITY_M_S2:.0f} m at speed_m_s[1] 25 m/s) "
                                "(plane.parm)")


def test_capped_vehicle_meets_every_limit():
    vehicle = dataclasses.replace(_vehicle(speed_min_m_s=8.0, speed_max_m_s=35.0, max_climb_m_s=6.0,
                                           max_descent_m_s=5.0, max_bank_deg=None), flight_time_max_s=900.0)
    capped = capped_vehicle(PLANE, vehicle)
    assert (capped.speed_min_m_s, capped.speed_max_m_s, capped.max_bank_deg) == (10.0, 30.0, 45.0)
    assert (capped.max_climb_m_s, capped.max_descent_m_s) == (5.0, 4.0)
    assert capped.flight_time_max_s == 900.0 and capped.kind is VehicleType.FIXED_WING
    assert compare_with_scenario(PLANE, capped) == []


def test_a_speed_range_outside_the_autopilots_cannot_be_capped():
    with pytest.raises(InfeasibleError) as err:
        capped_vehicle(PLANE, _vehicle(speed_min_m_s=32.0, speed_max_m_s=40.0))
    assert str(err.value) == ("vehicle.speed_m_s: [32, 40] m/s lies outside the autopilot's airspeed range [10, 30] m/s "
                              "(AIRSPEED_MIN, AIRSPEED_MAX; plane.parm)")


def test_a_multirotor_is_refused():
    copter = _vehicle(kind=VehicleType.MULTIROTOR)
    for fn in (compare_with_scenario, capped_vehicle):
        with pytest.raises(InputError) as err:
            fn(PLANE, copter)
        assert str(err.value) == ("autopilot limits: vehicle.type: ArduPlane's limits apply to a 'fixed_wing' or "
                                  "'vtol' vehicle, not 'multirotor'")


def test_limits_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PLANE.roll_limit_deg = 30.0
    assert isinstance(PLANE, AutopilotLimits)


def test_capping_random_vehicles_leaves_no_mismatch_and_only_tightens():
    rng = random.Random(17)
    for _ in range(300):
        low = rng.uniform(5.0, 28.0)
        vehicle = Vehicle(speed_min_m_s=low, speed_max_m_s=rng.uniform(low, 35.0), max_climb_m_s=rng.uniform(0.5, 8.0),
                          max_descent_m_s=rng.uniform(0.5, 8.0),
                          max_bank_deg=rng.choice([None, rng.uniform(10.0, 80.0)]))
        if vehicle.speed_max_m_s < PLANE.airspeed_min_m_s or vehicle.speed_min_m_s > PLANE.airspeed_max_m_s:
            with pytest.raises(InfeasibleError):
                capped_vehicle(PLANE, vehicle)
            continue
        capped = capped_vehicle(PLANE, vehicle)
        assert compare_with_scenario(PLANE, capped) == []
        assert capped.speed_min_m_s >= vehicle.speed_min_m_s and capped.speed_max_m_s <= vehicle.speed_max_m_s
        assert capped.max_climb_m_s <= vehicle.max_climb_m_s and capped.max_descent_m_s <= vehicle.max_descent_m_s
        keys = {m.key for m in compare_with_scenario(PLANE, vehicle)}
        assert (capped is vehicle) == (not keys)
        assert ("vehicle.max_climb_m_s" in keys) == (capped.max_climb_m_s < vehicle.max_climb_m_s)
