"""Scattered terrain heights from CSV files (the Delaunay path).

Gridded DEMs (GeoTIFF, DTED, SRTM ``.hgt``, ESRI ``.asc``, VRT mosaics and every
other format GDAL opens) are read by :mod:`gcsplan.rasters`; this module keeps
the one format GDAL has no grid for: points with heights, ``x,y,h`` in local
frame units or ``lat,lon,h`` in WGS84 degrees, heights in metres AMSL.
:func:`parse_height_csv` is a pure parser of text taking a ``name`` used in
messages and as the result's ``source``; :func:`read_height_csv` reads a file.
They feed :class:`gcsplan.terrain.DelaunayTerrain`.  :func:`check_ascii_grid`
holds an ESRI ASCII grid to its format before GDAL reads it (GDAL is lenient
with malformed ones).

Files are read through :func:`read_text` (size-limited by
:func:`gcsplan.inputfiles.read_input_bytes`; a byte-order mark dropped); numbers are ASCII
decimals, as the formats are written (Python's ``float`` would also take ``1_000`` and
non-ASCII digits), and lines are counted at ``\\n``, ``\\r\\n`` and ``\\r`` only.
Unreadable files raise :class:`~gcsplan.errors.TerrainDataError` with a one-line
message ``<name>[:<line>]: <field>: <reason>``, e.g. ``file.csv:12: h: not a number: 'abc'``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcsplan.errors import TerrainDataError
from gcsplan.inputfiles import MAX_INPUT_BYTES, quote_value, read_input_bytes

__all__ = [
    "MAX_ASC_BYTES",
    "MAX_CSV_BYTES",
    "MAX_HEIGHT_M",
    "MAX_LOCAL_COORDINATE",
    "HeightsKind",
    "ScatteredHeights",
    "check_ascii_grid",
    "parse_height_csv",
    "read_height_csv",
    "read_text",
    "split_lines",
]


class _CsvReader(Protocol):
    """What :func:`csv.reader` returns: rows and the number of the last line read."""

    line_num: int

    def __iter__(self) -> Iterator[list[str]]: ...

    def __next__(self) -> list[str]: ...


def _frozen(a: ArrayLike, ndim: int, where: str, name: str) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != ndim:
        raise ValueError(f"{where}: {name}: expected a {ndim}-D array, got shape {arr.shape}")
    if arr.flags.writeable or not arr.flags.c_contiguous:
        arr = np.array(arr, order="C", copy=True)
    arr.flags.writeable = False
    return arr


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


#: Largest CSV of scattered heights read, bytes (64 MiB: about two million points, more than a
#: Delaunay terrain is worth building).
MAX_CSV_BYTES = MAX_INPUT_BYTES
#: Largest ESRI ASCII grid checked, bytes (1 GiB: a 10 000 x 10 000 grid of 9-character values).
MAX_ASC_BYTES = 1024 * 1024 * 1024

# A number as the formats are written: ASCII decimal, optional exponent.  Python's float() also
# takes "1_000", "nan", "infinity" and non-ASCII digits; GDAL's C parser reads "1_0" as 1.
_NUMBER_TEXT = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NUMBER = re.compile(_NUMBER_TEXT)
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_NUMBER_ROW = re.compile(rf"[ \t]*{_NUMBER_TEXT}(?:[ \t]+{_NUMBER_TEXT})*[ \t]*")


def read_text(path: str | os.PathLike[str], *, what: str = "terrain file", max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the terrain file ``path`` (a byte-order mark dropped), at most ``max_bytes`` bytes.

    Raises TerrainDataError with one line naming the file for a missing file, a directory, a
    device or file larger than ``max_bytes``, an unreadable file and text that is not UTF-8.
    """
    data = read_input_bytes(path, what=what, max_bytes=max_bytes, error=TerrainDataError)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise TerrainDataError(f"{os.fspath(path)}: file: not UTF-8 text (byte {e.start})") from None


