"""Tests of gcsplan.rasters: DEMs written by GDAL itself (rasterio) and read back through a scenario.

Each file holds a plane or integer pattern whose heights are known in closed form,
so every check compares with an independent computation: the function the file
was written from, evaluated at coordinates that pyproj computes on its own
(a direct local-frame -> UTM pipeline, not gcsplan's two-step path).  Bilinear
interpolation reproduces a plane exactly, so tolerances are rounding only.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
from pyproj import CRS, Transformer
from rasterio.transform import from_origin

from gcsplan.cli import main
from gcsplan.errors import ScenarioError, TerrainDataError
from gcsplan.rasters import open_dem, read_window, source_window
from gcsplan.scenario import parse_scenario
from gcsplan.terrain import (
    GeographicGridTerrain,
    ProjectedGridTerrain,
    planning_window_m,
)

LAT0, LON0 = 36.5, -84.5  # the local frame's origin in every test


def scenario(source: str, *, start=(-3.0, -2.0), goal=(4.0, 3.0), max_length_km: float | None = 12.0,
             extra: str = "") -> str:
    """A scenario in km around (LAT0, LON0) over ``source`` (a TOML value), no threats."""
    bound = f"max_length = {max_length_km}\n" if max_length_km is not None else ""
    return (
        f'name = "dem"\n[frame]\norigin = {{ lat = {LAT0}, lon = {LON0} }}\nunits = "km"\n'
        f"[route]\nstart = {{ x = {start[0]}, y = {start[1]} }}\ngoal = {{ x = {goal[0]}, y = {goal[1]} }}\n{bound}"
        "[vehicle]\nspeed_m_s = [20.0, 30.0]\nflight_time_s = [0.0, 3600.0]\n"
        f"[terrain]\nsource = {source}\n{extra}"
    )


def load(tmp_path: Path, source: str, **kw):
    return parse_scenario(scenario(source, **kw), source="s.toml", base_dir=tmp_path)


def write_tif(path: Path, heights: np.ndarray, *, crs: str, transform, nodata: float | None = None,
              dtype: str = "float32", driver: str = "GTiff", units: str | None = None) -> Path:
    """Write ``heights`` (rows north first) with GDAL."""
    profile = {"driver": driver, "width": heights.shape[1], "height": heights.shape[0], "count": 1, "dtype": dtype,
               "crs": CRS.from_user_input(crs).to_wkt(), "transform": transform}
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(heights.astype(dtype), 1)
        if units is not None:
            ds.units = (units,)
    return path


# --------------------------------------------------------------------------- a geographic GeoTIFF


GEO_STEP = 1 / 1200  # 3 arc-seconds
GEO_N = 601  # half a degree: 36.25..36.75 N, 84.75..84.25 W (cell centres)
GEO_LAT_N, GEO_LON_W = 36.75, -84.75  # the north-west cell centre


def geo_plane(lat, lon):
    """The geographic file's heights: a plane in degrees (metres)."""
    return 400.0 + 2000.0 * (np.asarray(lon) - GEO_LON_W) - 1000.0 * (np.asarray(lat) - 36.25)


@pytest.fixture(scope="module")
def geo_tif(tmp_path_factory):
    d = tmp_path_factory.mktemp("geo")
    lat = GEO_LAT_N - GEO_STEP * np.arange(GEO_N)
    lon = GEO_LON_W + GEO_STEP * np.arange(GEO_N)
    h = geo_plane(lat[:, None], lon[None, :])
    transform = from_origin(GEO_LON_W - GEO_STEP / 2, GEO_LAT_N + GEO_STEP / 2, GEO_STEP, GEO_STEP)
    return write_tif(d / "area.tif", h, crs="EPSG:4326", transform=transform, dtype="float64")


def test_geographic_geotiff_gives_the_plane_it_was_written_from(geo_tif):
    sc = load(geo_tif.parent, '"area.tif"')
    t = sc.terrain
    assert isinstance(t, GeographicGridTerrain)
    rng = np.random.default_rng(3)
    xy = np.vstack((rng.uniform(-3000, 4000, 500), rng.uniform(-2000, 3000, 500)))
    lat, lon = sc.frame.enu_to_geodetic(xy[0], xy[1])
    np.testing.assert_allclose(t.height_m(xy), geo_plane(lat, lon), rtol=0, atol=1e-6)


