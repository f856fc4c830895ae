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

Run from the repository root: ``python bench/bench_terrain.py`` (a few seconds).
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
from numpy.typing import NDArray

from gcsplan.geo import LocalFrame
from gcsplan.terrain import GeographicGridTerrain, GridTerrain, Interpolation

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
        for f, p, a in zip(freq, phase, amp):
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000, help="query points per call (default 10^6)")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls, the best is kept (default 3)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random path (default 1)")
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
