"""Benchmark of line-of-sight threat sites (issue 15): the viewshed, the field's build and its evaluation.

On a synthetic rugged relief (hills up to ~900 m, ridges, a 30 m grid covering the range):

* :func:`gcsplan.viewshed.viewshed` for a site with a range of 10, 20 and 40 km (about
  670^2, 1330^2 and 2670^2 cells), best of ``--repeats`` wall-clock seconds and the fraction
  of the range seen.  Issue 15's target: 20 km at 30 m in under 1 s.
* its accuracy: on 1500 random cells of the 20 km viewshed, how many differ from an
  independent brute-force line of sight (scipy's bilinear terrain sampled every 3 m), and
  by how much their lines of sight clear or meet the terrain.
* the build of a :class:`gcsplan.site_threat.SiteThreat` (viewshed, softening, law, spline)
  for 20 km, and, for comparison, fitting scipy's ``RectBivariateSpline`` (kx = ky = 3, the
  interpolating bicubic spline) to the same node values: its build time and its undershoot
  below 0 next to the shadows (the quasi-interpolant SiteThreat uses cannot undershoot).
* evaluation cost per point (nanoseconds) of ``value`` and of value + gradient + Hessian on
  10^5 random points in the range (and along a straight path), against a one-source ``rational_smooth`` ThreatField and against
  RectBivariateSpline's six ``ev`` calls; and ``visibility_at`` (a ray test per 3D point).

* planning (issue 15's second target): three sites (a ``rational_smooth`` law each, 15 km
  range) over the 42 km relief, a 38 km route, planned with the masked field and with the
  same laws unmasked, without the sweep (``sweep_points = 0``, what ``gcsplan plan`` does
  without ``--plot``) and with it (8, the default): wall-clock seconds of
  :func:`gcsplan.planner.plan_path` for each, their ratio, their risks, and both paths' risk
  under the masked field.  Target: masked within 2x of unmasked.  The same laws as sites that
  see everywhere (judged 10 km above the terrain) separate the cost of the representation from
  that of the shadows.  Then where each plan's time goes (global stage, polish with its
  objective evaluations, BVP solves, the field's value+gradient calls).  ``--variants`` also plans on
  smoother (softening 120, 240 m) and coarser (60, 120, 240 m grid) site fields and prints how
  much riskier each path is under the exact field than the exact field's own optimum.

* the whole planning command (issue 15's second target as a user meets it): ``gcsplan plan`` as a
  process on a scenario file with the relief as a 30 m GeoTIFF (in the frame's own metres), the
  three sites as ``model = "site"`` threats and the same route, against the same scenario with the
  three laws as plain ``rational_smooth`` threats: best wall-clock seconds of ``--repeats`` runs
  each, their ratio (target: 2x), and where each run's time goes (summary.json's ``timings_s``
  stages; the rest is the start-up and loading the DEM and, masked, building the sites); then each
  trajectory's risk under the sites judged at the altitude flown, the unmasked one's too, and the
  masked scenario's with the sites judged 100, 150 and 250 m above the terrain instead of at the
  clearance, and judged where flown (``target_height_m = "flown"``, :func:`flown`).

Run from the repository root: ``python bench/bench_viewshed.py`` (about a minute);
``--only-planning [--variants]`` for the planning figures alone, ``--only-scenario`` for the command's.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline, RegularGridInterpolator

from gcsplan.errors import GcsplanError
from gcsplan.planner import PathPlan, PlannerOptions, PlanningProblem, line_integral_of_polyline, plan_path
from gcsplan.site_threat import RadarLaw, SiteThreat
from gcsplan.threats import RationalSmoothThreat, ThreatField
from gcsplan.viewshed import viewshed

_T = TypeVar("_T")
CELL_M = 30.0


def relief(range_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A rugged synthetic relief on a 30 m grid of half-width ``range_m`` + 1 km: ``(x (n,), y (n,), h (n, n))``."""
    half = range_m + 1000.0
    x = np.arange(-half, half + CELL_M / 2, CELL_M)
    rng = np.random.default_rng(15)
    gx, gy = np.meshgrid(x, x, sparse=True)
    h = 200.0 + np.zeros((x.size, x.size))
    for _ in range(int(40 * (half / 20_000.0) ** 2) + 10):
        cx, cy = rng.uniform(-half, half, 2)
        s = rng.uniform(400.0, 3000.0)
        h += rng.uniform(50.0, 600.0) * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    for _ in range(6):
        ang, off, height = rng.uniform(0, math.pi), rng.uniform(-half, half), rng.uniform(100.0, 300.0)
        across = gx * math.cos(ang) + gy * math.sin(ang) - off
        h += height * np.exp(-(across / 250.0) ** 2)
    return x, x.copy(), h


