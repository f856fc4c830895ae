"""Tests of the terrain file readers: SRTM .hgt and ESRI .asc through GDAL (gcsplan.rasters), CSV points (gcsplan.demfiles).

Synthetic files encode position in their heights (a plane with different east and
north slopes, plus single marked samples), so a flipped or transposed grid fails.
The .hgt and .asc files are the ones the hand-written readers were tested with;
GDAL now reads them and must give the same heights, exactly.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from gcsplan.demfiles import (
    HeightsKind,
    ScatteredHeights,
    check_ascii_grid,
    parse_height_csv,
    read_height_csv,
)
from gcsplan.errors import InputError, OutOfTerrainError, TerrainDataError
from gcsplan.geo import LocalFrame
from gcsplan.rasters import SourceGrid, grid_terrain, open_dem, read_window
from gcsplan.terrain import DelaunayTerrain, GeographicGridTerrain, GridTerrain

METHODS = ("bilinear", "triangles")


def read_grid(path, *, local: bool = False) -> SourceGrid:
    """Every cell of one file through GDAL; ``local``: a file without a CRS is in frame units, else degrees."""
    from pyproj import CRS

    return read_window(open_dem((Path(path),), crs=None if local else CRS.from_epsg(4326)))


# --------------------------------------------------------------------------- SRTM .hgt

N3 = 1201  # samples per side of a 3 arc-second tile
LAT0, LON0 = 36, -85  # south-west corner of N36W085


def hgt_plane_raw(n: int) -> np.ndarray:
    """File-order samples (row 0 north, column 0 west): 5000 + 3 col - 2 row metres, (n, n) int16."""
    r, c = np.mgrid[0:n, 0:n]
    return (5000 + 3 * c - 2 * r).astype(np.int16)


def hgt_plane_h(lat_deg, lon_deg, n: int = N3, lat0: float = LAT0, lon0: float = LON0):
    """The height of :func:`hgt_plane_raw` at a latitude/longitude (metres, a plane in degrees)."""
    col = (np.asarray(lon_deg) - lon0) * (n - 1)
    row = (lat0 + 1 - np.asarray(lat_deg)) * (n - 1)
    return 5000.0 + 3.0 * col - 2.0 * row


def hgt_bytes(raw: np.ndarray) -> bytes:
    return raw.astype(">i2").tobytes()


def write_hgt(directory: Path, name: str, raw: np.ndarray) -> Path:
    path = directory / name
    path.write_bytes(hgt_bytes(raw))
    return path


@pytest.fixture(scope="module")
def plane_tile(tmp_path_factory):
    return write_hgt(tmp_path_factory.mktemp("srtm"), "N36W085.hgt", hgt_plane_raw(N3))


def test_hgt_axes_and_corners_are_south_first(plane_tile):
    g = read_grid(plane_tile)
    assert g.dem.name == str(plane_tile) and g.dem.vertical_reference == "EGM96 height (SRTM)"
    assert g.heights_m.shape == (N3, N3) and g.heights_m.dtype == np.float64 and g.cells_read == N3 * N3
    # GDAL's cell centres are the tile's grid lines, to rounding
    np.testing.assert_allclose(g.y, LAT0 + np.arange(N3) / 1200, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.x, LON0 + np.arange(N3) / 1200, rtol=0, atol=1e-12)
    # file row 0 is the north edge: 5000 + 3 col at the north edge, 2600 + 3 col at the south
    assert g.heights_m[0, 0] == 2600.0  # south-west
    assert g.heights_m[0, -1] == 6200.0  # south-east
    assert g.heights_m[-1, 0] == 5000.0  # north-west
    assert g.heights_m[-1, -1] == 8600.0  # north-east
    lat, lon = np.meshgrid(LAT0 + np.arange(N3) / 1200, LON0 + np.arange(N3) / 1200, indexing="ij")
    np.testing.assert_allclose(g.heights_m, hgt_plane_h(lat, lon), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(g.heights_m, hgt_plane_raw(N3)[::-1])  # exactly the file's integers


def test_hgt_arrays_are_read_only(plane_tile):
    g = read_grid(plane_tile)
    for a in (g.x, g.y, g.heights_m):
        assert not a.flags.writeable


def test_hgt_marked_sample_lands_at_its_latitude_and_longitude(tmp_path):
    raw = hgt_plane_raw(N3)
    raw[1, 2] = 1234  # one row south of the north edge, two columns east of the west edge
    raw[-1, -3] = -77  # the south edge, three columns from the east edge
    g = read_grid(write_hgt(tmp_path, "N36W085.hgt", raw))
    assert g.heights_m[N3 - 2, 2] == 1234.0
    assert g.heights_m[0, N3 - 3] == -77.0
    t = GeographicGridTerrain(lat_deg=g.y, lon_deg=g.x, heights_m=g.heights_m,
                              frame=LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.5))
    h = t.height_at_geodetic([37.0 - 1 / 1200, 36.0], [-85.0 + 2 / 1200, -84.0 - 2 / 1200])
    np.testing.assert_allclose(h, [1234.0, -77.0], rtol=0, atol=1e-6)  # degrees -> index rounding only


@pytest.mark.parametrize("method", METHODS)
def test_hgt_terrain_matches_the_plane_through_the_local_frame(plane_tile, method):
    frame = LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.5)
    t = grid_terrain(read_grid(plane_tile), frame, method=method)
    assert isinstance(t, GeographicGridTerrain)
    rng = np.random.default_rng(7)
    lat = np.concatenate(([36.5, 36.001, 36.999, 36.999], rng.uniform(36.0005, 36.9995, 200)))
    lon = np.concatenate(([-84.5, -84.999, -84.001, -84.999], rng.uniform(-84.9995, -84.0005, 200)))
    x, y = frame.geodetic_to_enu(lat, lon)
    # the origin is the tile's centre: 5000 + 3 * 600 - 2 * 600
    assert float(t.height_m([0.0, 0.0])) == pytest.approx(5600.0, abs=1e-6)
    np.testing.assert_allclose(t.height_m(np.vstack((x, y))), hgt_plane_h(lat, lon), rtol=0, atol=1e-4)
    # a point north of the tile is outside even though it projects fine
    xn, yn = frame.geodetic_to_enu(37.001, -84.5)
    assert not t.contains([float(xn), float(yn)])
    assert t.describe().endswith(f", {N3 * N3} cells read, heights: EGM96 height (SRTM)")


def test_hgt_one_arc_second_tile_and_southern_eastern_name(tmp_path):
    n = 3601
    raw = np.zeros((n, n), dtype=np.int16)
    raw[0, 0] = 11  # north-west corner
    raw[n - 1, 1] = 22  # south edge, one step east
    (tmp_path / "tiles").mkdir()
    g = read_grid(write_hgt(tmp_path / "tiles", "s12e045.HGT", raw))
    assert g.heights_m.shape == (n, n)
    assert (g.y[0], g.y[-1], g.x[0], g.x[-1]) == pytest.approx((-12.0, -11.0, 45.0, 46.0), abs=1e-12)
    assert g.y[1] - g.y[0] == pytest.approx(1 / 3600, rel=1e-9)
    assert g.heights_m[n - 1, 0] == 11.0
    assert g.heights_m[0, 1] == 22.0
    assert np.count_nonzero(g.heights_m) == 2


def test_hgt_extreme_tiles_are_accepted(tmp_path):
    small = np.zeros((N3, N3), dtype=np.int16)
    g = read_grid(write_hgt(tmp_path, "S90W180.hgt", small))
    assert (g.y[0], g.y[-1], g.x[0], g.x[-1]) == pytest.approx((-90.0, -89.0, -180.0, -179.0), abs=1e-12)
    g = read_grid(write_hgt(tmp_path, "N89E179.hgt", small))
    assert (g.y[0], g.y[-1], g.x[0], g.x[-1]) == pytest.approx((89.0, 90.0, 179.0, 180.0), abs=1e-12)


def test_hgt_voids_become_nan_and_terrain_refuses_them(tmp_path):
    raw = hgt_plane_raw(N3)
    raw[0, 0] = -32768  # north-west corner
    raw[600, 600] = -32768  # the centre
    g = read_grid(write_hgt(tmp_path, "N36W085.hgt", raw))
    nan = np.isnan(g.heights_m)
    assert np.count_nonzero(nan) == 2
    assert nan[N3 - 1, 0] and nan[600, 600]
    assert g.heights_m[N3 - 1, 1] == 5003.0  # its east neighbour is untouched
    frame = LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.5)
    t = GeographicGridTerrain(lat_deg=g.y, lon_deg=g.x, heights_m=g.heights_m, frame=frame)
    x, y = frame.geodetic_to_enu(np.array([36.5 + 0.2 / 1200, 36.5 + 5 / 1200]), np.array([-84.5, -84.5]))
    np.testing.assert_array_equal(t.contains(np.vstack((x, y))), [False, True])
    with pytest.raises(OutOfTerrainError, match=r"touches a void \(no-data\) sample of the terrain data \(1 of 2 points\)$"):
        t.height_m(np.vstack((x, y)))


@pytest.mark.parametrize(
    "name, message",
    [
        ("N36W85.hgt", "N36W85.hgt: name: expected a tile name like N36W085.hgt, got 'N36W85.hgt'"),
        ("X36W085.hgt", "X36W085.hgt: name: expected a tile name like N36W085.hgt, got 'X36W085.hgt'"),
        ("N90E000.hgt", "N90E000.hgt: name: latitude 90 is not a tile's southern edge (-90..89)"),
        ("S00E180.hgt", "S00E180.hgt: name: longitude 180 is not a tile's western edge (-180..179)"),
        ("N00W181.hgt", "N00W181.hgt: name: longitude -181 is not a tile's western edge (-180..179)"),
    ],
)
def test_hgt_bad_name_is_refused_before_the_size(tmp_path, name, message):
    # GDAL's SRTMHGT driver takes the tile's corner from its name; without one it would not open the file
    path = tmp_path / name
    path.write_bytes(b"\x00" * 10)
    with pytest.raises(TerrainDataError) as info:
        read_grid(path)
    assert str(info.value) == f"{tmp_path}/{message}"


@pytest.mark.parametrize("size", [0, 100, 2 * N3 * N3 - 2, 2 * N3 * N3 + 1, 2 * 1200 * 1200, N3 * N3])
def test_hgt_wrong_size_is_refused(tmp_path, size):
    path = tmp_path / "N36W085.hgt"
    path.write_bytes(b"\x00" * size)
    with pytest.raises(TerrainDataError) as info:
        read_grid(path)
    assert str(info.value) == f"{path}: size: expected 2884802 or 25934402 bytes, got {size}"
    assert isinstance(info.value, ValueError) and isinstance(info.value, InputError)


def test_missing_file_is_reported(tmp_path):
    path = tmp_path / "N10E010.hgt"
    with pytest.raises(TerrainDataError) as info:
        read_grid(path)
    assert str(info.value) == f"{path}: file: no such file"
    with pytest.raises(TerrainDataError) as info:
        read_height_csv(path)
    assert str(info.value) == f"{path}: no such CSV file"


# --------------------------------------------------------------------------- ESRI ASCII grid


def asc_text(header: str, rows: list[list[float]]) -> str:
    return header + "".join(" ".join(f"{v:g}" for v in row) + "\n" for row in rows)


def write_asc(tmp_path: Path, text: str, name: str = "dem.asc") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", newline="")
    return path


# file order: the first row is the north; the value 100 * (file row) + column tells where it came from
ASC_ROWS = [[100 * r + c for c in range(4)] for r in range(3)]
PLANAR_HEADER = "ncols 4\nnrows 3\nxllcorner 100\nyllcorner 200\ncellsize 10\n"


def test_asc_planar_corner_header_and_north_first_rows(tmp_path):
    g = read_grid(write_asc(tmp_path, asc_text(PLANAR_HEADER, ASC_ROWS)), local=True)
    assert g.dem.crs is None and not g.dem.declared
    np.testing.assert_array_equal(g.x, [105.0, 115.0, 125.0, 135.0])
    np.testing.assert_array_equal(g.y, [205.0, 215.0, 225.0])
    # row 0 of the result is the LAST row of the file
    np.testing.assert_array_equal(g.heights_m, [[200, 201, 202, 203], [100, 101, 102, 103], [0, 1, 2, 3]])
    for a in (g.x, g.y, g.heights_m):
        assert not a.flags.writeable


def test_asc_planar_feeds_grid_terrain_at_the_right_points(tmp_path):
    g = read_grid(write_asc(tmp_path, asc_text(PLANAR_HEADER, ASC_ROWS)), local=True)
    t = grid_terrain(g, LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0))
    assert isinstance(t, GridTerrain)
    # north-west cell centre is the first value of the file, south-east the last
    np.testing.assert_array_equal(t.height_m([[105.0, 135.0, 115.0], [225.0, 205.0, 215.0]]), [0.0, 203.0, 101.0])
    # the centre of a cell is the mean of its corners, file rows 0 and 1, columns 0 and 1
    assert float(t.height_m([110.0, 220.0])) == pytest.approx((0 + 1 + 100 + 101) / 4)
    assert t.extent_m == (105.0, 135.0, 205.0, 225.0)
    # frame units of 1000 m: the same file at kilometre spacing
    tk = grid_terrain(g, LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0), unit_m=1000.0)
    assert tk.extent_m == (105000.0, 135000.0, 205000.0, 225000.0)


def test_asc_center_keys(tmp_path):
    header = "NCOLS 4\nNROWS 3\nXLLCENTER 100\nYLLCENTER 200\nCellSize 10\n"
    g = read_grid(write_asc(tmp_path, asc_text(header, ASC_ROWS)), local=True)
    np.testing.assert_array_equal(g.x, [100.0, 110.0, 120.0, 130.0])
    np.testing.assert_array_equal(g.y, [200.0, 210.0, 220.0])


@pytest.mark.parametrize("header, message", [
    ("NCOLS 4\nNROWS 3\nXLLCENTER 100\nyllcorner 200\nCellSize 10\n",
     "dem.asc:4: yllcorner: mixed with xllcenter (line 3); give both corners or both centres"),
    ("ncols 4\nnrows 3\nyllcenter 200\nxllcorner 100\ncellsize 10\n",
     "dem.asc:4: xllcorner: mixed with yllcenter (line 3); give both corners or both centres"),
])
def test_asc_center_keys_mixed_with_corner_keys_are_refused(tmp_path, header, message):
    # the hand-written reader took them; GDAL puts such a grid at (0, 0) without a word
    with pytest.raises(TerrainDataError) as info:
        read_grid(write_asc(tmp_path, asc_text(header, ASC_ROWS)), local=True)
    assert str(info.value) == f"{tmp_path}/{message}"


def test_asc_nodata_becomes_nan_only_with_the_header_key(tmp_path):
    rows = [[1, -9999, 3], [4, 5, -9999.0]]
    header = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n"
    g = read_grid(write_asc(tmp_path, asc_text(header + "NODATA_value -9999\n", rows)), local=True)
    np.testing.assert_array_equal(np.isnan(g.heights_m), [[False, False, True], [False, True, False]])
    np.testing.assert_array_equal(g.heights_m[~np.isnan(g.heights_m)], [4.0, 5.0, 1.0, 3.0])
    g = read_grid(write_asc(tmp_path, asc_text(header, rows), "b.asc"), local=True)
    np.testing.assert_array_equal(g.heights_m, [[4, 5, -9999], [1, -9999, 3]])


def test_asc_blank_lines_and_crlf_are_accepted(tmp_path):
    text = "ncols 2\r\n\r\nnrows 2\r\nxllcenter 0\r\nyllcenter 0\r\ncellsize 5\r\n\r\n1 2\r\n\r\n3 4\r\n\r\n"
    g = read_grid(write_asc(tmp_path, text), local=True)
    np.testing.assert_array_equal(g.heights_m, [[3.0, 4.0], [1.0, 2.0]])
    np.testing.assert_array_equal(g.y, [0.0, 5.0])
    # GDAL does not recognise a file whose first line is blank (the hand-written reader skipped it)
    with pytest.raises(TerrainDataError) as info:
        read_grid(write_asc(tmp_path, "\r\n" + text, "b.asc"), local=True)
    assert str(info.value) == f"{tmp_path}/b.asc:1: header: must start on the first line (GDAL does not recognise the file)"


@pytest.mark.parametrize("method", METHODS)
def test_asc_geographic_feeds_a_geographic_terrain(tmp_path, method):
    # 0.01 degree cells over a 0.2 x 0.1 degree area; h = 1000 + 2000 lon_offset - 5000 lat_offset (a plane)
    ncols, nrows, cs = 21, 11, 0.01
    lon = 8.0 + cs * np.arange(ncols)
    lat = 46.0 + cs * np.arange(nrows)
    h = 1000.0 + 2000.0 * (lon[None, :] - 8.0) - 5000.0 * (lat[:, None] - 46.0)
    header = f"ncols {ncols}\nnrows {nrows}\nxllcenter 8.0\nyllcenter 46.0\ncellsize {cs}\nnodata_value -9999\n"
    path = tmp_path / "alps.asc"
    path.write_text(header + "".join(" ".join(f"{v:.17g}" for v in row) + "\n" for row in h[::-1]), encoding="utf-8")
    g = read_grid(path)
    assert g.dem.name == str(path) and g.dem.vertical_reference == "not declared (taken as mean sea level)"
    np.testing.assert_allclose(g.x, lon, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.y, lat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.heights_m, h, rtol=0, atol=1e-9)
    assert g.heights_m[0, 0] == pytest.approx(1000.0) and g.heights_m[-1, 0] == pytest.approx(500.0)
    frame = LocalFrame(origin_lat_deg=46.05, origin_lon_deg=8.1)
    t = grid_terrain(g, frame, method=method)
    assert isinstance(t, GeographicGridTerrain)
    qlat = np.array([46.05, 46.01, 46.09, 46.033])
    qlon = np.array([8.1, 8.01, 8.19, 8.147])
    x, y = frame.geodetic_to_enu(qlat, qlon)
    expected = 1000.0 + 2000.0 * (qlon - 8.0) - 5000.0 * (qlat - 46.0)
    np.testing.assert_allclose(t.height_m(np.vstack((x, y))), expected, rtol=0, atol=1e-5)


def test_asc_geographic_out_of_range_is_refused(tmp_path):
    rows = [[1, 2], [3, 4]]
    frame = LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0)
    path = write_asc(tmp_path, asc_text("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 89\ncellsize 1\n", rows), "g.asc")
    with pytest.raises(TerrainDataError) as info:
        grid_terrain(read_grid(path), frame)
    assert str(info.value) == f"{path}: grid: lat_deg: must be within [-90, 90], got [89.5, 90.5]"
    path = write_asc(tmp_path, asc_text("ncols 2\nnrows 2\nxllcenter -181\nyllcenter 0\ncellsize 1\n", rows), "h.asc")
    with pytest.raises(TerrainDataError) as info:
        grid_terrain(read_grid(path), frame)
    assert str(info.value) == f"{path}: grid: lon_deg: must be within [-180, 180], got [-181.0, -180.0]"
    # the same numbers are fine as local metres
    g = read_grid(path, local=True)
    np.testing.assert_array_equal(g.x, [-181.0, -180.0])


GOOD_HEADER = ["ncols 3", "nrows 2", "xllcorner 0", "yllcorner 0", "cellsize 1"]


@pytest.mark.parametrize(
    "lines, message",
    [
        (["ncols 3", "nrows 2", "foo 1", "xllcorner 0", "yllcorner 0", "cellsize 1"], "dem.asc:3: foo: unknown header key"),
        (GOOD_HEADER + ["NCOLS 3"], "dem.asc:6: NCOLS: duplicate header key (line 1)"),
        (["ncols 3", "nrows 2 3"] + GOOD_HEADER[2:], "dem.asc:2: nrows: expected one value, got 2"),
        (["ncols"] + GOOD_HEADER[1:], "dem.asc:1: ncols: expected one value, got 0"),
        (GOOD_HEADER[:4] + ["cellsize ten"], "dem.asc:5: cellsize: not a number: 'ten'"),
        (GOOD_HEADER[:4] + ["cellsize inf"], "dem.asc:5: cellsize: must be finite, got 'inf'"),
        (GOOD_HEADER + ["xllcenter 0"], "dem.asc:6: xllcenter: conflicts with xllcorner (line 3)"),
        (["yllcenter 0"] + GOOD_HEADER, "dem.asc:1: yllcenter: conflicts with yllcorner (line 5)"),
        (GOOD_HEADER[:4], "dem.asc: header: missing cellsize"),
        (GOOD_HEADER[1:], "dem.asc: header: missing ncols"),
        (GOOD_HEADER[:3] + GOOD_HEADER[4:], "dem.asc: header: missing yllcorner or yllcenter"),
        (["ncols 2.5"] + GOOD_HEADER[1:], "dem.asc:1: ncols: expected an integer >= 2, got 2.5"),
        (GOOD_HEADER[:1] + ["nrows 1"] + GOOD_HEADER[2:], "dem.asc:2: nrows: expected an integer >= 2, got 1.0"),
        (GOOD_HEADER[:4] + ["cellsize 0"], "dem.asc:5: cellsize: must be > 0, got 0.0"),
        (GOOD_HEADER[:4] + ["cellsize -2"], "dem.asc:5: cellsize: must be > 0, got -2.0"),
    ],
)
def test_asc_bad_header_messages(tmp_path, lines, message):
    # GDAL's AAIGrid driver reads most of these without a word (zeros, shifted rows): the check refuses them
    text = "\n".join(lines) + "\n1 2 3\n4 5 6\n"
    with pytest.raises(TerrainDataError) as info:
        check_ascii_grid(text, "dem.asc")
    assert str(info.value) == message
    with pytest.raises(TerrainDataError) as info:
        read_grid(write_asc(tmp_path, text))
    assert str(info.value) == f"{tmp_path}/{message}"


@pytest.mark.parametrize(
    "data, message",
    [
        (["1 2 3", "4 5"], "dem.asc:7: row 2: expected 3 values, got 2"),
        (["1 2 3 4", "4 5 6"], "dem.asc:6: row 1: expected 3 values, got 4"),
        (["1 2 3", "", "4 5 6", "7 8 9"], "dem.asc:9: rows: expected 2 rows, got more"),
        (["1 2 3"], "dem.asc:6: rows: expected 2 rows, got 1"),
        ([], "dem.asc:5: rows: expected 2 rows, got 0"),
        (["1 2 3", "4 x 6"], "dem.asc:7: row 2, column 2: not a number: 'x'"),
        (["1 2 3", "", "4 5 -inf"], "dem.asc:8: row 2, column 3: must be finite, got -inf"),
    ],
)
def test_asc_bad_data_messages(tmp_path, data, message):
    text = "\n".join(GOOD_HEADER + data) + "\n"
    with pytest.raises(TerrainDataError) as info:
        check_ascii_grid(text, "dem.asc")
    assert str(info.value) == message
    with pytest.raises(TerrainDataError) as info:
        read_grid(write_asc(tmp_path, text))
    assert str(info.value) == f"{tmp_path}/{message}"


def test_asc_not_utf8_names_the_file(tmp_path):
    path = tmp_path / "dem.asc"
    path.write_bytes(b"ncols 3\n\xff\n")
    with pytest.raises(TerrainDataError) as info:
        read_grid(path)
    assert str(info.value) == f"{path}: file: not UTF-8 text (byte 8)"


@pytest.mark.parametrize("header, message", [
    ("ncols 100000\nnrows 100000\n", "dem.asc:6: row 1: expected 100000 values, got 2"),
    ("ncols 1e20\nnrows 2\n", "dem.asc:6: row 1: expected 100000000000000000000 values, got 2"),
])
def test_asc_huge_header_counts_fail_on_the_data_not_on_memory(header, message):
    text = header + "xllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n"
    with pytest.raises(TerrainDataError) as info:
        check_ascii_grid(text, "dem.asc")
    assert str(info.value) == message


def test_asc_literal_nan_is_an_error_not_a_void():
    text = "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n1 nan\n3 4\n"
    with pytest.raises(TerrainDataError) as info:
        check_ascii_grid(text, "dem.asc")
    assert str(info.value) == "dem.asc:7: row 1, column 2: must be finite, got nan"


# --------------------------------------------------------------------------- CSV points


def test_csv_xy_parses_in_file_order():
    s = parse_height_csv("x,y,h\n0,0,10\n100,0,20.5\n0,50,-3\n", "pts.csv")
    assert isinstance(s, ScatteredHeights) and s.kind is HeightsKind.XY and s.source == "pts.csv"
    np.testing.assert_array_equal(s.a, [0.0, 100.0, 0.0])
    np.testing.assert_array_equal(s.b, [0.0, 0.0, 50.0])
    np.testing.assert_array_equal(s.heights_m, [10.0, 20.5, -3.0])
    for a in (s.a, s.b, s.heights_m):
        assert not a.flags.writeable


def test_csv_columns_in_any_order_with_spaces_case_bom_and_blank_lines():
    text = "\ufeff\n  H , Y,x \n\n 7 , 2 , 1\n8,3,  4\n\n9 ,5,6\n"
    s = parse_height_csv(text, "pts.csv")
    assert s.kind is HeightsKind.XY
    np.testing.assert_array_equal(s.a, [1.0, 4.0, 6.0])  # x
    np.testing.assert_array_equal(s.b, [2.0, 3.0, 5.0])  # y
    np.testing.assert_array_equal(s.heights_m, [7.0, 8.0, 9.0])


def test_csv_latlon_puts_latitude_first(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text("lon,h,lat\n-84.5,300,36.5\n-84.4,310,36.5\n-84.5,320,36.6\n", encoding="utf-8")
    s = read_height_csv(path)
    assert s.kind is HeightsKind.LATLON and s.kind == "latlon" and s.source == str(path)
    np.testing.assert_array_equal(s.a, [36.5, 36.5, 36.6])  # lat
    np.testing.assert_array_equal(s.b, [-84.5, -84.4, -84.5])  # lon
    np.testing.assert_array_equal(s.heights_m, [300.0, 310.0, 320.0])


def test_csv_feeds_delaunay_terrain():
    # a plane h = 100 + 0.5 x - 0.25 y on a 3 x 3 lattice of points, rows shuffled
    pts = [(x, y, 100 + 0.5 * x - 0.25 * y) for y in (0, 40, 80) for x in (0, 60, 120)]
    order = [4, 0, 8, 2, 6, 1, 3, 5, 7]
    text = "x,y,h\n" + "".join(f"{pts[i][0]},{pts[i][1]},{pts[i][2]}\n" for i in order)
    s = parse_height_csv(text, "pts.csv")
    t = DelaunayTerrain(xy_m=np.vstack((s.a, s.b)), heights_m=s.heights_m)
    q = np.array([[10.0, 110.0, 60.0], [70.0, 5.0, 40.0]])
    np.testing.assert_allclose(t.height_m(q), 100 + 0.5 * q[0] - 0.25 * q[1], rtol=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "pts.csv:1: header: missing (no rows)"),
        ("x,y,z\n0,0,1\n", "pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x,y,z'"),
        ("\n\nX, Y ,H,Q\n", "pts.csv:3: header: expected columns x,y,h or lat,lon,h, got 'x,y,h,q'"),
        ("x,y\n", "pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x,y'"),
        ("x,lat,h\n", "pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x,lat,h'"),
        ("x,x,h\n", "pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x,x,h'"),
        ("x;y;h\n", "pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x;y;h'"),
        ("x,y,h\n0,0,1\n\n1,2\n", "pts.csv:4: row: expected 3 fields, got 2"),
        ("x,y,h\n0,0,1\n1,2,3,4\n", "pts.csv:3: row: expected 3 fields, got 4"),
        ("x,y,h\n0,0,1\n1,0,abc\n", "pts.csv:3: h: not a number: 'abc'"),
        ("h,y,x\n1,0, \n", "pts.csv:2: x: not a number: ''"),
        ("x,y,h\n0,nan,1\n", "pts.csv:2: y: must be finite, got 'nan'"),
        ("x,y,h\n0,0,-inf\n", "pts.csv:2: h: must be finite, got '-inf'"),
        ("lat,lon,h\n36,-84,1\n91,-84,1\n", "pts.csv:3: lat: must be within [-90, 90], got 91.0"),
        ("lat,lon,h\n36,-180.5,1\n", "pts.csv:2: lon: must be within [-180, 180], got -180.5"),
        ("x,y,h\n0,0,1\n\n1,0,2\n", "pts.csv: points: expected at least 3, got 2"),
        ("x,y,h\n", "pts.csv: points: expected at least 3, got 0"),
        ("x,y,h\n0,0,1\n1,0,2\n0,1,3\n\n1.0,0.0,9\n", "pts.csv:6: x,y: duplicate of the point on line 3"),
        ("lat,lon,h\n1,1,1\n2,1,1\n1,2,1\n2,1,5\n1,1,7\n",
         "pts.csv:5: lat,lon: duplicate of the point on line 3"),
        ("x,y,h\n0,0,1\n1,1,2\n2,2,3\n5,5,0\n", "pts.csv: points: all 4 points are collinear"),
    ],
)
def test_csv_bad_input_messages(text, message):
    with pytest.raises(TerrainDataError) as info:
        parse_height_csv(text, "pts.csv")
    assert str(info.value) == message


# --------------------------------------------------------------------------- the result types


def test_scattered_heights_refuse_an_unknown_kind():
    message = "ScatteredHeights: kind: expected 'xy' or 'latlon', got 'utm'"
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        ScatteredHeights(a=[0.0], b=[0.0], heights_m=[0.0], kind="utm")


def test_csv_row_of_empty_fields_is_an_error_not_a_blank_line():
    with pytest.raises(TerrainDataError) as info:
        parse_height_csv("x,y,h\n0,0,1\n , , \n1,0,2\n0,1,3\n", "pts.csv")
    assert str(info.value) == "pts.csv:3: x: not a number: ''"
