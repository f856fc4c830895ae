"""Planner benchmark: the whole ``gcsplan plan`` against fast marching, and the planner's scaling.

Run ``python bench/bench_planner.py`` (needs the ``bench`` extra: scikit-fmm; about ten minutes
on 2 cores; ``--quick`` skips the 1000- and 2000-threat rows of the scaling table).  Timings are
wall-clock seconds, best of 3 (the machine is shared: compare ratios taken in the same run).

**The issue's table** (issue 12).  Cases: the seed's example (``examples/seed-example.toml``),
three 10-threat fields over 20 km (two with a 30 km length bound, one in a 20 km square
planning area) and the 100-threat field over 20 km (30 km bound; and in the square area).  The
10- and 100-threat scenarios are written to a temporary directory as TOML (flat terrain).  For
each case:

* ``gcsplan`` whole process: ``gcsplan plan <scenario> --out <dir> --quiet`` (imports, scenario,
  2D plan, speed, 3D trajectory, mission files);
* ``gcsplan`` in-process: :func:`gcsplan.plan_mission` on the loaded scenario (the API user),
  placed for ArduPlane's default altitude control as ``gcsplan plan`` places an ArduPilot fixed
  wing's mission (so the 3D-length re-plan, and the 2D problem solved last, are the command's),
  and its 2D stage alone (:func:`gcsplan.planner.plan_path` on the problem the pipeline solved);
* the truth: ``tests/reference_optimum.py`` (its Richardson-extrapolated value) of the 2D problem
  the pipeline solved last (``MissionPlan.problem``: the 3D-length re-plan may have tightened
  the scenario's bound slightly), and gcsplan's relative error against it;
* fast marching (``bench/fmm_baseline.py``): for each ``rtol`` in 1e-3, 1e-4, 1e-5 the first grid
  (cells along the box's longer side, doubled from 50) whose traced path is within ``rtol`` of
  the truth; "in-process" is the search on that grid alone (the field on the grid, scikit-fmm,
  the trace; for a length bound the ``λ`` search started from gcsplan's ``λ``), "whole process"
  is a ``python`` process that imports the baseline and runs that same search.  Ratios are
  fast marching's time over gcsplan's, printed only where gcsplan itself is within ``rtol``.

Processes run with a bytecode cache (``PYTHONDONTWRITEBYTECODE`` dropped, ``PYTHONPYCACHEPREFIX`` in
the temporary directory), as an installed package has its ``.pyc`` files.

Targets at 1e-4 (issue 12): 10-threat fields >= 3x as whole processes and >= 10x in-process; the
100-threat field >= 1x and >= 2x; the seed's example >= 4x at 1e-5; the seed's example under
0.7 s as a whole process; the 2D stage <= 0.1 s on 10 threats, <= 0.5 s on 100.

**The scaling table**: :func:`plan_path` (sweep off) on ``random_threat_field(n, 20 km)`` with a
30 km bound for n = 10, 100, 1000, 2000, each in its own process: seconds (one run) and the
process's peak resident memory (``VmHWM`` of ``/proc/self/status``, Linux), with its value
before the plan (imports, field) in brackets.  Target: <= 5 s at 2000 threats.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tests"))

from gcsplan import load_scenario, plan_mission  # noqa: E402
from gcsplan.altitude_response import arduplane_response  # noqa: E402
from gcsplan.autopilot_limits import ARDUPLANE_DEFAULTS, limits_from_parameters  # noqa: E402
from gcsplan.flown_clearance import flown_clearance_applies  # noqa: E402
from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path  # noqa: E402
from gcsplan.threats import GaussianThreat, RationalSmoothThreat  # noqa: E402

from fmm_baseline import fmm_bounded, fmm_solve, random_threat_field  # noqa: E402
from reference_optimum import reference_optimum  # noqa: E402

RTOLS = (1e-3, 1e-4, 1e-5)
SIDE_M = 20_000.0
CORE = PlannerOptions(sweep_points=0)

# One fast-marching search as its own process: the case is rebuilt from its name.
_FMM_PROCESS = """
import sys, math
sys.path.insert(0, {here!r})
import numpy as np
from fmm_baseline import fmm_bounded, fmm_solve, random_threat_field, seed_field
name, cells, bound, lam, truth, rtol = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
box = tuple(float(v) for v in sys.argv[7:11])
if name == "seed":
    field, a, b = seed_field(), np.array([-3.0, -4.0]), np.array([3.0, 3.0])
