"""Gridded terrain files through GDAL (rasterio): every DEM format GDAL opens, read by the window.

The I/O edge of the terrain stage.  One reader serves GeoTIFF (in whatever CRS the
file declares: geographic, UTM, national grids), DTED levels 0-2 (``.dt0``,
``.dt1``, ``.dt2``), SRTM ``.hgt``, ESRI ASCII grids (``.asc``), GDAL virtual
mosaics (``.vrt``) and anything else GDAL reads; :mod:`gcsplan.demfiles` keeps the
CSV points.  The steps, each a function:

1. :func:`source_paths` turns ``terrain.source`` (a file, a directory, a list of
   files) into the files of a tile set; :func:`open_dem` refuses a path that is not a
   regular file (missing, a directory, a device or pipe) before GDAL sees it, reads
   the headers only (CRS, grid, no-data value, units, vertical reference) into a
   :class:`DemSource` and checks that the tiles share one CRS and one grid.
2. :func:`source_window` gives the rectangle of the file's CRS that covers a
   rectangle of the local frame (metres), and :func:`read_window` reads only the
   cells of that rectangle, plus two cells for the interpolation, from each tile
   that holds some of them: a 1 x 1 degree tile or a national DEM costs only its
   window.  The result is a :class:`SourceGrid` on the file's own grid (heights are
   never resampled): node coordinates at cell centres, row 0 the southernmost,
   voids NaN, and the number of cells read (at most :data:`MAX_WINDOW_CELLS`).
3. :func:`check_voids` refuses a void inside the window naming its latitude,
   longitude and file (a window without one valid height as that, naming the window); :func:`fill_voids` fills them instead with GDAL's
   ``FillNodata`` (inverse-distance weighting of the valid cells around each void,
   searched up to 100 cells away, no smoothing passes).
4. :func:`grid_terrain` makes the :mod:`gcsplan.terrain` model: a
   :class:`~gcsplan.terrain.GeographicGridTerrain` for WGS84 latitude/longitude
   grids, a :class:`~gcsplan.terrain.ProjectedGridTerrain` (queries transformed
   into the file's CRS by pyproj and interpolated there) for any other CRS, a
   :class:`~gcsplan.terrain.GridTerrain` for grids in local frame units.

Heights and datums.  Heights are metres; a band whose unit is feet (international or
US survey) is converted, any other unit is refused.  MAVLink's AMSL altitudes are
heights above the geoid (mean sea level), and so are almost all DEMs (SRTM and
DTED: EGM96; Copernicus: EGM2008).  The vertical reference a file declares is
recorded (``vertical_reference``: the vertical CRS's name, e.g. ``"EGM96 height"``,
or ``"not declared (taken as mean sea level)"``).  A file whose CRS declares
ellipsoidal heights (a geographic or projected 3D CRS, e.g. EPSG:4979) is
converted to EGM96 heights through pyproj when PROJ's geoid grid is installed, and
refused otherwise: datums are never mixed silently.

Errors are :class:`~gcsplan.errors.TerrainDataError`, one line
``<file>: <field>: <reason>``, e.g. ``area.tif: band 1: unit 'dm' is not metres or feet``;
rasterio's and GDAL's exceptions are translated here and nowhere else.
"""

from __future__ import annotations

import math
import re
import stat
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError, ProjError

from .demfiles import MAX_ASC_BYTES, check_ascii_grid
from .errors import TerrainDataError
from .geo import LocalFrame
from .inputfiles import quote_value, read_input_bytes
from .terrain import (
    GeographicGridTerrain,
    GridTerrain,
    Interpolation,
    ProjectedGridTerrain,
    Terrain,
)

__all__ = [
    "MAX_WINDOW_CELLS",
    "NOT_DECLARED",
    "RASTER_SUFFIXES",
    "DemSource",
    "DemTile",
    "SourceGrid",
    "check_voids",
    "fill_voids",
    "grid_terrain",
    "is_wgs84_geographic",
    "open_dem",
    "read_window",
    "source_paths",
    "source_window",
    "to_geoid_heights",
]

#: File name endings taken from a directory given as ``terrain.source`` (lower case).
RASTER_SUFFIXES = (".tif", ".tiff", ".hgt", ".dt0", ".dt1", ".dt2", ".asc", ".vrt", ".img", ".dem", ".bil", ".flt")
#: ``vertical_reference`` of a file that declares none.
NOT_DECLARED = "not declared (taken as mean sea level)"
#: Cells read beyond the requested rectangle on each side, for the interpolation.
MARGIN_CELLS = 2
#: Most cells :func:`read_window` reads (1e8: 800 MB of float64 heights; four 1-arc-second SRTM
#: tiles are 5.2e7).  A finer DEM over a larger planning area is refused rather than run out of memory.
MAX_WINDOW_CELLS = 100_000_000
#: How far (cells) :func:`fill_voids` looks for valid cells around a void.
FILL_DISTANCE_CELLS = 100

