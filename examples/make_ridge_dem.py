"""Write ``ridge-valley.asc``: a synthetic ridge-and-valley DEM for the km-scale example.

The grid is geographic (WGS84 degrees, 3 arc-second cells like SRTM3) around
36.59 N, 84.25 W, with ridges running north-east to south-west over valleys at
about 350 m AMSL.  It is synthetic: a deterministic sum of smooth functions, so
the file can be regenerated exactly with ``python examples/make_ridge_dem.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

LAT0, LON0 = 36.50, -84.36  # south-west corner of the lower-left cell, degrees
CELL_DEG = 1.0 / 1200.0     # 3 arc-seconds
NROWS, NCOLS = 217, 265


def heights_m(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Synthetic terrain heights (metres AMSL) at the given coordinates (degrees)."""
    # Local metres around the grid centre, good enough for shaping terrain.
    y = (lat_deg - 36.59) * 111_000.0
    x = (lon_deg + 84.25) * 111_000.0 * np.cos(np.radians(36.59))
    u = (x + y) / np.sqrt(2.0)  # across the ridges (south-east to north-west)
    v = (x - y) / np.sqrt(2.0)  # along the ridges
    h = 350.0 + 0.004 * v
    for centre_m, height_m, width_m in ((-6500.0, 320.0, 900.0), (-1500.0, 260.0, 700.0), (4200.0, 380.0, 1100.0)):
        h += height_m * np.exp(-(((u - centre_m - 300.0 * np.sin(v / 2500.0)) / width_m) ** 2))
    h += 25.0 * np.sin(x / 730.0) * np.cos(y / 910.0)
    return h


def main() -> None:
    rows = np.arange(NROWS)
    cols = np.arange(NCOLS)
    lat = LAT0 + (NROWS - 1 - rows + 0.5) * CELL_DEG  # first data row is the northernmost
    lon = LON0 + (cols + 0.5) * CELL_DEG
    h = heights_m(lat[:, None], lon[None, :])
    out = Path(__file__).with_name("ridge-valley.asc")
    with open(out, "w", encoding="ascii") as fh:
        fh.write(f"ncols {NCOLS}\nnrows {NROWS}\nxllcorner {LON0:.6f}\nyllcorner {LAT0:.6f}\n")
        fh.write(f"cellsize {CELL_DEG:.12f}\nNODATA_value -9999\n")
        for row in h:
            fh.write(" ".join(f"{v:.1f}" for v in row) + "\n")


if __name__ == "__main__":
    main()
