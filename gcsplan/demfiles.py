"""Readers of terrain height files: SRTM ``.hgt`` tiles, ESRI ASCII grids, CSV points.

Each format has a pure parser of bytes or text (``parse_hgt``, ``parse_asc``,
``parse_height_csv``), which takes a ``name`` used in messages and as the
result's ``source``, and a thin path wrapper (``read_hgt``, ``read_asc``,
``read_height_csv``) that reads the file and calls it.  Heights in the files
are metres above mean sea level; coordinates are WGS84 degrees or local-frame
metres (see :mod:`gcsplan.geo`).

Grids are returned with row 0 the SOUTHERNMOST row and ascending axes,
whatever the file's order (both SRTM and ESRI grids store the northernmost
row first), so ``heights_m[j, i]`` is the sample at ``(lat_deg[j], lon_deg[i])``
or ``(y_m[j], x_m[i])``.  Voids are NaN.  They feed
:class:`gcsplan.terrain.GeographicGridTerrain`, :class:`gcsplan.terrain.GridTerrain`
and :class:`gcsplan.terrain.DelaunayTerrain`.

Unreadable files raise :class:`~gcsplan.errors.TerrainDataError` with a one-line
message ``<name>[:<line>]: <field>: <reason>``, e.g.
``N36W085.hgt: size: expected 2884802 or 25934402 bytes, got 100`` or
``dem.asc:7: row 2: expected 40 values, got 39``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcsplan.errors import TerrainDataError

__all__ = [
    "GeoGrid",
    "PlanarGrid",
    "HeightsKind",
    "ScatteredHeights",
    "parse_hgt",
    "read_hgt",
    "parse_asc",
    "read_asc",
    "parse_height_csv",
    "read_height_csv",
]

HGT_VOID = -32768
_HGT_SIZES = {1201: 3, 3601: 1}  # samples per side -> arc-seconds
_HGT_NAME = re.compile(r"([NS])(\d{2})([EW])(\d{3})\.hgt", re.IGNORECASE)


def _frozen(a: ArrayLike, ndim: int, where: str, name: str) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != ndim:
        raise ValueError(f"{where}: {name}: expected a {ndim}-D array, got shape {arr.shape}")
    if arr.flags.writeable or not arr.flags.c_contiguous:
        arr = np.array(arr, order="C", copy=True)
    arr.flags.writeable = False
    return arr


def _check_axis(a: NDArray, where: str, name: str) -> None:
    if a.size < 2 or not np.isfinite(a).all() or not (np.diff(a) > 0).all():
        raise ValueError(f"{where}: {name}: expected at least 2 finite ascending values, got {a.size} values")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GeoGrid:
    """A grid regular in WGS84 latitude/longitude, as read from a file.

    ``lat_deg`` (ny,) and ``lon_deg`` (nx,) ascending degrees; ``heights_m``
    (ny, nx) float64 metres AMSL, NaN for voids, ``heights_m[j, i]`` at
    ``(lat_deg[j], lon_deg[i])``: row 0 is the SOUTHERNMOST row.  ``source``
    names the file.  Arrays are read-only.
    """

    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    source: str = ""

    def __post_init__(self) -> None:
        lat = _frozen(self.lat_deg, 1, "GeoGrid", "lat_deg")
        lon = _frozen(self.lon_deg, 1, "GeoGrid", "lon_deg")
        _check_axis(lat, "GeoGrid", "lat_deg")
        _check_axis(lon, "GeoGrid", "lon_deg")
        if lat[0] < -90.0 or lat[-1] > 90.0:
            raise ValueError(f"GeoGrid: lat_deg: must be within [-90, 90], got [{float(lat[0])!r}, {float(lat[-1])!r}]")
        if lon[0] < -180.0 or lon[-1] > 180.0:
            raise ValueError(f"GeoGrid: lon_deg: must be within [-180, 180], got [{float(lon[0])!r}, {float(lon[-1])!r}]")
        h = _frozen(self.heights_m, 2, "GeoGrid", "heights_m")
        if h.shape != (lat.size, lon.size):
            raise ValueError(f"GeoGrid: heights_m: expected shape {(lat.size, lon.size)}, got {h.shape}")
        object.__setattr__(self, "lat_deg", lat)
        object.__setattr__(self, "lon_deg", lon)
        object.__setattr__(self, "heights_m", h)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanarGrid:
    """A regular grid in local-frame metres, as read from a file.

    ``x_m`` (nx,) and ``y_m`` (ny,) ascending metres; ``heights_m`` (ny, nx)
    float64 metres AMSL, NaN for voids, row 0 SOUTHERNMOST.  Arrays are read-only.
    """

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    source: str = ""

    def __post_init__(self) -> None:
        x = _frozen(self.x_m, 1, "PlanarGrid", "x_m")
        y = _frozen(self.y_m, 1, "PlanarGrid", "y_m")
        _check_axis(x, "PlanarGrid", "x_m")
        _check_axis(y, "PlanarGrid", "y_m")
        h = _frozen(self.heights_m, 2, "PlanarGrid", "heights_m")
        if h.shape != (y.size, x.size):
            raise ValueError(f"PlanarGrid: heights_m: expected shape {(y.size, x.size)}, got {h.shape}")
        object.__setattr__(self, "x_m", x)
        object.__setattr__(self, "y_m", y)
        object.__setattr__(self, "heights_m", h)


class HeightsKind(StrEnum):
    """The coordinates of scattered heights: local metres or WGS84 degrees."""

    XY = "xy"
    LATLON = "latlon"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ScatteredHeights:
    """Heights at scattered points, as read from a CSV file.

    For ``kind == "xy"``, ``a`` (n,) is ``x_m`` and ``b`` (n,) ``y_m`` (local
    metres); for ``kind == "latlon"``, ``a`` is ``lat_deg`` and ``b``
    ``lon_deg`` (WGS84 degrees).  ``heights_m`` (n,) metres AMSL.  Arrays are read-only.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    kind: HeightsKind = HeightsKind.XY
    source: str = ""

    def __post_init__(self) -> None:
        a = _frozen(self.a, 1, "ScatteredHeights", "a")
        b = _frozen(self.b, 1, "ScatteredHeights", "b")
        h = _frozen(self.heights_m, 1, "ScatteredHeights", "heights_m")
        if not a.shape == b.shape == h.shape:
            raise ValueError(f"ScatteredHeights: a, b, heights_m: shapes differ, {a.shape}, {b.shape}, {h.shape}")
        try:
            kind = HeightsKind(self.kind)
        except ValueError:
            raise ValueError(f"ScatteredHeights: kind: expected 'xy' or 'latlon', got {self.kind!r}") from None
        for name, value in (("a", a), ("b", b), ("heights_m", h), ("kind", kind)):
            object.__setattr__(self, name, value)


