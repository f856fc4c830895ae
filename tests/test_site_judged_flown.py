"""Sites judged where flown (``target_height_m = "flown"``, pipeline step 7).

A site judges visibility at one height above the terrain; over rugged relief, with climbs and
descents a fixed-wing cannot make steeper, the path planned with the sites judged at the
clearance runs into shadows the trajectory flies above.  Judged again at the height the last
trajectory flew in each site's range, the kept flight is the one least seen at the altitude
flown.  The relief is tests/test_planner_rough.py's (seed 15, bench_viewshed's at half scale).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from test_planner_rough import CELL_M, rugged_relief
from test_scenario_site import SITE, parse
from test_viewshed import smooth_hills

from gcsplan import ScenarioError, load_scenario, plan_mission
from gcsplan.site_threat import RadarLaw, SiteThreat, height_flown_m, risk_3d_along
from gcsplan.summary import mission_summary
from gcsplan.viewshed import bilinear

_SITES_M = ((-3000.0, -2500.0), (2000.0, 3000.0), (4500.0, -1500.0))


def _text(target: str) -> str:
    lines = ['name = "judged"', "[frame]", "origin = { lat = 36.59, lon = -84.25 }", 'units = "m"', "[route]",
             "start = { x = -7500.0, y = -6000.0 }", "goal = { x = 7500.0, y = 6000.0 }",
             "area = { x_min = -10000.0, x_max = 10000.0, y_min = -10000.0, y_max = 10000.0 }"]
    for sx, sy in _SITES_M:
        lines += ["[[threats]]", 'model = "site"', f"at = {{ x = {sx}, y = {sy} }}", 'law = "rational_smooth"',
                  "a = 0.002", "b = 1.0", f"c = {1 / 1500.0**2!r}", f"d = {1 / 1500.0**2!r}", "n = 2",
                  "sensor_height_m = 10.0", "max_range = 7500.0", f"target_height_m = {target}"]
    lines += ["[vehicle]", "speed_m_s = [15.0, 25.0]", "flight_time_s = [0.0, 960.0]", "max_climb_m_s = 4.0",
              "max_descent_m_s = 3.0", "[terrain]", 'source = "relief.tif"', 'crs = "local"', "[altitude]",
              "clearance_m = 50.0", "ceiling_m = 1500.0", 'frame = "relative"', "[mission]", "takeoff_alt_m = 50.0"]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    root = tmp_path_factory.mktemp("judged")
    x, h = rugged_relief(10_500.0, 15)
    with rasterio.open(root / "relief.tif", "w", driver="GTiff", width=x.size, height=x.size, count=1, dtype="float32",
                       transform=from_origin(x[0] - CELL_M / 2, x[-1] + CELL_M / 2, CELL_M, CELL_M)) as dst:
        dst.write(h[::-1].astype(np.float32), 1)
    out = {}
    for name, target in (("clearance", "50.0"), ("flown", '"flown"')):
        (root / f"{name}.toml").write_text(_text(target))
        out[name] = plan_mission(load_scenario(root / f"{name}.toml"))
    return out


def test_judged_where_flown_the_flight_is_far_less_seen(plans):
    fixed, flown = plans["clearance"], plans["flown"]
    (note,) = [n for n in flown.notes if n.startswith("sites judged where flown")]
    tried, kept = note.rsplit("; kept ", 1)
    risks = [float(v) for v in re.findall(r"(\S+) (?:with the sites judged|at) \d", tried)]
    heights = re.findall(r"(\d+/\d+/\d+) m", tried)
    assert len(risks) == len(heights) >= 3
    # The first flight is the one judged at the clearance; the kept one is the least risky of those tried.
    assert risks[0] == pytest.approx(fixed.trajectory.risk_3d, rel=1e-3)
    assert flown.trajectory.risk_3d == pytest.approx(min(risks), rel=1e-3)
    assert flown.trajectory.risk_3d < 0.2 * fixed.trajectory.risk_3d
    kept = kept.removesuffix(" m")
    assert kept in heights
    sites = flown.scenario.threats.sites
    assert "/".join(f"{s.target_height_m:.0f}" for s in sites) == kept != "50/50/50"
    assert all(s.judged_where_flown for s in sites) and flown.problem.threats is flown.scenario.threats
    # The risk is the sites' at the altitude flown, whatever height they were planned at.
    traj = flown.trajectory
    assert sum(risk_3d_along(s, traj.xyz_m, traj.t_s) for s in sites) == pytest.approx(traj.risk_3d, rel=1e-12)
    figures = mission_summary(flown)["sites"]
    assert [f["target_height_m"] for f in figures] == [s.target_height_m for s in sites]
    assert [f["target_height_m"] for f in mission_summary(fixed)["sites"]] == [50.0] * 3


def test_judging_heights_are_where_the_previous_flight_flew(plans):
    # The second judging heights are the mean heights the clearance-judged flight flew in each range.
    fixed, flown = plans["clearance"], plans["flown"]
    traj = fixed.trajectory
    expect = "/".join(f"{max(0.0, round(height_flown_m(s, traj.xyz_m, traj.t_s))):.0f}" for s in fixed.scenario.threats.sites)
    (note,) = [n for n in flown.notes if n.startswith("sites judged where flown")]
    assert re.findall(r"(\d+/\d+/\d+) m", note)[1] == expect


def test_height_flown_is_the_time_weighted_height_above_the_terrain_in_range():
    x, y, h = smooth_hills(20.0, 3000.0, seed=7)
    site = SiteThreat(x_m=0.0, y_m=0.0, law=RadarLaw(a=0.02, r0_m=800.0), sensor_height_m=15.0, target_height_m=20.0,
                      max_range_m=1500.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h)
    s = np.linspace(-2800.0, 2800.0, 561)
    xy = np.stack([s, np.full(s.size, 100.0)])
    ground = bilinear(h, float(x[0]), float(y[0]), 20.0, 20.0, xy[0], xy[1])
    t = np.linspace(0.0, 280.0, s.size)
    assert height_flown_m(site, np.vstack((xy, ground + 120.0)), t) == pytest.approx(120.0, abs=0.5)
    # 200 m up inside the range (|x| < ~1497 m), 20 m outside: only the inside counts.
    above = np.where(np.abs(s) < 1000.0, 200.0, 20.0)
    inside = np.hypot(xy[0], xy[1]) <= 1500.0
    flown = height_flown_m(site, np.vstack((xy, ground + above)), t)
    assert flown is not None and 20.0 < flown < 200.0
    assert flown == pytest.approx(float(np.mean(above[inside])), abs=8.0)
    far = np.stack([s, np.full(s.size, 2900.0), ground + 50.0])
    assert height_flown_m(site, far, t) is None


def test_with_target_height_is_the_site_built_at_that_height():
    x, y, h = smooth_hills(20.0, 3000.0, seed=7)
    site = SiteThreat(x_m=150.0, y_m=-230.0, law=RadarLaw(a=0.02, r0_m=800.0), sensor_height_m=15.0,
                      target_height_m=20.0, max_range_m=2800.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h,
                      judged_where_flown=True)
    p = np.random.default_rng(3).uniform(-2500.0, 2500.0, (2, 300))
    _, sight = site.sight_thresholds_m(p)
    higher = site.with_target_height(120.0)
    fresh = SiteThreat(x_m=150.0, y_m=-230.0, law=RadarLaw(a=0.02, r0_m=800.0), sensor_height_m=15.0,
                       target_height_m=120.0, max_range_m=2800.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h)
    assert higher.target_height_m == 120.0 and higher.judged_where_flown
    np.testing.assert_array_equal(higher.visible, fresh.visible)
    assert higher.visible.sum() > site.visible.sum()
    np.testing.assert_array_equal(higher.value(p), fresh.value(p))
    assert higher.sight_thresholds_m(p)[1] is sight  # the thresholds do not depend on the judging height
    # Built to be judged where flown, the site's viewshed comes from its least visible heights: the same.
    plain = SiteThreat(x_m=150.0, y_m=-230.0, law=RadarLaw(a=0.02, r0_m=800.0), sensor_height_m=15.0,
                       target_height_m=20.0, max_range_m=2800.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h)
    np.testing.assert_array_equal(site.visible, plain.visible)
    np.testing.assert_array_equal(plain.with_target_height(120.0).visible, fresh.visible)
    # In other units the heights scale with the rest.
    k = 0.001
    np.testing.assert_array_equal(site.scaled(k).with_target_height(120.0 * k).visible, fresh.visible)


def test_target_height_flown_in_a_scenario_and_its_errors():
    sc = parse(SITE.replace("max_range = 5.0", 'max_range = 5.0\ntarget_height_m = "flown"'))
    (site,) = sc.threats.sources
    assert site.judged_where_flown and site.target_height_m == 40.0  # the clearance first
    (plain,) = parse(SITE).threats.sources
    assert not plain.judged_where_flown
    with pytest.raises(ScenarioError, match=r'^s\.toml: threats\[0\]\.target_height_m: must be a number >= 0 or "flown", got \'high\'$'):
        parse(SITE.replace("max_range = 5.0", 'max_range = 5.0\ntarget_height_m = "high"'))
    with pytest.raises(ScenarioError, match=r"^s\.toml: threats\[0\]\.target_height_m: must be >= 0, got -1\.0$"):
        parse(SITE.replace("max_range = 5.0", "max_range = 5.0\ntarget_height_m = -1.0"))
    with pytest.raises(ValueError, match="judged_where_flown: expected True or False"):
        SiteThreat(**{**{f: getattr(site, f) for f in ("x_m", "y_m", "law", "sensor_height_m", "target_height_m",
                                                        "max_range_m", "grid_x_m", "grid_y_m", "grid_heights_m")},
                      "judged_where_flown": 1})


def test_a_site_judged_far_below_the_flight_gets_a_note(plans):
    fixed, flown = plans["clearance"], plans["flown"]
    traj = fixed.trajectory
    heights = [height_flown_m(s, traj.xyz_m, traj.t_s) for s in fixed.scenario.threats.sites]
    low = [k for k, h in enumerate(heights) if h is not None and h > 100.0]  # judged at 50 m: max(2 x 50, 50 + 50)
    assert low
    (note,) = [n for n in fixed.notes if n.startswith("line-of-sight site")]
    assert note.startswith(f"line-of-sight site{'' if len(low) == 1 else 's'} {', '.join(map(str, low))} ")
    assert "/".join(f"{heights[k]:.0f}" for k in low) + " m above it on average" in note
    assert note.endswith('target_height_m = "flown" plans with the sites judged where flown')
    assert not [n for n in flown.notes if n.startswith("line-of-sight site")]
