"""The code's habits, checked in CI: ruff and mypy with the configuration in pyproject.toml.

Both tools come with the ``test`` extra, so CI (``pip install ".[test]"`` then pytest) runs
them; a test is skipped, saying why, only when its tool is not installed at all.  Each runs
as ``python -m <tool>`` from the repository root, so it reads ``[tool.ruff]`` and
``[tool.mypy]`` there, and a failure shows the tool's whole report.

The paths are every Python file under the package, the tests, the benchmarks, the SITL
fixtures and the examples: a new file is checked from its first commit.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# Every Python file of the project, clean under both ruff and mypy (issue 14 done: no list to grow).
TREES = ("gcsplan", "tests", "bench", "sitl_fixtures", "examples")
CHECKED = tuple(sorted(str(p.relative_to(ROOT)) for tree in TREES for p in (ROOT / tree).rglob("*.py")
                       if "__pycache__" not in p.parts))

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
