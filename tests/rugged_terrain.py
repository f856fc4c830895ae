"""Rugged synthetic DEMs and scenarios over them, for the terrain-feasibility tests.

The DEMs are geographic grids (WGS84 degrees, 1 or 3 arc-second cells, like SRTM) written as
ESRI ASCII grids, with real relief: ridges several hundred metres high whose flanks have
slopes of 30-60 %, over valleys near 300 m AMSL, and a little texture.  Everything is a
deterministic function of a seed, so a failing case can be regenerated.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

LAT0, LON0 = 36.40, -84.50  # centre of the DEMs, degrees
M_PER_DEG_LAT = 111_000.0


def ridges(seed: int, count: int = 6, half_size_m: float = 14_000.0) -> list[tuple[float, float, float, float, float]]:
    """Random ridges ``(x_m, y_m, angle_rad, height_m, width_m)``: 300-1000 m high, flanks of 30-60 % slope."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        height = float(rng.uniform(300.0, 1000.0))
        slope = float(rng.uniform(0.30, 0.60))
        # The steepest slope of h exp(-(u/w)^2) is h sqrt(2/e) / w.
        width = height * math.sqrt(2.0 / math.e) / slope
        out.append((float(rng.uniform(-0.8, 0.8) * half_size_m), float(rng.uniform(-0.8, 0.8) * half_size_m),
                    float(rng.uniform(0.0, math.pi)), height, width))
    return out


def heights_m(x_m: np.ndarray, y_m: np.ndarray, seed: int) -> np.ndarray:
    """Terrain heights (m AMSL) at local metres ``x_m``, ``y_m`` (any equal shapes)."""
    h = 300.0 + 0.0 * x_m
    for cx, cy, ang, height, width in ridges(seed):
        u = (x_m - cx) * math.cos(ang) + (y_m - cy) * math.sin(ang)
        v = -(x_m - cx) * math.sin(ang) + (y_m - cy) * math.cos(ang)
        along = np.exp(-((v / 9000.0) ** 4))  # ridges end: some can be flown around
        h = h + height * along * np.exp(-((u / width) ** 2))
    return h + 15.0 * np.sin(x_m / 610.0) * np.cos(y_m / 770.0)


def write_dem(path: Path, seed: int, *, arcsec: float = 3.0, half_size_m: float = 16_000.0) -> Path:
    """Write the DEM of ``seed`` to ``path`` (.asc): a square about ``2 half_size_m`` wide around LAT0, LON0."""
    cell = arcsec / 3600.0
    dlat = half_size_m / M_PER_DEG_LAT
    dlon = half_size_m / (M_PER_DEG_LAT * math.cos(math.radians(LAT0)))
    nrows = math.ceil(2 * dlat / cell)
    ncols = math.ceil(2 * dlon / cell)
    lat_s, lon_w = LAT0 - dlat, LON0 - dlon
    lat = lat_s + (nrows - 1 - np.arange(nrows) + 0.5) * cell  # first row is the northernmost
    lon = lon_w + (np.arange(ncols) + 0.5) * cell
    y = (lat[:, None] - LAT0) * M_PER_DEG_LAT
    x = (lon[None, :] - LON0) * M_PER_DEG_LAT * math.cos(math.radians(LAT0))
    h = heights_m(x + 0.0 * y, y + 0.0 * x, seed)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(f"ncols {ncols}\nnrows {nrows}\nxllcorner {lon_w:.9f}\nyllcorner {lat_s:.9f}\n")
        fh.write(f"cellsize {cell:.12f}\nNODATA_value -9999\n")
        np.savetxt(fh, h, fmt="%.1f")
    return path


def scenario_text(dem: str, *, start: tuple[float, float], goal: tuple[float, float], speed: tuple[float, float],
                  climb: float, descent: float, clearance: float, ceiling: float, time_max: float,
                  threats: tuple[tuple[float, float, float], ...] = (), takeoff_alt: float = 40.0,
                  home_amsl: float | None = None, max_length_km: float | None = None) -> str:
    """A scenario (TOML text, km units) over ``dem``; threats ``(x_km, y_km, a)`` rational-smooth, n = 1."""
    lines = [
        'name = "rugged"',
        "[frame]", f"origin = {{ lat = {LAT0}, lon = {LON0} }}", 'units = "km"',
        "[route]", f"start = {{ x = {start[0]}, y = {start[1]} }}", f"goal = {{ x = {goal[0]}, y = {goal[1]} }}",
    ]
    if max_length_km is not None:
        lines.append(f"max_length = {max_length_km}")
    for x, y, a in threats:
        lines += ["[[threats]]", 'model = "rational_smooth"', f"at = {{ x = {x}, y = {y} }}",
                  f"a = {a}", "b = 1.0", "c = 1.0", "d = 1.0", "n = 1"]
    lines += [
        "[vehicle]", f"speed_m_s = [{speed[0]}, {speed[1]}]", f"flight_time_s = [0.0, {time_max}]",
        f"max_climb_m_s = {climb}", f"max_descent_m_s = {descent}",
        "[terrain]", f'source = "{dem}"', 'crs = "geographic"', 'method = "bilinear"',
        "[altitude]", f"clearance_m = {clearance}", f"ceiling_m = {ceiling}", 'frame = "relative"',
    ]
    if home_amsl is not None:
        lines.append(f"home_amsl_m = {home_amsl}")
    lines += ["[mission]", 'autopilot = "ardupilot"', "tolerance_m = 10.0", f"takeoff_alt_m = {takeoff_alt}",
              'end = "rtl"']
    return "\n".join(lines) + "\n"