def best(fn: Callable[[], _T], repeats: int) -> tuple[float, _T]:
    """The best wall-clock time (seconds) of ``repeats`` calls of ``fn`` and its last result."""
    times = []
    out: _T
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def accuracy(x: NDArray[np.float64], y: NDArray[np.float64], h: NDArray[np.float64], seen: NDArray[np.bool_],
             repeats: int) -> None:
    """Print how often the 20 km viewshed disagrees with a brute-force line of sight (scipy's bilinear, 3 m steps)."""
    del repeats
    terrain = RegularGridInterpolator((y, x), h, method="linear")
    z0 = float(terrain([[0.0, 0.0]])[0]) + 10.0
    re = 4.0 / 3.0 * 6_371_000.0
    rng = np.random.default_rng(2)
    i, j = rng.integers(0, x.size, 4000), rng.integers(0, y.size, 4000)
    keep = np.hypot(x[i], y[j]) <= 20_000.0
    i, j = i[keep][:1500], j[keep][:1500]
    margins = np.empty(i.size)
    t0 = time.perf_counter()
    for k in range(i.size):
        d = math.hypot(x[i[k]], y[j[k]])
        t = np.linspace(0.0, 1.0, max(3, int(d / 3.0)))[1:-1]
        ground = terrain(np.stack([y[j[k]] * t, x[i[k]] * t], axis=-1)) - (d * t) ** 2 / (2 * re)
        line = z0 + (h[j[k], i[k]] + 30.0 - d * d / (2 * re) - z0) * t
        margins[k] = np.min(line - ground)
    wrong = seen[j, i] != (margins > 0)
    print(f"  accuracy, 20 km: {wrong.sum()} of {i.size} random cells differ from a brute-force line of sight"
          f" ({time.perf_counter() - t0:.1f} s); their margins {np.round(np.sort(np.abs(margins[wrong])), 2).tolist()} m;"
          f" {np.mean(np.abs(margins) < 1.0):.1%} of cells graze within 1 m")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only-planning", action="store_true", help="only the planning figures")
    parser.add_argument("--only-scenario", action="store_true", help="only the whole command's figures")
    parser.add_argument("--variants", action="store_true",
                        help="also plan on smoother and coarser site fields and judge the paths under the exact one")
    args = parser.parse_args()
    repeats = max(1, args.repeats)
    if args.only_planning:
        planning(*relief(20_000.0), repeats=min(repeats, 2), variants=args.variants)
        return
    if args.only_scenario:
        scenario(*relief(20_000.0), repeats=repeats)
        return

    print(f"viewshed, {CELL_M:g} m grid, sensor 10 m, target 30 m above the terrain, earth 4/3")
    seen_20km = np.zeros((0, 0), dtype=bool)
    for range_m in (10_000.0, 20_000.0, 40_000.0):
        x, y, h = relief(range_m)
        t, seen = best(lambda x=x, y=y, h=h, r=range_m: viewshed(  # type: ignore[misc]
            x, y, h, (0.0, 0.0), sensor_height_m=10.0, target_height_m=30.0, max_range_m=r,
            earth_radius_m=4.0 / 3.0 * 6_371_000.0), repeats)
        cells = int((np.hypot(*np.meshgrid(x, y, sparse=True)) <= range_m).sum())
        print(f"  {range_m / 1000:4.0f} km: {x.size}^2 grid, {cells:9d} cells in range, {t:6.3f} s,"
              f" {1e9 * t / cells:5.0f} ns/cell, {seen.sum() / cells:5.1%} seen")
        if range_m == 20_000.0:
            seen_20km = seen

    x, y, h = relief(20_000.0)
    accuracy(x, y, h, seen_20km, repeats)
    law = RadarLaw(a=1e-3, r0_m=4000.0)

    def build() -> SiteThreat:
        return SiteThreat(x_m=0.0, y_m=0.0, law=law, sensor_height_m=10.0, target_height_m=30.0,
                          max_range_m=20_000.0, grid_x_m=x, grid_y_m=y, grid_heights_m=h)

    t_build, site = best(build, repeats)
    print(f"SiteThreat build, 20 km: {t_build:.3f} s (viewshed, softening {site.softening_m:g} m, law, spline)")
    wx, wy = site.window_axes_m
    nodes = site.visibility * radar_law_nodes(law, wx, wy)
    t_rbs, rbs = best(lambda: RectBivariateSpline(wy, wx, nodes, kx=3, ky=3, s=0), 1)
    probe = np.linspace(-19_000.0, 19_000.0, 2001)
    dense = rbs(probe, probe)
    print(f"RectBivariateSpline fit to the same {nodes.shape[1]}x{nodes.shape[0]} nodes: {t_rbs:.3f} s;"
          f" its undershoot min f = {dense.min():.3g} /s (peak {nodes.max():.3g}); SiteThreat's min is 0 by construction")

    rng = np.random.default_rng(1)
    n = 100_000
    ang, r = rng.uniform(0, 2 * math.pi, n), 19_000.0 * np.sqrt(rng.uniform(0, 1, n))
    p = np.stack([r * np.cos(ang), r * np.sin(ang)])
    t_line = np.linspace(0.0, 1.0, n)
    path = np.stack([-15_000.0 + 30_000.0 * t_line, -8_000.0 + 16_000.0 * t_line])  # neighbouring points, as a path
    field = ThreatField((RationalSmoothThreat(x_m=0.0, y_m=0.0, a=1e-3, b=1.0, c=1e-8, d=1e-8, n=2.0),))
    rows = [
        ("SiteThreat value", lambda: site.value(p)),
        ("SiteThreat value+gradient+Hessian", lambda: site.evaluate(p, order=2)),
        ("SiteThreat value, points along a path", lambda: site.value(path)),
        ("SiteThreat derivatives, points along a path", lambda: site.evaluate(path, order=2)),
        ("rational_smooth ThreatField value", lambda: field.value(p)),
        ("rational_smooth ThreatField derivatives", lambda: field.derivatives(p)),
        ("RectBivariateSpline value", lambda: rbs.ev(p[1], p[0])),
        ("RectBivariateSpline 6 ev (f, grad, Hessian)",
         lambda: [rbs.ev(p[1], p[0], dx=a, dy=b) for a, b in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))]),
    ]
    print(f"evaluation, {n} points in range (ns/point, best of {repeats})")
    for name, fn in rows:
        t, _ = best(fn, repeats)
        print(f"  {name:45s} {1e9 * t / n:7.0f}")
    m = 5000
    z = 600.0 + 400.0 * rng.uniform(0, 1, m)
    t, seen3d = best(lambda: site.visibility_at(p[:, :m], z), repeats)
    print(f"  {'SiteThreat visibility_at (3D ray test)':45s} {1e9 * t / m:7.0f}  ({seen3d.mean():.1%} seen, {m} points)")
    planning(x, y, h, repeats=min(repeats, 2), variants=args.variants)
    scenario(x, y, h, repeats=repeats)


