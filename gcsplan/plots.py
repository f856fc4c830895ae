"""Figures of a pipeline run (the seed's Figs. 1, 2, 4 and 5, and the mission on the map).

Each ``*_figure(result)`` takes a :class:`~gcsplan.pipeline.MissionPlan` and returns a
:class:`matplotlib.figure.Figure` built with the object-oriented API on an Agg canvas: no
pyplot, no global backend switch, nothing shown or written.  :func:`render_plots` turns them
into PNG bytes and :func:`write_plots` writes those files atomically.

Planar axes are in the scenario's length unit when it is kilometres, else metres (the seed's
example is in metres, the demo in kilometres); altitudes are metres AMSL, the line integral
``∫ f dl`` is hazard·m, as everywhere in gcsplan.  The planning view is the box around the
start, the goal and every candidate path, widened by a margin and clipped to the planning area.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from .atomicio import OutputSet
from .mission.items import MavCmd, MavFrame

if TYPE_CHECKING:
    from .pipeline import MissionPlan

__all__ = [
    "PLOT_FILES",
    "threat_field_figure",
    "sweep_figure",
    "profile_figure",
    "trajectory_3d_figure",
    "mission_map_figure",
    "figure_png",
    "render_plots",
    "write_plots",
]

# Artist ids (``Artist.get_gid()``) that tests and tools can find the plotted data by.
GID_CHOSEN_PATH = "chosen-path"
GID_SITE_SHADOW = "site-shadow"
GID_SITES = "sites"
GID_SWEEP_MINIMUM = "sweep-minimum"
GID_TRAJECTORY = "trajectory"

_GRID = 161          # threat-field samples along each side of the view
_SURFACE_GRID = 41   # terrain samples along each side in the 3D view
_MARGIN = 0.15       # of the view's larger side, around start, goal and candidates
_DPI = 110


def _length_unit(result: MissionPlan) -> tuple[float, str]:
    """``(metres per plotted unit, unit name)``: km for scenarios written in km, else m."""
    return (1000.0, "km") if result.scenario.unit_m >= 1000.0 else (1.0, "m")


def _new_figure(width_in: float = 7.5, height_in: float = 6.0) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _view_box_m(result: MissionPlan) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` metres around start, goal and every candidate path."""
    plan = result.plan
    pts = [np.asarray(plan.problem.start_m, float)[:, None], np.asarray(plan.problem.goal_m, float)[:, None],
           plan.path_m, *(c.path_m for c in plan.candidates)]
    xy = np.concatenate(pts, axis=1)
    x0, x1 = float(xy[0].min()), float(xy[0].max())
    y0, y1 = float(xy[1].min()), float(xy[1].max())
    pad = _MARGIN * max(x1 - x0, y1 - y0)
    box = [x0 - pad, x1 + pad, y0 - pad, y1 + pad]
    for limit in (plan.problem.area_m, result.scenario.area_m):
        if limit is not None:
            box = [max(box[0], limit[0]), min(box[1], limit[1]), max(box[2], limit[2]), min(box[3], limit[3])]
    return (box[0], box[1], box[2], box[3])


