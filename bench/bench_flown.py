"""Plans flown in ArduPlane SITL: the clearance kept as planned (straight legs) and as placed for the autopilot.

For the demo and rugged synthetic DEMs (tests/rugged_terrain.py), plans each scenario twice —
without a model of the autopilot (the legs keep the clearance) and with ArduPlane's model read
from the SITL's parameter file (``gcsplan.altitude_response``, pipeline step 6) — writes each
mission, rehearses it in the SITL (``gcsplan.rehearse_mission``, speed-up 10) and prints per run:
waypoints reached, the lowest flown clearance past the first waypoint (and as a share of the
requested), the fraction of the flight below the requested clearance, the flown altitude against
the model's prediction (p95 and worst below/above), against the legs (p95 of |deviation|), the
plan's and the rehearsal's wall time.

``--plan-only`` skips the SITL: it plans each case (and the seed's example) as planned and for
ArduPlane ``--repeats`` times and prints the best wall time of the plan, of its mission builds (the
pipeline's "mission" stage) in all and per build, how many builds the plan made, the waypoint count
and a digest of the mission's waypoints (equal digests: the same waypoints to the last bit), so two
versions of the builder compare in seconds.

``--fit`` fits the model's tracking lag on the demo's flight as planned (a grid over the lag, the
height-demand time constant held at the SITL's TECS_HDEM_TCONST) and prints the worst flown
altitude below the prediction: the figures behind ``MEASURED_TRACKING_LAG_S`` and
``PREDICTION_MARGIN_M``.

    python bench/bench_flown.py [--sitl BINARY] [--defaults PARM] [--only demo|rugged] [--fit]
    python bench/bench_flown.py --plan-only [--repeats N] [--only seed|demo|rugged]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from gcsplan.altitude_response import arduplane_response  # noqa: E402
from gcsplan.autopilot_limits import limits_from_parm_file  # noqa: E402
from gcsplan.mission.build import clear_caches  # noqa: E402
from gcsplan.mission.formats import write_mission  # noqa: E402
from gcsplan.pipeline import plan_mission  # noqa: E402
from gcsplan.planner import PlannerOptions  # noqa: E402
from gcsplan.rehearsal.run import rehearse_mission  # noqa: E402
from gcsplan.scenario import load_scenario, parse_scenario  # noqa: E402

from rugged_terrain import scenario_text, write_dem  # noqa: E402

#: Rugged cases: (DEM seed, route angle in radians, half route length in km), routes that plan.
RUGGED = ((1, 2.5, 6.0), (3, 1.4, 6.0))


def rugged_scenario(base: Path, seed: int, angle: float, r_km: float):
    """A rugged scenario like bench_rugged's, taking off to its clearance."""
    dem = base / f"dem{seed}.asc"
    if not dem.exists():
        write_dem(dem, seed)
    text = scenario_text(dem.name, start=(-r_km * math.cos(angle), -r_km * math.sin(angle)),
                         goal=(r_km * math.cos(angle), r_km * math.sin(angle)), speed=(18.0, 25.0), climb=4.0,
                         descent=3.0, clearance=60.0, ceiling=400.0, time_max=1600.0,
                         threats=((0.5, 0.5, 0.001),), max_length_km=16.0, takeoff_alt=60.0)
    return parse_scenario(text, source=f"rugged{seed}.toml", base_dir=base)


def fly(label: str, scenario, response, sitl: str, defaults: str, base: Path) -> dict:
    options = PlannerOptions(sweep_points=0)
    t0 = time.perf_counter()
    planned = plan_mission(scenario, planner_options=options, altitude_response=response)
    plan_s = time.perf_counter() - t0
    path = base / f"{label}.waypoints"
    write_mission(planned.built.mission, path)
    result = rehearse_mission(planned.built.mission, scenario, sitl=sitl, defaults=defaults, speedup=10.0)
    s = result.summary()
    pred = s["from_prediction_m"] or {}
    low = s["minimum_clearance"]["clearance_m"] if s["minimum_clearance"] else math.nan
    req = scenario.altitude.clearance_m
    print(f"{label:<18} {len(result.reached):>3}/{len(result.waypoints):<3} {low:7.1f} {100 * low / req:5.1f}% "
          f"{100 * s['fraction_below_requested']:6.2f}% {pred.get('p95', math.nan):6.2f} "
          f"{pred.get('most_below', math.nan):7.2f} {pred.get('most_above', math.nan):7.2f} "
          f"{s['vertical_deviation_m']['p95']:7.2f} {plan_s:6.1f} {s['wall_time_s']:6.1f} "
          f"{s['flight_time_s']:6.0f}", flush=True)
    return {"result": result, "planned": planned}


