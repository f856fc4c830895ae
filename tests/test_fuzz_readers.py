"""Property-based tests of every file reader: mutated and random input gives a clean error or a valid result.

Each reader gets valid files (the sample missions and golden ``.plan`` files, a CSV of
scattered heights, an ESRI ASCII grid, a small GeoTIFF written by GDAL) mutated by byte flips,
truncation, insertion of bytes that matter to parsers (CR, LF, a byte-order mark, NUL,
separators, brackets), deletion, line shuffles, duplicated lines, CRLF line ends and numbers
replaced by huge, non-finite, negative or non-numeric text, and also random bytes.  A reader
must either raise :class:`gcsplan.InputError` with a one-line message or return a result that
is valid where it is used: a mission read for writing is written by every writer and reads
back to the same text; scattered heights triangulate; a raster's window becomes a terrain.
Anything else (a ``KeyError``, a ``RecursionError``, a GDAL exception that was not
translated, a message of two lines) fails the test.

Runs are derandomized (the same examples in every run, so CI is reproducible) and bounded:
the whole file takes well under 90 s.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
import rasterio
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyproj import CRS
from rasterio.transform import from_origin

from gcsplan import InputError
from gcsplan.demfiles import ScatteredHeights, parse_height_csv, read_height_csv
from gcsplan.geo import LocalFrame
from gcsplan.mission.formats import geojson as geojson_format
from gcsplan.mission.formats import qgc_plan, read_mission, waypoints
from gcsplan.mission.validate import validate_mission
from gcsplan.rasters import check_voids, fill_voids, grid_terrain, open_dem, read_window
from gcsplan.terrain import DelaunayTerrain

from mission_samples import ardupilot_mission, px4_mission, small_mission

GOLDEN = Path(__file__).resolve().parent / "golden"
T = TypeVar("T")

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FUZZ_RASTER = settings(FUZZ, max_examples=120)

# --------------------------------------------------------------------------- mutations

#: What replaces a number: huge, non-finite, negative, non-numeric and other-type text.
REPLACEMENTS = (b"1e400", b"-1e400", b"1e308", b"nan", b"NaN", b"inf", b"-Infinity", b"-1", b"-0", b"0",
                b"99999999999999999999999", b"1" + b"0" * 400, b"abc", b"", b"0x10", b"1_0", "\u0663".encode(),
                b"null", b"true", b'"s"', b"[]", b"{}", b"4.5", b"65536", b"-2147483649")
#: Bytes that matter to parsers, inserted at random places.
INSERTS = (b"\r", b"\n", b"\r\n", b"\xef\xbb\xbf", b"\x00", b"\t", b",", b" ", "\u2028".encode(), b'"', b"[", b"{",
           b"}", b"]", b":", b"\xff", b"\x0c")
_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?")


@st.composite
def mutated(draw: st.DrawFn, seeds: tuple[bytes, ...], max_ops: int = 3) -> bytes:
    """One of ``seeds`` changed by 1..``max_ops`` random edits."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(("flip", "truncate", "insert", "delete", "shuffle", "duplicate", "number", "number",
                                   "crlf", "bom")))
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
        elif op == "truncate":
            del data[draw(st.integers(0, len(data))):]
        elif op == "insert":
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.sampled_from(INSERTS) | st.binary(min_size=1, max_size=8))
        elif op == "delete" and data:
            i = draw(st.integers(0, len(data) - 1))
            del data[i:i + draw(st.integers(1, 16))]
        elif op == "shuffle":
            lines = bytes(data).split(b"\n")
            data = bytearray(b"\n".join(draw(st.permutations(lines))))
        elif op == "duplicate":
            lines = bytes(data).split(b"\n")
            k = draw(st.integers(0, len(lines) - 1))
            lines.insert(draw(st.integers(0, len(lines))), lines[k])
            data = bytearray(b"\n".join(lines))
        elif op == "number":
            matches = list(_NUMBER.finditer(data))
            if matches:
                m = matches[draw(st.integers(0, len(matches) - 1))]
                data[m.start():m.end()] = draw(st.sampled_from(REPLACEMENTS))
        elif op == "crlf":
            data = bytearray(bytes(data).replace(b"\n", b"\r\n"))
        elif op == "bom":
            data[0:0] = b"\xef\xbb\xbf"
    return bytes(data)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from((0, 1, 2, 3, 4, 10, 12, 16, 177, -1, 1e400, "SimpleItem", "ComplexItem", "Plan", "")) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=8) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12,
)