_WGS84 = CRS.from_epsg(4326)
_HGT_NAME = re.compile(r"([NS])(\d{2})([EW])(\d{3})\.hgt", re.IGNORECASE)
_HGT_BYTES = {2 * 1201 * 1201: 1201, 2 * 3601 * 3601: 3601}
_FEET = {"ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048,
         "us survey foot": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0, "us_survey_foot": 1200.0 / 3937.0}
_METRES = {"", "m", "metre", "meter", "metres", "meters"}
_ALIGN_TOL = 1e-6  # of a cell: tiles off the common grid by more are refused
# Formats whose specification fixes the vertical datum where the file does not say it.
_FORMAT_DATUMS = {"SRTMHGT": "EGM96 height (SRTM)", "DTED": "mean sea level, EGM96 (DTED)"}


def _error(name: str, field: str, reason: str) -> TerrainDataError:
    return TerrainDataError(f"{name}: {field}: {reason}")


def _gdal_reason(exc: Exception) -> str:
    """GDAL's message on one line, cut to 200 characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


@contextmanager
def _georeferencing_checked_here() -> Iterator[None]:
    """rasterio's warning for a file without a geotransform silenced: :func:`open_dem` refuses such a file in one line."""
    from rasterio.errors import NotGeoreferencedWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        yield


