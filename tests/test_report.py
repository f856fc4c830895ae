"""report.html: the summary figures, one inlined image per plot, the tables, and escaping."""

from __future__ import annotations

import base64
import dataclasses
import html
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

import gcsplan
from gcsplan import plots
from gcsplan.mission.items import MavCmd
from gcsplan.mission.validate import Violation, validate_mission
from gcsplan.pipeline import plan_mission
from gcsplan.report import report_html, write_report
from gcsplan.summary import mission_summary

ROOT = Path(__file__).resolve().parent.parent
NASTY = 'seed <script>alert("x")</script> & co'


class _Tables(HTMLParser):
    """Rows of each ``<table class=...>``, as lists of cell texts; every ``<img src>``."""

    def __init__(self):
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.images: list[str] = []
        self.tags: list[str] = []
        self._table = None
        self._cell = None

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        attrs = dict(attrs)
        if tag == "table":
            self._table = self.tables.setdefault(attrs.get("class", ""), [])
        elif tag == "tr" and self._table is not None:
            self._table.append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(attrs["src"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._table[-1].append("".join(self._cell))
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(page: str) -> _Tables:
    p = _Tables()
    p.feed(page)
    return p


@pytest.fixture(scope="module")
def seed():
    result = plan_mission(gcsplan.load_scenario(ROOT / "examples" / "seed-example.toml"))
    # The name is only printed: renaming the planned result proves escaping without planning again.
    return dataclasses.replace(result, scenario=dataclasses.replace(result.scenario, name=NASTY))


@pytest.fixture(scope="module")
def images(seed):
    return plots.render_plots(seed)


@pytest.fixture(scope="module")
def page(seed, images):
    return report_html(seed, images, version="9.9.9")


def _g(v: float) -> str:
    return f"{v:.6g}"


def test_summary_table_has_every_figure_as_formatted(seed, page):
    plan, traj, built = seed.plan, seed.trajectory, seed.built
    rows = dict(_parse(page).tables["summary"][1:])
    assert rows["path length, flown (3D)"] == f"{_g(traj.length_3d_m)} m"
    assert rows["path length, plan (2D)"] == f"{_g(plan.path_length_m)} m"
    assert rows["flight time"] == f"{_g(traj.flight_time_s)} s"
    assert rows["speed"] == f"{_g(plan.speed_m_s)} m/s"
    assert rows["risk, 2D plan"] == _g(plan.risk)
    assert rows["risk, 3D trajectory"] == _g(traj.risk_3d)
    assert rows["success probability"] == _g(math.exp(-traj.risk_3d))
    assert rows["mission items"] == str(len(built.mission))
    assert rows["min clearance, trajectory"] == f"{_g(traj.min_clearance_m)} m"
    assert rows["active bound"] == seed.active_bound


def test_summary_agrees_with_summary_json(seed, page):
    summary = mission_summary(seed)
    rows = dict(_parse(page).tables["summary"][1:])
    assert rows["flight time"] == f"{_g(summary['flight_time_s'])} s"
    assert rows["risk, 3D trajectory"] == _g(summary["risk_3d"])
    assert rows["mission items"] == str(summary["mission_items"])


def test_one_inlined_png_per_plot(page, images):
    srcs = _parse(page).images
    assert len(srcs) == len(plots.PLOT_FILES) == 5
    for src, (name, _) in zip(srcs, plots.PLOT_FILES, strict=True):
        prefix = "data:image/png;base64,"
        assert src.startswith(prefix)
        data = base64.b64decode(src[len(prefix):], validate=True)
        assert data == images[name]
        assert data[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_images_no_plots_section(seed):
    page = report_html(seed, None, violations=())
    assert "<img" not in page and "<h2>Plots</h2>" not in page


def test_no_sites_no_sites_section(seed, page):
    # The seed's threats are radial fields: no line-of-sight site, no sites table (tests/test_demo_site.py has one).
    from gcsplan.report import site_rows

    assert site_rows(seed) == ()
    assert "Sites with line of sight" not in page and "sites" not in _parse(page).tables


def test_mission_table_has_one_row_per_item(seed, page):
    rows = _parse(page).tables["mission"]
    mission = seed.built.mission
    assert rows[0] == ["seq", "command", "frame", "lat (deg)", "lon (deg)", "alt (m, in frame)", "planned time (s)"]
    assert len(rows) - 1 == len(mission)
    for row, item in zip(rows[1:], mission.items, strict=True):
        assert row[0] == str(item.seq)
        assert row[1] == MavCmd(item.command).name
        assert row[2].split()[0] == str(item.frame)
        if item.has_position:
            assert row[3] == f"{item.lat_deg:.7f}" and row[4] == f"{item.lon_deg:.7f}"
    takeoff = next(r for r in rows[1:] if r[1] == "NAV_TAKEOFF")
    assert takeoff[5] == _g(seed.scenario.mission.takeoff_alt_m)


def test_sweep_table_marks_the_minimum(seed, page):
    rows = _parse(page).tables["sweep"]
    assert len(rows) - 1 == len(seed.plan.sweep)
    minimum = [r for r in rows[1:] if r[5] == "converged (minimum)"]
    assert len(minimum) == 1
    assert minimum[0][3] == _g(seed.plan.line_integral)
    assert sum(r[5].startswith("failed") for r in rows[1:]) == sum(not s.converged for s in seed.plan.sweep)


def test_risk_for_each_admissible_speed(seed, page):
    rows = _parse(page).tables["speeds"][1:]
    # The seed's example flies V = 2 and V = 4: the faster halves the time and the risk.
    assert [r[0] for r in rows] == ["2", "4"]
    assert [r[2] for r in rows] == [_g(s.risk) for s in seed.plan.speed_risks]
    assert float(rows[0][2]) == pytest.approx(2 * float(rows[1][2]), rel=1e-5)
    assert [r[3] for r in rows] == [_g(s.success_probability) for s in seed.plan.speed_risks]


def test_validation_result(seed, page):
    assert validate_mission(seed.built.mission, seed.scenario) == ()
    assert "passes every check" in page
    bad = report_html(seed, violations=(Violation(seq=4, field="clearance", message="0.4 m < 0.5 m <here>"),))
    assert "1 violation:" in bad and "<li>item 4: clearance: 0.4 m &lt; 0.5 m &lt;here&gt;</li>" in bad
    assert "passes every check" not in bad


def test_scenario_name_is_escaped(page):
    assert NASTY not in page and "<script>" not in page
    assert html.escape(NASTY) in page
    assert re.search(r"<title>gcsplan report: seed &lt;script&gt;", page)
    assert "script" not in _parse(page).tags


def test_write_report_is_atomic_and_self_contained(seed, images, tmp_path):
    path = write_report(seed, tmp_path / "out", images, violations=(), version="1.0")
    assert path == tmp_path / "out" / "report.html"
    assert [p.name for p in path.parent.iterdir()] == ["report.html"]
    text = path.read_text(encoding="utf-8")
    assert text == report_html(seed, images, violations=(), version="1.0")
    assert not re.search(r'(src|href)="(?!data:)', text)  # nothing to fetch from elsewhere


def test_demo_report(tmp_path):
    result = plan_mission(gcsplan.load_scenario(ROOT / "gcsplan" / "data" / "demo.toml"))
    page = report_html(result, {"threat_field.png": plots.figure_png(plots.threat_field_figure(result))})
    parsed = _parse(page)
    assert len(parsed.images) == 1
    assert len(parsed.tables["mission"]) - 1 == len(result.built.mission)
    assert dict(parsed.tables["summary"][1:])["speed"] == "25 m/s"
    assert "<h2>Validation</h2>" in page
