"""The code's habits, checked in CI: ruff and mypy with the configuration in pyproject.toml.

Both tools come with the ``test`` extra, so CI (``pip install ".[test]"`` then pytest) runs
them; a test is skipped, saying why, only when its tool is not installed at all.  Each runs
as ``python -m <tool>`` from the repository root, so it reads ``[tool.ruff]`` and
``[tool.mypy]`` there, and a failure shows the tool's whole report.

The paths are the ones that are clean today (phase 1 of issue 14); the rest of the package
joins them once its own lint pass is done, until ``CHECKED`` is simply the four trees.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# Clean under both ruff and mypy.  Whole directories where the whole directory is clean.
CHECKED = (
    "gcsplan/__init__.py",
    "gcsplan/altitude_response.py",
    "gcsplan/autopilot_limits.py",
    "gcsplan/demfiles.py",
    "gcsplan/errors.py",
    "gcsplan/flown_clearance.py",
    "gcsplan/geo.py",
    "gcsplan/geofence.py",
    "gcsplan/inputfiles.py",
    "gcsplan/link/__init__.py",
    "gcsplan/link/api.py",
    "gcsplan/link/codec.py",
    "gcsplan/link/connection.py",
    "gcsplan/link/home.py",
    "gcsplan/link/params.py",
    "gcsplan/link/protocol.py",
    "gcsplan/link/pymavlink_transport.py",
    "gcsplan/link/sitl.py",
    "gcsplan/link/verify.py",
    "gcsplan/mission/__init__.py",
    "gcsplan/mission/fence_items.py",
    "gcsplan/mission/formats",
    "gcsplan/mission/items.py",
    "gcsplan/mission/takeoff.py",
    "gcsplan/mission/validate.py",
    "gcsplan/rasters.py",
    "gcsplan/rehearsal",
    "gcsplan/summary.py",
    "gcsplan/terrain.py",
    "gcsplan/trajectory.py",
    "sitl_fixtures",
    "bench/bench_flown.py",
    "bench/bench_lift.py",
    "bench/bench_link.py",
    "bench/bench_planner.py",
    "bench/bench_rugged.py",
    "bench/bench_terrain.py",
    "bench/fmm_baseline.py",
    "examples",
    "tests/conftest.py",
    "tests/mission_samples.py",
    "tests/reference_optimum.py",
    "tests/rugged_terrain.py",
    "tests/test_altitude_response.py",
    "tests/test_autopilot_limits.py",
    "tests/test_demfiles.py",
    "tests/test_flown_clearance.py",
    "tests/test_flown_sitl.py",
    "tests/test_formats_export.py",
    "tests/test_formats_fence.py",
    "tests/test_formats_fence_items.py",
    "tests/test_formats_files.py",
    "tests/test_formats_qgc_plan.py",
    "tests/test_formats_waypoints.py",
    "tests/test_fuzz_readers.py",
    "tests/test_geo.py",
    "tests/test_inputfiles.py",
    "tests/test_link_boot.py",
    "tests/test_link_home.py",
    "tests/test_link_loss.py",
    "tests/test_link_lossy_peers.py",
    "tests/test_link_mavsdk.py",
    "tests/test_link_params_sitl.py",
    "tests/test_link_protocol.py",
    "tests/test_link_sitl.py",
    "tests/test_link_udp.py",
    "tests/test_link_verify.py",
    "tests/test_lint.py",
    "tests/test_mission_optimality.py",
    "tests/test_planner_area.py",
    "tests/test_planner_blas.py",
    "tests/test_planner_reference.py",
    "tests/test_planner_warm.py",
    "tests/test_plots.py",
    "tests/test_project.py",
    "tests/test_rasters.py",
    "tests/test_readers_bad_input.py",
    "tests/test_reference_optimum.py",
    "tests/test_rehearse.py",
    "tests/test_report.py",
    "tests/test_takeoff.py",
    "tests/test_terrain.py",
    "tests/test_terrain_flight.py",
    "tests/test_trajectory.py",
    "tests/test_validate.py",
    # The CLI, its outputs, and the scenario-to-mission stages (H8's pass).
    "gcsplan/__main__.py",
    "gcsplan/atomicio.py",
    "gcsplan/cli.py",
    "gcsplan/feasibility.py",
    "gcsplan/link/options.py",
    "gcsplan/mission/build.py",
    "gcsplan/pipeline.py",
    "gcsplan/planner",
    "gcsplan/plots.py",
    "gcsplan/report.py",
    "gcsplan/scenario.py",
    "gcsplan/threats.py",
    "tests/test_cli.py",
    "tests/test_cli_autopilot.py",
    "tests/test_cli_exit_codes.py",
    "tests/test_feasibility.py",
    "tests/test_fuzz_scenario.py",
    "tests/test_link_cli.py",
    "tests/test_mission_build.py",
    "tests/test_outputs_atomic.py",
    "tests/test_planner.py",
    "tests/test_scenario.py",
    "tests/test_scenario_bad_input.py",
    "tests/test_threats.py",
)

# Clean under ruff, not yet under mypy (none today).
RUFF_ONLY: tuple[str, ...] = ()


def _run(tool: str, *args: str) -> subprocess.CompletedProcess[str]:
    """``python -m tool args`` in the repository root, its output captured."""
    if importlib.util.find_spec(tool) is None:
        pytest.skip(f"{tool} is not installed (it comes with the test extra: pip install '.[test]')")
    return subprocess.run([sys.executable, "-m", tool, *args], cwd=ROOT, capture_output=True, text=True,
                          check=False, timeout=300)


def test_the_checked_paths_exist():
    missing = [p for p in (*CHECKED, *RUFF_ONLY) if not (ROOT / p).exists()]
    assert not missing, f"paths in tests/test_lint.py that do not exist: {missing}"


def test_ruff_finds_nothing():
    done = _run("ruff", "check", "--no-cache", *CHECKED, *RUFF_ONLY)
    assert done.returncode == 0, f"ruff check found problems:\n{done.stdout}{done.stderr}"


def test_mypy_finds_nothing(tmp_path):
    # Modules imported from the checked ones but not yet in CHECKED are analysed, not reported
    # ("silent"); once CHECKED is the whole package the flag changes nothing.
    done = _run("mypy", "--cache-dir", str(tmp_path / "mypy-cache"), "--follow-imports=silent", *CHECKED)
    assert done.returncode == 0, f"mypy found problems:\n{done.stdout}{done.stderr}"
