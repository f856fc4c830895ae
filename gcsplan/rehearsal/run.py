"""Fly a mission in the user's ArduPilot SITL and record what the autopilot really did.

:func:`rehearse_mission` starts SITL (:class:`~gcsplan.link.sitl.SitlProcess`) at the
mission's home (its latitude, longitude and altitude AMSL, heading towards the first
waypoint away from home) with a wiped EEPROM in a temporary directory, listens on a
loopback UDP port, and then, each step bounded by one wall-time limit for the whole run:

1. waits for the vehicle's heartbeat and its ``HOME_POSITION`` (set once the simulated GPS
   has a 3D fix and the EKF its origin, about 1 s of wall time at 10x);
2. uploads the mission with :func:`gcsplan.upload_mission` (which rides out the boot-time
   ``MAV_MISSION_NO_SPACE``);
3. asks for ``GLOBAL_POSITION_INT`` at ``position_rate_hz`` of simulated time
   (``MAV_CMD_SET_MESSAGE_INTERVAL``), sets the mode AUTO (``MAV_CMD_DO_SET_MODE``, custom
   mode 10 for planes and rovers, 3 for copters) and arms (``MAV_CMD_COMPONENT_ARM_DISARM``,
   repeated every second while the vehicle refuses).  No parameter is changed and no arming
   check is skipped: with ``plane.parm`` ArduPlane SITL arms as soon as its home is set.
   A vehicle that still refuses at the limit fails the run, naming its last ``PreArm`` text;
4. records ``GLOBAL_POSITION_INT`` (latitude, longitude, altitude AMSL, relative altitude,
   ``time_boot_ms``), ``MISSION_CURRENT`` and ``MISSION_ITEM_REACHED`` until the last
   NAV_WAYPOINT is reached or the vehicle moves on to the item after it (the end action).

SITL is stopped (SIGTERM, then SIGKILL) when the run ends, whatever the outcome.  The
recorded track is turned into figures by the pure functions of :mod:`.figures`.

Times in the track are simulated seconds (the vehicle's ``time_boot_ms``); ``wall_time_s``
is the real time of the whole run.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..altitude_response import AltitudeResponse
from ..errors import (
    InputError,
    LinkTimeoutError,
    OutOfTerrainError,
    RehearsalError,
    RehearsalTimeoutError,
)
from ..flown_clearance import predicted_along_track
from ..mission.items import MavCmd, MavFrame, Mission, canonical_frame
from ..scenario import Autopilot, Scenario
from .figures import (
    ClearanceMinimum,
    along_track_m,
    clearance_minimum,
    flown_clearance_m,
    leg_deviation_m,
    time_fraction_below,
)

__all__ = [
    "FlownTrack",
    "RehearsalResult",
    "default_time_limit_s",
    "planned_flight_time_s",
    "planned_positions",
    "rehearse_mission",
]

_MAV_CMD_DO_SET_MODE = 176
_MAV_CMD_COMPONENT_ARM_DISARM = 400
_MAV_CMD_SET_MESSAGE_INTERVAL = 511
_MSG_GLOBAL_POSITION_INT = 33
_MSG_NAV_CONTROLLER_OUTPUT = 62
_MSG_VFR_HUD = 74
_MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
_MAV_MODE_FLAG_SAFETY_ARMED = 128
_FIXED_WING, _GROUND_ROVER = 1, 10
_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_AUTO_PLANE_ROVER, _AUTO_COPTER = 10, 3
_SLOWEST_GUESS_M_S = 10.0  # when a mission says no speed: ArduPlane's AIRSPEED_MIN default, a pessimistic pace

Progress = Callable[[str], None]


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FlownTrack:
    """The flown track, one column per ``GLOBAL_POSITION_INT`` from arming to the end (``n`` samples).

    ``time_s`` (simulated seconds since the vehicle booted), ``lat_deg``, ``lon_deg``,
    ``amsl_m`` (metres AMSL), ``relative_alt_m`` (metres above home), ``target_seq`` (the
    mission item the vehicle was flying to, from the latest ``MISSION_CURRENT``; -1 before
    the first): all ``(n,)``, read-only.  ``target_amsl_m``: the autopilot's own altitude
    target (metres AMSL: the altitude plus ``NAV_CONTROLLER_OUTPUT.alt_error``, the latest one
    before the sample) and ``airspeed_m_s`` (``VFR_HUD.airspeed``), NaN where the vehicle sent
    none (default all NaN).
    """

    time_s: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    amsl_m: NDArray[np.float64]
    relative_alt_m: NDArray[np.float64]
    target_seq: NDArray[np.int64]
    target_amsl_m: NDArray[np.float64] | None = None
    airspeed_m_s: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = len(self.time_s)
        for name in ("target_amsl_m", "airspeed_m_s"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(n, np.nan))
        for name in ("time_s", "lat_deg", "lon_deg", "amsl_m", "relative_alt_m", "target_seq", "target_amsl_m",
                     "airspeed_m_s"):
            a = np.asarray(getattr(self, name), dtype=np.int64 if name == "target_seq" else float)
            if a.shape != (n,):
                raise ValueError(f"track: {name}: expected shape ({n},), got {a.shape}")
            object.__setattr__(self, name, _readonly(a))

    def __len__(self) -> int:
        return len(self.time_s)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class RehearsalResult:
    """What a rehearsal measured.

    ``waypoints``: the NAV_WAYPOINT seqs of the mission, in order; ``reached``: the seqs the
    vehicle reported in ``MISSION_ITEM_REACHED``, in the order reported (other items, e.g.
    the takeoff, may appear); ``reached_times_s``: simulated time of each; ``all_reached``:
    every waypoint reported, in mission order.
    ``track``: the flown track; ``xy_m`` ``(2, n)`` its local-frame position (metres east,
    north); ``distance_m`` ``(n,)`` horizontal distance along it; ``terrain_m`` ``(n,)``
    the scenario's terrain under it (metres AMSL, NaN outside the terrain data);
    ``clearance_m`` ``(n,)`` flown height above that terrain; ``past_first_waypoint``
    ``(n,)`` bool, from the first waypoint's ``MISSION_ITEM_REACHED`` on.
    ``requested_clearance_m``: the scenario's ``altitude.clearance_m``; ``minimum``: the
    lowest clearance past the first waypoint (None without samples there);
    ``fraction_below``: the fraction of the flight time past the first waypoint spent below
    the requested clearance.
    ``horizontal_m``, ``vertical_m``, ``planned_amsl_m`` ``(n,)``: deviation from the leg
    flown (:func:`~gcsplan.rehearsal.figures.leg_deviation_m`; NaN before the first
    waypoint) and the plan's altitude there.
    ``flight_time_s``: simulated time from arming to the end; ``wall_time_s``: real time of
    the whole run (SITL start to stop); ``speedup``: the SITL speed-up asked for;
    ``command``: the SITL command line; ``notes``: remarks (samples off the terrain, ...).
    ``predicted_amsl_m`` ``(n,)``: the altitude the model of the autopilot
    (:mod:`gcsplan.altitude_response`, ``response``) predicts there (NaN before the first
    waypoint or without a model); ``from_prediction_m`` the flown altitude minus it.
    """

    waypoints: tuple[int, ...]
    reached: tuple[int, ...]
    reached_times_s: tuple[float, ...]
    all_reached: bool
    track: FlownTrack
    xy_m: NDArray[np.float64]
    distance_m: NDArray[np.float64]
    terrain_m: NDArray[np.float64]
    clearance_m: NDArray[np.float64]
    past_first_waypoint: NDArray[np.bool_]
    requested_clearance_m: float
    minimum: ClearanceMinimum | None
    fraction_below: float
    horizontal_m: NDArray[np.float64]
    vertical_m: NDArray[np.float64]
    planned_amsl_m: NDArray[np.float64]
    flight_time_s: float
    wall_time_s: float
    speedup: float
    command: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())
    predicted_amsl_m: NDArray[np.float64] | None = None
    response: AltitudeResponse | None = None

    def __post_init__(self) -> None:
        if self.predicted_amsl_m is None:
            object.__setattr__(self, "predicted_amsl_m", np.full(len(self.track), np.nan))
        for name in ("xy_m", "distance_m", "terrain_m", "clearance_m", "past_first_waypoint", "horizontal_m",
                     "vertical_m", "planned_amsl_m", "predicted_amsl_m"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def from_prediction_m(self) -> NDArray[np.float64]:
        """Flown altitude minus the predicted one, metres ``(n,)`` (NaN where there is no prediction)."""
        assert self.predicted_amsl_m is not None
        out = self.track.amsl_m - self.predicted_amsl_m
        out[~self.past_first_waypoint] = np.nan
        return out

    @property
    def minimum_lat_lon_deg(self) -> tuple[float, float] | None:
        """Where the lowest clearance was flown, ``(lat_deg, lon_deg)``, or None."""
        if self.minimum is None:
            return None
        i = self.minimum.index
        return float(self.track.lat_deg[i]), float(self.track.lon_deg[i])

    def summary(self) -> dict[str, Any]:
        """The figures as plain JSON-ready values (metres, seconds, degrees; NaN as None)."""
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else round(float(x), 3)

        def stats(values: NDArray[np.float64]) -> dict[str, float | None]:
            v = values[np.isfinite(values)]
            if v.size == 0:
                return {"median": None, "p95": None, "max": None}
            return {"median": num(np.median(v)), "p95": num(np.percentile(v, 95)), "max": num(v.max())}

        vertical = self.vertical_m[np.isfinite(self.vertical_m)]
        minimum = None
        if self.minimum is not None:
            lat, lon = self.minimum_lat_lon_deg  # type: ignore[misc]
            minimum = {"clearance_m": num(self.minimum.clearance_m), "distance_m": num(self.minimum.distance_m),
                       "time_s": num(self.minimum.time_s), "lat_deg": round(lat, 7), "lon_deg": round(lon, 7),
                       "amsl_m": num(self.minimum.amsl_m), "terrain_m": num(self.minimum.terrain_m),
                       "target_seq": int(self.track.target_seq[self.minimum.index])}
        return {
            "waypoints": list(self.waypoints),
            "reached": list(self.reached),
            "all_reached": self.all_reached,
            "requested_clearance_m": num(self.requested_clearance_m),
            "minimum_clearance": minimum,
            "fraction_below_requested": round(self.fraction_below, 4),
            "below_requested": [{"from_distance_m": num(a), "to_distance_m": num(b), "min_clearance_m": num(c)}
                                for a, b, c in self.below_requested_stretches()],
            "horizontal_deviation_m": stats(self.horizontal_m),
            "vertical_deviation_m": {**stats(np.abs(vertical)),
                                     "most_below_plan": num(vertical.min()) if vertical.size else None,
                                     "most_above_plan": num(vertical.max()) if vertical.size else None},
            "from_prediction_m": self._prediction_summary(num, stats),
            "flight_time_s": num(self.flight_time_s),
            "wall_time_s": num(self.wall_time_s),
            "speedup": self.speedup,
            "samples": len(self.track),
            "notes": list(self.notes),
        }

    def _prediction_summary(self, num: Callable[[float], float | None],
                            stats: Callable[[NDArray[np.float64]], dict[str, float | None]]) -> dict[str, Any] | None:
        d = self.from_prediction_m
        d = d[np.isfinite(d)]
        if d.size == 0 or self.response is None:
            return None
        r = self.response
        return {**stats(np.abs(d)), "most_below": num(d.min()), "most_above": num(d.max()),
                "model": {"climb_max_m_s": r.climb_max_m_s, "sink_max_m_s": r.sink_max_m_s,
                          "demand_time_constant_s": r.demand_time_constant_s,
                          "glide_slope_min_m": r.glide_slope_min_m, "waypoint_radius_m": r.waypoint_radius_m,
                          "tracking_lag_s": r.tracking_lag_s}}

    def below_requested_stretches(self) -> list[tuple[float, float, float]]:
        """Stretches past the first waypoint flown below the requested clearance: ``(from_m, to_m, lowest_m)``.

        ``from_m``/``to_m``: distance along the flown track (metres), ``lowest_m``: the least
        clearance in the stretch.
        """
        below = self.past_first_waypoint & np.isfinite(self.clearance_m) & (self.clearance_m < self.requested_clearance_m)
        out: list[tuple[float, float, float]] = []
        i, n = 0, below.shape[0]
        while i < n:
            if not below[i]:
                i += 1
                continue
            j = i
            while j + 1 < n and below[j + 1]:
                j += 1
            out.append((float(self.distance_m[i]), float(self.distance_m[j]), float(self.clearance_m[i:j + 1].min())))
            i = j + 1
        return out


# -- the mission's geometry -------------------------------------------------------------------------------------

def _has_home(mission: Mission) -> bool:
    return all(math.isfinite(v) for v in (mission.home_lat_deg, mission.home_lon_deg, mission.home_amsl_m))


def planned_positions(mission: Mission, scenario: Scenario) -> tuple[tuple[int, ...], NDArray[np.float64]]:
    """The mission's positions after home, in order: ``(seqs, xyz_m)`` with ``xyz_m`` ``(3, m)``.

    ``xyz_m``: metres east and north in ``scenario.frame``, altitude in metres AMSL (frame 3
    is relative to the mission's home, frame 10 to the scenario's terrain).  The home comes
    first (seq 0), so that the first leg starts there.  Only NAV_WAYPOINT and NAV_TAKEOFF
    items count; a takeoff without a position (lat/lon 0) is placed at home.
    """
    seqs, lat, lon, alt = [0], [mission.home_lat_deg], [mission.home_lon_deg], [mission.home_amsl_m]
    terrain_items: list[int] = []
    for item in mission.items[1:] if mission.has_home_item else mission.items:
        if item.command not in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF):
            continue
        at_home = item.lat_deg == 0.0 and item.lon_deg == 0.0
        frame = canonical_frame(item.frame)
        item_amsl_m = item.z_m + (mission.home_amsl_m if frame == MavFrame.GLOBAL_RELATIVE_ALT else 0.0)
        if frame == MavFrame.GLOBAL_TERRAIN_ALT:
            terrain_items.append(len(seqs))
        seqs.append(item.seq)
        lat.append(mission.home_lat_deg if at_home else item.lat_deg)
        lon.append(mission.home_lon_deg if at_home else item.lon_deg)
        alt.append(item_amsl_m)
    x, y = scenario.frame.geodetic_to_enu(np.array(lat), np.array(lon))
    z = np.array(alt, dtype=float)
    if terrain_items:
        idx = np.array(terrain_items)
        z[idx] += scenario.terrain.height_m(np.vstack((x[idx], y[idx])))
    return tuple(seqs), np.vstack((x, y, z))


def _speed_m_s(mission: Mission) -> float:
    speeds = [it.param2 for it in mission.items if it.command == MavCmd.DO_CHANGE_SPEED and it.param2 > 0]
    if speeds:
        return min(speeds)
    if math.isfinite(mission.cruise_speed_m_s) and mission.cruise_speed_m_s > 0:
        return mission.cruise_speed_m_s
    return _SLOWEST_GUESS_M_S


def planned_flight_time_s(mission: Mission, scenario: Scenario) -> float:
    """Simulated seconds the mission should take to its last waypoint (its planned times if it has them).

    Without planned times: the 3D length of its legs over its slowest DO_CHANGE_SPEED (or
    its cruise speed, else 10 m/s), plus the takeoff climb at 2 m/s.
    """
    times = [t for t in mission.planned_time_s if math.isfinite(t)]
    if times:
        return max(times)
    _, xyz = planned_positions(mission, scenario)
    length = float(np.sqrt((np.diff(xyz, axis=1) ** 2).sum(axis=0)).sum())
    climb = max(0.0, float(xyz[2].max() - xyz[2, 0]))
    return length / _speed_m_s(mission) + climb / 2.0


def default_time_limit_s(mission: Mission, scenario: Scenario, speedup: float) -> float:
    """The wall-time limit of a whole run: twice the planned flight time at ``speedup``, plus 60 s to boot and arm."""
    return 60.0 + 2.0 * planned_flight_time_s(mission, scenario) / speedup


def _heading_deg(xyz: NDArray[np.float64]) -> float:
    """Degrees from north to the first planned position more than 10 m from home (0 if none)."""
    d = np.hypot(xyz[0] - xyz[0, 0], xyz[1] - xyz[1, 0])
    far = np.flatnonzero(d > 10.0)
    if far.size == 0:
        return 0.0
    k = int(far[0])
    return math.degrees(math.atan2(xyz[0, k] - xyz[0, 0], xyz[1, k] - xyz[1, 0])) % 360.0


def _check(mission: object, scenario: object) -> tuple[Mission, Scenario]:
    if not isinstance(mission, Mission):
        raise InputError(f"rehearse: mission: expected a Mission, got {type(mission).__name__}")
    if not isinstance(scenario, Scenario):
        raise InputError(f"rehearse: scenario: expected a Scenario, got {type(scenario).__name__}")
    if mission.mission_type != 0:
        raise InputError(f"rehearse: mission: mission_type: only missions (0) are flown, got {mission.mission_type}")
    if mission.autopilot is not Autopilot.ARDUPILOT:
        raise InputError(f"rehearse: mission: autopilot: ArduPilot SITL flies ArduPilot missions (item 0 is home), "
                         f"got a {mission.autopilot.value} mission: plan it with mission.autopilot = \"ardupilot\"")
    if not _has_home(mission):
        raise InputError("rehearse: mission: home: the mission has no home position (an ArduPilot mission's item 0; "
                         "a PX4 mission needs one: gcsplan export --home LAT,LON,ALT)")
    if not any(it.command == MavCmd.NAV_WAYPOINT for it in mission.items[1:]):
        raise InputError("rehearse: mission: items: no NAV_WAYPOINT (16) to fly to")
    return mission, scenario


# -- the run ----------------------------------------------------------------------------------------------------

class _Deadline:
    def __init__(self, limit_s: float):
        self.start = time.monotonic()
        self.limit_s = limit_s
        self.end = self.start + limit_s

    def left(self) -> float:
        return self.end - time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.start


def _command(link: Any, command: int, *params: float) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    link.send(link.mav.command_long_encode(link.target_system, link.target_component, command, 0, *p))


def _from_vehicle(msg: Any, link: Any) -> bool:
    return msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == link.target_system


class _Recorder:
    """Collects the track and the mission events from the messages of one vehicle."""

    def __init__(self, last_waypoint: int):
        self.last_waypoint = last_waypoint
        self.rows: list[tuple[float, float, float, float, float, int, float, float]] = []
        self.alt_error_m = math.nan  # the latest NAV_CONTROLLER_OUTPUT.alt_error
        self.airspeed_m_s = math.nan  # the latest VFR_HUD.airspeed
        self.current = -1
        self.reached: list[int] = []
        self.reached_t: list[float] = []
        self.texts: list[str] = []
        self.flying = False  # set once the vehicle accepted arming
        self.armed_seen = False  # a heartbeat with the armed flag
        self.disarmed_after_arming = False
        self.done = False

    def feed(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            t = int(msg.time_boot_ms) / 1000.0
            if not self.rows or t > self.rows[-1][0]:
                amsl = int(msg.alt) / 1000.0
                self.rows.append((t, int(msg.lat) / 1e7, int(msg.lon) / 1e7, amsl,
                                  int(msg.relative_alt) / 1000.0, self.current, amsl + self.alt_error_m,
                                  self.airspeed_m_s))
        elif kind == "NAV_CONTROLLER_OUTPUT":
            self.alt_error_m = float(msg.alt_error)
        elif kind == "VFR_HUD":
            self.airspeed_m_s = float(msg.airspeed)
        elif kind == "MISSION_CURRENT":
            self.current = int(msg.seq)
            if self.flying and self.current > self.last_waypoint:
                self.done = True  # the end action has started
        elif kind == "MISSION_ITEM_REACHED":
            seq = int(msg.seq)
            if not self.reached or self.reached[-1] != seq:
                self.reached.append(seq)
                self.reached_t.append(self.rows[-1][0] if self.rows else math.nan)
            if self.flying and seq >= self.last_waypoint:
                self.done = True
        elif kind == "STATUSTEXT":
            self.texts = (self.texts + [str(msg.text).rstrip("\x00")])[-20:]
        elif kind == "HEARTBEAT":
            armed = bool(int(msg.base_mode) & _MAV_MODE_FLAG_SAFETY_ARMED)
            if armed:
                self.armed_seen = True
            elif self.armed_seen:
                self.disarmed_after_arming = True

    def last_text(self, prefix: str = "") -> str:
        for text in reversed(self.texts):
            if text.startswith(prefix):
                return text
        return ""


def _pump(link: Any, recorder: _Recorder, sitl: Any, deadline: _Deadline, timeout_s: float) -> Any | None:
    """One message from the vehicle (fed to the recorder), or None after ``timeout_s``; fails if SITL died."""
    status = sitl.exited()
    if status is not None:
        tail = sitl.log_tail(1).strip()
        raise RehearsalError(f"rehearse: sitl: exited with status {status}" + (f" ({tail})" if tail else ""))
    msg = link.receive(max(0.0, min(timeout_s, deadline.left())))
    if msg is None or not _from_vehicle(msg, link):
        return None
    recorder.feed(msg)
    return msg


def _timeout(deadline: _Deadline, what: str) -> RehearsalTimeoutError:
    return RehearsalTimeoutError(f"rehearse: time limit: {what} within the {deadline.limit_s:.0f} s wall-time limit")


def _wait_home(link: Any, recorder: _Recorder, sitl: Any, deadline: _Deadline) -> None:
    from ..link.home import _MAV_CMD_REQUEST_MESSAGE, _MSG_ID_HOME_POSITION

    ask_at = 0.0
    while deadline.left() > 0:
        if time.monotonic() >= ask_at:
            _command(link, _MAV_CMD_REQUEST_MESSAGE, _MSG_ID_HOME_POSITION)
            ask_at = time.monotonic() + 1.0
        msg = _pump(link, recorder, sitl, deadline, 0.25)
        if msg is not None and msg.get_type() == "HOME_POSITION":
            return
    raise _timeout(deadline, "the vehicle set no home (HOME_POSITION: GPS fix and EKF origin)")


def _acked(link: Any, recorder: _Recorder, sitl: Any, deadline: _Deadline, command: int, wait_s: float) -> int | None:
    """The result of the vehicle's COMMAND_ACK for ``command`` within ``wait_s``, or None."""
    end = min(time.monotonic() + wait_s, deadline.end)
    while time.monotonic() < end:
        msg = _pump(link, recorder, sitl, deadline, end - time.monotonic())
        if msg is not None and msg.get_type() == "COMMAND_ACK" and int(msg.command) == command:
            return int(msg.result)
    return None