def _check_file(path: Path) -> None:
    """Refuse, before GDAL sees it, a path that is not a regular file: missing, a directory, a device or pipe.

    GDAL would open a directory as a tile set of some drivers, and block on a pipe or read a
    device without end.
    """
    name = str(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise _error(name, "file", "no such file") from None
    except OSError as exc:
        raise _error(name, "file", f"cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise _error(name, "file", "is a directory, not a DEM file")
    if not stat.S_ISREG(mode):
        raise _error(name, "file", "not a regular file (a device, pipe or socket); give a DEM file")


# --------------------------------------------------------------------------- the files


def source_paths(path: Path) -> tuple[Path, ...]:
    """The raster files of ``path``: itself, or the files of a directory ending in :data:`RASTER_SUFFIXES`.

    A directory's files are sorted by name (where tiles overlap, the first wins).
    Raises TerrainDataError for a directory holding none.
    """
    if not path.is_dir():
        return (path,)
    try:
        found = tuple(sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in RASTER_SUFFIXES))
    except OSError as exc:
        raise _error(str(path), "directory", f"cannot list it: {exc.strerror or exc}") from None
    if not found:
        raise _error(str(path), "directory", f"holds no raster file ({', '.join(RASTER_SUFFIXES)})")
    return found


@dataclass(frozen=True, slots=True, kw_only=True)
class DemTile:
    """One file of a :class:`DemSource`: its path and where it lies on the common grid.

    ``col0``, ``row0`` are the grid indices (columns east, rows south from the
    common origin) of its north-west cell; ``width``, ``height`` its size in cells.
    """

    path: Path
    col0: int
    row0: int
    width: int
    height: int


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class DemSource:
    """The headers of a DEM's files: one CRS, one grid, no pixel read yet.

    The common grid: cell ``(row, col)`` has its centre at
    ``x = x_origin + (col + 0.5) * dx``, ``y = y_origin - (row + 0.5) * dy`` in the
    CRS's units (``dx``, ``dy`` > 0; rows run south).  ``crs`` is the horizontal
    CRS (pyproj), None when the files declare none; ``vertical_reference`` names
    the heights' datum; ``ellipsoidal`` is True when the heights are above the
    ellipsoid.  ``scale`` converts the band's unit to metres.  ``name`` is used in
    messages: the file, or the first file and the number of tiles.
    """

    name: str
    tiles: tuple[DemTile, ...]
    crs: CRS | None
    declared: bool
    vertical_reference: str
    ellipsoidal: bool
    x_origin: float
    y_origin: float
    dx: float
    dy: float
    nodata: float | None
    scale: float

    @property
    def columns(self) -> tuple[int, int]:
        """``(first, end)`` column indices covered by some tile."""
        return min(t.col0 for t in self.tiles), max(t.col0 + t.width for t in self.tiles)

    @property
    def rows(self) -> tuple[int, int]:
        """``(first, end)`` row indices covered by some tile."""
        return min(t.row0 for t in self.tiles), max(t.row0 + t.height for t in self.tiles)

    def tile_at(self, row: int, col: int) -> DemTile | None:
        """The first tile holding cell ``(row, col)`` of the common grid, or None."""
        for t in self.tiles:
            if t.row0 <= row < t.row0 + t.height and t.col0 <= col < t.col0 + t.width:
                return t
        return None


def _hgt_precheck(path: Path) -> None:
    """What GDAL's SRTMHGT driver needs and cannot say: a tile name and one of the two sizes."""
    base = path.name
    m = _HGT_NAME.fullmatch(base)
    if m is None:
        raise _error(str(path), "name", f"expected a tile name like N36W085.hgt, got {quote_value(base)}")
    lat0 = int(m.group(2)) * (1 if m.group(1).upper() == "N" else -1)
    lon0 = int(m.group(4)) * (1 if m.group(3).upper() == "E" else -1)
    if not -90 <= lat0 <= 89:
        raise _error(str(path), "name", f"latitude {lat0} is not a tile's southern edge (-90..89)")
    if not -180 <= lon0 <= 179:
        raise _error(str(path), "name", f"longitude {lon0} is not a tile's western edge (-180..179)")
    size = path.stat().st_size
    if size not in _HGT_BYTES:
        expected = " or ".join(str(s) for s in sorted(_HGT_BYTES))
        raise _error(str(path), "size", f"expected {expected} bytes, got {size}")


def _asc_precheck(path: Path) -> None:
    """An ESRI ASCII grid held to its format before GDAL reads it (see :func:`gcsplan.demfiles.check_ascii_grid`)."""
    data = read_input_bytes(path, what="ESRI ASCII grid", max_bytes=MAX_ASC_BYTES, error=TerrainDataError)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _error(str(path), "file", f"not UTF-8 text (byte {e.start})") from None
    check_ascii_grid(text, str(path))


def _vertical(crs: CRS, name: str) -> tuple[CRS, str, bool]:
    """``(horizontal CRS, vertical reference, ellipsoidal)`` of a file's CRS."""
    if crs.is_compound:
        horizontal, vertical = crs.sub_crs_list[0], crs.sub_crs_list[1]
        if not vertical.is_vertical:
            raise _error(name, "crs", f"compound CRS {quote_value(crs.name)} has no vertical part")
        return horizontal, vertical.name, False
    if len(crs.axis_info) == 3:
        up = crs.axis_info[2]
        if "ellipsoidal" in up.name.lower():
            return crs.to_2d(), f"ellipsoidal height ({crs.name})", True
    return crs, NOT_DECLARED, False


def _band_scale(unit: str | None, name: str) -> float:
    u = (unit or "").strip().lower()
    if u in _METRES:
        return 1.0
    if u in _FEET:
        return _FEET[u]
    raise _error(name, "band 1", f"unit {quote_value(unit)} is not metres or feet")


def open_dem(paths: tuple[Path, ...], *, crs: CRS | None = None) -> DemSource:
    """Read the headers of the files ``paths`` (one DEM or the tiles of one): no pixel is read.

    ``crs`` is the CRS of files that declare none (None: leave it undeclared);
    a file declaring one keeps its own.  Every tile must have the CRS, cell size
    and no-data value of the first and lie on its grid (within 1e-6 of a cell),
    with north-up, unrotated cells.  Raises TerrainDataError naming the file.
    """
    import rasterio
    from rasterio.errors import RasterioError

    if not paths:
        raise ValueError("open_dem: paths: expected at least one file")
    first: dict | None = None
    tiles = []
    for path in paths:
        name = str(path)
        _check_file(path)
        suffix = path.suffix.lower()
        if suffix == ".hgt":
            _hgt_precheck(path)
        elif suffix == ".asc":
            _asc_precheck(path)
        try:
            with _georeferencing_checked_here(), rasterio.Env(GTIFF_REPORT_COMPD_CS=True), rasterio.open(path) as ds:
                if ds.count < 1:
                    raise _error(name, "bands", "the file holds no raster band")
                t = ds.transform
                if t.is_identity:
                    raise _error(name, "transform", "the file is not georeferenced (it has no geotransform)")
                wkt = ds.crs.to_wkt() if ds.crs is not None else None
                info = {"a": t.a, "b": t.b, "c": t.c, "d": t.d, "e": t.e, "f": t.f, "width": ds.width,
                        "height": ds.height, "nodata": ds.nodata, "unit": ds.units[0] if ds.units else None,
                        "scale": ds.scales[0] if ds.scales else 1.0, "offset": ds.offsets[0] if ds.offsets else 0.0,
                        "driver": ds.driver, "dtype": ds.dtypes[0]}
        except RasterioError as exc:
            raise _error(name, "file", f"GDAL cannot read it: {_gdal_reason(exc)}") from None
        if not all(math.isfinite(info[k]) for k in "abcdef"):
            raise _error(name, "transform", "the grid's georeferencing is not finite")
        if info["b"] != 0.0 or info["d"] != 0.0:
            raise _error(name, "transform", "rotated or sheared grids are not supported")
        if not (info["a"] > 0.0 and info["e"] < 0.0):
            raise _error(name, "transform", f"expected north-up cells (dx > 0, dy < 0), got dx {info['a']!r}, dy {info['e']!r}")
        if info["width"] < 2 or info["height"] < 2:
            raise _error(name, "size", f"expected at least 2 x 2 cells, got {info['width']} x {info['height']}")
        if info["scale"] != 1.0 or info["offset"] != 0.0:
            raise _error(name, "band 1", f"scaled values (scale {info['scale']!r}, offset {info['offset']!r}) are not supported")
        file_crs: CRS | None
        if wkt is not None:
            try:
                file_crs = CRS.from_wkt(wkt)
            except CRSError as exc:
                raise _error(name, "crs", f"pyproj cannot use it: {exc}") from None
        else:
            file_crs = crs
        horizontal, vref, ellipsoidal = (None, NOT_DECLARED, False) if file_crs is None else _vertical(file_crs, name)
        if vref == NOT_DECLARED and info["driver"] in _FORMAT_DATUMS:
            vref = _FORMAT_DATUMS[info["driver"]]
        info.update(crs=horizontal, vref=vref, ellipsoidal=ellipsoidal, scale_m=_band_scale(info["unit"], name),
                    declared=wkt is not None)
        if first is None:
            first = info
            tiles.append(DemTile(path=path, col0=0, row0=0, width=info["width"], height=info["height"]))
            continue
        where = f"not on the grid of {paths[0].name}"
        if (info["crs"] is None) != (first["crs"] is None) or (info["crs"] is not None and info["crs"] != first["crs"]):
            raise _error(name, "crs", f"{_crs_label(info['crs'])} differs from {_crs_label(first['crs'])} of {paths[0].name}")
        if not (math.isclose(info["a"], first["a"], rel_tol=1e-9) and math.isclose(info["e"], first["e"], rel_tol=1e-9)):
            raise _error(name, "cell size", f"{info['a']!r} x {-info['e']!r} differs from {first['a']!r} x {-first['e']!r} of {paths[0].name}")
        if info["nodata"] != first["nodata"] and not (info["nodata"] is not None and first["nodata"] is not None
                                                   and math.isnan(info["nodata"]) and math.isnan(first["nodata"])):
            raise _error(name, "nodata", f"{info['nodata']!r} differs from {first['nodata']!r} of {paths[0].name}")
        if info["declared"] != first["declared"]:
            raise _error(name, "crs", f"{'declares' if info['declared'] else 'declares no'} CRS, unlike {paths[0].name}")
        if (info["vref"], info["scale_m"]) != (first["vref"], first["scale_m"]):
            raise _error(name, "heights", f"{info['vref']} in units x{info['scale_m']:g} m differ from"
                                          f" {first['vref']} x{first['scale_m']:g} m of {paths[0].name}")
        col = (info["c"] - first["c"]) / first["a"]
        row = (info["f"] - first["f"]) / first["e"]
        if abs(col - round(col)) > _ALIGN_TOL or abs(row - round(row)) > _ALIGN_TOL:
            raise _error(name, "transform", f"{where} (offset {col:.6f} x {row:.6f} cells)")
        tiles.append(DemTile(path=path, col0=round(col), row0=round(row), width=info["width"], height=info["height"]))
    assert first is not None
    name = str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} tiles)"
    return DemSource(
        name=name, tiles=tuple(tiles), crs=first["crs"], declared=first["declared"], vertical_reference=first["vref"],
        ellipsoidal=first["ellipsoidal"], x_origin=first["c"], y_origin=first["f"], dx=first["a"], dy=-first["e"],
        nodata=first["nodata"], scale=first["scale_m"],
    )


