"""Bad input to the file readers: one line naming the input file and the line or key, never a traceback.

Mission files (``.waypoints``, ``.plan``) and terrain files (CSV points, ESRI ASCII grids,
GDAL rasters): numbers that overflow to infinity, non-JSON constants, text with a byte-order
mark and CRLF line ends, binary garbage, over-long values echoed into a message (cut by
:func:`gcsplan.inputfiles.quote_value`), directories and devices given as files, a file
larger than any real one, an all-void DEM.  Every message is asserted whole.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from gcsplan.errors import MissionFormatError
from gcsplan.mission.formats import qgc_plan, read_mission, waypoints, write_mission

from mission_samples import small_mission

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
WAYPOINTS = waypoints.dumps(small_mission())
PLAN = (GOLDEN_DIR / "small.plan").read_text()


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and "\r" not in text
    return text


# --------------------------------------------------------------------------- .waypoints


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("36.6000000000", "1e400", "m.waypoints:5: lat_deg: '1e400' is out of the range of a float (it would read as infinity)"),
        ("\t75.125\t", "\t-1E+999\t", "m.waypoints:5: z_m: '-1E+999' is out of the range of a float (it would read as infinity)"),
        ("3\t0\t10\t16", "\u0663\t0\t10\t16", "m.waypoints:5: seq: expected an integer, got '\u0663'"),
        ("3\t0\t10\t16", "3\t0\t1_0\t16", "m.waypoints:5: frame: expected an integer, got '1_0'"),
        ("3\t0\t10\t16", "3\t0\t10\t" + "9" * 21, "m.waypoints:5: command: expected an integer, got '999999999999999999999'"),
        ("\t75.125\t", "\t" + "7" * 100 + "x\t",
         f"m.waypoints:5: z_m: expected a number, got '{'7' * 56}... (101 characters)"),
    ],
    ids=["lat-overflow", "alt-overflow", "arabic-digit", "underscore", "21-digits", "long-token"],
)
def test_waypoints_numbers_are_ascii_and_finite_unless_written_nan_or_inf(old, new, message):
    assert old in WAYPOINTS
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(WAYPOINTS.replace(old, new, 1), "m.waypoints")
    assert one_line(info.value) == message


def test_waypoints_long_header_is_cut():
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads("QGC " + "W" * 10_000 + "\n", "m.waypoints")
    assert one_line(info.value) == f"m.waypoints:1: header: expected 'QGC WPL 110', got 'QGC {'W' * 52}... (10004 characters)"


def test_waypoints_bom_and_crlf_read_the_same_mission():
    for text in ("\ufeff" + WAYPOINTS, WAYPOINTS.replace("\n", "\r\n"), "\ufeff" + WAYPOINTS.replace("\n", "\r")):
        assert waypoints.dumps(waypoints.loads(text)) == WAYPOINTS


def test_waypoints_line_numbers_count_only_real_line_breaks():
    # U+2028 and a form feed are line breaks to str.splitlines, not to an editor
    text = WAYPOINTS.replace("\t412.25\t1\n", "\t412.25\t1\u2028\n").replace("36.6000000000", "36,6")
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(text, "m.waypoints")
    assert one_line(info.value) == "m.waypoints:5: lat_deg: expected a number, got '36,6'"


def test_waypoints_inf_and_nan_are_kept_for_validation_but_refused_when_writing_is_asked():
    text = WAYPOINTS.replace("\t75.125\t", "\tinf\t").replace("36.6000000000", "nan")
    mission = waypoints.loads(text, "m.waypoints")
    assert math.isinf(mission.items[3].z_m) and math.isnan(mission.items[3].lat_deg)
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(text, "m.waypoints", writable=True)
    assert one_line(info.value) == "m.waypoints:5: z_m: must be finite or NaN, got inf"


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("36.6000000000", "91.5", "m.waypoints:5: lat_deg: must be within [-90, 90] degrees, got 91.5"),
        ("3\t0\t10\t16", "4\t0\t10\t16", "m.waypoints:5: seq: expected 3 (items must be in seq order), got 4"),
        ("3\t0\t10\t16", "3\t0\t1\t16", "m.waypoints:5: frame: a position command needs MAV_FRAME 0, 3 or 10 (or 5, 6, 11), got 1"),
        ("\t-84.2400001000\t75.125\t1", "\t-84.2400001000\t75.125\t7", "m.waypoints:5: autocontinue: must be 0 or 1, got 7"),
    ],
    ids=["lat", "seq", "frame", "autocontinue"],
)
def test_waypoints_read_for_writing_names_the_input_line(old, new, message):
    text = WAYPOINTS.replace(old, new, 1)
    waypoints.loads(text, "m.waypoints")  # kept for validation
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(text, "m.waypoints", writable=True)
    assert one_line(info.value) == message


def test_blank_lines_do_not_shift_the_line_named():
    text = WAYPOINTS.replace("\n3\t", "\n\n\n3\t").replace("36.6000000000", "91.5")
    with pytest.raises(MissionFormatError) as info:
        waypoints.loads(text, "m.waypoints", writable=True)
    assert one_line(info.value) == "m.waypoints:7: lat_deg: must be within [-90, 90] degrees, got 91.5"


# --------------------------------------------------------------------------- .plan


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("36.6,", "1e400,", "m.plan: mission.items[2].params[4]: 1e400 is out of the range of a float"),
        ("36.6,", "NaN,", "m.plan: json: NaN is not a JSON number (a .plan writes an unknown number as null)"),
        ("36.6,", "-Infinity,", "m.plan: json: -Infinity is not a JSON number (a .plan writes an unknown number as null)"),
        ("36.6,", "1" + "0" * 400 + ",",
         f"m.plan: mission.items[2].params[4]: 1{'0' * 56}... (401 characters) is out of the range of a float"),
        ("36.6,", "1" + "0" * 5000 + ",", "m.plan: json: an integer of more than 4300 digits"),
        ('"command": 22,', '"command": 1e30,', "m.plan: mission.items[0].command: expected an integer of at most 20 digits, got 1e+30"),
        ('"groundStation": "gcsplan"', '"groundStation": ' + '["' + "x" * 200 + '"]',
         f'm.plan: groundStation: expected a string, got ["{"x" * 55}... (204 characters)'),
        ('"circles": [],', '"circles": [], "' + "k" * 300 + '": 1,',
         (f'm.plan: geoFence["{"k" * 56}... (302 characters)]: unknown key; expected only version, polygons, circles,'
          " breachReturn (gcsplan would not carry it)")),
    ],
    ids=["overflow", "nan", "infinity", "long-int", "too-many-digits", "int-command", "long-value", "long-key"],
)
def test_plan_numbers_are_finite_json_and_values_are_cut(old, new, message):
    assert old in PLAN
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(PLAN.replace(old, new, 1), "m.plan")
    assert one_line(info.value) == message


def test_plan_nested_too_deeply_is_one_line():
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads("[" * 200_000 + "]" * 200_000, "m.plan")
    assert one_line(info.value) == "m.plan: json: nested too deeply to be a .plan"


def test_plan_bom_and_crlf_read_the_same_mission():
    assert qgc_plan.dumps(qgc_plan.loads("\ufeff" + PLAN.replace("\n", "\r\n"))) == PLAN


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("36.6,", "91.0,", "m.plan: mission.items[2].params[4]: must be within [-90, 90] degrees, got 91.0"),
        ("-84.2400001,", "-181.0,", "m.plan: mission.items[2].params[5]: must be within [-180, 180] degrees, got -181.0"),
    ],
    ids=["lat", "lon"],
)
def test_plan_read_for_writing_names_the_json_path(old, new, message):
    assert old in PLAN
    text = PLAN.replace(old, new, 1)
    qgc_plan.loads(text, "m.plan")  # kept for validation
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(text, "m.plan", writable=True)
    assert one_line(info.value) == message


def test_plan_home_read_for_writing_names_planned_home_position():
    text = PLAN.replace('"plannedHomePosition": [\n            36.5912345,', '"plannedHomePosition": [\n            95.0,')
    assert text != PLAN
    with pytest.raises(MissionFormatError) as info:
        qgc_plan.loads(text, "m.plan", writable=True)
    assert one_line(info.value) == "m.plan: mission.plannedHomePosition[0]: must be within [-90, 90] degrees, got 95.0"


# --------------------------------------------------------------------------- mission files on disk


def test_a_directory_a_device_and_an_endless_file_are_one_line(tmp_path):
    (tmp_path / "d.plan").mkdir()
    with pytest.raises(MissionFormatError) as info:
        read_mission(tmp_path / "d.plan")
    assert one_line(info.value) == f"{tmp_path / 'd.plan'}: is a directory, not a mission file"
    os.symlink("/dev/zero", tmp_path / "zero.waypoints")
    with pytest.raises(MissionFormatError) as info:
        read_mission(tmp_path / "zero.waypoints")
    assert one_line(info.value) == f"{tmp_path / 'zero.waypoints'}: larger than 64 MiB; not a mission file gcsplan reads"


def test_binary_garbage_that_is_utf8_is_a_header_or_json_error(tmp_path):
    garbage = bytes(range(1, 128)).decode("ascii") * 3 + "\u00e9\u4e2d\U0001f600"
    for name, start in (("g.waypoints", f"{tmp_path / 'g.waypoints'}:1: header: expected 'QGC WPL 110', got "),
                        ("g.plan", f"{tmp_path / 'g.plan'}:1: json: Expecting value (column 1)")):
        (tmp_path / name).write_text(garbage, encoding="utf-8")
        with pytest.raises(MissionFormatError) as info:
            read_mission(tmp_path / name)
        assert one_line(info.value).startswith(start)


def test_read_mission_for_writing_names_the_input_file_not_the_output(tmp_path):
    src = tmp_path / "in.waypoints"
    src.write_text(WAYPOINTS.replace("36.6000000000", "91.5"))
    read_mission(src)  # kept for validation
    with pytest.raises(MissionFormatError) as info:
        read_mission(src, writable=True)
    assert one_line(info.value) == f"{src}:5: lat_deg: must be within [-90, 90] degrees, got 91.5"
    # every mission read for writing can be written to every format
    good = read_mission(write_mission(small_mission(), tmp_path / "ok.plan"), writable=True)
    for name in ("back.waypoints", "back.plan", "back.geojson"):
        write_mission(good, tmp_path / name)


# --------------------------------------------------------------------------- terrain files

ASC = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5 6\n"
CSV = "x,y,h\n0,0,1\n1,0,2\n0,1,3\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (ASC.replace("4 5 6", "4 1_0 6"), "dem.asc:7: row 2, column 2: not a number: '1_0'"),
        (ASC.replace("4 5 6", "4 \u0665 6"), "dem.asc:7: row 2, column 2: not a number: '\u0665'"),
        (ASC.replace("4 5 6", "4 1e400 6"), "dem.asc:7: row 2, column 2: out of the range of a float, got '1e400'"),
        (ASC.replace("4 5 6", "4\u00a05 6"), "dem.asc:7: row 2: values must be separated by spaces or tabs"),
        (ASC.replace("cellsize 1", "cellsize 1e999"), "dem.asc:5: cellsize: out of the range of a float, got '1e999'"),
        (ASC.replace("cellsize 1", "k" * 100 + " 1"), f"dem.asc:5: '{'k' * 56}... (100 characters): unknown header key"),
        (ASC.replace("cellsize 1", "cellsize " + "9" * 100 + "x"), f"dem.asc:5: cellsize: not a number: '{'9' * 56}... (101 characters)"),
        ("\ufeff" + ASC, "dem.asc:1: header: starts with a UTF-8 byte-order mark, which GDAL does not recognise; save the file without it"),
        (ASC.replace("nrows 2\n", "nrows 2\u2028\n").replace("4 5 6", "4 x 6"), "dem.asc:7: row 2, column 2: not a number: 'x'"),
        (ASC.replace("1 2 3\n", "1 2 3\u2028\n"), "dem.asc:6: row 1: values must be separated by spaces or tabs"),
    ],
    ids=["underscore", "arabic-digit", "overflow", "nbsp", "header-overflow", "long-key", "long-value", "bom", "u2028",
         "u2028-in-row"],
)
def test_ascii_grid_numbers_are_what_gdal_reads(text, message):
    from gcsplan.demfiles import check_ascii_grid
    from gcsplan.errors import TerrainDataError

    with pytest.raises(TerrainDataError) as info:
        check_ascii_grid(text, "dem.asc")
    assert one_line(info.value) == message


def test_ascii_grid_with_crlf_passes_the_check_and_gdal_reads_it(tmp_path):
    from gcsplan.demfiles import check_ascii_grid
    from gcsplan.rasters import open_dem, read_window

    check_ascii_grid(ASC.replace("\n", "\r\n"), "dem.asc")
    path = tmp_path / "dem.asc"
    path.write_bytes(ASC.replace("\n", "\r\n").encode())
    grid = read_window(open_dem((path,)))
    assert grid.heights_m.tolist() == [[4.0, 5.0, 6.0], [1.0, 2.0, 3.0]]  # row 0 the southernmost


@pytest.mark.parametrize(
    "text, message",
    [
        (CSV.replace("1,0,2", "1_0,0,2"), "pts.csv:3: x: not a number: '1_0'"),
        (CSV.replace("1,0,2", "1,0,1e400"), "pts.csv:3: h: out of the range of a float, got '1e400'"),
        (CSV.replace("1,0,2", "1,0," + "8" * 80 + "z"), f"pts.csv:3: h: not a number: '{'8' * 56}... (81 characters)"),
        (CSV.replace("x,y,h", "x,y," + "h" * 100),
         f"pts.csv:1: header: expected columns x,y,h or lat,lon,h, got 'x,y,{'h' * 52}... (104 characters)"),
        (CSV.replace("1,0,2", '1,0,"' + "2" * 200_000 + '"'), "pts.csv:3: row: field larger than field limit (131072)"),
        (CSV.replace("0,0,1\n", "0,0,1\u2028\n").replace("1,0,2", "1,0,abc"), "pts.csv:3: h: not a number: 'abc'"),
    ],
    ids=["underscore", "overflow", "long-value", "long-header", "field-limit", "u2028"],
)
def test_height_csv_numbers_and_messages(text, message):
    from gcsplan.demfiles import parse_height_csv
    from gcsplan.errors import TerrainDataError

    with pytest.raises(TerrainDataError) as info:
        parse_height_csv(text, "pts.csv")
    assert one_line(info.value) == message


def test_height_csv_with_bom_and_crlf_reads_the_same_points():
    from gcsplan.demfiles import parse_height_csv

    plain = parse_height_csv(CSV, "pts.csv")
    for text in ("\ufeff" + CSV, CSV.replace("\n", "\r\n"), "\ufeff" + CSV.replace("\n", "\r")):
        got = parse_height_csv(text, "pts.csv")
        assert (got.a.tolist(), got.b.tolist(), got.heights_m.tolist()) == (plain.a.tolist(), plain.b.tolist(), plain.heights_m.tolist())


@pytest.mark.parametrize(
    "text, message",
    [
        ("x,y,h\n1e308,0,1\n-1e308,0,2\n0,1e308,3\n", "pts.csv:2: x: must be within [-1e9, 1e9] (frame units), got 1e+308"),
        ("x,y,h\n0,0,1\n1,0,2\n0,-1.5e9,3\n", "pts.csv:4: y: must be within [-1e9, 1e9] (frame units), got -1500000000.0"),
        ("lat,lon,h\n0,0,1\n1,0,2e5\n0,1,3\n", "pts.csv:3: h: must be within [-1e5, 1e5] metres, got 200000.0"),
    ],
    ids=["x-huge", "y-beyond", "h-beyond"],
)
def test_height_csv_values_a_triangulation_can_hold(text, message):
    """Found by fuzzing: points near 1e308 passed the reader and failed in the Delaunay triangulation."""
    from gcsplan.demfiles import parse_height_csv
    from gcsplan.errors import TerrainDataError

    with pytest.raises(TerrainDataError) as info:
        parse_height_csv(text, "pts.csv")
    assert one_line(info.value) == message


def test_height_csv_at_the_limits_triangulates():
    import numpy as np

    from gcsplan.demfiles import parse_height_csv
    from gcsplan.terrain import DelaunayTerrain

    pts = parse_height_csv("x,y,h\n1e9,0,1e5\n-1e9,1e-9,-1e5\n0,1e9,3\n1e-300,0,0\n", "pts.csv")
    terrain = DelaunayTerrain(xy_m=np.vstack([pts.a, pts.b]), heights_m=pts.heights_m)
    assert float(terrain.height_m([0.0, 5e8])) == pytest.approx(1.5, abs=1e-3)


def test_terrain_files_that_are_directories_devices_or_endless(tmp_path):
    from gcsplan.demfiles import read_height_csv
    from gcsplan.errors import TerrainDataError
    from gcsplan.rasters import open_dem

    (tmp_path / "d.csv").mkdir()
    (tmp_path / "d.tif").mkdir()
    os.symlink("/dev/zero", tmp_path / "zero.csv")
    os.symlink("/dev/zero", tmp_path / "zero.asc")
    os.symlink("/dev/zero", tmp_path / "zero.tif")
    cases = [
        (lambda: read_height_csv(tmp_path / "d.csv"), f"{tmp_path / 'd.csv'}: is a directory, not a CSV file"),
        (lambda: read_height_csv(tmp_path / "zero.csv"), f"{tmp_path / 'zero.csv'}: larger than 64 MiB; not a CSV file gcsplan reads"),
        (lambda: open_dem((tmp_path / "d.tif",)), f"{tmp_path / 'd.tif'}: file: is a directory, not a DEM file"),
        (lambda: open_dem((tmp_path / "zero.asc",)),
         f"{tmp_path / 'zero.asc'}: file: not a regular file (a device, pipe or socket); give a DEM file"),
        (lambda: open_dem((tmp_path / "zero.tif",)),
         f"{tmp_path / 'zero.tif'}: file: not a regular file (a device, pipe or socket); give a DEM file"),
        (lambda: open_dem((tmp_path / "none.tif",)), f"{tmp_path / 'none.tif'}: file: no such file"),
    ]
    for call, message in cases:
        with pytest.raises(TerrainDataError) as info:
            call()
        assert one_line(info.value) == message


def _all_void_tif(path: Path, n: int = 601) -> Path:
    import numpy as np
    import rasterio
    from pyproj import CRS
    from rasterio.transform import from_origin

    step = 1 / 1200
    profile = {"driver": "GTiff", "width": n, "height": n, "count": 1, "dtype": "float32", "nodata": -9999.0,
               "crs": CRS.from_epsg(4326).to_wkt(), "transform": from_origin(-84.75 - step / 2, 36.75 + step / 2, step, step)}
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(np.full((n, n), -9999.0, dtype="float32"), 1)
    return path


SCENARIO = """name = "dem"
[frame]
origin = { lat = 36.5, lon = -84.5 }
units = "km"
[route]
start = { x = -3.0, y = -2.0 }
goal = { x = 4.0, y = 3.0 }
max_length = 12.0
[vehicle]
speed_m_s = [20.0, 30.0]
flight_time_s = [0.0, 3600.0]
[terrain]
source = "void.tif"
"""


@pytest.mark.parametrize("fill", ["false", "true"])
def test_an_all_void_dem_names_the_file_and_the_planning_window(tmp_path, fill):
    from gcsplan.errors import TerrainDataError
    from gcsplan.scenario import parse_scenario

    path = _all_void_tif(tmp_path / "void.tif")
    with pytest.raises(TerrainDataError) as info:
        parse_scenario(SCENARIO + f"fill_voids = {fill}\n", source="s.toml", base_dir=tmp_path)
    assert one_line(info.value) == (
        f"{path}: band 1: no valid heights in the planning window (lat 36.440833..36.568333, lon -84.580000..-84.409167):"
        " all 31724 cells read there are void (no-data)")


def test_an_all_void_dem_read_whole_says_the_file_has_no_valid_heights(tmp_path):
    from gcsplan.errors import TerrainDataError
    from gcsplan.geo import LocalFrame
    from gcsplan.rasters import check_voids, fill_voids, grid_terrain, open_dem, read_window

    path = _all_void_tif(tmp_path / "void.tif", n=5)
    grid = read_window(open_dem((path,)))
    frame = LocalFrame(origin_lat_deg=36.75, origin_lon_deg=-84.75)
    for call in (lambda: check_voids(grid, frame), lambda: fill_voids(grid), lambda: grid_terrain(grid, frame)):
        with pytest.raises(TerrainDataError) as info:
            call()
        assert one_line(info.value) == f"{path}: band 1: no valid heights: all 25 cells are void (no-data)"


def test_a_raster_without_georeferencing_is_one_line_and_no_warning(tmp_path, recwarn):
    import numpy as np
    import rasterio

    from gcsplan.errors import TerrainDataError
    from gcsplan.rasters import open_dem

    path = tmp_path / "plain.tif"
    with rasterio.open(path, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32") as ds:
        ds.write(np.ones((4, 4), dtype="float32"), 1)
    recwarn.clear()
    with pytest.raises(TerrainDataError) as info:
        open_dem((path,))
    assert one_line(info.value) == f"{path}: transform: the file is not georeferenced (it has no geotransform)"
    assert not [w for w in recwarn if "geotransform" in str(w.message)]


def test_an_engineering_crs_that_pyproj_cannot_transform_is_one_line(tmp_path):
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    from gcsplan.errors import TerrainDataError
    from gcsplan.geo import LocalFrame
    from gcsplan.rasters import grid_terrain, open_dem, read_window

    # found by tests/test_fuzz_readers.py: a byte flip turned a GeoTIFF's CRS into this one
    wkt = ('ENGCRS["WGS 84",EDATUM["Unknown engineering datum"],CS[Cartesian,2],AXIS["easting",east,ORDER[1],'
           'LENGTHUNIT["unknown",1]],AXIS["northing",north,ORDER[2],LENGTHUNIT["unknown",1]]]')
    path = tmp_path / "eng.tif"
    with rasterio.open(path, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32", crs=wkt,
                       transform=from_origin(0.0, 4.0, 1.0, 1.0)) as ds:
        ds.write(np.ones((4, 4), dtype="float32"), 1)
    grid = read_window(open_dem((path,)))
    with pytest.raises(TerrainDataError) as info:
        grid_terrain(grid, LocalFrame(origin_lat_deg=0.0, origin_lon_deg=0.0))
    assert one_line(info.value) == (f"{path}: crs: pyproj cannot transform between WGS84 and 'WGS 84':"
                                    " Error creating Transformer from CRS.")


def _tif(path: Path, transform, n: int = 4) -> Path:
    import numpy as np
    import rasterio
    from pyproj import CRS

    with rasterio.open(path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32",
                       crs=CRS.from_epsg(4326).to_wkt(), transform=transform) as ds:
        ds.write(np.arange(n * n, dtype="float32").reshape(n, n), 1)
    return path


def test_a_window_of_more_cells_than_gcsplan_reads_is_refused(tmp_path, monkeypatch):
    from rasterio.transform import from_origin

    from gcsplan import rasters
    from gcsplan.errors import TerrainDataError

    path = _tif(tmp_path / "fine.tif", from_origin(-84.6, 36.6, 0.01, 0.01), n=20)
    dem = rasters.open_dem((path,))
    monkeypatch.setattr(rasters, "MAX_WINDOW_CELLS", 100)
    assert rasters.read_window(dem, (-84.55, -84.53, 36.55, 36.57)).heights_m.shape == (8, 8)  # 2 cells + margins
    with pytest.raises(TerrainDataError) as info:
        rasters.read_window(dem, (-84.55, -84.50, 36.50, 36.57))
    assert one_line(info.value) == (f"{path}: size: the planning window covers 11 x 13 cells, more than the 100 gcsplan"
                                    " reads; resample the DEM to coarser cells or plan over a smaller area"
                                    " (route.area, terrain.window_margin_m)")


def test_a_cell_size_near_zero_does_not_overflow_the_window_indices(tmp_path):
    """Found by reading the window arithmetic: (u - x0) / dx overflowed to infinity and math.floor raised."""
    from rasterio.transform import from_origin

    from gcsplan import rasters

    dem = rasters.open_dem((_tif(tmp_path / "tiny.tif", from_origin(0.0, 1e-300, 1e-310, 1e-310)),))
    assert rasters.read_window(dem, (-1.0, 1.0, -1.0, 1.0)).heights_m.shape == (4, 4)


def test_values_echoed_by_the_converter_and_the_raster_reader_are_cut(tmp_path):
    from gcsplan.errors import TerrainDataError
    from gcsplan.mission.formats import prepare_conversion
    from gcsplan.rasters import open_dem

    with pytest.raises(MissionFormatError) as info:
        prepare_conversion(small_mission(), "plan", target="o.plan", drop={"f" * 1000})
    assert one_line(info.value) == f"o.plan: drop: unknown '{'f' * 56}... (1000 characters), expected fence or rally"
    name = "N36W085" + "x" * 100 + ".hgt"
    (tmp_path / name).write_bytes(b"")
    with pytest.raises(TerrainDataError) as info:
        open_dem((tmp_path / name,))
    assert one_line(info.value) == f"{tmp_path / name}: name: expected a tile name like N36W085.hgt, got '{name[:56]}... (111 characters)"


def test_the_largest_mission_mavlink_can_number_is_within_the_size_limit():
    from gcsplan.mission.formats import MAX_MISSION_BYTES
    from gcsplan.mission.items import Mission, MissionItem, home_item

    n = 65_535  # MAVLink's seq is a uint16
    items = [home_item(lat_deg=-35.3632621, lon_deg=149.1652374, amsl_m=584.125)]
    items += [MissionItem(seq=k, frame=3, command=16, param4=math.nan, lat_deg=-35.3632621 + k * 1.234567e-6,
                          lon_deg=149.1652374 - k * 7.654321e-7, z_m=100.0 + k * 1.001e-3) for k in range(1, n)]
    mission = Mission(items=tuple(items), home_lat_deg=-35.3632621, home_lon_deg=149.1652374, home_amsl_m=584.125,
                      cruise_speed_m_s=18.5)
    size = len(qgc_plan.dumps(mission).encode())  # the larger format: 38 MB; .waypoints 4.5 MB
    assert size < 0.7 * MAX_MISSION_BYTES, size


def test_a_directory_that_cannot_be_listed_is_one_line(tmp_path, monkeypatch):
    from gcsplan.errors import TerrainDataError
    from gcsplan.rasters import source_paths

    def refuse(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "iterdir", refuse)  # chmod 000 does not stop root, who runs CI here
    with pytest.raises(TerrainDataError) as info:
        source_paths(tmp_path)
    assert one_line(info.value) == f"{tmp_path}: directory: cannot list it: Permission denied"