else:
    count, seed = (int(v) for v in name.split(":"))
    field, a, b = random_threat_field(count, {side!r}, seed), np.array([1000.0, 1000.0]), np.array([19000.0, 19000.0])
if math.isfinite(bound):
    fmm_bounded(field, a, b, box, cells, bound, target=truth, rtol=rtol, first_multiplier=lam)
else:
    fmm_solve(field, a, b, box, cells)
"""


def best_of(fn, repeats=3):
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


# Processes run with a bytecode cache, as an installed package has (pip compiles .pyc files): a shell
# with PYTHONDONTWRITEBYTECODE set would have every process compile gcsplan (and the baseline) from
# source, ~0.05-0.1 s each.  The best of the repeats is a run from the warmed cache.
_PROCESS_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
_PROCESS_ENV["PYTHONPYCACHEPREFIX"] = os.path.join(tempfile.gettempdir(), f"gcsplan-bench-pycache-{os.getuid()}")


def process_seconds(argv, repeats=3) -> float:
    """Best wall-clock time of the command ``argv`` (it must succeed)."""
    def run():
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_PROCESS_ENV)
    return best_of(run, repeats)[0]


def threat_toml(t) -> str:
    if isinstance(t, GaussianThreat):
        return (f'[[threats]]\nmodel = "gaussian"\nat = {{ x = {t.x_m!r}, y = {t.y_m!r} }}\n'
                f"alpha = {t.alpha!r}\nbeta = {t.beta!r}\ngamma = {t.gamma!r}\n")
    assert isinstance(t, RationalSmoothThreat)
    return (f'[[threats]]\nmodel = "rational_smooth"\nat = {{ x = {t.x_m!r}, y = {t.y_m!r} }}\n'
            f"a = {t.a!r}\nb = {t.b!r}\nc = {t.c!r}\nd = {t.d!r}\nn = {t.n!r}\n")


def field_scenario(path: Path, name: str, field, max_length_m=None, area=False) -> Path:
    """A 20 km scenario over flat terrain: A = (1, 1) km, B = (19, 19) km, 15-25 m/s."""
    route = ['start = { x = 1000.0, y = 1000.0 }', 'goal = { x = 19000.0, y = 19000.0 }']
    if max_length_m is not None:
        route.append(f"max_length = {max_length_m!r}")
    if area:
        route.append(f"area = {{ x_min = 0.0, x_max = {SIDE_M!r}, y_min = 0.0, y_max = {SIDE_M!r} }}")
    text = "\n".join([
        f'name = "{name}"', "", "[frame]", "origin = { lat = 36.4, lon = -84.5 }", 'units = "m"', "",
        "[route]", *route, "", *(threat_toml(t) for t in field.sources),
        "[vehicle]", "speed_m_s = [15.0, 25.0]", "max_climb_m_s = 5.0", "max_descent_m_s = 4.0", "",
        "[terrain]", 'source = "flat"', "elevation_m = 300.0", "",
        "[altitude]", "clearance_m = 100.0", "ceiling_m = 400.0", 'frame = "relative"', "",
        "[mission]", 'autopilot = "ardupilot"', "tolerance_m = 10.0", "max_items = 700", "takeoff_alt_m = 40.0",
        'end = "rtl"', "",
    ])
    path.write_text(text)
    return path


def fmm_ladder(problem: PlanningProblem, box, truth: float, lam: float, max_cells: int):
    """``{rtol: (cells, seconds)}`` for every rtol the baseline met on the grids 50, 100, ... ``max_cells``."""
    met: dict[float, tuple[int, float]] = {}
    cells = 50
    max_length_m = problem.max_length_m
    while cells <= max_cells and len(met) < len(RTOLS):
        tightest = min(r for r in RTOLS if r not in met)
        if max_length_m is not None and math.isfinite(max_length_m):
            run = fmm_bounded(problem.threats, problem.start_m, problem.goal_m, box, cells, max_length_m,
                              target=truth, rtol=tightest, first_multiplier=lam)
            history = run.history
        else:
            r = fmm_solve(problem.threats, problem.start_m, problem.goal_m, box, cells)
            history = ((r.seconds, r.line_integral if r.traced else math.inf),)
        for rtol in RTOLS:
            if rtol not in met:
                for seconds, value in history:
                    if abs(value - truth) <= rtol * abs(truth):
                        met[rtol] = (cells, seconds)
                        break
        cells *= 2
    return met


def case(title: str, scenario_path: Path, fmm_name: str, fmm_box, max_cells: int, reference_kwargs, rows: list):
    print(f"\n{title}", flush=True)
    exe = shutil.which("gcsplan", path=str(Path(sys.executable).parent)) or "gcsplan"
    with tempfile.TemporaryDirectory() as out:
        whole = process_seconds([exe, "plan", str(scenario_path), "--out", out, "--quiet"])
        summary = json.loads((Path(out) / "summary.json").read_text())
    sc = load_scenario(scenario_path)
    response = arduplane_response(limits_from_parameters(ARDUPLANE_DEFAULTS, "ArduPlane's defaults")) \
        if flown_clearance_applies(sc) else None
    t_api, result = best_of(lambda: plan_mission(sc, planner_options=CORE, altitude_response=response))
    problem = result.problem
    t_2d, core = best_of(lambda: plan_path(problem, CORE))
    t = time.perf_counter()
    bound = problem.max_length_m if problem.max_length_m is not None and math.isfinite(problem.max_length_m) else None
    ref = reference_optimum(problem.threats, problem.start_m, problem.goal_m, bound, **reference_kwargs)
    truth = ref.extrapolated_line_integral
    t_ref = time.perf_counter() - t
    err = (result.plan.line_integral - truth) / truth
    err_cli = (summary["line_integral"] - truth) / truth
    lam = max(core.multiplier_per_s, 0.0) if math.isfinite(core.multiplier_per_s) else 0.0
    print(f"  truth {truth:.10g} (reference, {t_ref:.0f} s; 2D bound {bound if bound else 'none'} m)")
    print(f"  gcsplan whole process {whole:7.3f} s   plan_mission {t_api:7.3f} s   2D stage {t_2d:7.3f} s;"
          f" error {err:+.1e} (CLI {err_cli:+.1e}), {core.active_bound}, {len(core.candidates)} candidates")
    met = fmm_ladder(problem, fmm_box, truth, lam, max_cells)
    print("  rtol   fmm cells  fmm in-process  fmm process   ratio process  ratio in-process")
    for rtol in RTOLS:
        if rtol not in met:
            print(f"  {rtol:.0e}  not met up to {max_cells} cells")
            rows.append((title, rtol, None, None, None, None, whole, t_api, t_2d, abs(err) <= rtol))
            continue
        cells, seconds = met[rtol]
        fmm_whole = process_seconds([sys.executable, "-c", _FMM_PROCESS.format(here=str(HERE), side=SIDE_M), fmm_name,
                                     str(cells), repr(bound if bound else math.inf), repr(lam), repr(truth), repr(rtol),
                                     *(repr(v) for v in fmm_box)])
        ok = abs(err) <= rtol
        r_proc = f"{fmm_whole / whole:8.2f}x" if ok else "   (gcsplan not within rtol)"
        r_api = f"{seconds / t_api:8.2f}x" if ok else ""
        print(f"  {rtol:.0e}  {cells:8d}  {seconds:10.3f} s  {fmm_whole:9.3f} s  {r_proc:>14s}  {r_api:>14s}", flush=True)
        rows.append((title, rtol, cells, seconds, fmm_whole, None, whole, t_api, t_2d, ok))
    return rows


_SCALING_PROCESS = """
import sys, math, time
sys.path.insert(0, {here!r})
import numpy as np
from fmm_baseline import random_threat_field
from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path
n = int(sys.argv[1])
problem = PlanningProblem(threats=random_threat_field(n, {side!r}, 2024), start_m=np.array([1000.0, 1000.0]),
                          goal_m=np.array([19000.0, 19000.0]), speed_range_m_s=(15.0, 25.0),
                          time_range_s=(0.0, math.inf), max_length_m=30e3)