def _crs_label(crs: CRS | None) -> str:
    if crs is None:
        return "no CRS"
    code = crs.to_epsg()
    return f"EPSG:{code}" if code is not None else quote_value(crs.name)


# --------------------------------------------------------------------------- the window


def is_wgs84_geographic(crs: CRS | None) -> bool:
    """True for WGS84 latitude/longitude in degrees (EPSG:4326 in either axis order)."""
    return crs is not None and crs.is_geographic and crs.equals(_WGS84, ignore_axis_order=True)


def source_window(
    dem: DemSource, frame: LocalFrame, rect_m: tuple[float, float, float, float], unit_m: float = 1.0
) -> tuple[float, float, float, float]:
    """The rectangle ``(x_min, x_max, y_min, y_max)`` of the DEM's CRS that covers ``rect_m``.

    ``rect_m`` is a rectangle of the local frame (metres); its boundary, sampled
    every 1/64 of a side, is carried into the CRS (WGS84 degrees, or pyproj's
    transform into the file's CRS, or frame units when the file has no CRS and
    is read as local: ``unit_m`` metres per unit).
    """
    x0, x1, y0, y1 = rect_m
    s = np.linspace(0.0, 1.0, 65)
    bx = np.concatenate([x0 + (x1 - x0) * s, np.full(65, x1), x1 - (x1 - x0) * s, np.full(65, x0)])
    by = np.concatenate([np.full(65, y0), y0 + (y1 - y0) * s, np.full(65, y1), y1 - (y1 - y0) * s])
    if dem.crs is None:
        u, v = bx / unit_m, by / unit_m
    else:
        lat, lon = frame.enu_to_geodetic(bx, by)
        if is_wgs84_geographic(dem.crs):
            u, v = lon, lat
        else:
            try:
                u, v = Transformer.from_crs(_WGS84, dem.crs, always_xy=True).transform(lon, lat, errcheck=True)
            except ProjError as exc:
                raise _error(dem.name, "crs", f"the planning area does not map into {_crs_label(dem.crs)}: {exc}") from None
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    if not (np.isfinite(u).all() and np.isfinite(v).all()):
        raise _error(dem.name, "crs", f"the planning area does not map into {_crs_label(dem.crs)}")
    return float(u.min()), float(u.max()), float(v.min()), float(v.max())


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SourceGrid:
    """A window of a DEM on its own grid: what :func:`read_window` read.

    ``x`` (nx,) and ``y`` (ny,) are ascending cell-centre coordinates in the CRS's
    units (longitude and latitude degrees, eastings and northings, or frame units
    for ``crs is None``); ``heights_m`` (ny, nx) metres, ``heights_m[j, i]`` at
    ``(x[i], y[j])``, row 0 the southernmost, NaN for voids.  ``cells_read`` is
    the number of cells read from the files, ``filled`` the number of voids
    filled by :func:`fill_voids`.  Arrays are read-only.
    """

    dem: DemSource
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    row0: int
    col0: int
    cells_read: int
    filled: int = 0

    def __post_init__(self) -> None:
        for name in ("x", "y", "heights_m"):
            a = np.array(getattr(self, name), dtype=float, order="C")
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        if self.heights_m.shape != (self.y.size, self.x.size):
            raise ValueError(f"SourceGrid: heights_m: expected shape {(self.y.size, self.x.size)}, got {self.heights_m.shape}")


