"""The project's own promises: the public API, the README's commands, CI."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
import types
from importlib.metadata import files, version
from pathlib import Path

import gcsplan

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _public_names(module) -> set[str]:
    return {n for n in dir(module) if not n.startswith("_")} - {"annotations"}


def test_all_lists_exactly_the_public_members():
    for name in gcsplan.__all__:  # load every lazy name (and the modules behind them) first
        getattr(gcsplan, name)
    exported = set(gcsplan.__all__) - {"__version__"}
    modules = {n for n in _public_names(gcsplan) if type(getattr(gcsplan, n)).__name__ == "module"}
    assert exported == _public_names(gcsplan) - modules
    for name in gcsplan.__all__:
        assert hasattr(gcsplan, name), name


def test_every_public_member_has_a_docstring():
    for name in gcsplan.__all__:
        obj = getattr(gcsplan, name)
        if isinstance(obj, (type, types.FunctionType)):
            assert (obj.__doc__ or "").strip(), f"{name} has no docstring"


def test_errors_form_one_tree():
    for name in gcsplan.__all__:
        obj = getattr(gcsplan, name)
        if isinstance(obj, type) and issubclass(obj, Exception):
            assert issubclass(obj, gcsplan.GcsplanError), name
    assert issubclass(gcsplan.InputError, ValueError)
    assert issubclass(gcsplan.LinkTimeoutError, TimeoutError)


def test_version_is_the_installed_distribution():
    assert gcsplan.__version__ == version("gcsplan")


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    setup = text.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", setup)


def test_readme_has_the_two_setup_commands_and_ci_runs_the_second():
    commands = _readme_commands()
    assert len(commands) == 2
    install_and_run, run_tests = commands
    assert install_and_run.startswith("pip install . && gcsplan ")
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert run_tests in ci, "the README's test command must be the last step of .ci/run, verbatim"
    assert ci[-1] == run_tests


def test_python_dash_m_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "gcsplan", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"gcsplan {gcsplan.__version__}"


def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    import shutil

    text = (ROOT / "README.md").read_text()
    block = re.findall(r"```python\n(.+?)\n```", text, re.S)[0]
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert (tmp_path / "mission.plan").stat().st_size > 0
    assert namespace["plan"].line_integral > 0.0 and len(namespace["result"].built.mission.items) > 5


def test_import_gcsplan_loads_nothing_heavy():
    # Every public name is loaded on first use: a plain import (and so ``gcsplan --help``)
    # needs neither scipy, pyproj, pymavlink nor matplotlib.
    code = ("import sys, gcsplan; heavy = {'scipy', 'pyproj', 'pymavlink', 'matplotlib', 'mavsdk', 'serial', 'rasterio'};"
            " print(sorted({m.split('.')[0] for m in sys.modules} & heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_plan_of_the_seed_example_imports_only_what_it_uses(tmp_path):
    # Issue 12: a plan imports what its stages use.  The seed's example (radial threats, the seed's
    # terrain function, no DEM file, no site with line of sight, no plot, no link) needs neither the
    # DEM reader (rasterio), the line-of-sight sites (scipy.ndimage), plotting nor MAVLink; the BVP is
    # gcsplan's own collocation solver and the polish's L-BFGS-B fallback is imported when it runs, so
    # scipy.integrate, scipy.interpolate, scipy.optimize (and the scipy.special they load) stay out
    # too (~0.15 s of every plan's start), and so does scattered terrain's scipy.spatial; the grid
    # search's scipy.sparse.csgraph is loaded.
    code = ("import sys; from gcsplan.cli import main;"
            f" rc = main(['plan', {str(EXAMPLES / 'seed-example.toml')!r}, '--out', {str(tmp_path / 'out')!r}, '--quiet']);"
            " loaded = {m for m in sys.modules};"
            " unused = {'scipy.ndimage', 'gcsplan.site_threat', 'gcsplan.viewshed', 'gcsplan.rasters', 'gcsplan.plots',"
            " 'gcsplan.link', 'rasterio', 'matplotlib', 'pymavlink', 'mavsdk', 'serial', 'scipy.integrate',"
            " 'scipy.interpolate', 'scipy.optimize', 'scipy.special', 'scipy.spatial'};"
            " print(rc, sorted(loaded & unused), 'scipy.sparse.csgraph' in loaded)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split(" ", 1) == ["0", "[] True\n"]


def test_py_typed_ships_so_users_type_checkers_read_the_annotations():
    assert (ROOT / "gcsplan" / "py.typed").is_file()
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in config["tool"]["setuptools"]["package-data"]["gcsplan"]
    installed = {str(f) for f in files("gcsplan") or ()}
    if any(f.startswith("gcsplan/") and f.endswith(".py") for f in installed):  # installed from a wheel
        assert "gcsplan/py.typed" in installed
