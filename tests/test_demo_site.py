"""The embedded scenario with a line-of-sight site (``gcsplan demo --site``, issue 15).

A radar in a valley of the demo terrain, 1.4 km from the ridge south-west of it, and a route
along the valley past it.  Planned with the terrain's shadows the path crosses that ridge and
flies behind it; planned as if the radar saw everywhere (the same site judged 10 km above the
terrain, where nothing is hidden) it swings around the radar, on either side (the two are mirror
images of equal risk: the radar lies on the route's line).  The figures
pinned below were measured on this scenario (2 cores, numpy 2, scipy 1.1x) and hold with the
tolerances given; the comparisons between the two plans are the point and have wide margins.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcsplan import load_scenario, parse_scenario
from gcsplan.cli import main, site_scenario_path
from gcsplan.pipeline import plan_mission
from gcsplan.planner import PlannerOptions, line_integral_of_polyline
from gcsplan.report import report_html, site_rows
from gcsplan.site_threat import RadarLaw, SiteThreat, risk_3d_along, visible_time_s


def _unmasked_text() -> str:
    text = site_scenario_path().read_text(encoding="utf-8")
    assert text.count("sensor_height_m = 10.0") == 1
    return text.replace("sensor_height_m = 10.0", "sensor_height_m = 10.0\ntarget_height_m = 10000.0")


@pytest.fixture(scope="module")
def plans():
    masked = load_scenario(site_scenario_path())
    unmasked = parse_scenario(_unmasked_text(), source="unmasked.toml", base_dir=site_scenario_path().parent)
    options = PlannerOptions(sweep_points=0)
    return {"masked": plan_mission(masked, planner_options=options),
            "unmasked": plan_mission(unmasked, planner_options=options)}


def _site(result) -> SiteThreat:
    (site,) = result.scenario.threats.sites
    return site


def _shadowed_fraction(site: SiteThreat, path_m: np.ndarray) -> float:
    """The fraction of the path's vertices on grid nodes the site cannot see (its shadow)."""
    x, y = site.grid_x_m, site.grid_y_m
    i = np.clip(np.rint((path_m[0] - x[0]) / (x[1] - x[0])).astype(int), 0, x.size - 1)
    j = np.clip(np.rint((path_m[1] - y[0]) / (y[1] - y[0])).astype(int), 0, y.size - 1)
    return float(site.shadow[j, i].mean())


def test_the_embedded_scenario_holds_one_radar_that_the_ridges_hide_in_part():
    sc = load_scenario(site_scenario_path())
    assert sc.name == "demo-site"
    (site,) = sc.threats.sites
    assert site.law == RadarLaw(a=0.004, r0_m=3000.0)
    assert (site.x_m, site.y_m, site.max_range_m) == (0.0, 0.0, 7000.0)
    assert site.target_height_m == sc.altitude.clearance_m == 60.0
    in_range = np.hypot(*np.meshgrid(site.grid_x_m, site.grid_y_m, sparse=True)) <= site.max_range_m
    hidden = site.shadow.sum() / in_range.sum()
    assert 0.35 < hidden < 0.65, hidden  # measured 0.51: the far sides of the ridges
    # The route's ends lie in the radar's valley, in view.
    ends = np.stack([np.asarray(sc.start_xy_m), np.asarray(sc.goal_xy_m)], axis=1)
    assert (site.value(ends) > 0).all()


def _mirror(path_m: np.ndarray) -> np.ndarray:
    """``path_m`` reflected in the line x + y = 0, on which the route's ends and the radar lie."""
    return np.vstack((-path_m[1], -path_m[0]))


def test_the_masked_plan_hides_behind_the_ridge_and_is_much_safer(plans):
    masked, unmasked = plans["masked"], plans["unmasked"]
    truth, seen_everywhere = masked.scenario.threats, unmasked.scenario.threats
    site = _site(masked)
    speed = unmasked.plan.speed_m_s

    def risk(field, path_m):
        return line_integral_of_polyline(field, path_m) / speed

    # Seen everywhere, the field is radial about the radar, which lies on the route's line: the
    # unmasked optimum has a mirror image of the same risk, around the radar's other side, and the
    # planner may return either.  Both stand for "planned as if the radar saw everywhere".
    around = {"unmasked": unmasked.plan.path_m, "mirror": _mirror(unmasked.plan.path_m)}
    assert risk(seen_everywhere, around["mirror"]) == pytest.approx(risk(seen_everywhere, around["unmasked"]), rel=1e-9)
    side = {name: float(np.mean(p[0] + p[1])) for name, p in around.items()}
    north_east = max(around, key=side.__getitem__)
    south_west = min(around, key=side.__getitem__)
    assert side[north_east] > 1000.0 > -1000.0 > side[south_west], side  # measured +-4980 m
    masked_risk = risk(truth, masked.plan.path_m)
    # Measured under the masked field: 0.00962 for the masked optimum; 0.110 for the unmasked one
    # north-east of the radar, 0.041 for its mirror south-west (partly behind the same ridge).
    assert masked_risk == pytest.approx(0.00962, rel=0.25)
    assert risk(truth, around[north_east]) == pytest.approx(0.110, rel=0.25)
    assert risk(truth, around[south_west]) == pytest.approx(0.041, rel=0.25)
    assert masked_risk < 0.4 * min(risk(truth, p) for p in around.values())
    assert masked.plan.risk == pytest.approx(masked_risk, rel=1e-3)
    # The site changes the path: the masked one crosses to the ridge's far side (south-west of
    # the valley's line x + y = 0), nearer the valley than the mirror optimum, and spends most of
    # its length in the shadow.
    masked_side = float(np.mean(masked.plan.path_m[0] + masked.plan.path_m[1]))
    assert side[south_west] + 1000.0 < masked_side < -1000.0, masked_side  # measured -2530 m
    shadowed = _shadowed_fraction(site, masked.plan.path_m)
    assert shadowed > 0.6 and shadowed > _shadowed_fraction(site, around[north_east]) + 0.15, shadowed  # 0.74, 0.49
    # The same path under the unmasked law is much riskier: the shadows are what it uses.
    assert risk(seen_everywhere, masked.plan.path_m) > 5 * masked_risk


