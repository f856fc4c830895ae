"""``report.html``: one self-contained page about a pipeline run (plots inlined as base64 PNG).

:func:`report_html` builds the page as a string (no I/O): the summary table, the figures of
each line-of-sight site (:func:`site_rows`: the time it sees the flight, its risk share), the plots, the
sweep table (the seed's Fig. 2 as numbers), the risk for each admissible speed (the seed's
V = 2 / V = 4 comparison), the validation result and the mission table.  :func:`write_report`
writes it atomically.  Every text that reaches the page goes through :func:`html.escape`.

Figures are printed with :func:`fmt` (6 significant digits); lengths in metres, times in
seconds, speeds in m/s, latitudes and longitudes in degrees with 7 decimals (MISSION_ITEM_INT's
resolution), altitudes in metres in the item's frame.
"""

from __future__ import annotations

import base64
import html
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .atomicio import write_text_atomic
from .mission.items import MavCmd, MavFrame

if TYPE_CHECKING:
    from .mission.validate import Violation
    from .pipeline import MissionPlan

__all__ = ["PLOT_CAPTIONS", "fmt", "summary_rows", "site_rows", "report_html", "write_report"]

# Captions of the plots, by file name (the names :func:`gcsplan.plots.write_plots` writes).
PLOT_CAPTIONS: dict[str, str] = {
    "threat_field.png": "Threat field, the best path of each homotopy class and the chosen path (seed Fig. 1)",
    "sweep.png": "Ṽ·J_aux against Ṽ for each class; hollow markers did not converge (seed Fig. 2)",
    "profile.png": "Terrain, flown altitude, clearance and ceiling along the path (seed Fig. 4)",
    "trajectory_3d.png": "The 3D trajectory over the terrain, coloured by the hazard rate (seed Fig. 5)",
    "mission_map.png": "Mission items over the map, by frame, with the commanded speed",
}

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.text, th.text { text-align: left; }
tr.mark { background: #fff3c4; } figure { margin: 1em 0; } img { max-width: 100%; }
.ok { color: #186a18; } .bad { color: #a01010; }
"""


def fmt(value: float) -> str:
    """A figure as the report prints it: 6 significant digits (``%.6g``); ``-`` for NaN."""
    return "-" if isinstance(value, float) and math.isnan(value) else f"{value:.6g}"


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], *, text_columns: Sequence[int] = (),
           marked: Iterable[int] = (), cls: str = "") -> str:
    marked = set(marked)

    def cell(tag: str, i: int, value: str) -> str:
        c = ' class="text"' if i in text_columns else ""
        return f"<{tag}{c}>{_e(value)}</{tag}>"

    out = [f'<table class="{_e(cls)}">' if cls else "<table>",
           "<tr>" + "".join(cell("th", i, h) for i, h in enumerate(header)) + "</tr>"]
    for k, row in enumerate(rows):
        mark = ' class="mark"' if k in marked else ""
        out.append(f"<tr{mark}>" + "".join(cell("td", i, v) for i, v in enumerate(row)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def summary_rows(result: MissionPlan) -> tuple[tuple[str, str], ...]:
    """The summary table: ``(quantity, value with unit)`` pairs, figures as :func:`fmt` prints them."""
    plan, traj, built = result.plan, result.trajectory, result.built
    return (
        ("path length, flown (3D)", f"{fmt(traj.length_3d_m)} m"),
        ("path length, plan (2D)", f"{fmt(plan.path_length_m)} m"),
        ("flight time", f"{fmt(traj.flight_time_s)} s"),
        ("speed", f"{fmt(plan.speed_m_s)} m/s"),
        ("risk, 2D plan", fmt(plan.risk)),
        ("risk, 3D trajectory", fmt(traj.risk_3d)),
        ("success probability", fmt(math.exp(-traj.risk_3d))),
        ("line integral ∫ f dl", f"{fmt(plan.line_integral)} hazard·m"),
        ("mission items", str(len(built.mission))),
        ("min clearance, trajectory", f"{fmt(traj.min_clearance_m)} m"),
        ("min clearance, mission legs", f"{fmt(built.simplification.min_leg_clearance_m)} m"),
        ("max deviation from the trajectory", f"{fmt(built.max_deviation_m)} m"),
        ("active bound", str(result.active_bound)),
        ("altitude frame", str(built.altitude_frame)),
        ("autopilot", str(built.mission.autopilot)),
    )


def _command_name(command: int) -> str:
    try:
        return MavCmd(command).name
    except ValueError:
        return f"MAV_CMD {command}"


def _frame_name(frame: int) -> str:
    try:
        return f"{frame} {MavFrame(frame).name}"
    except ValueError:
        return str(frame)


def _sweep_section(result: MissionPlan) -> str:
    plan = result.plan
    converged = [k for k, s in enumerate(plan.sweep) if s.converged and math.isfinite(s.product)]
    best = min(converged, key=lambda k: plan.sweep[k].product, default=None)

    def sig(k: int) -> str:
        return ",".join(map(str, plan.candidates[k].signature)) if 0 <= k < len(plan.candidates) else str(k)

    rows = [
        (fmt(s.specified_speed_m), f"{s.candidate} ({sig(s.candidate)})", fmt(s.j_aux), fmt(s.product),
         fmt(s.terminal_miss_m), "converged" + (" (minimum)" if k == best else "") if s.converged
         else f"failed: {s.reason}")
        for k, s in enumerate(plan.sweep)
    ]
    table = _table(("Ṽ (m)", "class", "J_aux (1/s)", "Ṽ·J_aux (hazard·m)", "terminal miss (m)", "status"), rows,
                   text_columns=(1, 5), marked=() if best is None else (best,), cls="sweep")
    return (f"<h2>Sweep over the specified speed Ṽ</h2>\n<p>{sum(s.converged for s in plan.sweep)} of "
            f"{len(plan.sweep)} solves converged; admissible Ṽ {_e(fmt(plan.length_range_m[0]))} .. "
            f"{_e(fmt(plan.length_range_m[1]))} m.</p>\n{table}")


def _speed_section(result: MissionPlan) -> str:
    plan = result.plan
    rows = [(fmt(r.speed_m_s), fmt(r.flight_time_s), fmt(r.risk), fmt(r.success_probability))
            for r in plan.speed_risks]
    chosen = [k for k, r in enumerate(plan.speed_risks) if r.speed_m_s == plan.speed_m_s]
    table = _table(("V (m/s)", "T = Ṽ/V (s)", "risk J = T·J_aux", "success probability exp(-J)"), rows,
                   marked=chosen, cls="speeds")
    return ("<h2>Risk at each admissible speed</h2>\n<p>The chosen 2D path flown at each speed (the seed's "
            f"V = 2 / V = 4 comparison); the fastest, {_e(fmt(plan.speed_m_s))} m/s, is flown.</p>\n{table}")


def _validation_section(violations: Sequence[Violation]) -> str:
    if not violations:
        return '<h2>Validation</h2>\n<p class="ok">The mission passes every check (no violations).</p>'
    items = "\n".join(f"<li>{_e(v)}</li>" for v in violations)
    return (f'<h2>Validation</h2>\n<p class="bad">{len(violations)} violation{"s" if len(violations) != 1 else ""}'
            f":</p>\n<ul>\n{items}\n</ul>")


def _mission_section(result: MissionPlan) -> str:
    mission = result.built.mission
    times = mission.planned_time_s or (math.nan,) * len(mission)
    rows = []
    for item, t in zip(mission.items, times, strict=True):
        pos = item.has_position
        rows.append((str(item.seq), _command_name(item.command), _frame_name(item.frame),
                     f"{item.lat_deg:.7f}" if pos else "-", f"{item.lon_deg:.7f}" if pos else "-",
                     fmt(item.z_m) if pos else "-", fmt(float(t))))
    table = _table(("seq", "command", "frame", "lat (deg)", "lon (deg)", "alt (m, in frame)", "planned time (s)"),
                   rows, text_columns=(1, 2), cls="mission")
    return f"<h2>Mission</h2>\n{table}"


def site_rows(result: MissionPlan) -> tuple[tuple[str, ...], ...]:
    """Per site with line of sight, the report's row (figures as :func:`fmt` prints them).

    Site number, latitude and longitude (degrees), sensor height and judging height (metres
    above the terrain), range (metres), the seconds the site sees the flight judged at the
    altitude flown (:func:`gcsplan.site_threat.visible_time_s`) and that time's share of the
    flight, the site's share of ``risk_3d`` (:func:`gcsplan.site_threat.risk_3d_along`) and of
    the whole ``risk_3d`` in percent, and the 2D plan's risk from the site's softened planning
    field along the planned path (``∫ f dl / V``).  Empty without sites.
    """
    sites = result.scenario.threats.sites
    if not sites:
        return ()
    from .planner import line_integral_of_polyline
    from .site_threat import risk_3d_along, visible_time_s
    from .threats import ThreatField

    traj, plan = result.trajectory, result.plan
    flight_s = traj.flight_time_s
    rows = []
    for k, site in enumerate(sites):
        seen_s = visible_time_s(site, traj.xyz_m, traj.t_s)
        risk = risk_3d_along(site, traj.xyz_m, traj.t_s)
        planned = line_integral_of_polyline(ThreatField((site,)), plan.path_m) / plan.speed_m_s
        lat, lon = result.scenario.frame.enu_to_geodetic(site.x_m, site.y_m)
        share = 100.0 * risk / traj.risk_3d if traj.risk_3d > 0 else math.nan
        rows.append((str(k), f"{float(lat):.7f}", f"{float(lon):.7f}", fmt(site.sensor_height_m), fmt(site.target_height_m),
                     fmt(site.max_range_m), fmt(seen_s), fmt(100.0 * seen_s / flight_s if flight_s > 0 else math.nan),
                     fmt(risk), fmt(share), fmt(planned)))
    return tuple(rows)


def _sites_section(result: MissionPlan) -> str:
    rows = site_rows(result)
    if not rows:
        return ""
    table = _table(("site", "lat (deg)", "lon (deg)", "sensor (m above terrain)", "judged at (m above terrain)",
                    "range (m)", "visible (s)", "visible (% of flight)", "risk_3d share", "of risk_3d (%)",
                    "2D plan risk (softened field)"), rows, cls="sites")
    return ("<h2>Sites with line of sight</h2>\n<p>Each site sees the flight only where the line of sight from its "
            "sensor clears the terrain, judged at the altitude flown (the trajectory climbs above the planning "
            "height where the limits force it); the 2D plan used each site's softened viewshed at the judging "
            f"height.</p>\n{table}")


def _plots_section(images: dict[str, bytes]) -> str:
    out = ["<h2>Plots</h2>"]
    for name, data in images.items():
        caption = PLOT_CAPTIONS.get(name, name)
        b64 = base64.b64encode(data).decode("ascii")
        out.append(f'<figure><img src="data:image/png;base64,{b64}" alt="{_e(caption)}">'
                   f"<figcaption>{_e(caption)}</figcaption></figure>")
    return "\n".join(out)


def report_html(result: MissionPlan, images: dict[str, bytes] | None = None, *,
                violations: Sequence[Violation] | None = None, version: str = "") -> str:
    """The report page of ``result`` as HTML text (module docstring).

    ``images``: PNG bytes by file name (:func:`gcsplan.plots.render_plots`), inlined in order;
    ``None`` leaves the plots out.  ``violations``: the mission's validation result; ``None``
    runs :func:`gcsplan.mission.validate.validate_mission` against the scenario.  ``version``
    is printed in the page's footer.
    """
    if violations is None:
        from .mission.validate import validate_mission

        violations = validate_mission(result.built.mission, result.scenario)
    name = result.scenario.name
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>gcsplan report: {_e(name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>gcsplan report: {_e(name)}</h1>",
        f"<p>Scenario {_e(result.scenario.source)}.</p>",
        "<h2>Summary</h2>",
        _table(("quantity", "value"), summary_rows(result), text_columns=(0,), cls="summary"),
        _sites_section(result),
    ]
    notes = list(result.notes) + list(result.built.mission.notes)
    if notes:
        parts.append("<h3>Notes</h3>\n<ul>\n" + "\n".join(f"<li>{_e(n)}</li>" for n in notes) + "\n</ul>")
    if images:
        parts.append(_plots_section(images))
    parts += [_sweep_section(result), _speed_section(result), _validation_section(tuple(violations)),
              _mission_section(result)]
    parts.append(f"<footer><p>gcsplan {_e(version)}</p></footer>" if version else "")
    parts.append("</body></html>\n")
    return "\n".join(p for p in parts if p)


def write_report(result: MissionPlan, out_dir: str | os.PathLike[str], images: dict[str, bytes] | None = None, *,
                 violations: Sequence[Violation] | None = None, version: str = "") -> Path:
    """Write :func:`report_html` to ``out_dir/report.html`` atomically; return its path."""
    return write_text_atomic(Path(out_dir) / "report.html",
                             report_html(result, images, violations=violations, version=version))