_SITES_M = ((-6000.0, -5000.0), (4000.0, 6000.0), (9000.0, -3000.0))


def _site_laws() -> list[RationalSmoothThreat]:
    return [RationalSmoothThreat(x_m=sx, y_m=sy, a=2e-3, b=1.0, c=1 / 3000.0**2, d=1 / 3000.0**2, n=2.0) for sx, sy in _SITES_M]


def _sites(x: NDArray[np.float64], y: NDArray[np.float64], h: NDArray[np.float64], every: int = 1,
           softening_m: float | None = None, target_height_m: float = 50.0, max_range_m: float = 15_000.0) -> ThreatField:
    """The three sites masked, on every ``every``-th node of the relief, softened by ``softening_m`` (default 2 steps)."""
    return ThreatField(tuple(
        SiteThreat(x_m=sx, y_m=sy, law=law, sensor_height_m=10.0, target_height_m=target_height_m, max_range_m=max_range_m,
                   grid_x_m=x[::every], grid_y_m=y[::every], grid_heights_m=h[::every, ::every], softening_m=softening_m)
        for (sx, sy), law in zip(_SITES_M, _site_laws(), strict=True)))


def _problem(field: ThreatField) -> PlanningProblem:
    return PlanningProblem(threats=field, start_m=np.array([-15_000.0, -12_000.0]), goal_m=np.array([15_000.0, 12_000.0]),
                           speed_range_m_s=(15.0, 25.0), time_range_s=(0.0, 1920.0),
                           area_m=(-20_000.0, 20_000.0, -20_000.0, 20_000.0))