def test_only_the_window_is_read_and_describe_says_how_much(geo_tif):
    t = load(geo_tif.parent, '"area.tif"').terrain
    ny, nx = t.heights_m.shape
    assert t.cells_read == nx * ny < GEO_N * GEO_N / 4
    # the window holds the reachable ellipse (12 km path from A to B) plus the 2 km margin
    box = planning_window_m((-3000.0, -2000.0), (4000.0, 3000.0), 12000.0, None, 2000.0)
    x0, x1, y0, y1 = t.extent_m
    assert x0 <= box[0] and x1 >= box[1] and y0 <= box[2] and y1 >= box[3]
    assert t.describe().endswith(f", {nx * ny} cells read, heights: not declared (taken as mean sea level)")
    # without a length bound the window covers three times the shortest admissible length
    wide = load(geo_tif.parent, '"area.tif"', max_length_km=None).terrain
    assert wide.cells_read > t.cells_read


def test_route_area_cuts_the_window(geo_tif):
    text = scenario('"area.tif"').replace("max_length = 12.0\n", "max_length = 12.0\narea = { x_min = -4.0, x_max = 5.0,"
                                                                  " y_min = -2.5, y_max = 3.5 }\n")
    t = parse_scenario(text, source="s.toml", base_dir=geo_tif.parent).terrain
    full = load(geo_tif.parent, '"area.tif"').terrain
    assert t.cells_read < full.cells_read
    assert t.extent_m[0] < -6000.0 and t.extent_m[1] > 7000.0  # 2 km margin around the area


def test_start_outside_the_file_is_refused_as_before(geo_tif):
    with pytest.raises(ScenarioError) as info:
        load(geo_tif.parent, '"area.tif"', start=(-40.0, 0.0), max_length_km=60.0)
    assert str(info.value) == "s.toml: route.start: (-40000.0, 0.0) m lies outside the terrain data"


# --------------------------------------------------------------------------- a UTM GeoTIFF


UTM = "EPSG:32616"  # zone 16N, central meridian 87 W: the frame is 2.5 degrees east of it
UTM_STEP = 30.0


def utm_plane(e, n):
    """The UTM file's heights: a plane in eastings and northings (metres)."""
    return 700.0 + 0.01 * (np.asarray(e) - 700000.0) - 0.02 * (np.asarray(n) - 4040000.0)


@pytest.fixture(scope="module")
def utm_tif(tmp_path_factory):
    d = tmp_path_factory.mktemp("utm")
    e0, n0 = 710000.0, 4060000.0  # north-west cell centre; the frame origin is near (724 km, 4042 km)
    e = e0 + UTM_STEP * np.arange(1001)
    n = n0 - UTM_STEP * np.arange(1001)
    h = utm_plane(e[None, :], n[:, None])
    transform = from_origin(e0 - UTM_STEP / 2, n0 + UTM_STEP / 2, UTM_STEP, UTM_STEP)
    return write_tif(d / "utm.tif", h, crs=UTM, transform=transform, dtype="float64")