def _clip_to_terrain(result: MissionPlan, box: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    extent = result.scenario.terrain.extent_m
    if extent is None:
        return box
    return (max(box[0], extent[0]), min(box[1], extent[1]), max(box[2], extent[2]), min(box[3], extent[3]))


def _grid(box: tuple[float, float, float, float], n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Meshgrid ``(n, n)`` arrays X, Y (metres) over ``box``."""
    return np.meshgrid(np.linspace(box[0], box[1], n), np.linspace(box[2], box[3], n))


def _threat_grid(result: MissionPlan, box: tuple[float, float, float, float], n: int = _GRID):
    X, Y = _grid(box, n)
    F = result.scenario.threats.value(np.vstack((X.ravel(), Y.ravel()))).reshape(X.shape)
    return X, Y, F


def _class_label(signature: tuple[int, ...]) -> str:
    return "(" + ",".join(str(s) for s in signature) + ")"


# --------------------------------------------------------------------------- Fig. 1


def threat_field_figure(result: MissionPlan) -> Figure:
    """Filled contours of the hazard rate f with the candidate family and the chosen path (Fig. 1).

    The chosen path is the line with gid ``"chosen-path"``; its data are ``plan.path_m``
    in the plotted unit.  A site with line of sight shows its range (a dotted circle) and, hatched,
    the terrain's shadow: the cells in range it cannot see at its judging height (gid
    ``"site-shadow-K"`` for site ``K``), and the sites are white triangles (gid ``"sites"``).
    Each candidate (the best path of one homotopy class) is a thin
    line labelled with its class signature and line integral.
    """
    plan = result.plan
    scale, unit = _length_unit(result)
    box = _view_box_m(result)
    X, Y, F = _threat_grid(result, box)
    fig = _new_figure()
    ax = fig.add_subplot()
    filled = ax.contourf(X / scale, Y / scale, F, levels=24, cmap="magma_r")
    ax.contour(X / scale, Y / scale, F, levels=np.asarray(filled.levels)[::3], colors="k", linewidths=0.3, alpha=0.4)
    fig.colorbar(filled, ax=ax, label="hazard rate f (1/s)")
    others = ("tab:cyan", "tab:green", "white", "tab:olive", "tab:pink", "tab:gray", "tab:orange", "tab:red")
    for k, c in enumerate(c for c in plan.candidates if c.index != plan.chosen):
        style = "--" if c.converged else ":"
        ax.plot(c.path_m[0] / scale, c.path_m[1] / scale, style, color=others[k % len(others)], lw=1.4,
                label=f"class {_class_label(c.signature)}: ∫f dl = {c.line_integral:.4g}")
    chosen = plan.candidates[plan.chosen] if 0 <= plan.chosen < len(plan.candidates) else None
    sig = f" class {_class_label(chosen.signature)}" if chosen is not None else ""
    ax.plot(plan.path_m[0] / scale, plan.path_m[1] / scale, "-", color="tab:blue", lw=2.5, gid=GID_CHOSEN_PATH,
            label=f"chosen{sig}: ∫f dl = {plan.line_integral:.4g}")
    for k, site in enumerate(result.scenario.threats.sites):
        # The terrain's shadow: in range, but hidden from the sensor at the judging height.
        ax.contourf(site.grid_x_m / scale, site.grid_y_m / scale, site.shadow.astype(float), levels=[0.5, 1.5],
                    colors="none", hatches=["////"], gid=f"{GID_SITE_SHADOW}-{k}")
        ax.contour(site.grid_x_m / scale, site.grid_y_m / scale, site.shadow.astype(float), levels=[0.5],
                   colors="tab:blue", linewidths=0.6, alpha=0.7)
        ax.add_patch(Circle((site.x_m / scale, site.y_m / scale), site.max_range_m / scale, fill=False, ls=":",
                            color="tab:blue", lw=1.0, label="site range; hatched: hidden by the terrain" if k == 0 else None))
    centres = result.scenario.threats.centres_m
    if centres.shape[1]:
        ax.plot(centres[0] / scale, centres[1] / scale, "x", color="k", ms=6, label="threat centres")
    sites = result.scenario.threats.sites
    if sites:
        ax.plot([s.x_m / scale for s in sites], [s.y_m / scale for s in sites], "^", color="white", mec="k", ms=10,
                gid=GID_SITES, label="sites with line of sight")
    a, b = plan.problem.start_m, plan.problem.goal_m
    ax.plot([a[0] / scale], [a[1] / scale], "o", color="tab:green", ms=9, mec="k", label="start A")
    ax.plot([b[0] / scale], [b[1] / scale], "s", color="tab:red", ms=9, mec="k", label="goal B")
    ax.set_xlim(box[0] / scale, box[1] / scale)
    ax.set_ylim(box[2] / scale, box[3] / scale)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x east ({unit})")
    ax.set_ylabel(f"y north ({unit})")
    ax.set_title(f"{result.scenario.name}: threat field, candidate paths and the chosen path")
    ax.legend(loc="best", fontsize="small", framealpha=0.85)
    return fig


# --------------------------------------------------------------------------- Fig. 2


def sweep_figure(result: MissionPlan) -> Figure:
    """``Ṽ J_aux`` (the line integral, hazard·m) against ``Ṽ`` per homotopy class (Fig. 2).

    Converged solves are filled markers joined per class; failed ones hollow markers; the
    least converged product is the marker with gid ``"sweep-minimum"``.  The admissible
    lengths ``[Ṽ_min, Ṽ_max]`` are shaded.
    """
    plan = result.plan
    scale, unit = _length_unit(result)
    fig = _new_figure(10.0, 5.0)
    ax = fig.add_subplot()
    lo, hi = plan.length_range_m
    if math.isfinite(lo) and math.isfinite(hi):
        ax.axvspan(lo / scale, hi / scale, color="0.92", zorder=0, label="admissible Ṽ")
    colours = [f"C{i % 10}" for i in range(len(plan.candidates) or 1)]
    classes = sorted({s.candidate for s in plan.sweep})
    for k in classes:
        samples = sorted((s for s in plan.sweep if s.candidate == k), key=lambda s: s.specified_speed_m)
        colour = colours[k % len(colours)]
        sig = _class_label(plan.candidates[k].signature) if 0 <= k < len(plan.candidates) else str(k)
        ok = [s for s in samples if s.converged and math.isfinite(s.product)]
        bad = [s for s in samples if not s.converged and math.isfinite(s.product)]
        if ok:
            ax.plot([s.specified_speed_m / scale for s in ok], [s.product for s in ok], "o-", color=colour,
                    label=f"class {sig} converged")
        if bad:
            ax.plot([s.specified_speed_m / scale for s in bad], [s.product for s in bad], "o", mfc="none",
                    color=colour, label=f"class {sig} failed")
    converged = [s for s in plan.sweep if s.converged and math.isfinite(s.product)]
    if converged:
        best = min(converged, key=lambda s: s.product)
        ax.plot([best.specified_speed_m / scale], [best.product], "*", color="gold", mec="k", ms=18, zorder=5,
                gid=GID_SWEEP_MINIMUM, label=f"minimum: Ṽ = {best.specified_speed_m / scale:.5g} {unit},"
                f" ∫f dl = {best.product:.5g}")
    ax.set_xlabel(f"specified speed Ṽ = path length ({unit})")
    ax.set_ylabel("Ṽ·J_aux = ∫ f dl (hazard·m)")
    ax.set_title(f"{result.scenario.name}: sweep over the specified speed (seed Fig. 2)")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside right upper", fontsize="small")
    return fig


# --------------------------------------------------------------------------- Fig. 4


def profile_figure(result: MissionPlan) -> Figure:
    """Terrain along the path, the flown altitude, clearance and ceiling (metres AMSL) (Fig. 4).

    Over the horizontal distance along the path; the mission's waypoints are marked.
    """
    traj = result.trajectory
    scale, unit = _length_unit(result)
    s = np.asarray(traj.horizontal_distance_m) / scale
    ground = np.asarray(traj.terrain_m)
    fig = _new_figure(9.0, 4.8)
    ax = fig.add_subplot()
    base = float(min(ground.min(), traj.xyz_m[2].min()))
    span = float(max(ground.max() + traj.ceiling_m, traj.xyz_m[2].max()) - base) or 1.0
    floor = base - 0.08 * span
    ax.fill_between(s, floor, ground, color="#b59b7c", alpha=0.8, label="terrain")
    ax.plot(s, ground + traj.clearance_m, "--", color="tab:orange", lw=1.2,
            label=f"clearance floor (terrain + {traj.clearance_m:g} m)")
    ax.plot(s, ground + traj.ceiling_m, "--", color="tab:purple", lw=1.2,
            label=f"ceiling (terrain + {traj.ceiling_m:g} m)")
    ax.plot(s, traj.xyz_m[2], "-", color="tab:blue", lw=2.0, gid=GID_TRAJECTORY, label="flown altitude")
    idx = np.asarray(result.built.simplification.indices)
    if idx.size:
        ax.plot(s[idx], result.built.simplification.xyz_m[2], "o", color="k", ms=4, label="mission waypoints")
    ax.set_xlim(float(s[0]), float(s[-1]))
    ax.set_ylim(floor, base + 1.05 * span)
    ax.set_xlabel(f"horizontal distance along the path ({unit})")
    ax.set_ylabel("altitude (m AMSL)")
    ax.set_title(f"{result.scenario.name}: altitude profile (seed Fig. 4)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


# --------------------------------------------------------------------------- Fig. 5


def trajectory_3d_figure(result: MissionPlan) -> Figure:
    """The 3D trajectory above the terrain surface, coloured by the hazard rate f (Fig. 5)."""
    import matplotlib
    from matplotlib import cm, colors

    traj = result.trajectory
    scale, unit = _length_unit(result)
    box = _clip_to_terrain(result, _view_box_m(result))
    X, Y = _grid(box, _SURFACE_GRID)
    pts = np.vstack((X.ravel(), Y.ravel()))
    Z = np.asarray(result.scenario.terrain.height_m(pts), float).reshape(X.shape)
    F = result.scenario.threats.value(pts).reshape(X.shape)
    norm = colors.Normalize(vmin=float(F.min()), vmax=float(F.max()))
    cmap = matplotlib.colormaps["magma_r"]
    fig = _new_figure(8.0, 6.5)
    # mplot3d sorts artists by depth, which hides a line behind a surface it flies over: draw in order.
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.plot_surface(X / scale, Y / scale, Z, facecolors=cmap(norm(F)), rstride=1, cstride=1, linewidth=0,
                    antialiased=False, shade=False, alpha=0.8, zorder=1)
    x, y, z = traj.xyz_m
    ax.plot(x / scale, y / scale, np.asarray(traj.terrain_m), "-", color="0.15", lw=1.0, zorder=2,
            label="ground track")
    ax.plot(x / scale, y / scale, z, "-", color="tab:blue", lw=2.5, gid=GID_TRAJECTORY, zorder=3, label="trajectory")
    ax.scatter([x[0] / scale], [y[0] / scale], [z[0]], color="tab:green", s=50, zorder=4, label="start A")
    ax.scatter([x[-1] / scale], [y[-1] / scale], [z[-1]], color="tab:red", s=50, marker="s", zorder=4,
               label="goal B")
    mappable = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=ax, shrink=0.6, label="hazard rate f (1/s) on the terrain")
    ax.set_xlabel(f"x east ({unit})")
    ax.set_ylabel(f"y north ({unit})")
    ax.set_zlabel("altitude (m AMSL)")
    ax.set_title(f"{result.scenario.name}: 3D trajectory over the terrain (seed Fig. 5)")
    ax.legend(loc="upper left", fontsize="small")
    return fig


# --------------------------------------------------------------------------- mission map


def _frame_name(frame: int) -> str:
    try:
        return f"frame {frame} ({MavFrame(frame).name})"
    except ValueError:
        return f"frame {frame}"


def mission_map_figure(result: MissionPlan) -> Figure:
    """The mission's positioned items in longitude/latitude over the threat field.

    Items are coloured by MAV_FRAME and labelled with their seq (items at one position share
    a label); speed changes (``DO_CHANGE_SPEED``) are listed in the legend.
    """
    scenario, mission = result.scenario, result.built.mission
    frame = scenario.frame
    box = _view_box_m(result)
    X, Y, F = _threat_grid(result, box, 101)
    lat, lon = frame.enu_to_geodetic(X.ravel(), Y.ravel())
    LAT, LON = np.asarray(lat).reshape(X.shape), np.asarray(lon).reshape(X.shape)
    fig = _new_figure(8.0, 6.5)
    ax = fig.add_subplot()
    filled = ax.contourf(LON, LAT, F, levels=16, cmap="magma_r", alpha=0.6)
    fig.colorbar(filled, ax=ax, label="hazard rate f (1/s)")
    tlat, tlon = frame.enu_to_geodetic(result.trajectory.xyz_m[0], result.trajectory.xyz_m[1])
    ax.plot(tlon, tlat, "-", color="tab:blue", lw=1.0, alpha=0.8, label="trajectory")
    positioned = [it for it in mission.items if it.has_position and not (it.lat_deg == 0.0 and it.lon_deg == 0.0)]
    markers = "sov^D<>p"
    # Rarer frames (home, AMSL) drawn last and larger, so a shared position shows them.
    frames = sorted({it.frame for it in positioned}, key=lambda fr: -sum(it.frame == fr for it in positioned))
    for k, fr in enumerate(frames):
        its = [it for it in positioned if it.frame == fr]
        ax.plot([it.lon_deg for it in its], [it.lat_deg for it in its], markers[fr % len(markers)],
                ms=6 + 3 * k, mec="k", mfc=f"C{(fr + 2) % 10}", ls="none", zorder=3 + k,
                label=f"{_frame_name(fr)}: {len(its)} item{'s' if len(its) != 1 else ''}")
    groups: dict[tuple[float, float], list[int]] = {}
    for it in positioned:
        groups.setdefault((round(it.lon_deg, 7), round(it.lat_deg, 7)), []).append(it.seq)
    for (x, y), seqs in groups.items():
        ax.annotate(",".join(str(q) for q in seqs), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)
    handles, labels = ax.get_legend_handles_labels()
    for it in mission.items:
        if it.command == MavCmd.DO_CHANGE_SPEED:
            kind = {0: "airspeed", 1: "ground speed"}.get(int(it.param1), f"speed type {it.param1:g}")
            handles.append(Line2D([], [], ls="none"))
            labels.append(f"item {it.seq} DO_CHANGE_SPEED: {kind} {it.param2:g} m/s")
    if math.isfinite(mission.cruise_speed_m_s):
        handles.append(Line2D([], [], ls="none"))
        labels.append(f"planned speed {mission.cruise_speed_m_s:g} m/s")
    ax.legend(handles, labels, loc="best", fontsize="small", framealpha=0.85)
    lat0 = float(np.mean([it.lat_deg for it in positioned])) if positioned else frame.origin_lat_deg
    ax.set_aspect(1.0 / max(math.cos(math.radians(lat0)), 1e-6), adjustable="datalim")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(6))
    ax.set_xlabel("longitude (deg E)")
    ax.set_ylabel("latitude (deg N)")
    ax.set_title(f"{result.scenario.name}: {len(mission)} mission items ({mission.autopilot})")
    return fig


# --------------------------------------------------------------------------- files


PLOT_FILES: tuple[tuple[str, Callable[[MissionPlan], Figure]], ...] = (
    ("threat_field.png", threat_field_figure),
    ("sweep.png", sweep_figure),
    ("profile.png", profile_figure),
    ("trajectory_3d.png", trajectory_3d_figure),
    ("mission_map.png", mission_map_figure),
)


def figure_png(fig: Figure) -> bytes:
    """The PNG bytes of ``fig``."""
    buf = BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def render_plots(result: MissionPlan) -> dict[str, bytes]:
    """Every figure as PNG bytes, keyed by file name (``threat_field.png``, ... as :data:`PLOT_FILES`)."""
    return {name: figure_png(make(result)) for name, make in PLOT_FILES}


def write_plots(result: MissionPlan, out_dir: str | os.PathLike[str],
                images: dict[str, bytes] | None = None) -> list[Path]:
    """Write every figure as PNG into ``out_dir`` (created if needed); return the paths written.

    All figures are rendered before the first file is written, and the files are put in place
    together (:class:`gcsplan.atomicio.OutputSet`): a failure leaves the old figures or none.
    ``images``: already rendered bytes (from :func:`render_plots`) to write instead.
    """
    rendered = render_plots(result) if images is None else images
    with OutputSet(out_dir) as outputs:
        for name, _ in PLOT_FILES:
            outputs.write_bytes(name, rendered[name])
        return outputs.commit()