def _until_accepted(link: Any, recorder: _Recorder, sitl: Any, deadline: _Deadline, what: str, command: int,
                    *params: float) -> None:
    result: int | None = None
    while deadline.left() > 0:
        _command(link, command, *params)
        result = _acked(link, recorder, sitl, deadline, command, 1.0)
        if result == 0:
            return
    why = f"last MAV_RESULT {result}" if result is not None else "no COMMAND_ACK"
    text = recorder.last_text("PreArm") or recorder.last_text()
    raise _timeout(deadline, f"the vehicle did not accept {what} ({why}{'; ' + repr(text) if text else ''})")


def _connect(process: Any, deadline: _Deadline) -> Any:
    """The link to SITL once its first heartbeat is heard; fails at once if the process exits meanwhile."""
    from ..link import LinkOptions, open_connection

    while True:
        status = process.exited()
        if status is not None:
            tail = process.log_tail(1).strip()
            raise RehearsalError(f"rehearse: sitl: exited with status {status} before its first heartbeat"
                                 + (f" ({tail})" if tail else ""))
        left = deadline.left()
        if left <= 0:
            raise _timeout(deadline, "no heartbeat from the simulator")
        try:
            return open_connection(process.url, LinkOptions(heartbeat_timeout_s=max(0.1, min(2.0, left))))
        except LinkTimeoutError:
            continue