def _timed_plan(field: ThreatField, sweep_points: int, repeats: int) -> tuple[float, PathPlan | str]:
    """Best wall-clock seconds of ``repeats`` plans and the last plan (or the error's text)."""
    try:
        return best(lambda: plan_path(_problem(field), PlannerOptions(sweep_points=sweep_points)), repeats)
    except GcsplanError as exc:
        return math.nan, str(exc)


def planning(x: NDArray[np.float64], y: NDArray[np.float64], h: NDArray[np.float64], repeats: int = 1,
             variants: bool = False) -> None:
    """Print the planning times and risks of three sites masked and unmasked (module docstring).

    With and without the sweep (``sweep_points`` 0: ``gcsplan plan`` without ``--plot``; 8, the
    default, with it); each risk also under the exact masked field.  ``variants``: the masked
    field planned smoother (softening 120, 240 m) or on a coarser grid (60, 120, 240 m), each
    path's risk under the exact field against the exact optimum's.
    """
    t0 = time.perf_counter()
    truth = _sites(x, y, h)
    build = time.perf_counter() - t0
    unmasked = ThreatField(tuple(_site_laws()))
    route = float(np.hypot(30_000.0, 24_000.0))
    print(f"planning, 3 sites (built in {build:.2f} s), route {route / 1000:.1f} km, T2 1920 s at 25 m/s (best of {repeats})")

    def exact_risk(plan: PathPlan) -> float:
        return line_integral_of_polyline(truth, plan.path_m) / plan.speed_m_s

    exact = math.nan
    for sweep in (0, 8):
        times = {}
        for name, fld in (("unmasked", unmasked), ("masked", truth)):
            seconds, plan = _timed_plan(fld, sweep, repeats)
            times[name] = seconds
            if isinstance(plan, str):
                print(f"  sweep {sweep}  {name:9s} failed: {plan}")
                continue
            if name == "masked":
                exact = exact_risk(plan)
            print(f"  sweep {sweep}  {name:9s} {seconds:6.2f} s, length {plan.path_length_m / 1000:.2f} km, risk {plan.risk:.4g}"
                  f" (under the masked field {exact_risk(plan):.4g})")
        print(f"  sweep {sweep}  masked / unmasked: {times['masked'] / times['unmasked']:.1f}x (target: 2x)")
    # The same laws through the site machinery (viewshed, softening, spline) with nothing hidden:
    # what the representation costs apart from the shadows.
    for label, fld in (("seen everywhere (judged 10 km up), 15 km range", _sites(x, y, h, target_height_m=10_000.0)),
                       ("seen everywhere, 30 km range (no edge in the area)",
                        _sites(x, y, h, target_height_m=10_000.0, max_range_m=30_000.0))):
        seconds, plan = _timed_plan(fld, 0, repeats)
        if isinstance(plan, str):
            print(f"  sweep 0  {label}: failed: {plan}")
            continue
        print(f"  sweep 0  sites {label}: {seconds:.2f} s, risk {plan.risk:.4g}")
    breakdown(truth, unmasked)
    if not variants:
        return
    print("  planning fields smoother than the exact one (sweep 0): time, risk under the exact field, change vs the exact optimum")
    for label, every, soft in (("softening 120 m", 1, 120.0), ("softening 240 m", 1, 240.0),
                               ("grid 60 m", 2, None), ("grid 120 m", 4, None), ("grid 240 m", 8, None)):
        seconds, plan = _timed_plan(_sites(x, y, h, every, soft), 0, 1)
        if isinstance(plan, str):
            print(f"    {label:16s} failed: {plan}")
            continue
        r = exact_risk(plan)
        print(f"    {label:16s} {seconds:6.2f} s, risk {r:.4g} ({100.0 * (r / exact - 1.0):+.0f} %)")