def split_lines(text: str) -> list[str]:
    """The lines of ``text`` split at ``\\n``, ``\\r\\n`` and ``\\r`` only (line numbers as an editor counts them)."""
    lines = re.split(r"\r\n|\r|\n", text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _number(token: str) -> float | None:
    """The value of an ASCII decimal ``token`` (``nan``, ``inf`` and ``1_0`` are not numbers here), or None."""
    if not _NUMBER.fullmatch(token):
        return None
    return float(token)


# --------------------------------------------------------------------------- ESRI ASCII grid check

_ASC_KEYS = ("ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize", "nodata_value")


def _is_number(token: str) -> bool:
    return _NUMBER.fullmatch(token) is not None


def _shown_key(token: str) -> str:
    """A header key as given, or quoted and cut if it is long or not printable."""
    return token if len(token) <= 40 and token.isprintable() else quote_value(token)


def check_ascii_grid(text: str, name: str) -> None:
    """Refuse an ESRI ASCII grid (``.asc``) that GDAL would read wrongly without a word.

    GDAL's AAIGrid driver reads the file (:mod:`gcsplan.rasters`), but it takes
    unknown or duplicate header keys, a fractional ``ncols``, a missing
    ``yllcorner``, a corner mixed with a centre, short rows and words in the data
    as given, reading zeros, shifted rows or a grid at (0, 0).  This check holds the file to the format: a header of
    ``ncols``, ``nrows`` (integers >= 2), ``xllcorner`` or ``xllcenter``,
    ``yllcorner`` or ``yllcenter`` (both corners or both centres), ``cellsize`` (> 0) and optionally
    ``NODATA_value`` (keys case-insensitive, one ``key value`` per line, finite
    numbers) starting on the first line, then ``nrows`` lines of ``ncols``
    finite numbers (NODATA_value included), other blank lines skipped.  Nothing is kept.  Raises TerrainDataError
    naming the line, e.g. ``dem.asc:7: row 2: expected 40 values, got 39``
    (rows counted from 1 in file order).
    """
    if text.startswith("\ufeff"):
        raise TerrainDataError(f"{name}:1: header: starts with a UTF-8 byte-order mark, which GDAL does not recognise;"
                               " save the file without it")
    lines = split_lines(text)
    header: dict[str, tuple[float, int]] = {}
    first_data = len(lines)
    for lineno, line in enumerate(lines, start=1):
        tokens = line.split()
        if not tokens:
            continue
        if _is_number(tokens[0]):
            first_data = lineno - 1
            break
        key = tokens[0].lower()
        shown = _shown_key(tokens[0])
        if key not in _ASC_KEYS:
            raise TerrainDataError(f"{name}:{lineno}: {shown}: unknown header key")
        if key in header:
            raise TerrainDataError(f"{name}:{lineno}: {shown}: duplicate header key (line {header[key][1]})")
        if len(tokens) != 2:
            raise TerrainDataError(f"{name}:{lineno}: {shown}: expected one value, got {len(tokens) - 1}")
        if _NON_FINITE.fullmatch(tokens[1]):
            raise TerrainDataError(f"{name}:{lineno}: {shown}: must be finite, got {quote_value(tokens[1])}")
        value = _number(tokens[1])
        if value is None:
            raise TerrainDataError(f"{name}:{lineno}: {shown}: not a number: {quote_value(tokens[1])}")
        if not math.isfinite(value):
            raise TerrainDataError(f"{name}:{lineno}: {shown}: out of the range of a float, got {quote_value(tokens[1])}")
        header[key] = (value, lineno)
    for a, b in (("xllcorner", "xllcenter"), ("yllcorner", "yllcenter")):
        if a in header and b in header:
            raise TerrainDataError(f"{name}:{header[b][1]}: {b}: conflicts with {a} (line {header[a][1]})")
    for x, y in (("xllcorner", "yllcenter"), ("xllcenter", "yllcorner")):
        if x in header and y in header:
            # GDAL places such a grid at (0, 0) without a word
            later, earlier = (y, x) if header[y][1] > header[x][1] else (x, y)
            raise TerrainDataError(f"{name}:{header[later][1]}: {later}: mixed with {earlier} (line {header[earlier][1]});"
                                   " give both corners or both centres")
    if lines and not lines[0].strip():
        raise TerrainDataError(f"{name}:1: header: must start on the first line (GDAL does not recognise the file)")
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
    row = 0
    for lineno in range(first_data + 1, len(lines) + 1):
        line = lines[lineno - 1]
        tokens = line.split()
        if not tokens:
            continue
        if row == nrows:
            raise TerrainDataError(f"{name}:{lineno}: rows: expected {nrows} rows, got more")
        if len(tokens) != ncols:
            raise TerrainDataError(f"{name}:{lineno}: row {row + 1}: expected {ncols} values, got {len(tokens)}")
        if not _NUMBER_ROW.fullmatch(line):
            col = next((c for c, token in enumerate(tokens, start=1) if not _is_number(token)), None)
            if col is None:  # numbers apart from a separator other than spaces and tabs
                raise TerrainDataError(f"{name}:{lineno}: row {row + 1}: values must be separated by spaces or tabs")
            if _NON_FINITE.fullmatch(tokens[col - 1]):
                # Only NODATA_value marks a void: a literal nan or inf is an error.
                raise TerrainDataError(f"{name}:{lineno}: row {row + 1}, column {col}: must be finite,"
                                       f" got {float(tokens[col - 1])!r}")
            raise TerrainDataError(
                f"{name}:{lineno}: row {row + 1}, column {col}: not a number: {quote_value(tokens[col - 1])}"
            )
        values = np.array(tokens, dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            # a decimal too large for a float (1e400): GDAL would read infinity
            col = int(np.flatnonzero(bad)[0])
            raise TerrainDataError(f"{name}:{lineno}: row {row + 1}, column {col + 1}: out of the range of a float,"
                                   f" got {quote_value(tokens[col])}")
        row += 1
    if row < nrows:
        raise TerrainDataError(f"{name}:{len(lines)}: rows: expected {nrows} rows, got {row}")


# --------------------------------------------------------------------------- CSV points

_CSV_COLUMNS = {frozenset(("x", "y", "h")): HeightsKind.XY, frozenset(("lat", "lon", "h")): HeightsKind.LATLON}
#: Largest |x|, |y| of local-frame points (frame units): a million km in metres.  The Delaunay
#: triangulation squares coordinates; far beyond this it loses the points' differences or overflows.
MAX_LOCAL_COORDINATE = 1e9
#: Largest |h| of a height, metres (100 km: Earth's relief is -11 km to +9 km).
MAX_HEIGHT_M = 1e5


def parse_height_csv(text: str, name: str) -> ScatteredHeights:
    """Parse scattered heights from CSV text.

    The first row is a header naming the columns, in any order: ``x,y,h``
    (local-frame metres) or ``lat,lon,h`` (WGS84 degrees); spaces around names
    and values are allowed, names are case-insensitive.  ``h`` is metres AMSL.
    Numbers are ASCII decimals; ``x``, ``y`` within +-:data:`MAX_LOCAL_COORDINATE`
    frame units, ``h`` within +-:data:`MAX_HEIGHT_M` metres.  A byte-order mark and
    CRLF line ends are read; blank lines are skipped.  At least 3 points, not all collinear, no point
    twice.  Returns :class:`ScatteredHeights` (``a``, ``b`` = x, y or lat, lon).
    Raises TerrainDataError naming the line, e.g. ``file.csv:12: h: not a number: 'abc'``.
    """
    rows = csv.reader(split_lines(text.lstrip("\ufeff")))
    try:
        return _parse_rows(rows, name)
    except csv.Error as exc:  # a field longer than the csv module's limit (128 kB), a NUL
        raise TerrainDataError(f"{name}:{rows.line_num}: row: {exc}") from None


def _parse_rows(rows: _CsvReader, name: str) -> ScatteredHeights:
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
            f"{name}:{header_line}: header: expected columns x,y,h or lat,lon,h, got {quote_value(','.join(header))}"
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
            if _NON_FINITE.fullmatch(cell):
                raise TerrainDataError(f"{name}:{lineno}: {header[col]}: must be finite, got {quote_value(cell)}")
            v = _number(cell)
            if v is None:
                raise TerrainDataError(f"{name}:{lineno}: {header[col]}: not a number: {quote_value(cell)}")
            if not math.isfinite(v):
                raise TerrainDataError(f"{name}:{lineno}: {header[col]}: out of the range of a float, got {quote_value(cell)}")
            parsed.append(v)
        if kind is HeightsKind.LATLON:
            if not -90.0 <= parsed[0] <= 90.0:
                raise TerrainDataError(f"{name}:{lineno}: lat: must be within [-90, 90], got {parsed[0]!r}")
            if not -180.0 <= parsed[1] <= 180.0:
                raise TerrainDataError(f"{name}:{lineno}: lon: must be within [-180, 180], got {parsed[1]!r}")
        else:
            for label, v in zip("xy", parsed[:2], strict=False):
                if not abs(v) <= MAX_LOCAL_COORDINATE:
                    raise TerrainDataError(f"{name}:{lineno}: {label}: must be within [-1e9, 1e9] (frame units), got {v!r}")
        if not abs(parsed[2]) <= MAX_HEIGHT_M:
            raise TerrainDataError(f"{name}:{lineno}: h: must be within [-1e5, 1e5] metres, got {parsed[2]!r}")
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
    scaled = pts / np.max(np.abs(pts))  # not 0: the points are distinct; no overflow near 1e308
    centred = scaled - scaled.mean(axis=1, keepdims=True)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-12 * sv[0]:
        raise TerrainDataError(f"{name}: points: all {n} points are collinear")
    return ScatteredHeights(a=arr[0], b=arr[1], heights_m=arr[2], kind=kind, source=name)


def read_height_csv(path: str | os.PathLike[str]) -> ScatteredHeights:
    """Read scattered heights from a CSV file at ``path`` (UTF-8; see :func:`parse_height_csv`)."""
    return parse_height_csv(read_text(path, what="CSV file", max_bytes=MAX_CSV_BYTES), os.fspath(path))
