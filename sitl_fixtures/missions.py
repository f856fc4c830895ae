"""Sample missions and the wire form they must arrive in, computed independently of gcsplan's codec."""

from __future__ import annotations

import math
import struct

from .vehicle import WireItem

__all__ = ["expected_wire", "wire_keys", "f32", "sample_mission"]

_SYNONYMS = {5: 0, 6: 3, 11: 10}
_GLOBAL = {0, 3, 10}


def f32(value: float) -> float:
    """``value`` as a float32 carries it."""
    if math.isnan(value):
        return value
    return struct.unpack("<f", struct.pack("<f", value))[0]


def expected_wire(mission) -> tuple:
    """The ``MISSION_ITEM_INT`` fields each item of ``mission`` must arrive with, as :class:`WireItem`.

    Frames 5/6/11 are sent as 0/3/10; in the global frames x/y are round(deg * 1e7), else the
    values unscaled; params and z are float32.
    """
    out = []
    for it in mission.items:
        frame = _SYNONYMS.get(it.frame, it.frame)
        scale = 1e7 if frame in _GLOBAL else 1.0
        out.append(WireItem(it.seq, frame, it.command, it.current, it.autocontinue, f32(it.param1), f32(it.param2),
                            f32(it.param3), f32(it.param4), round(it.lat_deg * scale), round(it.lon_deg * scale),
                            f32(it.z_m), it.mission_type))
    return tuple(out)


def wire_keys(items) -> list:
    """Comparable tuples (NaN equal to NaN) of :class:`WireItem` objects (None stays None)."""
    return [None if it is None else it.key() for it in items]


def sample_mission(n: int = 10, autopilot: str = "ardupilot", mission_type: int = 0):
    """A plausible ``n``-item gcsplan Mission (``n`` >= 4 for missions).

    Mission: for ArduPilot a home item at seq 0; a takeoff, waypoints at 1e-7 degree
    resolution in frame 3 with centimetre-odd altitudes, a DO_CHANGE_SPEED (frame 2) and an
    RTL last.  Fence: an inclusion polygon of ``n`` vertices.  Rally: ``n`` rally points.
    """
    from gcsplan.mission.items import Mission, MissionItem
    from gcsplan.scenario import Autopilot

    lat0, lon0 = 47.3977419, 8.5455938
    items = []
    for seq in range(n):
        lat, lon = lat0 + seq * 1.234567e-4, lon0 + seq * 7.654321e-5
        if mission_type == 1:
            items.append(MissionItem(seq=seq, frame=0, command=5001, param1=float(n), lat_deg=lat, lon_deg=lon, mission_type=1))
        elif mission_type == 2:
            items.append(MissionItem(seq=seq, frame=3, command=5100, lat_deg=lat, lon_deg=lon, z_m=40.0 + seq, mission_type=2))
        elif autopilot == "ardupilot" and seq == 0:
            items.append(MissionItem(seq=0, frame=0, command=16, lat_deg=lat0, lon_deg=lon0, z_m=488.0))
        elif seq == (1 if autopilot == "ardupilot" else 0):
            items.append(MissionItem(seq=seq, frame=3, command=22, current=1, param1=15.0, lat_deg=lat, lon_deg=lon, z_m=30.0))
        elif seq == n - 1:
            items.append(MissionItem(seq=seq, frame=2, command=20))
        elif seq == 3:
            items.append(MissionItem(seq=seq, frame=2, command=178, param1=1.0, param2=12.5, param3=-1.0))
        else:
            items.append(MissionItem(seq=seq, frame=3, command=16, param2=2.0, lat_deg=lat, lon_deg=lon,
                                     z_m=50.0 + seq * 0.3719))
    return Mission(items=tuple(items), autopilot=Autopilot(autopilot), mission_type=mission_type)
