"""The exception tree of gcsplan.

Every error gcsplan raises on purpose derives from :class:`GcsplanError`::

    GcsplanError
    ├── InputError (also ValueError)          bad input: a scenario, a data file, an argument
    │   ├── ScenarioError                     a scenario file's key or value
    │   ├── TerrainDataError                  a terrain file that cannot be read
    │   ├── OutOfTerrainError                 a height asked for outside the terrain data
    │   └── MissionFormatError                a mission file that cannot be read or written
    ├── PlanningError                         no admissible, converged plan
    │   └── InfeasibleError (also ValueError) limits that no path can meet
    ├── LinkError                             a MAVLink transfer that failed
    │   ├── LinkTimeoutError (also TimeoutError)
    │   └── HomeMismatchError                 the vehicle's home is not the planned one (gcsplan.link.home)
    └── RehearsalError                        a SITL rehearsal that could not start or fly
        └── RehearsalTimeoutError (also TimeoutError)

Messages are one line, ``<where>: <field>: <reason>``, e.g.
``scenario.toml: threats[2].b: must be > 0, got -5.0``.  The command line maps
:class:`InputError` and :class:`InfeasibleError` to exit status 2 and every other
:class:`GcsplanError` to 1.
"""

from __future__ import annotations

__all__ = [
    "GcsplanError",
    "InputError",
    "ScenarioError",
    "TerrainDataError",
    "OutOfTerrainError",
    "MissionFormatError",
    "PlanningError",
    "InfeasibleError",
    "LinkError",
    "LinkTimeoutError",
    "RehearsalError",
    "RehearsalTimeoutError",
]


class GcsplanError(Exception):
    """Base class of every error gcsplan raises on purpose."""


class InputError(GcsplanError, ValueError):
    """Bad input: a file, a field or an argument that gcsplan refuses."""


class ScenarioError(InputError):
    """A scenario file that is unreadable or has an invalid key or value."""


class TerrainDataError(InputError):
    """A terrain data file (any raster GDAL reads: GeoTIFF, DTED, SRTM ``.hgt``, ESRI ``.asc``, VRT; or CSV points) that cannot be read."""


class OutOfTerrainError(InputError):
    """A terrain height requested at a point outside the terrain data."""


class MissionFormatError(InputError):
    """A mission file that cannot be read, or a mission that a writer refuses."""


class PlanningError(GcsplanError):
    """The planner found no admissible, converged solution."""


class InfeasibleError(PlanningError, ValueError):
    """The limits (speeds, flight times, lengths, altitudes) admit no solution."""


class LinkError(GcsplanError):
    """A MAVLink transfer failed (error ACK, protocol violation, lost vehicle)."""


class LinkTimeoutError(LinkError, TimeoutError):
    """The vehicle did not answer within the timeout and retries."""


class RehearsalError(GcsplanError):
    """A SITL rehearsal failed: the simulator would not start, arm, take the mode or fly the mission."""


class RehearsalTimeoutError(RehearsalError, TimeoutError):
    """A SITL rehearsal did not finish within its wall-time limit."""