def _nodes(value: object, path: tuple = ()) -> Iterator[tuple]:
    """The paths (tuples of keys and indices) of every node of a JSON value, the root first."""
    yield path
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _nodes(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _nodes(v, (*path, i))


@st.composite
def json_mutated(draw: st.DrawFn, seeds: tuple[bytes, ...]) -> bytes:
    """A JSON seed with 1..3 nodes replaced by random JSON values, deleted, or given an extra key."""
    doc = json.loads(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_nodes(doc))[1:]
        path = paths[draw(st.integers(0, len(paths) - 1))]
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        op = draw(st.sampled_from(("replace", "replace", "delete", "extra")))
        if op == "replace":
            parent[path[-1]] = draw(JSON_VALUES)
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=6))] = draw(JSON_VALUES)
        else:
            parent.append(draw(JSON_VALUES))
    return json.dumps(doc, indent=4).encode()


def inputs(seeds: tuple[bytes, ...], max_size: int = 2000) -> st.SearchStrategy[bytes]:
    """Mutated seeds (mostly) and random bytes or random UTF-8 text."""
    return st.one_of(mutated(seeds), mutated(seeds), mutated(seeds),
                     st.binary(max_size=max_size), st.text(max_size=max_size).map(lambda t: t.encode("utf-8")))


