"""Start-up benchmark: the whole ``gcsplan plan`` of the seed's example as a process, and its floors.

Run ``python bench/bench_startup.py [--repeats N]`` (default 7).  Wall-clock seconds, best of N
(the machine is shared: compare figures taken in the same run).  Issue 12's targets: the default
plan of ``examples/seed-example.toml`` under 0.7 s as a whole process; ``gcsplan plan --help`` and
``import gcsplan`` within 0.1 s of the scipy floor.

Printed, each as its own process (``python -m gcsplan`` is the console script's code path):

* ``python -c pass``: the interpreter alone;
* the scipy floors: ``from scipy.integrate import solve_bvp`` (the issue's, from when the BVP was
  scipy's; a plan no longer imports scipy.integrate, scipy.interpolate or scipy.optimize), and the
  scipy packages a plan needs imported together: ``scipy.sparse.csgraph`` for the grid geodesics
  (it loads ``scipy.sparse.linalg`` itself), ``scipy.linalg`` (LAPACK's banded solvers) for the
  collocation BVP's Newton steps and the polish; every scipy import pays scipy's own ~0.1 s
  array-API set-up;
* ``import gcsplan``, ``python -m gcsplan plan --help``;
* the seed's plan, ``python -m gcsplan plan examples/seed-example.toml --out DIR --quiet``;
* the seed's plan with ``-X importtime``: the seconds spent importing, and the planner's stages
  from ``--verbose`` (one run), so that what is left above the floor can be read off;
* the command's own work: the imports of the gcsplan and pyproj modules a seed plan loads, and the
  first ``gcsplan.cli.main`` of the seed's plan, both timed in a fresh process whose scipy is
  already imported (best of N), and what is left of the process above the floor, those imports and
  that work; and ``cli.main`` run again in one process (its caches warm: lower than a user's run).

Bytecode: a process started with ``PYTHONDONTWRITEBYTECODE`` set (as in some CI shells) compiles
every gcsplan module from source on each start (~0.05-0.1 s).  An installed package has its
``.pyc`` files (pip compiles them), so the figures are taken with a bytecode cache: the variable
removed and ``PYTHONPYCACHEPREFIX`` pointed at a temporary directory warmed by one run first.  The
seed's plan is also printed without the cache when the variable was set.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "examples" / "seed-example.toml"
FLOOR_BVP = "from scipy.integrate import solve_bvp"
ISSUE_FLOOR = f"scipy floor (the issue's): {FLOOR_BVP}"
FLOOR_PLAN = "import scipy.linalg, scipy.sparse.csgraph, scipy.sparse.linalg"


def seconds(argv: list[str], env: dict[str, str]) -> float:
    """The wall time (s) of one run of ``argv``, which must succeed."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def best_seconds(commands: list[list[str]], env: dict[str, str], repeats: int) -> list[float]:
    """The least wall time (s) of each command over ``repeats`` rounds, the commands interleaved in
    each round (a load that comes and goes on a shared machine weighs on all of them alike)."""
    best = [float("inf")] * len(commands)
    for _ in range(repeats):
        for k, argv in enumerate(commands):
            best[k] = min(best[k], seconds(argv, env))
    return best


def import_seconds(argv: list[str], env: dict[str, str]) -> float:
    """Seconds spent importing (the top-level rows of ``-X importtime``) in one run of ``argv``."""
    err = subprocess.run([sys.executable, "-X", "importtime", *argv], check=True, env=env, cwd=tempfile.gettempdir(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True).stderr
    total_us = 0
    for line in err.splitlines():
        parts = line.split("|")
        if line.startswith("import time:") and len(parts) == 3 and parts[2].startswith(" ") and not parts[2].startswith("  "):
            try:
                total_us += int(parts[1])
            except ValueError:
                continue  # the header row
    return total_us / 1e6


WARM = """
import contextlib, io, sys, time
from gcsplan.cli import main
argv, runs = sys.argv[2:], int(sys.argv[1])
best = float("inf")
for k in range(runs + 1):
    with contextlib.redirect_stdout(io.StringIO()):
        t0 = time.perf_counter()
        main(argv)
        if k:  # the first run pays the imports and first calls
            best = min(best, time.perf_counter() - t0)
print(best)
"""


def warm_seconds(argv: list[str], env: dict[str, str], repeats: int) -> float:
    """The least wall time (s) of ``gcsplan.cli.main(argv)`` run again in one process: the command's own work."""
    out = subprocess.run([sys.executable, "-c", WARM, str(repeats), *argv], check=True, env=env, cwd=tempfile.gettempdir(),
                         stdout=subprocess.PIPE, text=True).stdout
    return float(out.split()[-1])


LOADED = """
import sys
from gcsplan.cli import main
main(sys.argv[1:])
print(" ".join(sorted(m for m in sys.modules if m.split(".")[0] in ("gcsplan", "pyproj"))))
"""

FRESH = """
import contextlib, importlib, io, sys, time
""" + FLOOR_PLAN + """
modules, argv = sys.argv[1].split(","), sys.argv[2:]
t0 = time.perf_counter()
for name in modules:
    importlib.import_module(name)
t1 = time.perf_counter()
from gcsplan.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    t2 = time.perf_counter()
    main(argv)
    t3 = time.perf_counter()
print(t1 - t0, t3 - t2)
"""


def fresh_seconds(argv: list[str], env: dict[str, str], repeats: int) -> tuple[float, float]:
    """``(imports, work)``: the least seconds (over ``repeats`` processes) of importing the gcsplan and
    pyproj modules a run of ``gcsplan.cli.main(argv)`` loads, with scipy's already imported, and of
    that first run itself in the same process (its caches cold, as in a user's process)."""
    loaded = subprocess.run([sys.executable, "-c", LOADED, *argv], check=True, env=env, cwd=tempfile.gettempdir(),
                            stdout=subprocess.PIPE, text=True).stdout.split("\n")[-2].split()
    best = [float("inf"), float("inf")]
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", FRESH, ",".join(loaded), *argv], check=True, env=env,
                             cwd=tempfile.gettempdir(), stdout=subprocess.PIPE, text=True).stdout
        imports, work = (float(v) for v in out.split()[-2:])
        best = [min(best[0], imports), min(best[1], work)]
    return best[0], best[1]