def read_window(dem: DemSource, window: tuple[float, float, float, float] | None = None) -> SourceGrid:
    """Read the cells of ``dem`` covering ``window`` (CRS units, see :func:`source_window`), or all of it for None.

    The window is widened by :data:`MARGIN_CELLS` cells on each side and clipped to
    the tiles' union; each tile holding some of it is read once, only there.
    Cells no tile holds and no-data cells are NaN.  Raises TerrainDataError when the
    window misses the data altogether or a tile cannot be read.
    """
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.windows import Window

    c_lo, c_hi = dem.columns
    r_lo, r_hi = dem.rows
    if window is not None:
        u0, u1, v0, v1 = window
        # cell centre col k at x_origin + (k + 0.5) dx: cells whose centres bracket [u0, u1];
        # indices clipped near the data first (a tiny cell size makes them overflow to infinity)
        def clip(index: float, lo: int, hi: int) -> float:
            return min(max(index, lo - MARGIN_CELLS - 1.0), hi + MARGIN_CELLS + 1.0)

        c0 = math.floor(clip((u0 - dem.x_origin) / dem.dx - 0.5, c_lo, c_hi)) - MARGIN_CELLS
        c1 = math.ceil(clip((u1 - dem.x_origin) / dem.dx - 0.5, c_lo, c_hi)) + MARGIN_CELLS + 1
        r0 = math.floor(clip((dem.y_origin - v1) / dem.dy - 0.5, r_lo, r_hi)) - MARGIN_CELLS
        r1 = math.ceil(clip((dem.y_origin - v0) / dem.dy - 0.5, r_lo, r_hi)) + MARGIN_CELLS + 1
        c_lo, c_hi, r_lo, r_hi = max(c_lo, c0), min(c_hi, c1), max(r_lo, r0), min(r_hi, r1)
    if c_hi - c_lo < 2 or r_hi - r_lo < 2:
        raise _error(dem.name, "extent", "the planning area lies outside the data")
    if (c_hi - c_lo) * (r_hi - r_lo) > MAX_WINDOW_CELLS:
        where = "the file" if window is None else "the planning window"
        raise _error(dem.name, "size", f"{where} covers {c_hi - c_lo} x {r_hi - r_lo} cells, more than the"
                                       f" {MAX_WINDOW_CELLS:,} gcsplan reads; resample the DEM to coarser cells"
                                       " or plan over a smaller area (route.area, terrain.window_margin_m)")
    heights = np.full((r_hi - r_lo, c_hi - c_lo), np.nan)
    cells = 0
    for tile in dem.tiles:
        tc0, tc1 = max(c_lo, tile.col0), min(c_hi, tile.col0 + tile.width)
        tr0, tr1 = max(r_lo, tile.row0), min(r_hi, tile.row0 + tile.height)
        if tc0 >= tc1 or tr0 >= tr1:
            continue
        region = heights[tr0 - r_lo:tr1 - r_lo, tc0 - c_lo:tc1 - c_lo]
        if not np.isnan(region).any():
            continue  # an earlier tile already holds all of it
        try:
            with _georeferencing_checked_here(), rasterio.open(tile.path) as ds:
                raw = ds.read(1, window=Window(tc0 - tile.col0, tr0 - tile.row0, tc1 - tc0, tr1 - tr0))
        except RasterioError as exc:
            raise _error(str(tile.path), "band 1", f"GDAL cannot read it: {_gdal_reason(exc)}") from None
        cells += raw.size
        values = raw.astype(np.float64)
        void = ~np.isfinite(values)
        if dem.nodata is not None and not math.isnan(dem.nodata):
            void |= raw == np.asarray(dem.nodata).astype(raw.dtype)
        values[void] = np.nan
        if dem.scale != 1.0:
            values *= dem.scale
        empty = np.isnan(region)
        region[empty] = values[empty]
    x = dem.x_origin + (np.arange(c_lo, c_hi, dtype=np.float64) + 0.5) * dem.dx
    y = dem.y_origin - (np.arange(r_lo, r_hi, dtype=np.float64) + 0.5) * dem.dy
    return SourceGrid(dem=dem, x=x, y=y[::-1], heights_m=heights[::-1], row0=r_lo, col0=c_lo, cells_read=cells)