def clean(exc: InputError) -> None:
    """Assert ``exc``'s message is one line (no character that a terminal or ``splitlines`` breaks at)."""
    text = str(exc)
    assert text and len(text.splitlines()) == 1 and not text.endswith(("\n", "\r")), repr(text)


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    d = Path(tempfile.mkdtemp(prefix="gcsplan-fuzz-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def outcome(call: Callable[[], T]) -> T | None:
    """``call()``'s result, or None after asserting it raised a clean InputError."""
    try:
        return call()
    except InputError as exc:
        clean(exc)
        return None


# --------------------------------------------------------------------------- mission files

WAYPOINT_SEEDS = tuple(waypoints.dumps(m()).encode() for m in (small_mission, ardupilot_mission, px4_mission))
PLAN_SEEDS = ((GOLDEN / "small.plan").read_bytes(), (GOLDEN / "fenced.plan").read_bytes(),
              qgc_plan.dumps(px4_mission()).encode())


def _check_mission_file(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    loose = outcome(lambda: read_mission(path))
    strict = outcome(lambda: read_mission(path, writable=True))
    if loose is None:
        assert strict is None  # what is refused loosely is refused strictly
        return
    validate_mission(loose)  # values kept for validation are reported, never crash it
    if strict is None:
        return
    # A mission read for writing is written by every writer (or refused cleanly for what the
    # format cannot hold, e.g. a PX4 mission without a home for a .plan) and reads back the same.
    for codec in (waypoints, qgc_plan):
        text = outcome(lambda codec=codec: codec.dumps(strict))  # type: ignore[misc]
        if text is not None:
            again = codec.loads(text, writable=True)
            assert codec.dumps(again) == text
    outcome(lambda: geojson_format.dumps(strict))


@FUZZ
@given(data=inputs(WAYPOINT_SEEDS))
def test_waypoints_reader_never_crashes(workdir, data):
    _check_mission_file(workdir / "m.waypoints", data)


@FUZZ
@given(data=inputs(PLAN_SEEDS))
def test_plan_reader_never_crashes(workdir, data):
    _check_mission_file(workdir / "m.plan", data)


@FUZZ
@given(data=json_mutated(PLAN_SEEDS))
def test_plan_reader_never_crashes_on_valid_json_of_the_wrong_shape(workdir, data):
    _check_mission_file(workdir / "m.plan", data)


def test_the_mutations_reach_past_the_first_line():
    """The mission fuzz is worth something only if many mutants parse or fail deep in the file."""
    deep = 0

    @settings(FUZZ, max_examples=100)
    @given(data=mutated(WAYPOINT_SEEDS))
    def run(data: bytes) -> None:
        nonlocal deep
        try:
            waypoints.loads(data.decode("utf-8", "replace"))
            deep += 1
        except InputError as exc:
            if not str(exc).startswith("mission.waypoints:1:"):
                deep += 1

    run()
    assert deep >= 30  # 47 of 100 when written


# --------------------------------------------------------------------------- CSV points

CSV_SEEDS = (
    b"x,y,h\n0,0,100\n1000,0,110.5\n0,1000,120\n1000,1000,95.25\n500,500,130\n",
    b"lat,lon,h\n36.5,-84.5,400\n36.6,-84.5,410\n36.5,-84.4,420\n36.6,-84.4,415\n",
    b" H , X , Y \r\n1,2,3\r\n\r\n4,5,7\r\n9,1,2\r\n",
)


@FUZZ
@given(data=inputs(CSV_SEEDS))
def test_height_csv_reader_never_crashes(workdir, data):
    path = workdir / "pts.csv"
    path.write_bytes(data)
    pts = outcome(lambda: read_height_csv(path))
    if pts is None:
        return
    assert isinstance(pts, ScatteredHeights) and pts.a.size >= 3
    assert np.isfinite(pts.a).all() and np.isfinite(pts.b).all() and np.isfinite(pts.heights_m).all()
    # what the reader accepts, the Delaunay terrain built from it takes (scaled to metres)
    xy = np.vstack([pts.a, pts.b])
    DelaunayTerrain(xy_m=xy, heights_m=pts.heights_m)


_COORDINATE = st.one_of(st.floats(-2e9, 2e9), st.integers(-5, 5).map(float), st.floats(-1e-9, 1e-9),
                        st.sampled_from((0.0, 1e9, -1e9, 5e-324, 1e-300, 1e308, -1e308, 1e5, 1e5 + 1)))


@FUZZ
@given(points=st.lists(st.tuples(_COORDINATE, _COORDINATE, _COORDINATE), min_size=3, max_size=8))
def test_height_csv_of_random_numbers_triangulates_or_is_refused(points):
    """Found a bug: points near 1e308 passed the reader and failed in the triangulation."""
    text = "x,y,h\n" + "".join(f"{x!r},{y!r},{h!r}\n" for x, y, h in points)
    pts = outcome(lambda: parse_height_csv(text, "pts.csv"))
    if pts is not None:
        DelaunayTerrain(xy_m=np.vstack([pts.a, pts.b]), heights_m=pts.heights_m)


# --------------------------------------------------------------------------- ESRI ASCII grids

ASC_SEEDS = (
    (b"ncols 4\nnrows 3\nxllcorner -84.51\nyllcorner 36.49\ncellsize 0.01\nNODATA_value -9999\n"
     b"400 401 402 403\n410 411 -9999 413\n420 421 422 423\n"),
    b"NCOLS 3\r\nNROWS 2\r\nXLLCENTER 0\r\nYLLCENTER 0\r\nCELLSIZE 30\r\n1.5 2.5 3.5\r\n4 5 6\r\n",
)
FRAME = LocalFrame(origin_lat_deg=36.5, origin_lon_deg=-84.5)


def _check_raster(path: Path) -> None:
    dem = outcome(lambda: open_dem((path,)))
    if dem is None:
        return
    grid = outcome(lambda: read_window(dem))
    if grid is None:
        return
    outcome(lambda: check_voids(grid, FRAME))
    filled = outcome(lambda: fill_voids(grid))
    if filled is not None:
        terrain = outcome(lambda: grid_terrain(filled, FRAME))
        if terrain is not None:
            assert np.isfinite(filled.heights_m).all()


@FUZZ
@given(data=inputs(ASC_SEEDS))
def test_ascii_grid_reader_never_crashes(workdir, data):
    path = workdir / "dem.asc"
    path.write_bytes(data)
    _check_raster(path)


# --------------------------------------------------------------------------- GeoTIFF


def write_tif_seeds(workdir: Path) -> tuple[bytes, ...]:
    """Two small GeoTIFFs written by GDAL: geographic float32 with a no-data value, and int16 in UTM."""
    seeds = []
    for name, crs, transform, dtype, nodata in (
        ("geo.tif", "EPSG:4326", from_origin(-84.51, 36.51, 0.005, 0.005), "float32", -9999.0),
        ("utm.tif", "EPSG:32616", from_origin(700000.0, 4050000.0, 30.0, 30.0), "int16", None),
    ):
        heights = (400 + 3 * np.arange(36).reshape(6, 6)).astype(dtype)
        if nodata is not None:
            heights[2, 3] = nodata
        profile = {"driver": "GTiff", "width": 6, "height": 6, "count": 1, "dtype": dtype,
                   "crs": CRS.from_user_input(crs).to_wkt(), "transform": transform}
        if nodata is not None:
            profile["nodata"] = nodata
        with rasterio.open(workdir / name, "w", **profile) as ds:
            ds.write(heights, 1)
        seeds.append((workdir / name).read_bytes())
    return tuple(seeds)


@pytest.fixture(scope="module")
def tif_seeds(workdir: Path) -> tuple[bytes, ...]:
    return write_tif_seeds(workdir)


@FUZZ_RASTER
@given(data=st.data())
def test_geotiff_reader_never_crashes(workdir, tif_seeds, data):
    blob = data.draw(st.one_of(mutated(tif_seeds, max_ops=2), mutated(tif_seeds, max_ops=2), st.binary(max_size=600)))
    path = workdir / "dem.tif"
    path.write_bytes(blob)
    _check_raster(path)


# --------------------------------------------------------------------------- SRTM .hgt

_HGT = (1000 + np.add.outer(np.arange(1201) // 3, np.arange(1201) % 500)).astype(">i2").tobytes()


@settings(FUZZ, max_examples=25)
@given(edits=st.lists(st.tuples(st.integers(0, len(_HGT) - 1), st.integers(1, 255)), min_size=1, max_size=40),
       cut=st.sampled_from((0, 0, 0, 1, 2, len(_HGT) // 2)),
       name=st.sampled_from(("N36W085.hgt", "n36w085.HGT", "N36W085.hgt", "X36W085.hgt")))
def test_hgt_reader_never_crashes(workdir, edits, cut, name):
    """An SRTM tile (big-endian int16, 1201 x 1201) with bytes flipped (voids, extremes), cut short or misnamed."""
    data = bytearray(_HGT)
    for i, x in edits:
        data[i] ^= x
    if cut:
        del data[-cut:]
    path = workdir / name
    path.write_bytes(bytes(data))
    try:
        _check_raster(path)
    finally:
        path.unlink()


def test_the_unmutated_seeds_are_read(workdir, tif_seeds):
    """The seeds themselves are valid: every reader returns a result for them."""
    for k, blob in enumerate(tif_seeds):
        path = workdir / f"seed{k}.tif"
        path.write_bytes(blob)
        grid = read_window(open_dem((path,)))
        assert grid_terrain(fill_voids(grid), FRAME) is not None
    for k, blob in enumerate(ASC_SEEDS):
        path = workdir / f"seed{k}.asc"
        path.write_bytes(blob)
        assert grid_terrain(fill_voids(read_window(open_dem((path,)))), FRAME) is not None
    for k, blob in enumerate(CSV_SEEDS):
        path = workdir / f"seed{k}.csv"
        path.write_bytes(blob)
        assert read_height_csv(path).a.size >= 3
    for blob, name in [(b, "m.waypoints") for b in WAYPOINT_SEEDS] + [(b, "m.plan") for b in PLAN_SEEDS]:
        path = workdir / name
        path.write_bytes(blob)
        assert read_mission(path, writable=True).items
