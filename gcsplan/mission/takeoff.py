"""The home and the takeoff climb over the terrain around the start (pure numerics, no I/O).

A mission starts on the ground: the vehicle arms at its home, climbs to the takeoff altitude
(``NAV_TAKEOFF``, metres above home) and then flies to the first waypoint, which the trajectory
places at least the clearance above the terrain.  Two things can go wrong before that first
waypoint, and both are judged here:

* **The home is underground.**  A home altitude (metres AMSL) below the terrain at the start
  puts every relative altitude of the mission, and the takeoff, too low by the difference.
  The home may lie at most :data:`HOME_TOLERANCE_M` below the terrain (the terrain's
  interpolation is not a survey); above the terrain it may lie anywhere (a roof, a mast).
* **The climb-out meets the terrain.**  A fixed-wing vehicle climbs out along its heading,
  which the plan does not know, at most at its climb gradient ``g = max_climb_m_s / V``; it
  reaches the takeoff altitude ``t`` above home ``R = t / g`` metres from home.  At ``r`` metres
  from home it is at most ``home + g r`` (capped at ``home + t``) high, so the climb-out is safe
  in every direction only when the terrain within ``R`` stays below that cone::

      max terrain at distance r  <=  home + min(g r, t)        for 0 < r <= R

  The vehicle leaves the ground at home, so the clearance cannot hold during the climb: the
  cone is judged against the terrain itself (the first waypoint, above home, is where the
  clearance starts).  The least height of the cone above the terrain is reported
  (``TakeoffCheck.min_height_m``) so that a thin margin is visible.
  A vertical (multirotor) takeoff is the case ``R = 0``: only the home is judged.

Units: metres (x east, y north in the local frame; altitudes AMSL), gradients dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..terrain import Terrain

__all__ = ["HOME_TOLERANCE_M", "TakeoffCheck", "check_takeoff"]

HOME_TOLERANCE_M = 0.5
"""How far (m) the home may lie below the terrain at the start before it is refused."""

# Spacing (m) of the terrain samples on the rings around home, along and across them.
_RING_STEP_M = 15.0
#: Farthest ring sampled around home over a terrain without bounds (a function), metres: a
#: climb-out cone reaching farther (a climb gradient near zero) is judged out to here.
MAX_UNBOUNDED_RADIUS_M = 20_000.0

_Floats = NDArray[np.float64]  # the shape is in each docstring


@dataclass(frozen=True, slots=True, kw_only=True)
class TakeoffCheck:
    """The home and takeoff climb judged against the terrain (:func:`check_takeoff`).

    ``ground_m`` the terrain at home (m AMSL); ``home_amsl_m`` the home altitude; ``home_ok``
    whether it lies at most :data:`HOME_TOLERANCE_M` below the ground.  ``takeoff_alt_m`` the
    takeoff altitude above home, ``radius_m`` the climb-out radius ``R`` (0 for a vertical
    takeoff); ``worst_distance_m`` / ``worst_xy_m`` where the terrain comes closest to the
    climb-out cone (distance from home, local metres), ``worst_terrain_m`` the terrain there
    (m AMSL) and ``worst_cone_m`` the cone's altitude there (so ``min_height_m =
    worst_cone_m - worst_terrain_m``, negative when the climb-out meets the terrain);
    ``climb_ok`` whether the home and the climb-out are safe.  ``max_takeoff_alt_m`` the
    highest takeoff altitude whose climb-out is safe (None when none of at least 1 m is), a
    fix when the cone fails further out; ``min_climb_gradient`` a climb gradient that makes the
    cone clear every terrain point judged (None for a vertical takeoff or an underground
    home), the other fix.  ``sampled`` how many terrain points were judged.
    """

    ground_m: float
    home_amsl_m: float
    home_ok: bool
    takeoff_alt_m: float
    radius_m: float
    worst_distance_m: float
    worst_xy_m: tuple[float, float]
    worst_terrain_m: float
    worst_cone_m: float
    climb_ok: bool
    max_takeoff_alt_m: float | None
    min_climb_gradient: float | None
    sampled: int

    @property
    def ok(self) -> bool:
        """True when the home and the climb-out are both safe."""
        return self.home_ok and self.climb_ok

    @property
    def home_reason(self) -> str:
        """Why the home is refused (one line, no key name)."""
        return (f"the home at {self.home_amsl_m:.1f} m AMSL lies {self.ground_m - self.home_amsl_m:.1f} m below the"
                f" terrain at the start ({self.ground_m:.1f} m AMSL); give the home's true altitude, at least"
                f" {self.ground_m - HOME_TOLERANCE_M:.1f} m")

    def climb_reason(self, position: str, climb_gradient: float, speed_m_s: float) -> str:
        """Why the climb-out is refused (one line, no key name): where (``position``, e.g. lat/lon),
        by how much, and the takeoff altitude or climb rate (at ``speed_m_s``) that clears it."""
        fixes = []
        if self.max_takeoff_alt_m is not None:
            fixes.append(f"mission.takeoff_alt_m <= {self.max_takeoff_alt_m:.1f}")
        if self.min_climb_gradient is not None:
            rate = math.floor(self.min_climb_gradient * speed_m_s * 10.0 + 1e-9) / 10.0 + 0.1
            fixes.append(f"vehicle.max_climb_m_s >= {rate:.1f}")
        fix = "; " + " or ".join(fixes) + " clears it" if fixes else ""
        return (f"the climb-out to {self.takeoff_alt_m:g} m above home (climb gradient {climb_gradient:.4g},"
                f" {self.radius_m:.6g} m from home in any direction) meets terrain of {self.worst_terrain_m:.1f} m"
                f" AMSL {self.worst_distance_m:.0f} m from home {position}, {-self.min_height_m:.1f} m above the"
                f" climb{fix}")

    @property
    def min_height_m(self) -> float:
        """The least height (m) of the climb-out cone above the terrain (negative: it meets the terrain)."""
        return self.worst_cone_m - self.worst_terrain_m


def _sampled_radius_m(terrain: Terrain, home: _Floats, radius_m: float) -> float:
    """How far out the rings go: ``radius_m``, but no farther than the terrain's data reach from ``home``
    (rings outside are not judged anyway), and :data:`MAX_UNBOUNDED_RADIUS_M` over a terrain without
    bounds.  A climb gradient near zero makes the cone's radius astronomical (``1e-154 m/s`` of climb)."""
    extent = terrain.extent_m
    if extent is None:
        return min(radius_m, MAX_UNBOUNDED_RADIUS_M)
    x0, x1, y0, y1 = extent
    far = math.hypot(max(abs(home[0] - x0), abs(home[0] - x1)), max(abs(home[1] - y0), abs(home[1] - y1)))
    return min(radius_m, far)