def fit(result) -> None:
    """Grid-fit the tracking lag on a flown result (time constant as the SITL's)."""
    from gcsplan.flown_clearance import predicted_along_track

    r0 = result.response
    track = result.track
    past = result.past_first_waypoint
    print("tracking lag s   rms m   worst below m   worst above m")
    best = None
    for lag in np.arange(0.0, 1.51, 0.25):
        r = dataclasses.replace(r0, tracking_lag_s=float(lag))
        speed = float(np.nanmedian(track.airspeed_m_s[past])) if np.isfinite(track.airspeed_m_s).any() else 20.0
        pred = predicted_along_track(result_mission[0], result_scenario[0], r, speed, result.xy_m, track.target_seq)
        d = (track.amsl_m - pred)[past]
        d = d[np.isfinite(d)]
        rms = float(np.sqrt(np.mean(d**2)))
        print(f"{lag:13.2f} {rms:7.2f} {d.min():15.2f} {d.max():15.2f}")
        if best is None or rms < best[0]:
            best = (rms, lag, d.min())
    assert best is not None
    print(f"best: tracking lag {best[1]:.2f} s (rms {best[0]:.2f} m); the flight fell {-best[2]:.2f} m below the "
          f"prediction at worst")


def plan_only(label: str, scenario, response, repeats: int) -> None:
    """Plan ``repeats`` times without flying; print the best plan and mission-stage times (s)."""
    options = PlannerOptions(sweep_points=0)
    best_plan = best_build = math.inf
    for _ in range(repeats):
        clear_caches()  # each plan's builds start cold, as in a new process
        t0 = time.perf_counter()
        planned = plan_mission(scenario, planner_options=options, altitude_response=response)
        best_plan = min(best_plan, time.perf_counter() - t0)
        builds = [s for name, s in planned.timings_s if name == "mission"]
        best_build = min(best_build, sum(builds))
    wps = [(it.lat_deg, it.lon_deg, it.z_m) for it in planned.built.mission.items]
    digest = hashlib.sha256(np.array(wps, dtype=float).tobytes()).hexdigest()[:12]
    print(f"{label:<20} {best_plan:7.3f} {best_build:8.3f} {1e3 * best_build / max(1, len(builds)):8.1f} {len(builds):6d} "
          f"{len(planned.built.simplification.indices):5d} {digest}", flush=True)


result_mission: list = []
result_scenario: list = []


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sitl", default=str(ROOT.parent / "shared" / "sitl" / "arduplane"))
    ap.add_argument("--defaults", default=str(ROOT.parent / "shared" / "sitl" / "plane.parm"))
    ap.add_argument("--only", choices=("seed", "demo", "rugged"), help="seed: with --plan-only only")
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--plan-only", action="store_true", help="plan without the SITL; print plan and build times")
    ap.add_argument("--repeats", type=int, default=3, help="with --plan-only: best of this many plans (default 3)")
    args = ap.parse_args()
    if args.plan_only:
        response = arduplane_response(limits_from_parm_file(args.defaults))
        print(f"{'run':<20} {'plan s':>7} {'builds s':>8} {'ms/build':>8} {'builds':>6} {'wps':>5} digest")
        with tempfile.TemporaryDirectory() as tmp:
            base = Path(tmp)
            cases = []
            if args.only in (None, "seed"):
                cases.append(("seed", load_scenario(ROOT / "examples" / "seed-example.toml")))
            if args.only in (None, "demo"):
                cases.append(("demo", load_scenario(ROOT / "gcsplan" / "data" / "demo.toml")))
            if args.only in (None, "rugged"):
                cases += [(f"rugged{seed}", rugged_scenario(base, seed, angle, r)) for seed, angle, r in RUGGED]
            for name, sc in cases:
                plan_only(f"{name} as planned", sc, None, args.repeats)
                plan_only(f"{name} for ArduPlane", sc, response, args.repeats)
        return
    if not Path(args.sitl).exists():
        sys.exit(f"bench_flown: {args.sitl}: no SITL binary (--sitl)")
    response = arduplane_response(limits_from_parm_file(args.defaults))
    print(f"model: {response}")
    print(f"{'run':<18} {'reached':>7} {'min m':>7} {'share':>6} {'below':>7} {'p95 m':>6} {'below m':>7} "
          f"{'above m':>7} {'legs95':>7} {'plan s':>6} {'wall s':>6} {'flight':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        cases = []
        if args.only in (None, "demo"):
            cases.append(("demo", load_scenario(ROOT / "gcsplan" / "data" / "demo.toml")))
        if args.only in (None, "rugged") and not args.fit:
            cases += [(f"rugged{seed}", rugged_scenario(base, seed, angle, r)) for seed, angle, r in RUGGED]
        for name, sc in cases:
            plain = fly(f"{name} as planned", sc, None, args.sitl, args.defaults, base)
            if args.fit:
                result_mission.append(plain["planned"].built.mission)
                result_scenario.append(sc)
                fit(plain["result"])
                return
            fly(f"{name} for ArduPlane", sc, response, args.sitl, args.defaults, base)


if __name__ == "__main__":
    main()