def _read_bytes(path: str | os.PathLike[str]) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise TerrainDataError(f"{os.fspath(path)}: file: cannot read: {e.strerror or e}") from None


def _read_text(path: str | os.PathLike[str]) -> str:
    data = _read_bytes(path)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise TerrainDataError(f"{os.fspath(path)}: file: not UTF-8 text (byte {e.start})") from None


# --------------------------------------------------------------------------- SRTM .hgt


def parse_hgt(data: bytes, name: str) -> GeoGrid:
    """Parse an SRTM ``.hgt`` tile.

    ``name`` (a file name or path) gives the tile's south-west corner, e.g.
    ``N36W085.hgt`` = latitude 36, longitude -85 (case-insensitive, N/S, E/W).
    ``data`` is 1201 x 1201 (3 arc-second) or 3601 x 3601 (1 arc-second)
    big-endian int16 samples in metres AMSL, rows from north to south, -32768
    for voids.  Samples lie on the grid lines: the tile covers lat..lat+1 and
    lon..lon+1 degrees inclusive, at 1/1200 or 1/3600 degree spacing.

    Returns a :class:`GeoGrid` with row 0 southernmost (lat), voids NaN.
    Raises TerrainDataError for a wrong name or size.
    """
    base = os.path.basename(name)
    m = _HGT_NAME.fullmatch(base)
    if m is None:
        raise TerrainDataError(f"{name}: name: expected a tile name like N36W085.hgt, got {base!r}")
    ns, lat_s, ew, lon_s = m.groups()
    lat0 = int(lat_s) * (1 if ns.upper() == "N" else -1)
    lon0 = int(lon_s) * (1 if ew.upper() == "E" else -1)
    if not (-90 <= lat0 <= 89):
        raise TerrainDataError(f"{name}: name: latitude {lat0} is not a tile's southern edge (-90..89)")
    if not (-180 <= lon0 <= 179):
        raise TerrainDataError(f"{name}: name: longitude {lon0} is not a tile's western edge (-180..179)")
    sizes = {2 * n * n: n for n in _HGT_SIZES}
    n = sizes.get(len(data))
    if n is None:
        expected = " or ".join(str(s) for s in sorted(sizes))
        raise TerrainDataError(f"{name}: size: expected {expected} bytes, got {len(data)}")
    raw = np.frombuffer(data, dtype=">i2").reshape(n, n)[::-1]  # north-first -> south-first
    heights = raw.astype(np.float64)
    heights[raw == HGT_VOID] = np.nan
    k = np.arange(n) / (n - 1)
    return GeoGrid(lat_deg=lat0 + k, lon_deg=lon0 + k, heights_m=heights, source=name)