def _scenario_text(masked: bool) -> str:
    """The planning benchmark's problem as a scenario file over ``relief.tif``: sites, or their laws unmasked."""
    lines = ['name = "three-sites"', "[frame]", "origin = { lat = 36.59, lon = -84.25 }", 'units = "m"', "[route]",
             "start = { x = -15000.0, y = -12000.0 }", "goal = { x = 15000.0, y = 12000.0 }",
             "area = { x_min = -20000.0, x_max = 20000.0, y_min = -20000.0, y_max = 20000.0 }"]
    for (sx, sy), law in zip(_SITES_M, _site_laws(), strict=True):
        lines += ["[[threats]]", 'model = "site"' if masked else 'model = "rational_smooth"', f"at = {{ x = {sx!r}, y = {sy!r} }}"]
        if masked:
            lines += ['law = "rational_smooth"', "sensor_height_m = 10.0", "max_range = 15000.0", "target_height_m = 50.0"]
        lines += [f"a = {law.a!r}", f"b = {law.b!r}", f"c = {law.c!r}", f"d = {law.d!r}", f"n = {law.n!r}"]
    lines += ["[vehicle]", "speed_m_s = [15.0, 25.0]", "flight_time_s = [0.0, 1920.0]", "max_climb_m_s = 4.0",
              "max_descent_m_s = 3.0", "[terrain]", 'source = "relief.tif"', 'crs = "local"', "[altitude]",
              "clearance_m = 50.0", "ceiling_m = 1500.0", 'frame = "relative"', "[mission]", 'autopilot = "ardupilot"',
              "max_items = 700", "takeoff_alt_m = 50.0", 'end = "rtl"']
    return "\n".join(lines) + "\n"