def rehearse_mission(mission: Mission, scenario: Scenario, *, sitl: str | os.PathLike[str],
                     defaults: str | os.PathLike[str] | None = None, speedup: float = 10.0,
                     time_limit_s: float | None = None, position_rate_hz: float = 5.0,
                     workdir: str | os.PathLike[str] | None = None, progress: Progress | None = None,
                     predict: bool = True) -> RehearsalResult:
    """Fly ``mission`` in the ArduPilot SITL executable ``sitl`` over ``scenario``'s terrain and measure it.

    ``defaults``: a SITL parameter file (``--defaults``, e.g. ArduPilot's ``plane.parm``);
    ``speedup``: simulated seconds per wall second; ``time_limit_s``: wall seconds for the
    whole run (default :func:`default_time_limit_s`); ``position_rate_hz``: the
    ``GLOBAL_POSITION_INT`` rate asked for, per simulated second; ``workdir``: where SITL
    runs (default a temporary directory, removed afterwards); ``progress(stage)`` is called
    as each stage starts.  See the module docstring for the steps.  ``predict``: read the
    autopilot's altitude-control parameters from the simulator once it answers
    (:func:`~gcsplan.autopilot_limits.fetch_autopilot_limits`) and compare the flight with what
    the model of :mod:`gcsplan.altitude_response` predicts for them (``result.from_prediction_m``).

    Raises :class:`InputError` (before anything starts) for a mission without a home or
    waypoints, a missing SITL binary or bad numbers; :class:`RehearsalTimeoutError` when the
    limit is hit (naming the step and the last waypoint reached); :class:`RehearsalError`
    when SITL dies or disarms mid-mission; :class:`LinkError` from the link.  SITL is always
    stopped before this returns or raises.
    """
    from ..altitude_response import arduplane_response
    from ..autopilot_limits import fetch_autopilot_limits
    from ..link import LinkOptions, upload_mission
    from ..link.sitl import SitlHome, SitlProcess, check_sitl_binary

    mission, scenario = _check(mission, scenario)
    for name, value in (("speedup", speedup), ("position_rate_hz", position_rate_hz)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise InputError(f"rehearse: {name}: must be a finite number > 0, got {value!r}")
    check_sitl_binary(sitl, "rehearse: sitl")
    seqs, planned_xyz = planned_positions(mission, scenario)
    waypoints = tuple(it.seq for it in mission.items[1:] if it.command == MavCmd.NAV_WAYPOINT)
    limit = default_time_limit_s(mission, scenario, speedup) if time_limit_s is None else time_limit_s
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not (math.isfinite(limit) and limit > 0):
        raise InputError(f"rehearse: time_limit_s: must be a finite number > 0, got {limit!r}")
    home = SitlHome(lat_deg=mission.home_lat_deg, lon_deg=mission.home_lon_deg, amsl_m=mission.home_amsl_m,
                    heading_deg=_heading_deg(planned_xyz))
    say = progress or (lambda stage: None)
    recorder = _Recorder(waypoints[-1])
    deadline = _Deadline(float(limit))
    with tempfile.TemporaryDirectory(prefix="gcsplan-sitl-") as tmp:
        process = SitlProcess(sitl, workdir if workdir is not None else tmp, home=home, speedup=speedup,
                              defaults=defaults)
        with process:
            say("start SITL")
            link = _connect(process, deadline)
            with link:
                if link.target_autopilot != _MAV_AUTOPILOT_ARDUPILOTMEGA:
                    raise RehearsalError(f"rehearse: sitl: the simulator's heartbeat says MAV_AUTOPILOT "
                                         f"{link.target_autopilot}, not ArduPilot (3)")
                response = None
                if predict:
                    say("read the autopilot's parameters")
                    response = arduplane_response(fetch_autopilot_limits(link))
                say("wait for home")
                _wait_home(link, recorder, process, deadline)
                say("upload")
                upload_mission(link, mission, LinkOptions())
                interval_us = 1e6 / position_rate_hz
                for msg_id, name in ((_MSG_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT"),
                                     (_MSG_NAV_CONTROLLER_OUTPUT, "NAV_CONTROLLER_OUTPUT"), (_MSG_VFR_HUD, "VFR_HUD")):
                    _until_accepted(link, recorder, process, deadline, f"{name}'s rate",
                                    _MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
                auto = _AUTO_PLANE_ROVER if link.target_type in (_FIXED_WING, _GROUND_ROVER) else _AUTO_COPTER
                _until_accepted(link, recorder, process, deadline, "mode AUTO", _MAV_CMD_DO_SET_MODE,
                                _MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, auto)
                say("arm")
                recorder.rows.clear()
                _until_accepted(link, recorder, process, deadline, "arming", _MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                recorder.flying = True
                recorder.rows.clear()  # the track starts at arming
                say("fly")
                while not recorder.done:
                    if deadline.left() <= 0:
                        last = recorder.reached[-1] if recorder.reached else None
                        flown = recorder.rows[-1][0] - recorder.rows[0][0] if recorder.rows else 0.0
                        raise _timeout(deadline, f"the last waypoint (seq {waypoints[-1]}) was not reached "
                                                 f"(last reached: {'none' if last is None else f'seq {last}'}, "
                                                 f"{flown:.0f} s flown)")
                    _pump(link, recorder, process, deadline, 0.5)
                    if recorder.disarmed_after_arming:
                        text = recorder.last_text()
                        raise RehearsalError(f"rehearse: flight: the vehicle disarmed before the last waypoint"
                                             f"{' (' + repr(text) + ')' if text else ''}")
            command = tuple(process.command())
    return analyse(mission, scenario, recorder_track(recorder), reached=tuple(recorder.reached),
                   reached_times_s=tuple(recorder.reached_t), planned=(seqs, planned_xyz),
                   wall_time_s=deadline.elapsed(), speedup=float(speedup), command=command, response=response)


def recorder_track(recorder: _Recorder) -> FlownTrack:
    rows = np.array(recorder.rows, dtype=float).reshape(-1, 8).T
    return FlownTrack(time_s=rows[0], lat_deg=rows[1], lon_deg=rows[2], amsl_m=rows[3], relative_alt_m=rows[4],
                      target_seq=rows[5].astype(np.int64), target_amsl_m=rows[6], airspeed_m_s=rows[7])


def analyse(mission: Mission, scenario: Scenario, track: FlownTrack, *, reached: tuple[int, ...],
            reached_times_s: tuple[float, ...], planned: tuple[tuple[int, ...], NDArray[np.float64]] | None = None,
            wall_time_s: float = math.nan, speedup: float = math.nan, command: tuple[str, ...] = (),
            response: AltitudeResponse | None = None) -> RehearsalResult:
    """The figures of a flown ``track`` of ``mission`` over ``scenario`` (no I/O: usable on a synthetic track).

    ``reached``/``reached_times_s``: the ``MISSION_ITEM_REACHED`` seqs in order and their
    simulated times (seconds, the track's clock).  ``response``: the model of the autopilot whose
    prediction the flight is compared with (none without).
    """
    waypoints = tuple(it.seq for it in mission.items[1:] if it.command == MavCmd.NAV_WAYPOINT)
    seqs, planned_xyz = planned if planned is not None else planned_positions(mission, scenario)
    notes: list[str] = []
    x, y = scenario.frame.geodetic_to_enu(track.lat_deg, track.lon_deg)
    xy = np.vstack((np.asarray(x, dtype=float).reshape(-1), np.asarray(y, dtype=float).reshape(-1)))
    inside = np.asarray(scenario.terrain.contains(xy), dtype=bool).reshape(-1)
    terrain = np.full(len(track), np.nan)
    if inside.any():
        with contextlib.suppress(OutOfTerrainError):  # pragma: no cover - contains() said inside
            terrain[inside] = scenario.terrain.height_m(xy[:, inside])
    if (~inside).any():
        notes.append(f"{int((~inside).sum())} of {len(track)} flown samples are outside the scenario's terrain data: "
                     f"their clearance is unknown")
    clearance = flown_clearance_m(track.amsl_m, terrain)
    distance = along_track_m(xy)
    first_time = next((t for s, t in zip(reached, reached_times_s, strict=True) if s == waypoints[0]), math.inf)
    past = track.time_s >= first_time
    minimum = clearance_minimum(clearance, past, distance_m=distance, time_s=track.time_s, amsl_m=track.amsl_m)
    fraction = time_fraction_below(track.time_s, clearance, scenario.altitude.clearance_m, past)
    index_of = {s: k for k, s in enumerate(seqs)}
    leg = np.array([index_of.get(int(s), -1) for s in track.target_seq], dtype=int)
    leg[~past] = -1
    horizontal, vertical, planned_amsl = leg_deviation_m(xy, track.amsl_m, leg, planned_xyz)
    it = iter(reached)
    in_order = all(any(r == w for r in it) for w in waypoints)
    flight_time = float(track.time_s[-1] - track.time_s[0]) if len(track) else 0.0
    predicted = np.full(len(track), np.nan)
    if response is not None and len(track):
        try:
            # From the altitude the vehicle had at the first waypoint: the model predicts the route, not the takeoff.
            start = float(track.amsl_m[int(np.argmax(past))]) if past.any() else None
            predicted = predicted_along_track(mission, scenario, response, _speed_m_s(mission), xy, track.target_seq,
                                              start_amsl_m=start)
        except ValueError as exc:  # a route the model cannot fly (fewer than two waypoints)
            notes.append(f"no prediction of the flown altitude: {exc}")
        predicted[~past] = np.nan
    return RehearsalResult(waypoints=waypoints, reached=reached, reached_times_s=reached_times_s, all_reached=in_order,
                           track=track, xy_m=xy, distance_m=distance, terrain_m=terrain, clearance_m=clearance,
                           past_first_waypoint=past, requested_clearance_m=scenario.altitude.clearance_m,
                           minimum=minimum, fraction_below=fraction, horizontal_m=horizontal, vertical_m=vertical,
                           planned_amsl_m=planned_amsl, flight_time_s=flight_time, wall_time_s=wall_time_s,
                           speedup=speedup, command=command, notes=tuple(notes), predicted_amsl_m=predicted,
                           response=response)
