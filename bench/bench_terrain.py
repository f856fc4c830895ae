"""Benchmark of terrain height look-ups on an SRTM-sized grid.

Measures ``height_m`` of :class:`gcsplan.terrain.GridTerrain` (a 3601 x 3601
grid in local metres, 30 m cells, about 108 km a side) and of
:class:`gcsplan.terrain.GeographicGridTerrain` (a 3601 x 3601 grid over the
1 x 1 degree tile N36W085, 1 arc-second cells, with a :class:`gcsplan.geo.LocalFrame`
at the tile's centre, so each call also unprojects every point through pyproj)
on 10^6 points along a random smooth path inside the grid, with each
interpolation method (``bilinear`` and ``triangles``).

For each terrain and method it prints the number of points, the best of
``--repeats`` wall-clock times in seconds, nanoseconds per point and the peak
memory allocated during one call beyond what was held before it
(``tracemalloc``, measured in a separate untimed call), in MB.

Target: 10^6 heights well under a second on a 3601^2 grid.

``--files`` adds what reading DEM files costs (:mod:`gcsplan.rasters`): the same
3601^2 relief written as a GeoTIFF (float32, 256 x 256 tiles, and GDAL's default
strips), then, best of ``--repeats``: opening it and reading the window a 20 km x
20 km planning area needs, against reading the whole tile, with the cells read;
the scenario's whole terrain load (window, void check, terrain model); and 10^6
heights on the windowed geographic terrain and on a UTM GeoTIFF of the same
relief (a :class:`gcsplan.terrain.ProjectedGridTerrain`, one more pyproj transform
per call).  Issue 13's targets: the window read in under 0.2 s, heights as fast
as on the geographic grid above (<= 0.25 s for 10^6 points).

Run from the repository root: ``python bench/bench_terrain.py`` (a few seconds),
``python bench/bench_terrain.py --files`` (about half a minute more).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from gcsplan.geo import LocalFrame
from gcsplan.terrain import GeographicGridTerrain, GridTerrain, Interpolation, ProjectedGridTerrain

_T = TypeVar("_T")

N_NODES = 3601
CELL_M = 30.0
TILE_LAT0_DEG, TILE_LON0_DEG = 36.0, -85.0  # south-west corner of N36W085


def synthetic_heights_m(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """A smooth relief (metres AMSL) on node indices ``u`` (nx,) east and ``v`` (ny,) north -> (ny, nx).

    Separable terms only, so building 3601^2 samples needs few full-size temporaries.
    """
    su, cu = np.sin(u / 97.0), np.cos(u / 97.0)
    sv, cv = np.sin(v / 131.0), np.cos(v / 131.0)
    h = np.multiply.outer(np.cos(v / 400.0), np.sin(u / 300.0))
    h *= 250.0
    h += 400.0
    # 30 sin(u/97 + v/131) = 30 (sin u' cos v' + cos u' sin v')
    h += 30.0 * np.multiply.outer(cv, su)
    h += 30.0 * np.multiply.outer(sv, cu)
    return h


def smooth_path(rng: np.random.Generator, extent: tuple[float, float, float, float], n: int) -> NDArray[np.float64]:
    """``n`` points (2, n) metres along a random smooth closed curve inside ``extent`` (x0, x1, y0, y1).

    Each coordinate is the rectangle's centre plus a sum of 6 random sinusoids in
    the path parameter, scaled to stay within 95% of the half-width.
    """
    t = np.linspace(0.0, 1.0, n)
    xy = np.empty((2, n))
    for k, (lo, hi) in enumerate((extent[:2], extent[2:])):
        freq = rng.integers(1, 40, size=6)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=6)
        amp = rng.uniform(0.2, 1.0, size=6)
        s = np.zeros(n)
        for f, p, a in zip(freq, phase, amp, strict=True):
            s += a * np.sin(2.0 * np.pi * f * t + p)
        s *= 0.95 / np.abs(s).max()
        xy[k] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * s
    return xy


def time_heights(terrain, xy_m: NDArray[np.float64], repeats: int) -> tuple[float, float, float]:
    """Best wall-clock seconds of ``terrain.height_m(xy_m)`` over ``repeats`` calls, peak extra MB, a checksum."""
    best = float("inf")
    h = terrain.height_m(xy_m)  # warm-up (and a checksum to show work was done)
    for _ in range(repeats):
        t0 = time.perf_counter()
        terrain.height_m(xy_m)
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        terrain.height_m(xy_m)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return best, (peak - base) / 1e6, float(h.mean())


def build_terrains(method: Interpolation) -> tuple[GridTerrain, GeographicGridTerrain]:
    """The two 3601^2 terrains with ``method``; they share one read-only heights array."""
    idx = np.arange(N_NODES, dtype=float)
    heights = synthetic_heights_m(idx, idx)
    heights.flags.writeable = False  # lets both terrains keep it without a copy
    axis_m = CELL_M * (idx - (N_NODES - 1) / 2)
    grid = GridTerrain(x_m=axis_m, y_m=axis_m, heights_m=heights, method=method, name="grid 30 m")
    frame = LocalFrame(origin_lat_deg=TILE_LAT0_DEG + 0.5, origin_lon_deg=TILE_LON0_DEG + 0.5)
    geo = GeographicGridTerrain(
        lat_deg=TILE_LAT0_DEG + idx / (N_NODES - 1),
        lon_deg=TILE_LON0_DEG + idx / (N_NODES - 1),
        heights_m=heights,
        frame=frame,
        method=method,
        name="geographic 1\"",
    )
    return grid, geo


def write_geotiff(path: Path, heights_north_first: NDArray[np.float64], crs: str, west: float, north: float,
                  step: float, tiled: bool) -> Path:
    """Write a float32 GeoTIFF of ``heights_north_first`` (ny, nx) with its north-west cell corner at (west, north)."""
    import rasterio
    from rasterio.transform import from_origin

    ny, nx = heights_north_first.shape
    profile = {"driver": "GTiff", "width": nx, "height": ny, "count": 1, "dtype": "float32", "crs": crs,
               "transform": from_origin(west, north, step, step)}
    if tiled:
        profile.update(tiled=True, blockxsize=256, blockysize=256)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(heights_north_first.astype(np.float32), 1)
    return path


def best_of(repeats: int, func: Callable[[], _T]) -> tuple[float, _T]:
    """``(best seconds, last result)`` of ``max(1, repeats)`` calls of ``func()``."""
    t0 = time.perf_counter()
    result = func()
    best = time.perf_counter() - t0
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - t0)
    return best, result


def bench_files(points: int, repeats: int, seed: int) -> None:
    """The file half of the benchmark (see the module docstring)."""
    from pyproj import CRS

    from gcsplan import rasters
    from gcsplan.terrain import planning_window_m

    idx = np.arange(N_NODES, dtype=float)
    heights = synthetic_heights_m(idx, idx)[::-1]  # north first, as files hold it
    step = 1.0 / (N_NODES - 1)
    frame = LocalFrame(origin_lat_deg=TILE_LAT0_DEG + 0.5, origin_lon_deg=TILE_LON0_DEG + 0.5)
    # a 20 km x 20 km planning area: a 14 km route with a 16 km length bound, plus the default 2 km margin
    area = planning_window_m((-7000.0, 0.0), (7000.0, 0.0), 16000.0, (-8000.0, 8000.0, -8000.0, 8000.0), 2000.0)
    with tempfile.TemporaryDirectory() as tmp:
        print(f"\n{'file (3601 x 3601)':<26} {'read':<8} {'cells read':>11} {'seconds':>8}")
        for tiled in (True, False):
            path = write_geotiff(Path(tmp) / f"tile{int(tiled)}.tif", heights, "EPSG:4326",
                                 TILE_LON0_DEG - step / 2, TILE_LAT0_DEG + 1 + step / 2, step, tiled)
            label = "GeoTIFF, 256^2 tiles" if tiled else "GeoTIFF, strips"
            for what in ("window", "whole"):
                def read(what=what, path=path):
                    dem = rasters.open_dem((path,))
                    window = rasters.source_window(dem, frame, area) if what == "window" else None
                    return rasters.read_window(dem, window)
                seconds, grid = best_of(repeats, read)
                print(f"{label:<26} {what:<8} {grid.cells_read:>11} {seconds:>8.3f}")
        def load(path=Path(tmp) / "tile1.tif"):
            dem = rasters.open_dem((path,))
            grid = rasters.read_window(dem, rasters.source_window(dem, frame, area))
            rasters.check_voids(grid, frame)
            return rasters.grid_terrain(grid, frame)
        seconds, geo = best_of(repeats, load)
        print(f"{'terrain load (window)':<26} {'':<8} {geo.cells_read:>11} {seconds:>8.3f}")

        # the same relief on a 30 m UTM grid (zone 16N) around the frame's origin
        e_west, n_north = 680000.0, 4095000.0
        utm = write_geotiff(Path(tmp) / "utm.tif", heights, CRS.from_epsg(32616).to_wkt(), e_west, n_north, 30.0, True)
        dem = rasters.open_dem((utm,))
        proj = rasters.grid_terrain(rasters.read_window(dem, rasters.source_window(dem, frame, area)), frame)

        print(f"\n{'terrain (windowed file)':<26} {'method':<10} {'points':>9} {'seconds':>8} {'ns/point':>9} {'peak MB':>8}")
        for terrain, label in ((geo, "geographic GeoTIFF"), (proj, "UTM GeoTIFF")):
            if terrain.extent_m is None or not isinstance(terrain, (GridTerrain, GeographicGridTerrain, ProjectedGridTerrain)):
                raise RuntimeError(f"{label}: expected a bounded grid terrain, got {terrain.describe()}")
            xy = smooth_path(np.random.default_rng(seed), terrain.extent_m, points)
            seconds, peak_mb, _ = time_heights(terrain, xy, repeats)
            print(f"{label:<26} {terrain.method.value:<10} {points:>9} {seconds:>8.3f}"
                  f" {1e9 * seconds / points:>9.1f} {peak_mb:>8.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000, help="query points per call (default 10^6)")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls, the best is kept (default 3)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random path (default 1)")
    parser.add_argument("--files", action="store_true", help="also time reading GeoTIFFs by the window (gcsplan.rasters)")
    args = parser.parse_args(argv)

    print(f"{'terrain':<16} {'method':<10} {'points':>9} {'seconds':>8} {'ns/point':>9} {'peak MB':>8}  mean h (m)")
    for method in Interpolation:
        for terrain in build_terrains(method):
            xy = smooth_path(np.random.default_rng(args.seed), terrain.extent_m, args.points)
            seconds, peak_mb, mean_h = time_heights(terrain, xy, args.repeats)
            print(
                f"{terrain.name:<16} {method.value:<10} {args.points:>9} {seconds:>8.3f}"
                f" {1e9 * seconds / args.points:>9.1f} {peak_mb:>8.1f}  {mean_h:.3f}"
            )
    if args.files:
        bench_files(args.points, args.repeats, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