def test_the_flights_risk_judged_at_the_altitude_flown(plans):
    site = _site(plans["masked"])
    flown = {}
    for name, r in plans.items():
        tr = r.trajectory
        flown[name] = (risk_3d_along(site, tr.xyz_m, tr.t_s), visible_time_s(site, tr.xyz_m, tr.t_s), tr.flight_time_s)
    risk_m, seen_m, time_m = flown["masked"]
    risk_u, seen_u, time_u = flown["unmasked"]
    assert plans["masked"].trajectory.risk_3d == pytest.approx(risk_m, rel=1e-12)  # the only threat
    # Measured: the masked flight 0.0356, seen 186 s of 704 s.  The unmasked plan (either side of
    # the radar, see above) flown: north-east 0.122, seen 398 s; south-west 0.042, seen 140 s.
    # Above the planning height over the ridge the masked flight is seen longer than its plan
    # says, so flown it is only slightly safer than the south-western unmasked path.
    assert risk_m == pytest.approx(0.0356, rel=0.25)
    assert seen_m == pytest.approx(186.0, rel=0.2)
    path = plans["unmasked"].plan.path_m
    if float(np.mean(path[0] + path[1])) > 0.0:
        assert risk_u == pytest.approx(0.122, rel=0.25) and seen_u == pytest.approx(398.0, rel=0.2)
        assert risk_m < 0.5 * risk_u and seen_m < 0.7 * seen_u, flown
    else:
        assert risk_u == pytest.approx(0.042, rel=0.25) and seen_u == pytest.approx(140.0, rel=0.2)
        assert risk_m < risk_u, flown
    assert seen_m < time_m and seen_u < time_u
    # Above the planning height the vehicle is seen more: the 3D risk exceeds the plan's.
    assert risk_m > plans["masked"].plan.risk


def test_report_lists_the_sites_figures(plans):
    result = plans["masked"]
    site = _site(result)
    tr = result.trajectory
    (row,) = site_rows(result)
    assert row[0] == "0"
    assert float(row[3]) == 10.0 and float(row[4]) == 60.0 and float(row[5]) == 7000.0
    assert float(row[6]) == pytest.approx(visible_time_s(site, tr.xyz_m, tr.t_s), rel=1e-5)
    assert float(row[7]) == pytest.approx(100.0 * float(row[6]) / tr.flight_time_s, rel=1e-5)
    assert float(row[8]) == pytest.approx(tr.risk_3d, rel=1e-5) and float(row[9]) == pytest.approx(100.0)
    assert float(row[10]) == pytest.approx(result.plan.risk, rel=1e-3)
    lat, lon = result.scenario.frame.enu_to_geodetic(0.0, 0.0)
    assert (float(row[1]), float(row[2])) == pytest.approx((float(lat), float(lon)), abs=1e-7)
    page = report_html(result, None, violations=())
    assert "<h2>Sites with line of sight</h2>" in page and '<table class="sites">' in page


def test_the_threat_field_plot_marks_the_site(plans):
    from gcsplan.plots import GID_SITES, threat_field_figure

    fig = threat_field_figure(plans["masked"])
    (marker,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == GID_SITES]
    assert list(marker.get_xdata()) == [0.0] and list(marker.get_ydata()) == [0.0]  # km, the site at the origin


def test_gcsplan_demo_site_writes_the_sites_figures(tmp_path, capsys):
    out = tmp_path / "demo-site"
    assert main(["demo", "--site", "--straight-legs", "--quiet", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["scenario"] == "demo-site"
    (fig,) = summary["sites"]
    assert (fig["x_m"], fig["y_m"]) == (0.0, 0.0)
    assert 0.0 < fig["visible_time_s"] < summary["flight_time_s"]
    assert fig["risk_3d"] == pytest.approx(summary["risk_3d"], rel=1e-9)
    assert fig["risk_3d"] < 0.07  # the masked flight (0.036 measured); the unmasked plan flies 0.12
    page = (out / "report.html").read_text(encoding="utf-8")
    assert '<table class="sites">' in page
    assert (out / "threat_field.png").stat().st_size > 10_000
    assert capsys.readouterr().out == ""