# --------------------------------------------------------------------------- voids


def _geodetic_of(grid: SourceGrid, frame: LocalFrame, unit_m: float, u: float, v: float) -> tuple[float, float]:
    if grid.dem.crs is None:
        lat_a, lon_a = frame.enu_to_geodetic(u * unit_m, v * unit_m)
        return float(lat_a), float(lon_a)
    if is_wgs84_geographic(grid.dem.crs):
        return float(v), float(u)
    try:
        lon, lat = Transformer.from_crs(grid.dem.crs, _WGS84, always_xy=True).transform(u, v)
    except ProjError as exc:
        raise _error(grid.dem.name, "crs", f"pyproj cannot transform {_crs_label(grid.dem.crs)} to WGS84: {exc}") from None
    return float(lat), float(lon)


def _missing_tile_name(lat: float, lon: float) -> str:
    la, lo = math.floor(lat), math.floor(lon)
    return f"{'N' if la >= 0 else 'S'}{abs(la):02d}{'E' if lo >= 0 else 'W'}{abs(lo):03d}.hgt"


def _covers_the_file(grid: SourceGrid) -> bool:
    """True when ``grid`` holds every cell of its DEM (no planning window cut it)."""
    (c_lo, c_hi), (r_lo, r_hi) = grid.dem.columns, grid.dem.rows
    return (grid.col0, grid.row0, grid.x.size, grid.y.size) == (c_lo, r_lo, c_hi - c_lo, r_hi - r_lo)


