"""Local planar frame <-> WGS84 geodetic coordinates.

gcsplan plans in a local frame centred on the scenario's origin: ``x`` east and
``y`` north, in metres.  The frame is a transverse Mercator projection of the
WGS84 ellipsoid whose central meridian and origin latitude pass through the
origin, with unit scale there, evaluated by pyproj (PROJ's exact
Poder/Engsager series).  Within 100 km of the origin its scale differs from 1
by at most about 1.3e-4 (east-west), so planar lengths agree with geodesic
distances to that relative accuracy; round trips are exact to well below 1 mm.

Latitudes and longitudes are degrees (``lat_deg``, ``lon_deg``), planar
coordinates metres (``x_m``, ``y_m``).  These are the only converters between
the two; nothing else in gcsplan projects coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Geod, Transformer

__all__ = ["LocalFrame", "geodesic_distance_m"]

_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True, slots=True, kw_only=True)
class LocalFrame:
    """A local east-north frame in metres, centred on ``(origin_lat_deg, origin_lon_deg)``.

    Raises ``ValueError`` for an origin outside [-90, 90] x [-180, 180] degrees
    or within 1 degree of a pole (where an east-north frame is ill defined).
    """

    origin_lat_deg: float
    origin_lon_deg: float
    _to_enu: Transformer = field(init=False, repr=False, compare=False)
    _to_geodetic: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat, lon = float(self.origin_lat_deg), float(self.origin_lon_deg)
        if not (math.isfinite(lat) and -89.0 <= lat <= 89.0):
            raise ValueError(f"origin_lat_deg: must be within [-89, 89] degrees, got {self.origin_lat_deg!r}")
        if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise ValueError(f"origin_lon_deg: must be within [-180, 180] degrees, got {self.origin_lon_deg!r}")
        object.__setattr__(self, "origin_lat_deg", lat)
        object.__setattr__(self, "origin_lon_deg", lon)
        tmerc = f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84"
        # The operations that Transformer.from_crs(EPSG:4326 <-> this tmerc, always_xy=True) resolves
        # to, given directly: the same numbers (tests/test_geo.py) without its ~20 ms database search.
        object.__setattr__(self, "_to_enu", Transformer.from_pipeline(
            f"+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step {tmerc}"))
        object.__setattr__(self, "_to_geodetic", Transformer.from_pipeline(
            f"+proj=pipeline +step +inv {tmerc} +step +proj=unitconvert +xy_in=rad +xy_out=deg"))

    def geodetic_to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Project WGS84 ``lat_deg``, ``lon_deg`` (degrees, any equal shapes) to ``(x_m, y_m)`` east/north metres."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        if lat.shape != lon.shape:
            raise ValueError(f"lat_deg and lon_deg: shapes differ, {lat.shape} vs {lon.shape}")
        x, y = self._to_enu.transform(lon, lat)
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

    def enu_to_geodetic(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unproject local ``x_m`` (east), ``y_m`` (north) metres to WGS84 ``(lat_deg, lon_deg)``."""
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        if x.shape != y.shape:
            raise ValueError(f"x_m and y_m: shapes differ, {x.shape} vs {y.shape}")
        lon, lat = self._to_geodetic.transform(x, y)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def geodesic_distance_m(lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike, lon2_deg: ArrayLike) -> NDArray[np.float64]:
    """Geodesic distance on the WGS84 ellipsoid between two sets of points, in metres."""
    lat1, lon1, lat2, lon2 = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (lat1_deg, lon1_deg, lat2_deg, lon2_deg))
    )
    _, _, dist = _GEOD.inv(lon1, lat1, lon2, lat2)
    return np.asarray(dist, dtype=float)