def _rings(home: _Floats, radius_m: float) -> tuple[_Floats, _Floats]:
    """Points ``(2, k)`` on rings around ``home`` (2,) out to ``radius_m``, and their distances (k,)."""
    count = max(1, math.ceil(radius_m / _RING_STEP_M))
    radii = np.linspace(0.0, radius_m, count + 1)[1:]
    xs, ds = [], []
    for r in radii:
        n = max(8, math.ceil(2.0 * math.pi * r / _RING_STEP_M))
        th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        xs.append(np.vstack((home[0] + r * np.cos(th), home[1] + r * np.sin(th))))
        ds.append(np.full(n, r))
    return np.hstack(xs), np.concatenate(ds)


def _cone_m(distance_m: _Floats, home_amsl_m: float, gradient: float, takeoff_alt_m: float) -> _Floats:
    return home_amsl_m + np.minimum(gradient * distance_m, takeoff_alt_m)


def check_takeoff(
    terrain: Terrain, home_xy_m: ArrayLike, *, home_amsl_m: float, takeoff_alt_m: float,
    climb_gradient: float | None,
) -> TakeoffCheck:
    """Judge the home and the takeoff climb-out (module docstring) over ``terrain``.

    ``home_xy_m`` (2,) the home in the local frame (m); ``home_amsl_m`` its altitude (m AMSL);
    ``takeoff_alt_m`` the takeoff altitude above home (m, > 0); ``climb_gradient`` the climb-out gradient (``max_climb_m_s / V``), or
    None for a vertical takeoff.  Points around home outside the terrain data are not judged.
    Raises ``ValueError`` for misuse.
    """
    home = np.asarray(home_xy_m, dtype=float)
    if home.shape != (2,) or not np.isfinite(home).all():
        raise ValueError(f"takeoff: home_xy_m: expected a finite (2,) point, got {home_xy_m!r}")
    if not math.isfinite(home_amsl_m):
        raise ValueError(f"takeoff: home_amsl_m: must be finite, got {home_amsl_m!r}")
    if not (math.isfinite(takeoff_alt_m) and takeoff_alt_m > 0.0):
        raise ValueError(f"takeoff: takeoff_alt_m: must be > 0, got {takeoff_alt_m!r}")
    if climb_gradient is not None and not (math.isfinite(climb_gradient) and climb_gradient > 0.0):
        raise ValueError(f"takeoff: climb_gradient: must be > 0 or None, got {climb_gradient!r}")
    ground = float(terrain.height_m(home))
    home_ok = home_amsl_m >= ground - HOME_TOLERANCE_M

    def home_only(radius_m: float) -> TakeoffCheck:
        """The check when no climb-out is judged (a vertical takeoff, or no terrain around)."""
        return TakeoffCheck(ground_m=ground, home_amsl_m=float(home_amsl_m), home_ok=home_ok,
                            takeoff_alt_m=float(takeoff_alt_m), radius_m=radius_m, worst_distance_m=0.0,
                            worst_xy_m=(float(home[0]), float(home[1])), worst_terrain_m=ground,
                            worst_cone_m=float(home_amsl_m), climb_ok=home_ok,
                            max_takeoff_alt_m=float(takeoff_alt_m) if home_ok else None, min_climb_gradient=None,
                            sampled=1)

    if climb_gradient is None:
        return home_only(0.0)
    g = float(climb_gradient)
    radius = takeoff_alt_m / g
    pts, dist = _rings(home, _sampled_radius_m(terrain, home, radius))
    inside = np.asarray(terrain.contains(pts), dtype=bool)
    pts, dist = pts[:, inside], dist[inside]
    if dist.size == 0:
        return home_only(radius)
    h = np.asarray(terrain.height_m(pts), dtype=float)
    cone = _cone_m(dist, home_amsl_m, g, takeoff_alt_m)
    short = h - cone
    k = int(np.argmax(short))
    climb_ok = home_ok and bool(short[k] <= 0.0)
    best: float | None = float(takeoff_alt_m) if climb_ok else None
    steepest: float | None = g if climb_ok else None
    if not climb_ok and home_ok:
        best = _highest_safe_takeoff(h, dist, home_amsl_m, g, takeoff_alt_m)
        # Judged again on its own climb-out's samples, lowered until it holds there too.
        for _ in range(50):
            if best is None or _climb_clear(terrain, home, home_amsl_m, g, best):
                break
            best = round(best - 0.1, 1) if best > 1.05 else None
        # A steeper climb shortens the climb-out, so the samples out to R bound it from above.
        steepest = float(np.max((h - home_amsl_m) / dist)) * (1.0 + 1e-9)
    return TakeoffCheck(
        ground_m=ground, home_amsl_m=float(home_amsl_m), home_ok=home_ok, takeoff_alt_m=float(takeoff_alt_m),
        radius_m=radius, worst_distance_m=float(dist[k]), worst_xy_m=(float(pts[0, k]), float(pts[1, k])),
        worst_terrain_m=float(h[k]), worst_cone_m=float(cone[k]),
        climb_ok=climb_ok, max_takeoff_alt_m=best, min_climb_gradient=steepest, sampled=int(dist.size) + 1,
    )


