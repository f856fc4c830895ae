"""Sites with line of sight in a whole plan (issue 15): risk_3d and summary.json judge them at the altitude flown."""

from __future__ import annotations

import numpy as np
import pytest
from test_scenario_site import SITE  # a radar 2 km south of a 6 km route over flat ground

from gcsplan import parse_scenario
from gcsplan.pipeline import plan_mission
from gcsplan.planner import PlannerOptions
from gcsplan.site_threat import SiteThreat
from gcsplan.summary import mission_summary
from gcsplan.trajectory import risk_along


@pytest.fixture(scope="module")
def planned():
    sc = parse_scenario(SITE, source="site.toml", base_dir=".")
    return plan_mission(sc, planner_options=PlannerOptions(sweep_points=0))


def test_risk_3d_over_flat_ground_is_the_law_along_the_flight(planned):
    # Flat ground: the sensor sees every point in range, so the site's risk is its law integrated
    # along the flight (an independent midpoint sum on a fine split of the trajectory).
    traj = planned.trajectory
    (site,) = planned.scenario.threats.sites
    assert isinstance(site, SiteThreat)
    xyz, t = traj.xyz_m, traj.t_s
    k = 20
    frac = (np.arange(k) + 0.5) / k
    mid = (xyz[:, :-1, None] + np.diff(xyz, axis=1)[:, :, None] * frac).reshape(3, -1)
    dt = np.repeat(np.diff(t) / k, k)
    law = site.rate_at(mid[:2], mid[2])
    inside = np.hypot(mid[0] - site.x_m, mid[1] - site.y_m) <= site.max_range_m
    assert np.all(law[inside] > 0)  # seen everywhere in range over flat ground
    assert traj.risk_3d == pytest.approx(float(np.dot(law, dt)), rel=2e-3)
    assert risk_along(planned.scenario.threats, xyz, traj.speed_m_s) == traj.risk_3d


def test_summary_reports_each_sites_visible_time(planned):
    summary = mission_summary(planned)
    (fig,) = summary["sites"]
    assert (fig["x_m"], fig["y_m"]) == (0.0, -2000.0)
    traj = planned.trajectory
    # Seen while within range (5 km of the site): the time the flight spends within it, summed over
    # a fine split of the trajectory (20 pieces per interval, each counted at its midpoint).
    xyz, t = traj.xyz_m, traj.t_s
    k = 20
    frac = (np.arange(k) + 0.5) / k
    mid = (xyz[:2, :-1, None] + np.diff(xyz[:2], axis=1)[:, :, None] * frac).reshape(2, -1)
    dt = np.repeat(np.diff(t) / k, k)
    t_in = float(dt[np.hypot(mid[0] - 0.0, mid[1] + 2000.0) <= 5000.0].sum())
    # The summary's pieces are up to one grid step long; where they straddle the range's edge the
    # two sums differ.  This optimum rides that edge (it crosses it 36 times, within 0.1 m): measured
    # 0.03 s apart; allowed, the time of two of the summary's pieces and two of ours.
    piece_s = min(planned.scenario.threats.sites[0].grid_steps_m) / traj.speed_m_s
    assert fig["visible_time_s"] == pytest.approx(t_in, abs=2.0 * (piece_s + float(dt.max())))
    assert fig["risk_3d"] == pytest.approx(traj.risk_3d, rel=1e-9)  # the only threat


def test_the_threat_field_plot_hatches_the_terrains_shadow(tmp_path):
    # A 160 m ridge at y = -1 km between the site (y = -2 km) and the route: the plot hatches its shadow.
    from matplotlib.collections import Collection
    from test_scenario_site import on_the_ridge, ridge_asc

    from gcsplan.plots import GID_SITE_SHADOW, threat_field_figure

    ridge_asc(tmp_path)
    sc = parse_scenario(on_the_ridge(), source="ridge.toml", base_dir=tmp_path)
    result = plan_mission(sc, planner_options=PlannerOptions(sweep_points=0))
    fig = threat_field_figure(result)
    ax = fig.axes[0]
    hatched = [c for c in ax.findobj(Collection) if str(c.get_gid() or "").startswith(GID_SITE_SHADOW)]
    assert hatched and all(list(getattr(c, "hatches", [])) == ["////"] for c in hatched)
    (site,) = sc.threats.sites
    assert site.shadow.any()  # the ridge hides part of the range