def read_hgt(path: str | os.PathLike[str]) -> GeoGrid:
    """Read an SRTM ``.hgt`` tile from ``path`` (see :func:`parse_hgt`)."""
    return parse_hgt(_read_bytes(path), os.fspath(path))


# --------------------------------------------------------------------------- ESRI ASCII grid

_ASC_KEYS = ("ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize", "nodata_value")


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def parse_asc(text: str, name: str, *, geographic: bool) -> GeoGrid | PlanarGrid:
    """Parse an ESRI ASCII grid (``.asc``).

    The header holds ``ncols``, ``nrows``, ``xllcorner`` or ``xllcenter``,
    ``yllcorner`` or ``yllcenter``, ``cellsize`` and optionally
    ``NODATA_value`` (keys case-insensitive, one ``key value`` per line), then
    ``nrows`` lines of ``ncols`` heights in metres AMSL, the first line the
    NORTHERNMOST row.  With ``*llcorner`` the lower-left corner of the
    lower-left cell is given and the cell centres, where the samples are, lie at
    ``xll + (j + 0.5) * cellsize``; with ``*llcenter`` at ``xll + j * cellsize``.
    Samples equal to NODATA_value become NaN.  Blank lines are skipped.

    ``geographic=True``: x is longitude and y latitude in degrees and a
    :class:`GeoGrid` is returned; otherwise x, y are local-frame metres and a
    :class:`PlanarGrid` is returned.  Row 0 of the result is the southernmost.
    Raises TerrainDataError naming the line, e.g. ``dem.asc:7: row 2: expected 40 values, got 39``
    (rows counted from 1 in file order).
    """
    lines = text.splitlines()
    header: dict[str, tuple[float, int]] = {}
    lineno = 0
    first_data = len(lines)
    for lineno, line in enumerate(lines, start=1):
        tokens = line.split()
        if not tokens:
            continue
        if _is_number(tokens[0]):
            first_data = lineno - 1
            break
        key = tokens[0].lower()
        if key not in _ASC_KEYS:
            raise TerrainDataError(f"{name}:{lineno}: {tokens[0]}: unknown header key")
        if key in header:
            raise TerrainDataError(f"{name}:{lineno}: {tokens[0]}: duplicate header key (line {header[key][1]})")
        if len(tokens) != 2:
            raise TerrainDataError(f"{name}:{lineno}: {tokens[0]}: expected one value, got {len(tokens) - 1}")
        try:
            value = float(tokens[1])
        except ValueError:
            raise TerrainDataError(f"{name}:{lineno}: {tokens[0]}: not a number: {tokens[1]!r}") from None
        if not math.isfinite(value):
            raise TerrainDataError(f"{name}:{lineno}: {tokens[0]}: must be finite, got {tokens[1]!r}")
        header[key] = (value, lineno)

    for a, b in (("xllcorner", "xllcenter"), ("yllcorner", "yllcenter")):
        if a in header and b in header:
            raise TerrainDataError(f"{name}:{header[b][1]}: {b}: conflicts with {a} (line {header[a][1]})")
    for key in ("ncols", "nrows", "xll", "yll", "cellsize"):
        if key in ("xll", "yll"):
            if f"{key}corner" not in header and f"{key}center" not in header:
                raise TerrainDataError(f"{name}: header: missing {key}corner or {key}center")
        elif key not in header:
            raise TerrainDataError(f"{name}: header: missing {key}")
    counts = {}
    for key in ("ncols", "nrows"):
        value, ln = header[key]
        if value != int(value) or value < 2:
            raise TerrainDataError(f"{name}:{ln}: {key}: expected an integer >= 2, got {value!r}")
        counts[key] = int(value)
    ncols, nrows = counts["ncols"], counts["nrows"]
    cellsize, ln = header["cellsize"]
    if cellsize <= 0:
        raise TerrainDataError(f"{name}:{ln}: cellsize: must be > 0, got {cellsize!r}")
    nodata = header.get("nodata_value", (None, 0))[0]

    # Rows are collected as they are read, so a wrong header cannot allocate more than the data.
    collected: list[NDArray[np.float64]] = []
    row = 0
    for lineno in range(first_data + 1, len(lines) + 1):
        tokens = lines[lineno - 1].split()
        if not tokens:
            continue
        if row == nrows:
            raise TerrainDataError(f"{name}:{lineno}: rows: expected {nrows} rows, got more")
        if len(tokens) != ncols:
            raise TerrainDataError(f"{name}:{lineno}: row {row + 1}: expected {ncols} values, got {len(tokens)}")
        try:
            collected.append(np.array(tokens, dtype=float))
        except ValueError:
            for col, token in enumerate(tokens, start=1):
                if not _is_number(token):
                    raise TerrainDataError(
                        f"{name}:{lineno}: row {row + 1}, column {col}: not a number: {token!r}"
                    ) from None
            raise
        row += 1
    if row < nrows:
        raise TerrainDataError(f"{name}:{len(lines)}: rows: expected {nrows} rows, got {row}")
    heights = np.vstack(collected)

    # Only NODATA_value marks a void: a literal nan or inf in the data is an error.
    if not np.isfinite(heights).all():
        r, c = (int(v) for v in np.argwhere(~np.isfinite(heights))[0])
        raise TerrainDataError(
            f"{name}:{_data_line(lines, first_data, r)}: row {r + 1}, column {c + 1}: must be finite, got {float(heights[r, c])!r}"
        )
    if nodata is not None:
        heights[np.abs(heights - nodata) <= 1e-7 * max(1.0, abs(nodata))] = np.nan
    heights = heights[::-1]  # file order is north first

    xs = header.get("xllcenter", (None, 0))[0]
    x0 = xs if xs is not None else header["xllcorner"][0] + 0.5 * cellsize
    ys = header.get("yllcenter", (None, 0))[0]
    y0 = ys if ys is not None else header["yllcorner"][0] + 0.5 * cellsize
    x = x0 + cellsize * np.arange(ncols)
    y = y0 + cellsize * np.arange(nrows)
    if not geographic:
        return PlanarGrid(x_m=x, y_m=y, heights_m=heights, source=name)
    if y[0] < -90.0 or y[-1] > 90.0:
        raise TerrainDataError(
            f"{name}: yll: cell centres span latitudes [{float(y[0])!r}, {float(y[-1])!r}], outside [-90, 90]"
        )
    if x[0] < -180.0 or x[-1] > 180.0:
        raise TerrainDataError(
            f"{name}: xll: cell centres span longitudes [{float(x[0])!r}, {float(x[-1])!r}], outside [-180, 180]"
        )
    return GeoGrid(lat_deg=y, lon_deg=x, heights_m=heights, source=name)