def stage_lines(out: Path, env: dict[str, str]) -> list[str]:
    """The ``--verbose`` stage timings of one run of the seed's plan."""
    err = subprocess.run([sys.executable, "-m", "gcsplan", "plan", str(SEED), "--out", str(out), "--quiet", "--verbose"],
                         check=True, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True).stderr
    return [line.removeprefix("gcsplan: ") for line in err.splitlines() if line.startswith("gcsplan: ")]


def main() -> None:
    repeats = int(sys.argv[sys.argv.index("--repeats") + 1]) if "--repeats" in sys.argv else 7
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        env = dict(os.environ)
        no_cache = env.pop("PYTHONDONTWRITEBYTECODE", None) is not None
        env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
        plan = [py, "-m", "gcsplan", "plan", str(SEED), "--out", str(tmp / "out"), "--quiet"]
        subprocess.run(plan, check=True, env=env, cwd=tmp, stdout=subprocess.DEVNULL)  # warms the bytecode cache
        rows = [
            ("python -c pass", [py, "-c", "pass"]),
            (ISSUE_FLOOR, [py, "-c", FLOOR_BVP]),
            (f"scipy floor of a plan: {FLOOR_PLAN}", [py, "-c", FLOOR_PLAN]),
            ("import gcsplan", [py, "-c", "import gcsplan"]),
            ("gcsplan plan --help", [py, "-m", "gcsplan", "plan", "--help"]),
            ("gcsplan plan examples/seed-example.toml", plan),
        ]
        print(f"whole processes, wall-clock seconds, best of {repeats} interleaved rounds (bytecode cached)")
        figures = dict(zip((name for name, _ in rows), best_seconds([argv for _, argv in rows], env, repeats), strict=True))
        for name, _argv in rows:
            print(f"  {figures[name]:6.3f}  {name}")
        seed = figures["gcsplan plan examples/seed-example.toml"]
        floor = figures[f"scipy floor of a plan: {FLOOR_PLAN}"]
        if no_cache:
            cold = dict(env, PYTHONDONTWRITEBYTECODE="1")
            cold.pop("PYTHONPYCACHEPREFIX")
            print(f"  {best_seconds([plan], cold, repeats)[0]:6.3f}  the same plan with PYTHONDONTWRITEBYTECODE=1"
                  " (gcsplan compiled each run)")
        print(f"seed plan {seed:.3f} s: target < 0.7 s {'met' if seed < 0.7 else 'NOT met'};"
              f" {seed - floor:.3f} s above the scipy floor of a plan ({floor:.3f} s)")
        imports, first = fresh_seconds(plan[3:], env, repeats)
        work = warm_seconds(plan[3:], env, repeats)
        print(f"  of which gcsplan's and pyproj's imports {imports:.3f} s and the command's first run {first:.3f} s"
              f" (both in a fresh process after scipy's imports, best of {repeats}); the rest,"
              f" {seed - floor - imports - first:.3f} s: teardown and noise")
        print(f"  the command run again in the same process: {work:.3f} s (its caches warm: terrain under"
              f" candidate legs, the grid's pattern; a user's process runs it once)")
        help_s = figures["gcsplan plan --help"]
        print(f"plan --help {help_s:.3f} s, import gcsplan {figures['import gcsplan']:.3f} s"
              f" (target: within 0.1 s of the scipy floor {figures[ISSUE_FLOOR]:.3f} s)")
        print(f"one seed plan under -X importtime: {import_seconds(plan[1:], env):.3f} s importing; its stages (--verbose):")
        for line in stage_lines(tmp / "verbose", env):
            print(f"  {line}")


if __name__ == "__main__":
    main()