def _climb_clear(terrain: Terrain, home: _Floats, home_amsl_m: float, g: float, takeoff_alt_m: float) -> bool:
    """True when the climb-out cone to ``takeoff_alt_m`` clears the terrain at its own samples."""
    pts, dist = _rings(home, _sampled_radius_m(terrain, home, takeoff_alt_m / g))
    inside = np.asarray(terrain.contains(pts), dtype=bool)
    h = np.asarray(terrain.height_m(pts[:, inside]), dtype=float)
    return bool((h <= _cone_m(dist[inside], home_amsl_m, g, takeoff_alt_m)).all())


def _highest_safe_takeoff(h: _Floats, dist: _Floats, home_amsl_m: float, g: float,
                          takeoff_alt_m: float) -> float | None:
    """The highest takeoff altitude below ``takeoff_alt_m`` (whole decimetres, >= 1 m) whose climb-out
    is safe over the samples ``h`` at ``dist`` (each (k,)), or None."""
    for t in np.arange(math.floor(takeoff_alt_m * 10.0) / 10.0, 0.95, -0.1):
        near = dist <= t / g
        if not near.any():
            return None  # a climb-out shorter than the samples' spacing: nothing judged, nothing claimed
        if (h[near] - _cone_m(dist[near], home_amsl_m, g, t) <= 0.0).all():
            return round(float(t), 1)
    return None