def _window_label(grid: SourceGrid, frame: LocalFrame | None, unit_m: float) -> str:
    """The rectangle of ``grid``'s cell centres: latitudes and longitudes (degrees), or file units without a CRS and frame."""
    corners = [(float(u), float(v)) for u in (grid.x[0], grid.x[-1]) for v in (grid.y[0], grid.y[-1])]
    if grid.dem.crs is None and frame is None:
        return f"x {grid.x[0]:.6f}..{grid.x[-1]:.6f}, y {grid.y[0]:.6f}..{grid.y[-1]:.6f} in the file's units"
    if frame is None:
        frame = LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0)  # used only without a CRS
    lat, lon = zip(*(_geodetic_of(grid, frame, unit_m, u, v) for u, v in corners), strict=True)
    return f"lat {min(lat):.6f}..{max(lat):.6f}, lon {min(lon):.6f}..{max(lon):.6f}"


def _all_void(grid: SourceGrid, frame: LocalFrame | None, unit_m: float) -> TerrainDataError:
    """The error for a grid without one valid height, naming the file and, if one cut it, the planning window."""
    n = grid.heights_m.size
    name = str(grid.dem.tiles[0].path) if len(grid.dem.tiles) == 1 else grid.dem.name
    if _covers_the_file(grid):
        return _error(name, "band 1", f"no valid heights: all {n} cells are void (no-data)")
    return _error(name, "band 1", f"no valid heights in the planning window ({_window_label(grid, frame, unit_m)}):"
                                  f" all {n} cells read there are void (no-data)")


def check_voids(grid: SourceGrid, frame: LocalFrame, unit_m: float = 1.0) -> None:
    """Refuse a grid with a void (NaN) cell, naming the first one's latitude, longitude and file.

    A cell no tile holds is reported as missing data (naming the SRTM tile that
    would hold it, for ``.hgt`` sets); a no-data cell of a tile as a void; a grid with
    no valid height at all as that, naming the file and the planning window.
    """
    void = np.isnan(grid.heights_m)
    if not void.any():
        return
    if void.all() and all(grid.dem.tile_at(grid.row0 + j, grid.col0 + i) is not None
                          for j in (0, grid.y.size - 1) for i in (0, grid.x.size - 1)):
        raise _all_void(grid, frame, unit_m)
    n = int(np.count_nonzero(void))
    j, i = (int(k) for k in np.argwhere(void)[0])
    lat, lon = _geodetic_of(grid, frame, unit_m, float(grid.x[i]), float(grid.y[j]))
    row = grid.row0 + (grid.y.size - 1 - j)
    tile = grid.dem.tile_at(row, grid.col0 + i)
    where = f"lat {lat:.6f}, lon {lon:.6f}"
    if tile is None:
        first = grid.dem.tiles[0].path
        hint = f" (no {_missing_tile_name(lat, lon)} beside {first.name})" if first.suffix.lower() == ".hgt" else ""
        raise _error(grid.dem.name, "tiles", f"no file holds the data at {where}{hint}, inside the planning area"
                                             f" ({n} cells missing)")
    raise _error(str(tile.path), "band 1", f"void (no-data) cell at {where} inside the planning area ({n} void cells);"
                                           " terrain.fill_voids = true fills them")


def fill_voids(grid: SourceGrid) -> SourceGrid:
    """The grid with its voids filled by GDAL's ``FillNodata`` (inverse-distance weighting, no smoothing).

    Each void cell gets the inverse-distance weighted mean of the valid cells found
    along rays from it, up to :data:`FILL_DISTANCE_CELLS` cells away (GDAL's
    ``GDALFillNodata``).  Raises TerrainDataError when a void is farther than that from data.
    """
    from rasterio.fill import fillnodata

    void = np.isnan(grid.heights_m)
    if not void.any():
        return grid
    if void.all():
        raise _all_void(grid, None, 1.0)
    out = fillnodata(grid.heights_m.astype(np.float64), mask=(~void).astype(np.uint8),
                     max_search_distance=FILL_DISTANCE_CELLS, smoothing_iterations=0)
    filled = np.asarray(out, dtype=np.float64)
    filled[~void] = grid.heights_m[~void]
    if np.isnan(filled).any():
        j, i = (int(k) for k in np.argwhere(np.isnan(filled))[0])
        raise _error(grid.dem.name, "band 1", f"void at ({grid.x[i]:.6f}, {grid.y[j]:.6f}) is more than"
                                              f" {FILL_DISTANCE_CELLS} cells from data: cannot fill it")
    return SourceGrid(dem=grid.dem, x=grid.x, y=grid.y, heights_m=filled, row0=grid.row0, col0=grid.col0,
                      cells_read=grid.cells_read, filled=int(np.count_nonzero(void)))


# --------------------------------------------------------------------------- datums