def high_water_mb():
    # VmHWM, not ru_maxrss: Linux keeps ru_maxrss across exec, so a child reports its parent's peak.
    with open("/proc/self/status") as f:
        return next(float(line.split()[1]) / 1024.0 for line in f if line.startswith("VmHWM:"))
base = high_water_mb()
t = time.perf_counter()
plan = plan_path(problem, PlannerOptions(sweep_points=0))
seconds = time.perf_counter() - t
peak = high_water_mb()
print(seconds, base, peak, plan.line_integral, plan.active_bound, len(plan.candidates))
"""


def scaling(counts) -> None:
    """The scaling table: each row in its own process (peak RSS, ``VmHWM``, before and after the plan)."""
    print("\nscaling: plan_path, sweep off, random_threat_field(n, 20 km), 30 km bound; one run per row in its own process")
    print("  threats   seconds   peak RSS MB (after imports and field)   line integral    bound        candidates")
    for n in counts:
        out = subprocess.run([sys.executable, "-c", _SCALING_PROCESS.format(here=str(HERE), side=SIDE_M), str(n)],
                             check=True, capture_output=True, text=True).stdout.split()
        seconds, base, peak, value = (float(v) for v in out[:4])
        print(f"  {n:7d}  {seconds:8.2f}  {peak:8.1f} ({base:6.1f})                      {value:.10g}  {out[4]:11s}"
              f"  {out[5]}", flush=True)


def main() -> None:
    quick = "--quick" in sys.argv[1:]
    rows: list = []
    case("seed example (examples/seed-example.toml: 4 threats, length <= 14.561)", ROOT / "examples" / "seed-example.toml",
         "seed", (-10.0, 10.0, -10.0, 10.0), 1600, {}, rows)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        square = (0.0, SIDE_M, 0.0, SIDE_M)
        for seed in (1, 7):
            path = field_scenario(tmp / f"ten-{seed}.toml", f"ten-{seed}", random_threat_field(10, SIDE_M, seed), 30e3)
            case(f"10 threats over 20 km (seed {seed}, length <= 30 km)", path, f"10:{seed}",
                 (-5000.0, SIDE_M + 5000.0, -5000.0, SIDE_M + 5000.0), 3200, {}, rows)
        path = field_scenario(tmp / "ten-area.toml", "ten-area", random_threat_field(10, SIDE_M, 1), area=True)
        case("10 threats in a 20 km square area (seed 1, no length bound)", path, "10:1", square, 3200,
             {"box_m": square}, rows)
        hundred = random_threat_field(100, SIDE_M, 2024)
        path = field_scenario(tmp / "hundred.toml", "hundred", hundred, 30e3)
        case("100 threats over 20 km (length <= 30 km)", path, "100:2024",
             (-5000.0, SIDE_M + 5000.0, -5000.0, SIDE_M + 5000.0), 1600, {}, rows)
        path = field_scenario(tmp / "hundred-area.toml", "hundred-area", hundred, area=True)
        case("100 threats in a 20 km square area (no length bound)", path, "100:2024", square, 3200,
             {"box_m": square}, rows)
    scaling((10, 100) if quick else (10, 100, 1000, 2000))


if __name__ == "__main__":
    main()
