"""Converting a mission file to another format without losing anything silently.

:func:`prepare_conversion` is the policy of ``gcsplan export``: it takes the mission read
from ``source`` and the format of ``target`` and returns the mission to write together with
what was left out on request and what the target does not record.  It refuses, with one
line naming what would be lost:

* a geofence or rally points for a format that cannot hold them (``.waypoints``), unless
  ``drop`` names them (``fence``, ``rally``): they are then left out and listed in
  :attr:`Conversion.dropped`;
* a PX4 mission without a home position for a ``.plan`` (whose ``plannedHomePosition`` it
  needs), unless a home is given (``home``, from a scenario or ``--home``);
* a vehicle type that contradicts the one the file records.

Planning metadata that no vehicle acts on (speeds, vehicle type, ``current`` flags) and that
the target does not record is listed in :attr:`Conversion.unrecorded` for the caller to
report.  Nothing here touches a file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ...errors import MissionFormatError
from ...geofence import GeoFence, describe_rally, latlon_problem
from ...inputfiles import quote_value
from ..items import Mission, home_item

__all__ = ["DROPPABLE", "Conversion", "HomePosition", "prepare_conversion", "unrecorded"]

#: What ``drop`` may name.
DROPPABLE = ("fence", "rally")

_HOLDS_FENCE_AND_RALLY = frozenset({"plan", "geojson"})


@dataclass(frozen=True, slots=True, kw_only=True)
class HomePosition:
    """A home position for a mission that has none: ``lat_deg``, ``lon_deg`` (degrees), ``amsl_m`` (metres AMSL)."""

    lat_deg: float
    lon_deg: float
    amsl_m: float

    def __post_init__(self) -> None:
        problem = latlon_problem(self.lat_deg, self.lon_deg)
        if problem:
            raise ValueError(f"home: {problem[0]}: {problem[1]}")
        if isinstance(self.amsl_m, bool) or not isinstance(self.amsl_m, (int, float)) or not math.isfinite(self.amsl_m):
            raise ValueError(f"home: amsl_m: must be a finite number of metres, got {quote_value(self.amsl_m)}")
        for name in ("lat_deg", "lon_deg", "amsl_m"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True, slots=True, kw_only=True)
class Conversion:
    """The mission to write (``mission``), what ``drop`` left out (``dropped``) and what the target does not record (``unrecorded``)."""

    mission: Mission
    dropped: tuple[str, ...] = ()
    unrecorded: tuple[str, ...] = ()


def unrecorded(mission: Mission, kind: str) -> tuple[str, ...]:
    """What of ``mission`` a file of format ``kind`` (``waypoints`` or ``plan``) does not record.

    Only data that no vehicle acts on is listed, one phrase each (``cruise speed 18.5 m/s``):
    the geofence and rally points are not (a format that cannot hold them refuses the
    mission instead), nor the planned times, distances and notes, nor anything for
    ``geojson`` (a map of the mission, not a mission file).
    """
    lost: list[str] = []
    if kind == "waypoints":
        if math.isfinite(mission.cruise_speed_m_s):
            lost.append(f"cruise speed {mission.cruise_speed_m_s:g} m/s")
        if math.isfinite(mission.hover_speed_m_s):
            lost.append(f"hover speed {mission.hover_speed_m_s:g} m/s")
        if mission.vehicle_type is not None:
            lost.append(f"vehicle type {mission.vehicle_type} (MAV_TYPE)")
        if not mission.has_home_item and math.isfinite(mission.home_lat_deg):
            lost.append("home position (PX4 files have no home item)")
    elif kind == "plan":
        items = mission.items
        current = [item.seq for item in items if item.current]
        if current != [item.seq for item in items[:1]]:
            lost.append(f"current flags on items {current} (a .plan marks item {items[0].seq if items else 0} current)")
        if mission.has_home_item and items:
            home = items[0]
            canonical = home_item(lat_deg=home.lat_deg, lon_deg=home.lon_deg, amsl_m=home.z_m, current=home.current)
            if home.params[:4] != canonical.params[:4] or home.autocontinue != 1 or home.command != canonical.command:
                lost.append("home item parameters (a .plan records only its position)")
    return tuple(lost)


def _has_home(mission: Mission) -> bool:
    if mission.has_home_item:
        return bool(mission.items)
    return all(math.isfinite(v) for v in (mission.home_lat_deg, mission.home_lon_deg, mission.home_amsl_m))


def prepare_conversion(
    mission: Mission,
    kind: str,
    *,
    target: str,
    drop: frozenset[str] | set[str] = frozenset(),
    home: HomePosition | None = None,
    home_is_explicit: bool = False,
    vehicle_type: int | None = None,
    vehicle_type_source: str = "vehicle_type",
) -> Conversion:
    """What to write to ``target`` (format ``kind``: ``waypoints``, ``plan`` or ``geojson``) for ``mission``.

    ``drop``: a subset of :data:`DROPPABLE` the caller allows to be left out.  ``home``: the
    home position of a mission without one (PX4), used only then; with ``home_is_explicit``
    a ``home`` for a mission that has one is refused (it would be ignored).
    ``vehicle_type``: the MAV_TYPE to record if the mission does not say;
    ``vehicle_type_source`` names where it came from in the refusal of a contradiction.
    Raises MissionFormatError naming ``target``, the field and what would be lost.
    """
    unknown = sorted(set(drop) - set(DROPPABLE))
    if unknown:
        raise MissionFormatError(f"{target}: drop: unknown {quote_value(unknown[0])}, expected {' or '.join(DROPPABLE)}")
    dropped: list[str] = []
    changes: dict[str, Any] = {}
    if kind not in _HOLDS_FENCE_AND_RALLY:
        label = f".{kind}"
        if not mission.geofence.is_empty:
            what = f"the fence ({mission.geofence.describe()})"
            if "fence" not in drop:
                raise MissionFormatError(
                    f"{target}: geofence: a {label} file cannot hold {what}; write a .plan, or pass --drop fence to leave it out"
                )
            dropped.append(what)
            changes["geofence"] = GeoFence()
        if mission.rally_points:
            what = f"the {describe_rally(mission.rally_points)}"
            if "rally" not in drop:
                raise MissionFormatError(
                    f"{target}: rally_points: a {label} file cannot hold {what}; write a .plan, or pass --drop rally to leave it out"
                )
            dropped.append(what)
            changes["rally_points"] = ()

    if home is not None:
        if _has_home(mission):
            if home_is_explicit:
                raise MissionFormatError(
                    f"{target}: home: the mission has its home position already; --home is for missions without one (PX4)"
                )
        else:
            changes.update(home_lat_deg=home.lat_deg, home_lon_deg=home.lon_deg, home_amsl_m=home.amsl_m)
    elif kind == "plan" and not _has_home(mission):
        raise MissionFormatError(
            f"{target}: mission.plannedHomePosition: the mission has no home position (a PX4 file has no home item);"
            " give --scenario SCENARIO or --home LAT,LON,ALT_AMSL"
        )

    if vehicle_type is not None:
        if mission.vehicle_type is None:
            changes["vehicle_type"] = int(vehicle_type)
        elif mission.vehicle_type != int(vehicle_type):
            raise MissionFormatError(
                f"{target}: vehicleType: {vehicle_type_source} says MAV_TYPE {int(vehicle_type)}, the mission says {mission.vehicle_type};"
                " refusing to change it"
            )
    out = dataclasses.replace(mission, **changes) if changes else mission
    return Conversion(mission=out, dropped=tuple(dropped), unrecorded=unrecorded(out, kind))