def test_utm_geotiff_is_interpolated_on_its_own_grid(utm_tif):
    sc = load(utm_tif.parent, '"utm.tif"')
    t = sc.terrain
    assert isinstance(t, ProjectedGridTerrain) and t.crs.to_epsg() == 32616
    rng = np.random.default_rng(5)
    xy = np.vstack((rng.uniform(-3000, 4000, 500), rng.uniform(-2000, 3000, 500)))
    # pyproj's own pipeline from the local transverse Mercator straight to UTM
    local = (f"+proj=tmerc +lat_0={LAT0!r} +lon_0={LON0!r} +k_0=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
    e, n = Transformer.from_crs(CRS.from_proj4(local), CRS(UTM), always_xy=True).transform(xy[0], xy[1])
    np.testing.assert_allclose(t.height_m(xy), utm_plane(e, n), rtol=0, atol=1e-6)
    assert t.contains(xy).all()
    assert "grid in WGS 84 / UTM zone 16N" in t.describe()


def test_utm_window_is_read_not_the_whole_file(utm_tif):
    t = load(utm_tif.parent, '"utm.tif"').terrain
    assert t.cells_read == t.heights_m.size < 1001 * 1001 / 2


def test_terrain_crs_may_not_contradict_the_file(utm_tif):
    with pytest.raises(ScenarioError) as info:
        load(utm_tif.parent, '"utm.tif"', extra='crs = "geographic"\n')
    assert str(info.value) == ("s.toml: terrain.crs: 'geographic' contradicts the CRS 'WGS 84 / UTM zone 16N' the file"
                               " declares (terrain.crs is for files that declare none)")


# --------------------------------------------------------------------------- DTED


def test_dted_level_1_tile_is_read_with_its_integers(tmp_path):
    # DTED level 1 below 50 degrees: 3 arc-second posts, 1201 x 1201 per degree, posts on the grid lines
    n = 1201
    r, c = np.mgrid[0:n, 0:n]
    raw = (300 + c - 2 * (r % 500)).astype(np.int16)
    transform = from_origin(-85.0 - 0.5 / 1200, 37.0 + 0.5 / 1200, 1 / 1200, 1 / 1200)
    path = write_tif(tmp_path / "w085_n36.dt1", raw, crs="EPSG:4326", transform=transform, dtype="int16", driver="DTED")
    with rasterio.open(path) as ds:
        assert ds.driver == "DTED"
    sc = load(tmp_path, '"w085_n36.dt1"')
    t = sc.terrain
    assert isinstance(t, GeographicGridTerrain)
    assert t.vertical_reference == "mean sea level, EGM96 (DTED)"
    # at the posts themselves the height is the file's integer
    rows = np.array([530, 560, 600, 640])  # file rows (north first) and columns inside the window
    cols = np.array([510, 560, 600, 700])
    lat = 37.0 - rows / 1200
    lon = -85.0 + cols / 1200
    x, y = sc.frame.geodetic_to_enu(lat, lon)
    np.testing.assert_allclose(t.height_m(np.vstack((x, y))), raw[rows, cols], rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- SRTM tiles meeting at a degree line


def hgt_tile(lat0: int, lon0: int) -> np.ndarray:
    """A 3 arc-second tile of one global pattern: 1000 + global column - global row / 2 (int16, north first)."""
    r, c = np.mgrid[0:1201, 0:1201]
    gcol = (lon0 + 86) * 1200 + c
    grow = (38 - (lat0 + 1)) * 1200 + r
    return (1000 + (gcol % 3000) - (grow % 2000) // 2).astype(np.int16)


def global_pattern(lat, lon):
    gcol = np.rint((np.asarray(lon) + 86) * 1200).astype(int)
    grow = np.rint((38 - np.asarray(lat)) * 1200).astype(int)
    return 1000 + (gcol % 3000) - (grow % 2000) // 2


TILES = {"N36W085.hgt": (36, -85), "N36W084.hgt": (36, -84), "N37W085.hgt": (37, -85), "N37W084.hgt": (37, -84)}


@pytest.fixture(scope="module")
def tile_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiles")
    for name, (la, lo) in TILES.items():
        (d / name).write_bytes(hgt_tile(la, lo).astype(">i2").tobytes())
    return d


def corner_route(source: str, tile_dir: Path, extra: str = ""):
    """A route across the corner 37 N, 84 W where the four tiles meet (frame origin at the corner)."""
    text = scenario(source, start=(-4.0, -3.0), goal=(3.0, 4.0), max_length_km=11.0, extra=extra)
    text = text.replace(f"lat = {LAT0}, lon = {LON0}", "lat = 37.0, lon = -84.0")
    return parse_scenario(text, source="s.toml", base_dir=tile_dir)


def nodes_around_corner(frame, k: int = 400):
    """Grid posts within a few km of the corner in every tile, and their local coordinates."""
    rng = np.random.default_rng(11)
    lat = 37.0 + rng.integers(-60, 61, k) / 1200
    lon = -84.0 + rng.integers(-60, 61, k) / 1200
    x, y = frame.geodetic_to_enu(lat, lon)
    return lat, lon, np.vstack((x, y))


@pytest.mark.parametrize("source", [
    '"."',  # the directory
    '["N36W085.hgt", "N36W084.hgt", "N37W085.hgt", "N37W084.hgt"]',
    '["N37W084.hgt", "N36W085.hgt", "N37W085.hgt", "N36W084.hgt"]',  # any order
])
def test_four_tiles_meeting_at_a_corner_form_one_grid(tile_dir, source):
    sc = corner_route(source, tile_dir)
    t = sc.terrain
    lat, lon, xy = nodes_around_corner(sc.frame)
    np.testing.assert_allclose(t.height_m(xy), global_pattern(lat, lon), rtol=0, atol=1e-6)
    assert t.name == "N36W084.hgt +3 tiles" or t.name.endswith("+3 tiles")
    assert t.cells_read < 1201 * 1201  # a window of each of the four, less than one whole tile


def test_a_vrt_of_the_tiles_reads_the_same(tile_dir, tmp_path):
    sources = []
    for name, (la, lo) in TILES.items():
        xoff, yoff = (lo + 85) * 1200, (37 - la) * 1200
        sources.append(
            f"<SimpleSource><SourceFilename relativeToVRT=\"0\">{tile_dir / name}</SourceFilename>"
            "<SourceBand>1</SourceBand><SrcRect xOff=\"0\" yOff=\"0\" xSize=\"1201\" ySize=\"1201\"/>"
            f"<DstRect xOff=\"{xoff}\" yOff=\"{yoff}\" xSize=\"1201\" ySize=\"1201\"/></SimpleSource>")
    step = 1 / 1200
    vrt = (f'<VRTDataset rasterXSize="2401" rasterYSize="2401"><SRS>EPSG:4326</SRS>'
           f"<GeoTransform>{-85 - step / 2!r}, {step!r}, 0, {38 + step / 2!r}, 0, {-step!r}</GeoTransform>"
           '<VRTRasterBand dataType="Int16" band="1"><NoDataValue>-32768</NoDataValue>'
           + "".join(sources) + "</VRTRasterBand></VRTDataset>")
    (tmp_path / "tiles.vrt").write_text(vrt)
    sc = corner_route('"tiles.vrt"', tmp_path)
    lat, lon, xy = nodes_around_corner(sc.frame)
    np.testing.assert_allclose(sc.terrain.height_m(xy), global_pattern(lat, lon), rtol=0, atol=1e-6)
    assert sc.terrain.cells_read < 1201 * 1201


def test_a_missing_tile_is_named(tile_dir):
    with pytest.raises(TerrainDataError) as info:
        corner_route('["N36W085.hgt", "N36W084.hgt", "N37W085.hgt"]', tile_dir)
    message = str(info.value)
    assert message.startswith(f"{tile_dir / 'N36W085.hgt'} (+2 tiles): tiles: no file holds the data at lat 37.")
    assert "(no N37W084.hgt beside N36W085.hgt), inside the planning area" in message


# --------------------------------------------------------------------------- voids


@pytest.fixture
def void_tif(tmp_path):
    h = geo_plane((GEO_LAT_N - GEO_STEP * np.arange(GEO_N))[:, None], (GEO_LON_W + GEO_STEP * np.arange(GEO_N))[None, :])
    h[300, 300] = -9999.0  # the frame's origin, 36.5 N 84.5 W
    h[300, 301] = -9999.0
    h[5, 5] = -9999.0  # far outside the planning window
    transform = from_origin(GEO_LON_W - GEO_STEP / 2, GEO_LAT_N + GEO_STEP / 2, GEO_STEP, GEO_STEP)
    return write_tif(tmp_path / "voids.tif", h, crs="EPSG:4326", transform=transform, nodata=-9999.0, dtype="float64")


def test_a_void_inside_the_window_is_an_error_naming_where(void_tif):
    with pytest.raises(TerrainDataError) as info:
        load(void_tif.parent, '"voids.tif"')
    assert str(info.value) == (f"{void_tif}: band 1: void (no-data) cell at lat 36.500000, lon -84.500000 inside the"
                               " planning area (2 void cells); terrain.fill_voids = true fills them")


def test_a_void_outside_the_window_is_not_read(void_tif):
    t = load(void_tif.parent, '"voids.tif"', start=(10.0, 10.0), goal=(14.0, 13.0), max_length_km=6.0).terrain
    assert not np.isnan(t.heights_m).any()


def test_fill_voids_fills_from_the_neighbours(void_tif):
    sc = load(void_tif.parent, '"voids.tif"', extra="fill_voids = true\n")
    h0 = float(sc.terrain.height_m([0.0, 0.0]))
    # GDAL's inverse-distance fill of a plane lies between the heights around the hole
    lat = 36.5 + np.array([-1, 1, 0, 0]) * GEO_STEP
    lon = -84.5 + np.array([0, 0, -1, 2]) * GEO_STEP
    around = geo_plane(lat, lon)
    assert around.min() - 1e-3 <= h0 <= around.max() + 1e-3
    assert not np.isnan(sc.terrain.heights_m).any()
    # the cells that were not voids are untouched
    x, y = sc.frame.geodetic_to_enu(36.52, -84.48)
    assert float(sc.terrain.height_m([float(x), float(y)])) == pytest.approx(float(geo_plane(36.52, -84.48)), abs=1e-6)


def test_fill_voids_must_be_a_boolean(void_tif):
    with pytest.raises(ScenarioError) as info:
        load(void_tif.parent, '"voids.tif"', extra='fill_voids = "yes"\n')
    assert str(info.value) == "s.toml: terrain.fill_voids: must be true or false, got 'yes'"


# --------------------------------------------------------------------------- datums and units


def small_geo(path: Path, *, crs: str, units: str | None = None) -> Path:
    lat = GEO_LAT_N - GEO_STEP * np.arange(GEO_N)
    lon = GEO_LON_W + GEO_STEP * np.arange(GEO_N)
    h = geo_plane(lat[:, None], lon[None, :])
    transform = from_origin(GEO_LON_W - GEO_STEP / 2, GEO_LAT_N + GEO_STEP / 2, GEO_STEP, GEO_STEP)
    return write_tif(path, h, crs=crs, transform=transform, dtype="float64", units=units)


def test_ellipsoidal_heights_are_refused_without_the_geoid_grid(tmp_path):
    small_geo(tmp_path / "ell.tif", crs="EPSG:4979")
    with pytest.raises(TerrainDataError) as info:
        load(tmp_path, '"ell.tif"')
    assert str(info.value) == (
        f"{tmp_path / 'ell.tif'}: crs: heights are ellipsoidal height (WGS 84); converting them to mean sea level"
        " needs PROJ's geoid grid us_nga_egm96_15.tif, not installed (projsync --file NAME, or give a file in geoid heights)"
    )


@pytest.fixture
def constant_geoid(tmp_path):
    """A stand-in for PROJ's EGM96 grid (its old name, egm96_15.gtx): the geoid 30 m above the ellipsoid everywhere."""
    import struct

    import pyproj

    d = tmp_path / "proj"
    d.mkdir()
    rows, cols = 181, 361  # 1 degree posts over the globe; GTX: big-endian header, float32 rows from the south
    header = struct.pack(">4d2i", -90.0, -180.0, 1.0, 1.0, rows, cols)
    (d / "egm96_15.gtx").write_bytes(header + np.full((rows, cols), 30.0, dtype=">f4").tobytes())
    before = pyproj.datadir.get_data_dir()
    pyproj.datadir.append_data_dir(str(d))
    try:
        yield 30.0
    finally:
        pyproj.datadir.set_data_dir(before)


def test_ellipsoidal_heights_are_converted_when_the_geoid_grid_is_there(tmp_path, constant_geoid):
    small_geo(tmp_path / "ell.tif", crs="EPSG:4979")
    sc = load(tmp_path, '"ell.tif"')
    assert sc.terrain.vertical_reference == "EGM96 height (converted from ellipsoidal heights)"
    xy = np.array([[0.0, 1500.0, -2500.0], [0.0, 2000.0, -1000.0]])
    lat, lon = sc.frame.enu_to_geodetic(xy[0], xy[1])
    # H (above the geoid) = h (above the ellipsoid) - N, the geoid's height above the ellipsoid
    np.testing.assert_allclose(sc.terrain.height_m(xy), geo_plane(lat, lon) - constant_geoid, rtol=0, atol=1e-4)


def test_a_declared_geoid_is_recorded(tmp_path):
    small_geo(tmp_path / "egm.tif", crs="EPSG:4326+3855")
    t = load(tmp_path, '"egm.tif"').terrain
    assert t.vertical_reference == "EGM2008 height"
    assert t.describe().endswith("heights: EGM2008 height")


def test_heights_in_feet_are_converted(tmp_path):
    small_geo(tmp_path / "ft.tif", crs="EPSG:4326", units="ft")
    sc = load(tmp_path, '"ft.tif"')
    assert float(sc.terrain.height_m([0.0, 0.0])) == pytest.approx(0.3048 * float(geo_plane(36.5, -84.5)), abs=1e-6)
    small_geo(tmp_path / "dm.tif", crs="EPSG:4326", units="dm")
    with pytest.raises(TerrainDataError) as info:
        load(tmp_path, '"dm.tif"')
    assert str(info.value) == f"{tmp_path / 'dm.tif'}: band 1: unit 'dm' is not metres or feet"


# --------------------------------------------------------------------------- errors at the edge


def test_a_file_gdal_cannot_read_is_one_line(tmp_path):
    (tmp_path / "area.tif").write_bytes(b"II*\x00garbage")
    with pytest.raises(TerrainDataError) as info:
        load(tmp_path, '"area.tif"')
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'area.tif'}: file: GDAL cannot read it: ") and "\n" not in message


def test_tiles_on_different_grids_are_refused(tmp_path, geo_tif, utm_tif):
    with pytest.raises(TerrainDataError) as info:
        open_dem((geo_tif, utm_tif))
    assert str(info.value) == f"{utm_tif}: crs: EPSG:32616 differs from EPSG:4326 of area.tif"


def test_cli_refuses_a_bad_dem_with_exit_2_and_one_line(tmp_path, capsys):
    (tmp_path / "area.tif").write_bytes(b"not a tiff")
    path = tmp_path / "s.toml"
    path.write_text(scenario('"area.tif"'))
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gcsplan: error: {tmp_path / 'area.tif'}: file: GDAL cannot read it: ")
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_source_window_covers_the_local_rectangle(utm_tif):
    from gcsplan.geo import LocalFrame

    dem = open_dem((utm_tif,))
    frame = LocalFrame(origin_lat_deg=LAT0, origin_lon_deg=LON0)
    rect = (-3000.0, 4000.0, -2000.0, 3000.0)
    e0, e1, n0, n1 = source_window(dem, frame, rect)
    grid = read_window(dem, (e0, e1, n0, n1))
    assert grid.x[0] <= e0 - 2 * UTM_STEP + 1e-6 and grid.x[-1] >= e1 + 2 * UTM_STEP - 1e-6
    assert grid.y[0] <= n0 - 2 * UTM_STEP + 1e-6 and grid.y[-1] >= n1 + 2 * UTM_STEP - 1e-6
    assert grid.cells_read == grid.heights_m.size


def test_cli_plans_and_validates_over_a_utm_geotiff(utm_tif, tmp_path, capsys):
    text = scenario(f'"{utm_tif}"') + "[altitude]\nclearance_m = 60.0\nceiling_m = 900.0\n"
    text = text.replace("[vehicle]", '[[threats]]\nmodel = "rational_smooth"\nat = { x = 0.5, y = 0.5 }\n'
                                     "a = 4.0\nb = 1.0\nc = 1.0\nd = 1.0\nn = 1\n[vehicle]")
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out), "--quiet", "--verbose"]) == 0
    err = capsys.readouterr().err.splitlines()
    cells = load(tmp_path, f'"{utm_tif}"').terrain.cells_read
    assert err[0].startswith(f"gcsplan: load scenario ({cells} terrain cells read): ")
    assert main(["validate", str(out / "mission.waypoints"), "--scenario", str(path)]) == 0
    assert capsys.readouterr().out.strip().endswith("no violations")


