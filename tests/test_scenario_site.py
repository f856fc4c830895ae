"""Scenario files: ``model = "site"`` threats (issue 15), built on the scenario's terrain; their error contract."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcsplan import ScenarioError, parse_scenario
from gcsplan.site_threat import RadarLaw, SiteThreat, range_law_value
from gcsplan.threats import GaussianThreat

SITE = """\
name = "site"
[frame]
origin = { lat = 36.59, lon = -84.25 }
units = "km"
[route]
start = { x = -3.0, y = 0.0 }
goal = { x = 3.0, y = 0.0 }
[[threats]]
model = "site"
at = { x = 0.0, y = -2.0 }
law = "radar"
a = 0.002
r0 = 2.0
sensor_height_m = 10.0
max_range = 5.0
[vehicle]
speed_m_s = [15.0, 25.0]
flight_time_s = [0.0, 900.0]
[terrain]
source = "flat"
elevation_m = 100.0
[altitude]
clearance_m = 40.0
ceiling_m = 300.0
"""


def parse(text: str, tmp_path: Path | None = None):
    return parse_scenario(text, source="s.toml", base_dir=tmp_path or ".")


def test_a_radar_site_over_flat_ground():
    sc = parse(SITE)
    (site,) = sc.threats.sources
    assert isinstance(site, SiteThreat)
    assert (site.x_m, site.y_m) == (0.0, -2000.0)
    assert site.law == RadarLaw(a=0.002, r0_m=2000.0)
    assert site.max_range_m == 5000.0 and site.sensor_height_m == 10.0
    assert site.target_height_m == 40.0  # altitude.clearance_m
    xs, _ = site.window_axes_m
    assert xs[1] - xs[0] == pytest.approx(30.0)  # no grid terrain: 30 m
    assert site.sensor_altitude_m == 110.0
    # Flat ground: seen everywhere in range, so the field is the law away from the range's edge.
    p = np.array([[0.0, 1500.0, -2500.0], [0.0, -1000.0, -2000.0]])
    np.testing.assert_allclose(sc.threats.value(p), range_law_value(site.law, 0.0, -2000.0, p[0], p[1]), rtol=2e-3)
    np.testing.assert_array_equal(sc.threats.value(np.array([[0.0], [3100.0]])), 0.0)
    assert sc.threats.centres_m.tolist() == [[0.0], [-2000.0]]


def test_a_gaussian_law_is_scaled_from_frame_units_and_centred_on_the_site():
    text = SITE.replace('law = "radar"\na = 0.002\nr0 = 2.0', 'law = "gaussian"\nalpha = 0.01\nbeta = 0.5\ngamma = 0.25')
    text = text.replace("max_range = 5.0", "max_range = 5.0\ntarget_height_m = 12.5\ngrid_step = 0.05\nsoftening = 0.2")
    (site,) = parse(text).threats.sources
    assert isinstance(site.law, GaussianThreat)
    assert site.law.beta == pytest.approx(0.5e-6) and site.law.gamma == pytest.approx(0.25e-6)
    assert (site.law.x_m, site.law.y_m) == (site.x_m, site.y_m)
    assert site.target_height_m == 12.5 and site.softening_m == pytest.approx(200.0)
    xs, _ = site.window_axes_m
    assert xs[1] - xs[0] == pytest.approx(50.0)


def ridge_asc(tmp_path: Path) -> Path:
    """A local-metres ESRI grid, 20 m cells over [-8, 8] km: flat 100 m with a 160 m high ridge along y = -1 km."""
    cell, n = 20.0, 801
    centres = -8000.0 + cell * np.arange(n)
    ridge = 100.0 + 160.0 * np.clip(1.0 - np.abs(centres + 1000.0) / 40.0, 0.0, None)
    rows = [f"{v:g}" for v in ridge[::-1]]  # the file's first row is the north
    lines = [" ".join([r] * n) for r in rows]
    header = f"ncols {n}\nnrows {n}\nxllcorner {-8000.0 - cell / 2}\nyllcorner {-8000.0 - cell / 2}\ncellsize {cell:g}\n"
    path = tmp_path / "ridge.asc"
    path.write_text(header + "\n".join(lines) + "\n", encoding="utf-8")
    return path


def on_the_ridge(terrain_keys: str = "") -> str:
    """SITE in metres (a local grid is in frame units) over :func:`ridge_asc`."""
    text = SITE.replace('source = "flat"\nelevation_m = 100.0', 'source = "ridge.asc"\ncrs = "local"' + terrain_keys)
    text = text.replace('units = "km"', 'units = "m"').replace("x = -3.0", "x = -3000.0").replace("x = 3.0", "x = 3000.0")
    return text.replace("y = -2.0", "y = -2000.0").replace("r0 = 2.0", "r0 = 2000.0").replace("max_range = 5.0", "max_range = 5000.0")


def test_a_ridge_on_a_dem_hides_the_route(tmp_path):
    ridge_asc(tmp_path)
    sc = parse(on_the_ridge(), tmp_path)
    (site,) = sc.threats.sources
    xs, _ = site.window_axes_m
    assert xs[1] - xs[0] == pytest.approx(20.0)  # the DEM's own step
    # The sensor (110 m) is below the crest (260 m): nothing north of the ridge is seen within the range.
    north = np.stack([np.linspace(-2000.0, 2000.0, 81), np.full(81, 0.0)])
    np.testing.assert_array_equal(sc.threats.value(north), 0.0)
    south = np.stack([np.linspace(-2000.0, 2000.0, 81), np.full(81, -3000.0)])
    assert (sc.threats.value(south) > 0).all()
    # Flying 400 m above the flat ground north of it, the vehicle is seen again.
    assert site.visibility_at(north, np.full(81, 500.0)).all()


@pytest.mark.parametrize("step_key", ["", "\ngrid_step = 30.0"])
def test_the_site_grid_holds_the_terrain_at_its_nodes(tmp_path, step_key):
    # On the DEM's own step the heights are the DEM's samples, on another step they are interpolated:
    # either way they are the terrain's heights at the site's nodes.
    ridge_asc(tmp_path)
    sc = parse(on_the_ridge().replace("max_range = 5000.0", "max_range = 5000.0" + step_key), tmp_path)
    (site,) = sc.threats.sources
    gx, gy = np.meshgrid(site.grid_x_m, site.grid_y_m)
    assert site.grid_x_m[1] - site.grid_x_m[0] == pytest.approx(30.0 if step_key else 20.0)
    expect = sc.terrain.height_m(np.stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    np.testing.assert_allclose(site.grid_heights_m, expect, rtol=1e-12, atol=1e-9)
    assert np.ptp(site.grid_heights_m) > 100.0  # the ridge is in it


def test_the_terrain_window_grows_to_hold_a_site_off_the_route(tmp_path):
    ridge_asc(tmp_path)
    text = on_the_ridge("\nwindow_margin_m = 100.0").replace("at = { x = 0.0, y = -2000.0 }", "at = { x = 0.0, y = -7000.0 }")
    text = text.replace("flight_time_s = [0.0, 900.0]", "flight_time_s = [0.0, 300.0]")
    sc = parse(text, tmp_path)
    ext = sc.terrain.extent_m
    assert ext[2] <= -7000.0 - 100.0 + 20.0 and ext[3] < 6000.0


_SITE_ERRORS = [
    ('law = "radar"\n', "", "s.toml: threats[0].law: missing"),
    ('law = "radar"', 'law = "cubic"',
     "s.toml: threats[0].law: must be one of 'gaussian', 'rational', 'modified_rational', 'rational_smooth', 'radar', got 'cubic'"),
    ("r0 = 2.0\n", "", "s.toml: threats[0].r0: missing"),
    ("r0 = 2.0", "r0 = 2.0\nb = 1.0", "s.toml: threats[0].b: not a parameter of law 'radar' (it takes a, r0)"),
    ("r0 = 2.0", "r0 = 2.0\nmin_distance = 1.0", "s.toml: threats[0].min_distance: not a parameter of law 'radar' (it takes a, r0)"),
    ("r0 = 2.0", "r0 = -2.0", "s.toml: threats[0].r0: must be > 0, got -2.0"),
    ("a = 0.002", "a = 0.0", "s.toml: threats[0].a: must be > 0, got 0.0"),
    ('law = "radar"\na = 0.002\nr0 = 2.0', 'law = "gaussian"\nalpha = 1.0\nbeta = 1.0\ngamma = 1.0\nr0 = 2.0',
     "s.toml: threats[0].r0: not a parameter of law 'gaussian' (it takes alpha, beta, gamma)"),
    ('law = "radar"\na = 0.002\nr0 = 2.0', 'law = "gaussian"\nalpha = 1.0\nbeta = 1.0\ngamma = 1.0\nc = 2.0',
     "s.toml: threats[0].c: not a parameter of law 'gaussian' (it takes alpha, beta, gamma)"),
    ('law = "radar"\na = 0.002\nr0 = 2.0', 'law = "gaussian"\nalpha = 1.0\nbeta = -1.0\ngamma = 1.0',
     "s.toml: threats[0].beta: must be > 0, got -1.0"),
    ("sensor_height_m = 10.0\n", "", "s.toml: threats[0].sensor_height_m: missing"),
    ("sensor_height_m = 10.0", "sensor_height_m = -1.0", "s.toml: threats[0].sensor_height_m: must be >= 0, got -1.0"),
    ("sensor_height_m = 10.0", "sensor_height_m = 10.0\ntarget_height_m = inf",
     "s.toml: threats[0].target_height_m: must be >= 0, got inf"),
    ("max_range = 5.0", "max_range = 0.0", "s.toml: threats[0].max_range: must be > 0, got 0.0"),
    ("max_range = 5.0\n", "", "s.toml: threats[0].max_range: missing"),
    ("max_range = 5.0", "max_range = 0.2\ngrid_step = 0.03",
     ("s.toml: threats[0].max_range: must exceed the reach of the softening and the spline, 424.264 m"
      " (softening 60 m, grid step 30 m), got 200.0 (lengths in metres: frame.units is 1000.0 m)")),
    ("max_range = 5.0", "max_range = 5.0\ngrid_step = 0.001",
     ("s.toml: threats[0].grid_step: a grid of step 0.001 over max_range 5 (frame units) would have 10001 nodes a side,"
      " more than 4097: raise grid_step or lower max_range")),
    ("max_range = 5.0", "max_range = 5.0\nsoftening = -1.0", "s.toml: threats[0].softening: must be > 0, got -1.0"),
    ("max_range = 5.0", "max_range = 5.0\nradius = 1.0", "s.toml: threats[0].radius: unknown key"),
    ("at = { x = 0.0, y = -2.0 }", "at = { lat = 36.59, lon = -84.25 }\nsensor = 1",
     "s.toml: threats[0].sensor: unknown key; did you mean threats[0].sensor_height_m?"),
    ("a = 0.002", "a = 1e305",
     ("s.toml: threats[0].a: must be <= 6.5e+299 for this scenario, got 1e+305: the field's peak rate (1e+305 /s)"
      " must stay below 6.5e+299 /s, beyond which the planner's line integrals over paths of up to 22500 m overflow a double")),
]


@pytest.mark.parametrize("old, new, message", _SITE_ERRORS)
def test_site_key_errors(old, new, message):
    assert old in SITE
    with pytest.raises(ScenarioError) as info:
        parse(SITE.replace(old, new, 1))
    assert str(info.value) == message


def test_site_keys_on_a_radial_model_and_a_site_off_the_terrain(tmp_path):
    radial = SITE.replace('model = "site"', 'model = "rational_smooth"').replace('law = "radar"\na = 0.002\nr0 = 2.0',
                                                                                'a = 1.0\nb = 1.0\nc = 1.0\nd = 1.0\nn = 1')
    with pytest.raises(ScenarioError, match=r"^s\.toml: threats\[0\]\.sensor_height_m: only for model 'site', not 'rational_smooth'$"):
        parse(radial)
    ridge_asc(tmp_path)
    off = on_the_ridge("\nwindow_margin_m = 0.0").replace("at = { x = 0.0, y = -2000.0 }", "at = { x = 0.0, y = -9000.0 }")
    with pytest.raises(ScenarioError, match=r"^s\.toml: threats\[0\]\.at: \(0\.0, -9000\.0\) m lies outside the terrain data$"):
        parse(off, tmp_path)
    assert math.isfinite(parse(SITE).threats.sources[0].peak_rate_per_s)


def short_ridge_asc(tmp_path: Path) -> Path:
    """20 m cells over [-8, 8] km: 100 m ground, a ridge 160 m high along y = -1 km for |x| < 1.5 km (smooth ends)."""
    cell, n = 20.0, 801
    c = -8000.0 + cell * np.arange(n)
    gx, gy = np.meshgrid(c, c)
    ends = 1.0 / (1.0 + np.exp((np.abs(gx) - 1500.0) / 100.0))
    h = 100.0 + 160.0 * np.exp(-((gy + 1000.0) / 80.0) ** 2) * ends
    header = f"ncols {n}\nnrows {n}\nxllcorner {-8000.0 - cell / 2}\nyllcorner {-8000.0 - cell / 2}\ncellsize {cell:g}\n"
    body = "\n".join(" ".join(f"{v:.2f}" for v in row) for row in h[::-1])
    path = tmp_path / "short.asc"
    path.write_text(header + body + "\n", encoding="utf-8")
    return path


def test_the_masked_optimum_is_much_safer_than_the_unmasked_one(tmp_path):
    # A radar 2.5 km south of the route behind a 3 km ridge: planning with its shadows, the path
    # hides behind the ridge; planning as if it saw everywhere (flat ground), the path swings
    # north.  Measured: risk 0.0014 masked against 0.020 unmasked (each under its own field);
    # under the masked field (the truth) the unmasked path's risk is 0.0020, above the masked
    # optimum's, which is the optimum of that field.
    from gcsplan.planner import line_integral_of_polyline, plan_path, problem_from_scenario

    short_ridge_asc(tmp_path)
    text = on_the_ridge().replace("ridge.asc", "short.asc").replace("y = -2000.0", "y = -2500.0")
    text = text.replace("flight_time_s = [0.0, 900.0]", "flight_time_s = [0.0, 400.0]").replace("max_range = 5000.0", "max_range = 7000.0")
    masked = parse(text, tmp_path)
    unmasked = parse(text.replace('source = "short.asc"\ncrs = "local"', 'source = "flat"\nelevation_m = 100.0'), tmp_path)
    plans = {name: plan_path(problem_from_scenario(sc)) for name, sc in (("masked", masked), ("unmasked", unmasked))}
    truth = {name: line_integral_of_polyline(masked.threats, p.path_m) / p.speed_m_s for name, p in plans.items()}
    assert plans["masked"].risk == pytest.approx(truth["masked"], rel=1e-2)
    assert plans["masked"].risk < 0.2 * plans["unmasked"].risk, (plans["masked"].risk, plans["unmasked"].risk)
    assert truth["masked"] <= truth["unmasked"], truth


def test_a_site_at_a_latitude_and_longitude():
    sc = parse(SITE.replace("at = { x = 0.0, y = -2.0 }", "at = { lat = 36.58, lon = -84.25 }"))
    (site,) = sc.threats.sources
    lat, lon = sc.frame.enu_to_geodetic(site.x_m, site.y_m)
    assert float(lat) == pytest.approx(36.58, abs=1e-9) and float(lon) == pytest.approx(-84.25, abs=1e-9)
    assert site.y_m == pytest.approx(-1110.0, abs=2.0)


def test_sites_of_one_scenario_share_a_lattice_and_sum_into_one_spline(tmp_path):
    from gcsplan.site_threat import combine_splines

    ridge_asc(tmp_path)
    one = on_the_ridge()
    block = one[one.index("[[threats]]") : one.index("[vehicle]")]
    two = one.replace(block, block + block.replace("x = 0.0, y = -2000.0", "x = 1234.5, y = -2222.2"))
    sc = parse(two, tmp_path)
    assert len(sc.threats.sites) == 2
    assert len(combine_splines(tuple(s.spline for s in sc.threats.sites))) == 1
    p = np.stack([np.linspace(-3000.0, 3000.0, 50), np.linspace(-4000.0, 1000.0, 50)])
    np.testing.assert_allclose(sc.threats.value(p), sum(s.value(p) for s in sc.threats.sites), rtol=1e-12, atol=1e-18)


def test_a_site_field_finer_than_the_mesh_limit_plans_the_same_optimum(tmp_path):
    # The short ridge's masked field crosses about 330 spline cells of 30 m along the route: with
    # a mesh limit of 500 nodes (under twice that) the BVP does not converge from the polished
    # polyline, which then stands for the class (finished at the looser tolerance of such
    # fields).  Its risk is the default mesh limit's to the tolerance below.
    from gcsplan.planner import PlannerOptions, plan_path, problem_from_scenario

    short_ridge_asc(tmp_path)
    text = on_the_ridge().replace("ridge.asc", "short.asc").replace("y = -2000.0", "y = -2500.0")
    text = text.replace("flight_time_s = [0.0, 900.0]", "flight_time_s = [0.0, 400.0]").replace("max_range = 5000.0", "max_range = 7000.0")
    problem = problem_from_scenario(parse(text, tmp_path))
    full = plan_path(problem, PlannerOptions(sweep_points=0))
    fine = plan_path(problem, PlannerOptions(sweep_points=0, max_nodes=500))
    assert fine.candidates[0].terminal_miss_m == 0.0  # the polished polyline (the BVP's has a miss)
    # A free-length optimum (no bound binds) in a valley nearly flat in the length (the path hides
    # behind the ridge): the polyline (polished at 6 Gauss points per segment on such fields)
    # settles lower in it than the default mesh limit's BVP extremal (measured: 4.4e-6 below it,
    # 6.24 km against 8.46 km long), so the lengths are not compared.
    assert fine.risk <= full.risk * (1.0 + 1e-6)
    assert fine.risk == pytest.approx(full.risk, rel=2e-5)
    assert fine.active_bound == full.active_bound == "none"
