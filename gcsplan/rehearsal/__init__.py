"""Rehearse a mission in the user's ArduPilot SITL: fly it, record the track, measure it against the plan.

:func:`rehearse_mission` runs the simulator and returns a :class:`RehearsalResult` (the
run is in :mod:`.run`); the figures (flown clearance, time below it, deviation from the
legs) are pure functions in :mod:`.figures`; the profile plot is in :mod:`.plot`, which
alone imports matplotlib.
"""

from .figures import (
                  ClearanceMinimum,
                  along_track_m,
                  clearance_minimum,
                  flown_clearance_m,
                  leg_deviation_m,
                  time_fraction_below,
)
from .run import (
                  FlownTrack,
                  RehearsalResult,
                  analyse,
                  default_time_limit_s,
                  planned_flight_time_s,
                  planned_positions,
                  rehearse_mission,
)

__all__ = [
                  "ClearanceMinimum",
                  "FlownTrack",
                  "RehearsalResult",
                  "along_track_m",
                  "analyse",
                  "clearance_minimum",
                  "default_time_limit_s",
                  "flown_clearance_m",
                  "leg_deviation_m",
                  "planned_flight_time_s",
                  "planned_positions",
                  "rehearse_mission",
                  "time_fraction_below",
]