def _plan_and_validate(text: str, base: Path, tmp_path: Path, capsys) -> dict:
    path = base / f"cli-{tmp_path.name}.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    assert main(["validate", str(out / "mission.waypoints"), "--scenario", str(path)]) == 0
    assert capsys.readouterr().out.strip().endswith("no violations")
    return json.loads((out / "summary.json").read_text())


def test_cli_plans_and_validates_over_a_geographic_geotiff(geo_tif, tmp_path, capsys):
    summary = _plan_and_validate(scenario(f'"{geo_tif}"'), tmp_path, tmp_path, capsys)
    assert summary["terrain_cells_read"] > 0


def test_cli_plans_and_validates_over_a_dted_tile(tmp_path, capsys):
    n = 1201
    r, c = np.mgrid[0:n, 0:n]
    raw = (300 + c - 2 * (r % 500)).astype(np.int16)
    transform = from_origin(-85.0 - 0.5 / 1200, 37.0 + 0.5 / 1200, 1 / 1200, 1 / 1200)
    write_tif(tmp_path / "w085_n36.dt1", raw, crs="EPSG:4326", transform=transform, dtype="int16", driver="DTED")
    summary = _plan_and_validate(scenario('"w085_n36.dt1"'), tmp_path, tmp_path, capsys)
    assert summary["terrain_vertical_reference"] == "mean sea level, EGM96 (DTED)"


def test_cli_plans_and_validates_over_four_hgt_tiles(tile_dir, tmp_path, capsys):
    text = scenario('"."', start=(-4.0, -3.0), goal=(3.0, 4.0), max_length_km=11.0)
    text = text.replace(f"lat = {LAT0}, lon = {LON0}", "lat = 37.0, lon = -84.0")
    summary = _plan_and_validate(text, tile_dir, tmp_path, capsys)
    assert 0 < summary["terrain_cells_read"] < 4 * 1201 * 1201
