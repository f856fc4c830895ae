"""Scaling of the 2D stage with the number of threats: exact sums against :mod:`gcsplan.far_field` (issue 12).

For n = 10, 100, 1000, 2000 threats of :func:`fmm_baseline.random_threat_field` (seed 1, a 20 km
square, half gaussians, half rational-smooth with 1/rho^2 tails), each run in its own process
(so that its peak memory is its own):

* ``plan_path`` on A = (1000, 1000), B = (19000, 19000), length <= 30 km, sweep off: wall-clock
  seconds and peak RSS (``VmHWM``), with the field summed exactly (``exact``) and as
  :class:`~gcsplan.threats.ThreatField` does by default (``auto``: exactly below
  ``FAR_FIELD_MIN_SOURCES`` radial sources, by the far-field method from there on);
* the line integral of the ``auto`` plan, and the same path integrated with the exact field
  (their relative difference is the method's effect on the value), and the exact plan's
  line integral where it was run;
* field throughput, points x sources per second, for value-and-gradient at 4000 random points
  of the square: exact, and the method once its boxes are built (``warm``) and including the
  builds (``cold``).

``python bench/bench_many_threats.py`` runs everything but the exact plan at 2000 threats
(about two minutes here; ``--exact-max 2000`` adds it, ~1.5-2 min more); ``--quick`` stops at
1000 threats; ``--crossover`` times both ways at 100 .. 1000 threats with the method forced on.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gcsplan.planner import PlannerOptions, PlanningProblem, plan_path
from gcsplan.threats import FAR_FIELD_MIN_SOURCES, ThreatField

from fmm_baseline import random_threat_field

_START, _GOAL, _LENGTH = (1000.0, 1000.0), (19000.0, 19000.0), 30_000.0


def _peak_rss_kib() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return -1


def _field(n: int, mode: str) -> ThreatField:
    base = random_threat_field(n, 20_000.0, 1)
    return ThreatField(base.sources, far_field={"exact": False, "auto": None, "far": True}[mode])


def _integral(field: ThreatField, path: np.ndarray) -> float:
    """``∫ f dl`` along the polyline ``path`` ``(2, m)`` by 8-point Gauss-Legendre per segment."""
    t, w = np.polynomial.legendre.leggauss(8)
    t, w = 0.5 * (t + 1.0), 0.5 * w
    d = np.diff(path, axis=1)
    pts = path[:, :-1, None] + d[:, :, None] * t
    f = field.value(pts.reshape(2, -1)).reshape(d.shape[1], t.size)
    return float(np.hypot(*d) @ (f @ w))


def _one(n: int, mode: str, plan: bool) -> dict:
    """One process's measurements (a JSON-able dict)."""
    out: dict = {"n": n, "mode": mode}
    rng = np.random.default_rng(7)
    xy = rng.uniform(0.0, 20_000.0, (2, 4000))
    field = _field(n, mode)
    t = time.perf_counter()
    field.value_and_gradient(xy)
    cold = time.perf_counter() - t
    t = time.perf_counter()
    field.value_and_gradient(xy)
    warm = time.perf_counter() - t
    out["pairs_per_s_cold"] = xy.shape[1] * n / cold
    out["pairs_per_s_warm"] = xy.shape[1] * n / warm
    out["far_field"] = bool(field._far)
    if plan:
        field = _field(n, mode)  # fresh: the plan builds its own boxes
        problem = PlanningProblem(threats=field, start_m=np.array(_START), goal_m=np.array(_GOAL), speed_range_m_s=(15.0, 25.0),
                                  time_range_s=(0.0, 1e9), max_length_m=_LENGTH)
        t = time.perf_counter()
        result = plan_path(problem, PlannerOptions(sweep_points=0))
        out["plan_s"] = time.perf_counter() - t
        out["line_integral"] = float(result.line_integral)
        path = np.asarray(result.path_m, dtype=float)
        out["path_integral_method"] = _integral(field, path)
        out["path_integral_exact"] = _integral(_field(n, "exact"), path)
    out["peak_rss_kib"] = _peak_rss_kib()
    return out


def _run(n: int, mode: str, plan: bool = True) -> dict:
    cmd = [sys.executable, __file__, "--one", str(n), "--mode", mode] + ([] if plan else ["--no-plan"])
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="stop at 1000 threats")
    ap.add_argument("--exact-max", type=int, default=2000, help="run the exact plan up to this many threats")
    ap.add_argument("--crossover", action="store_true", help="plan times exact vs the method forced on, 100 .. 1000 threats")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="auto", help=argparse.SUPPRESS)
    ap.add_argument("--no-plan", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one is not None:
        print(json.dumps(_one(args.one, args.mode, not args.no_plan)))
        return 0
    if args.crossover:
        print("threats   exact plan s   far-field plan s   ratio   rel. diff of J")
        for n in (100, 200, 400, 700, 1000):
            e, f = _run(n, "exact"), _run(n, "far")
            print(f"{n:7d}   {e['plan_s']:12.2f}   {f['plan_s']:16.2f}   {e['plan_s'] / f['plan_s']:5.2f}   "
                  f"{(f['line_integral'] - e['line_integral']) / e['line_integral']:+.2e}")
        return 0
    sizes = (10, 100, 1000) if args.quick else (10, 100, 1000, 2000)
    print(f"plan_path, sweep off, A {_START} -> B {_GOAL}, length <= {_LENGTH:.0f} m; "
          f"the method from {FAR_FIELD_MIN_SOURCES} radial sources (auto)")
    print("threats  mode   method  plan s   peak MiB   J (plan)          J exact on its path   rel.diff   "
          "exact plan J      rel.diff   Mpairs/s exact  method warm  cold")
    for n in sizes:
        auto = _run(n, "auto")
        exact = _run(n, "exact", plan=n <= args.exact_max)
        j, je = auto["line_integral"], auto["path_integral_exact"]
        rel_path = (auto["path_integral_method"] - je) / je
        if "line_integral" in exact:
            ex_j = f"{exact['line_integral']:16.10g}  {(j - exact['line_integral']) / exact['line_integral']:+.2e}"
        else:
            ex_j = f"{'(not run)':>16s}  {'':9s}"
        print(f"{n:7d}  auto   {'far' if auto['far_field'] else 'exact':6s}  {auto['plan_s']:6.2f}   {auto['peak_rss_kib'] / 1024:8.1f}   "
              f"{j:16.10g}  {je:16.10g}      {rel_path:+.2e}   {ex_j}   {exact['pairs_per_s_warm'] / 1e6:12.1f}  "
              f"{auto['pairs_per_s_warm'] / 1e6:10.1f}  {auto['pairs_per_s_cold'] / 1e6:5.1f}")
        if "plan_s" in exact:
            print(f"{n:7d}  exact  exact   {exact['plan_s']:6.2f}   {exact['peak_rss_kib'] / 1024:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
