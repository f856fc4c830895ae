"""What terrain feasibility costs on rugged DEMs: plans that need no speed search against those that do.

For several rugged synthetic DEMs (tests/rugged_terrain.py: ridges 300-1000 m high with flanks of
30-60 %, 3 arc-second geographic grids) and routes across them, plan each scenario twice: with
the vertical limits loose enough that the top speed flies (the baseline: one envelope, no
fallback) and with the scenario's own limits (speed search, re-plans, other paths).  Prints the
wall time of each, the ratio, what held the speed down and which fallbacks ran.

    python bench/bench_rugged.py
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from gcsplan.errors import GcsplanError
from gcsplan.pipeline import plan_mission
from gcsplan.planner import PlannerOptions
from gcsplan.scenario import parse_scenario

from rugged_terrain import scenario_text, write_dem


def main() -> None:
    options = PlannerOptions(sweep_points=0)
    print(f"{'case':>6} {'loose s':>8} {'own s':>8} {'ratio':>6}  speed  limited by / outcome")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        for seed in range(4):
            write_dem(base / f"dem{seed}.asc", seed)
            for k, angle in enumerate((0.3, 1.4, 2.5)):
                r = 6.0
                text = scenario_text(f"dem{seed}.asc", start=(-r * math.cos(angle), -r * math.sin(angle)),
                                     goal=(r * math.cos(angle), r * math.sin(angle)), speed=(18.0, 25.0),
                                     climb=4.0, descent=3.0, clearance=60.0, ceiling=400.0, time_max=1600.0,
                                     threats=((0.5, 0.5, 0.001),), max_length_km=16.0)
                sc = parse_scenario(text, source=f"s{seed}.toml", base_dir=base)
                loose = dataclasses.replace(sc, altitude=dataclasses.replace(sc.altitude, ceiling_m=5000.0))
                times = []
                outcome = ""
                for case in (loose, sc):
                    t0 = time.perf_counter()
                    try:
                        res = plan_mission(case, planner_options=options)
                        outcome = f"{res.speed.speed_m_s:5.2f}  {res.speed.description}; {len(res.notes)} notes"
                    except GcsplanError as exc:
                        outcome = f"  -    refused: {str(exc)[:70]}"
                    times.append(time.perf_counter() - t0)
                print(f"{seed}.{k:<4} {times[0]:8.2f} {times[1]:8.2f} {times[1] / times[0]:6.2f}  {outcome}")


if __name__ == "__main__":
    main()