def to_geoid_heights(grid: SourceGrid) -> SourceGrid:
    """Ellipsoidal heights converted to EGM96 geoid heights (metres AMSL) through pyproj.

    Uses PROJ's best transformation from the file's 3D CRS to its horizontal CRS +
    EGM96 height (EPSG:5773), which needs the geoid grid ``us_nga_egm96_15.tif``
    installed for PROJ (offline: ``projsync --file us_nga_egm96_15.tif``).  Without
    it, raises TerrainDataError naming the grid: a ballpark (zero) correction is never used.
    """
    import warnings

    from pyproj.crs import CompoundCRS
    from pyproj.transformer import TransformerGroup

    dem = grid.dem
    if not dem.ellipsoidal or dem.crs is None:
        return grid
    source_3d = dem.crs.to_3d()
    target = CompoundCRS(f"{dem.crs.name} + EGM96 height", [dem.crs, CRS.from_epsg(5773)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # pyproj warns of the missing grid; we say it below
        group = TransformerGroup(source_3d, target, always_xy=True)
    exact = [tr for tr in group.transformers if "ballpark" not in tr.description.lower()]
    if not exact:
        missing = sorted({g.short_name for op in group.unavailable_operations for g in op.grids if not g.available})
        need = f"PROJ's geoid grid {', '.join(missing)}" if missing else "a geoid model PROJ has"
        raise _error(dem.name, "crs", f"heights are {dem.vertical_reference}; converting them to mean sea level needs"
                                      f" {need}, not installed (projsync --file NAME, or give a file in geoid heights)")
    xx, yy = np.meshgrid(grid.x, grid.y)
    _, _, z = exact[0].transform(xx, yy, grid.heights_m, errcheck=True)
    dem_msl = DemSource(name=dem.name, tiles=dem.tiles, crs=dem.crs, declared=dem.declared,
                        vertical_reference="EGM96 height (converted from ellipsoidal heights)", ellipsoidal=False,
                        x_origin=dem.x_origin, y_origin=dem.y_origin, dx=dem.dx, dy=dem.dy, nodata=dem.nodata,
                        scale=dem.scale)
    return SourceGrid(dem=dem_msl, x=grid.x, y=grid.y, heights_m=np.asarray(z, dtype=float), row0=grid.row0,
                      col0=grid.col0, cells_read=grid.cells_read, filled=grid.filled)


# --------------------------------------------------------------------------- the terrain model


def grid_terrain(grid: SourceGrid, frame: LocalFrame, *, unit_m: float = 1.0,
                 method: Interpolation | str = Interpolation.BILINEAR) -> Terrain:
    """The terrain model of ``grid`` in the local frame ``frame``, interpolated on the file's own grid.

    WGS84 latitude/longitude grids give a GeographicGridTerrain, grids in any other
    CRS a ProjectedGridTerrain, grids without a CRS (frame units, ``unit_m`` metres
    each) a GridTerrain.  Ellipsoidal heights must have been converted first.
    """
    dem = grid.dem
    if dem.ellipsoidal:
        raise _error(dem.name, "crs", f"heights are {dem.vertical_reference}: convert them to mean sea level first")
    if np.isnan(grid.heights_m).all():
        raise _all_void(grid, frame, unit_m)
    name = Path(dem.tiles[0].path).name if len(dem.tiles) == 1 else f"{Path(dem.tiles[0].path).name} +{len(dem.tiles) - 1} tiles"
    try:
        interpolation = Interpolation(method)
    except ValueError:
        raise _error(dem.name, "grid", f"method: expected 'bilinear' or 'triangles', got {method!r}") from None
    heights_m, vref, cells = grid.heights_m, dem.vertical_reference, grid.cells_read
    try:
        if dem.crs is None:
            return GridTerrain(x_m=grid.x * unit_m, y_m=grid.y * unit_m, heights_m=heights_m, method=interpolation,
                               name=name, vertical_reference=vref, cells_read=cells)
        if is_wgs84_geographic(dem.crs):
            return GeographicGridTerrain(lat_deg=grid.y, lon_deg=grid.x, frame=frame, heights_m=heights_m,
                                         method=interpolation, name=name, vertical_reference=vref, cells_read=cells)
        return ProjectedGridTerrain(x_src=grid.x, y_src=grid.y, crs=dem.crs, frame=frame, heights_m=heights_m,
                                    method=interpolation, name=name, vertical_reference=vref, cells_read=cells)
    except ValueError as exc:
        # the terrain class's name ("GridTerrain: ") means nothing to the user
        raise _error(dem.name, "grid", re.sub(r"^[A-Za-z]+Terrain: ", "", str(exc))) from None
    except ProjError as exc:
        raise _error(dem.name, "crs", f"pyproj cannot transform between WGS84 and {_crs_label(dem.crs)}: {exc}") from None