def scenario(x: NDArray[np.float64], y: NDArray[np.float64], h: NDArray[np.float64], repeats: int = 3) -> None:
    """Print ``gcsplan plan``'s wall-clock seconds on the masked and the unmasked scenario (module docstring)."""
    import rasterio
    from rasterio.transform import from_origin

    with tempfile.TemporaryDirectory(prefix="gcsplan-bench-") as tmp:
        root = Path(tmp)
        with rasterio.open(root / "relief.tif", "w", driver="GTiff", width=x.size, height=y.size, count=1,
                           dtype="float32", transform=from_origin(x[0] - CELL_M / 2, y[-1] + CELL_M / 2, CELL_M, CELL_M)) as dst:
            dst.write(h[::-1].astype(np.float32), 1)
        print(f"gcsplan plan, the planning scenario over a {x.size}^2 GeoTIFF of {CELL_M:g} m (best of {repeats} processes)")
        seconds = {}
        for name, masked in (("unmasked", False), ("masked", True)):
            (root / f"{name}.toml").write_text(_scenario_text(masked))
            runs = []
            for _ in range(repeats):
                out = root / f"out-{name}"
                t0 = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "gcsplan", "plan", str(root / f"{name}.toml"), "--out", str(out),
                                       "--quiet"], check=False, capture_output=True, text=True, timeout=600)
                wall = time.perf_counter() - t0
                if done.returncode != 0:
                    print(f"  {name}: failed ({done.returncode}): {done.stderr.strip()}")
                    return
                summary = json.loads((out / "summary.json").read_text())
                runs.append((wall, summary))
            wall, summary = min(runs, key=lambda r: r[0])
            seconds[name] = wall
            stages = summary["timings_s"]
            rest = wall - sum(stages.values())
            parts = ", ".join(f"{k} {v:.2f}" for k, v in stages.items() if v >= 0.005)
            print(f"  {name:9s} {wall:5.2f} s: {parts}; start-up, loading and writing {rest:.2f}"
                  f" (risk_3d {summary['risk_3d']:.4g})")
        print(f"  masked / unmasked: {seconds['masked'] / seconds['unmasked']:.2f}x (target: 2x)")
        flown(root)


def flown(root: Path) -> None:
    """Print each planned trajectory's risk under the three sites judged at the altitude flown.

    The unmasked scenario's trajectory judged by the masked sites (its own ``risk_3d`` knows no
    shadows), and the masked scenario planned again with the sites judged 100, 150 and 250 m
    above the terrain instead of at the clearance (50 m), and judged where flown
    (``target_height_m = "flown"``, with its time and note): where the trajectory must fly above
    the clearance, the default judging height misjudges the shadows it is planned into.
    """
    from gcsplan.scenario import load_scenario
    from gcsplan.site_threat import risk_3d_along, visible_time_s

    sites = load_scenario(root / "masked.toml").threats.sites
    text = (root / "masked.toml").read_text()
    runs = [("unmasked", root / "out-unmasked"), ("masked at 50 m", root / "out-masked")]
    for label, value in (("100 m", "100.0"), ("150 m", "150.0"), ("250 m", "250.0"), ("flown", '"flown"')):
        name = f"masked at {label}"
        (root / "judged.toml").write_text(text.replace("target_height_m = 50.0", f"target_height_m = {value}"))
        out = root / f"out-{label.replace(' ', '')}"
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "gcsplan", "plan", str(root / "judged.toml"), "--out", str(out), "--quiet"],
                              check=False, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            print(f"  {name}: failed ({done.returncode}): {done.stderr.strip()}")
            continue
        if label == "flown":
            notes = json.loads((out / "summary.json").read_text())["notes"]
            judged = [n for n in notes if n.startswith("sites judged where flown")]
            print(f"  judged where flown: {time.perf_counter() - t0:.2f} s (one process); {judged[0] if judged else 'no note'}")
        runs.append((name, out))
    print("  flown, under the three sites judged at the altitude flown (risk; seconds seen per site; mean height above the terrain)")
    for name, out in runs:
        table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
        t, xyz, ground = table[:, 0], table[:, 1:4].T, table[:, 6]
        risk = sum(risk_3d_along(site, xyz, t) for site in sites)
        seen = ", ".join(f"{visible_time_s(site, xyz, t):.0f}" for site in sites)
        print(f"    {name:16s} risk {risk:.4g}; seen {seen} s; {float(np.mean(xyz[2] - ground)):.0f} m")