def _data_line(lines: list[str], first_data: int, row: int) -> int:
    """The 1-based line number of data row ``row`` (0-based, file order)."""
    seen = -1
    for lineno in range(first_data + 1, len(lines) + 1):
        if lines[lineno - 1].split():
            seen += 1
            if seen == row:
                return lineno
    return len(lines)


def read_asc(path: str | os.PathLike[str], *, geographic: bool) -> GeoGrid | PlanarGrid:
    """Read an ESRI ASCII grid from ``path`` (UTF-8; see :func:`parse_asc`)."""
    return parse_asc(_read_text(path), os.fspath(path), geographic=geographic)


# --------------------------------------------------------------------------- CSV points

_CSV_COLUMNS = {frozenset(("x", "y", "h")): HeightsKind.XY, frozenset(("lat", "lon", "h")): HeightsKind.LATLON}


def parse_height_csv(text: str, name: str) -> ScatteredHeights:
    """Parse scattered heights from CSV text.

    The first row is a header naming the columns, in any order: ``x,y,h``
    (local-frame metres) or ``lat,lon,h`` (WGS84 degrees); spaces around names
    and values are allowed, names are case-insensitive.  ``h`` is metres AMSL.
    Blank lines are skipped.  At least 3 points, not all collinear, no point
    twice.  Returns :class:`ScatteredHeights` (``a``, ``b`` = x, y or lat, lon).
    Raises TerrainDataError naming the line, e.g. ``file.csv:12: h: not a number: 'abc'``.
    """
    rows = csv.reader(text.lstrip("\ufeff").splitlines())
    header: list[str] | None = None
    for header_row in rows:
        if any(cell.strip() for cell in header_row):
            header = [cell.strip().lower() for cell in header_row]
            break
    if header is None:
        raise TerrainDataError(f"{name}:1: header: missing (no rows)")
    header_line = rows.line_num
    kind = _CSV_COLUMNS.get(frozenset(header)) if len(header) == 3 else None
    if kind is None:
        raise TerrainDataError(
            f"{name}:{header_line}: header: expected columns x,y,h or lat,lon,h, got {','.join(header)!r}"
        )
    first, second = ("x", "y") if kind is HeightsKind.XY else ("lat", "lon")
    order = [header.index(c) for c in (first, second, "h")]
    values: list[tuple[float, float, float]] = []
    line_of: list[int] = []
    for row in rows:
        # Only a truly blank line is skipped; a row of empty fields (",,") is an error below.
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        lineno = rows.line_num
        if len(row) != 3:
            raise TerrainDataError(f"{name}:{lineno}: row: expected 3 fields, got {len(row)}")
        parsed = []
        for col in order:
            cell = row[col].strip()
            try:
                v = float(cell)
            except ValueError:
                raise TerrainDataError(f"{name}:{lineno}: {header[col]}: not a number: {cell!r}") from None
            if not math.isfinite(v):
                raise TerrainDataError(f"{name}:{lineno}: {header[col]}: must be finite, got {cell!r}")
            parsed.append(v)
        if kind is HeightsKind.LATLON:
            if not -90.0 <= parsed[0] <= 90.0:
                raise TerrainDataError(f"{name}:{lineno}: lat: must be within [-90, 90], got {parsed[0]!r}")
            if not -180.0 <= parsed[1] <= 180.0:
                raise TerrainDataError(f"{name}:{lineno}: lon: must be within [-180, 180], got {parsed[1]!r}")
        values.append((parsed[0], parsed[1], parsed[2]))
        line_of.append(lineno)
    n = len(values)
    if n < 3:
        raise TerrainDataError(f"{name}: points: expected at least 3, got {n}")
    arr = np.array(values).T  # (3, n)
    pts = arr[:2]
    _, first_idx, inverse = np.unique(pts.T, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    dup = np.flatnonzero(first_idx[inverse] != np.arange(n))
    if dup.size:
        i = int(dup[0])
        raise TerrainDataError(
            f"{name}:{line_of[i]}: {first},{second}: duplicate of the point on line {line_of[int(first_idx[inverse[i]])]}"
        )
    centred = pts - pts.mean(axis=1, keepdims=True)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-12 * sv[0]:
        raise TerrainDataError(f"{name}: points: all {n} points are collinear")
    return ScatteredHeights(a=arr[0], b=arr[1], heights_m=arr[2], kind=kind, source=name)


def read_height_csv(path: str | os.PathLike[str]) -> ScatteredHeights:
    """Read scattered heights from a CSV file at ``path`` (UTF-8; see :func:`parse_height_csv`)."""
    return parse_height_csv(_read_text(path), os.fspath(path))