def breakdown(masked: ThreatField, unmasked: ThreatField) -> None:
    """Print where the time of a plan (sweep 0) goes, masked and unmasked: the global stage, the polish, the BVP.

    Wall-clock seconds of the planner's stages (its module functions wrapped for the run):
    the grid graph and homotopy classes, the polish (calls, objective evaluations and the
    points each evaluation samples), the BVP solves (how many converged), the field's
    evaluations of order 1 (what the polish asks for) and the rest.
    """
    import gcsplan.planner.polish as polish
    import gcsplan.planner.solve as solve

    names = [(solve, "build_grid_graph"), (solve, "homotopy_grid_paths"), (solve, "polish_path"), (polish, "_objective"),
             (polish, "_objective_hessian"), (solve, "_fixed"), (solve, "_free")]
    saved = [(mod, name, getattr(mod, name)) for mod, name in names]
    saved_eval = ThreatField._evaluate
    acc: dict[str, list[float]] = {}

    def wrapped(key: str, fn: Callable[..., object]) -> Callable[..., object]:
        def call(*args: object, **kwargs: object) -> object:
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            slot = acc.setdefault(key, [0, 0.0, 0])
            slot[0] += 1
            slot[1] += time.perf_counter() - t0
            slot[2] += int(getattr(out, "converged", 0))
            return out
        return call

    def evaluate(self: ThreatField, xy_m: ArrayLike, order: int):
        t0 = time.perf_counter()
        out = saved_eval(self, xy_m, order)
        slot = acc.setdefault(f"eval{order}", [0, 0.0, 0])
        slot[0] += 1
        slot[1] += time.perf_counter() - t0
        slot[2] += np.shape(xy_m)[1]
        return out

    print("  where the time goes (sweep 0, best of 3): seconds")
    try:
        for mod, name, fn in saved:
            setattr(mod, name, wrapped(name, fn))
        ThreatField._evaluate = evaluate  # type: ignore[method-assign]
        for label, fld in (("unmasked", unmasked), ("masked", masked)):
            best_run: tuple[float, dict[str, list[float]]] | None = None
            for _ in range(3):
                acc.clear()
                t0 = time.perf_counter()
                plan_path(_problem(fld), PlannerOptions(sweep_points=0))
                total = time.perf_counter() - t0
                if best_run is None or total < best_run[0]:
                    best_run = (total, {k: list(v) for k, v in acc.items()})
            assert best_run is not None
            total, a = best_run
            z = [0, 0.0, 0]
            glob = a.get("build_grid_graph", z)[1] + a.get("homotopy_grid_paths", z)[1]
            pol, obj, newton = a.get("polish_path", z), a.get("_objective", z), a.get("_objective_hessian", z)
            fixed, free = a.get("_fixed", z), a.get("_free", z)
            ev1 = a.get("eval1", z)
            bvp = fixed[1] + free[1]
            print(f"    {label:8s} total {total:.3f}: global stage {glob:.3f}; polish {pol[1]:.3f} ({pol[0]:.0f} polishes,"
                  f" {obj[0]:.0f} L-BFGS-B evaluations, {obj[1]:.3f} in them; {newton[0]:.0f} Newton evaluations with"
                  f" the Hessian, {newton[1]:.3f} in them); BVP {bvp:.3f} ({fixed[0] + free[0]:.0f} solves,"
                  f" {fixed[2] + free[2]:.0f} converged); rest {total - glob - pol[1] - bvp:.3f}")
            ev2 = a.get("eval2", z)
            print(f"    {'':8s} field value+gradient: {ev1[0]:.0f} calls, {ev1[2]:.0f} points, {ev1[1]:.3f} s"
                  f" ({1e9 * ev1[1] / max(ev1[2], 1):.0f} ns/point); with the Hessian: {ev2[0]:.0f} calls,"
                  f" {ev2[2]:.0f} points, {ev2[1]:.3f} s")
    finally:
        for mod, name, fn in saved:
            setattr(mod, name, fn)
        ThreatField._evaluate = saved_eval  # type: ignore[method-assign]


def radar_law_nodes(law: RadarLaw, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """The radar law at the nodes ``(y.size, x.size)`` of axes ``x``, ``y`` around the origin."""
    gx, gy = np.meshgrid(x, y)
    return law.a / (1.0 + (np.hypot(gx, gy) / law.r0_m) ** 4)


if __name__ == "__main__":
    main()
