"""Figures of a pipeline run: PNG files, labelled axes, and the plotted data read back from the artists."""

from __future__ import annotations

import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gcsplan
from gcsplan import plots
from gcsplan.atomicio import write_bytes_atomic
from gcsplan.pipeline import plan_mission

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = {"seed": ROOT / "examples" / "seed-example.toml", "demo": ROOT / "gcsplan" / "data" / "demo.toml"}
# Metres per plotted length unit: the seed's example is written in metres, the demo in km.
SCALE = {"seed": 1.0, "demo": 1000.0}
FILES = ["threat_field.png", "sweep.png", "profile.png", "trajectory_3d.png", "mission_map.png"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
UNIT = re.compile(r"\((?:m|km|m AMSL|1/s|deg [EN]|hazard·m)\)")


@pytest.fixture(scope="module")
def results():
    return {name: plan_mission(gcsplan.load_scenario(path)) for name, path in SCENARIOS.items()}


@pytest.fixture(scope="module", params=sorted(SCENARIOS))
def case(request, results):
    return request.param, results[request.param]


def _line(fig, gid):
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(lines) == 1, f"expected one line with gid {gid!r}, got {len(lines)}"
    return lines[0]


def test_write_plots_writes_five_valid_pngs(case, tmp_path):
    _name, result = case
    paths = plots.write_plots(result, tmp_path / "out")
    assert [p.name for p in paths] == FILES
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(FILES)  # no temporary files left
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE, p.name
        assert data[12:16] == b"IHDR"
        width, height = struct.unpack(">II", data[16:24])
        assert width >= 400 and height >= 300, (p.name, width, height)
        assert len(data) > 20_000, (p.name, len(data))  # a blank canvas compresses to a few kB


def test_write_plots_writes_nothing_when_a_figure_fails(results, tmp_path, monkeypatch):
    def broken(result):
        raise RuntimeError("render failed")

    monkeypatch.setattr(plots, "PLOT_FILES", plots.PLOT_FILES[:-1] + (("mission_map.png", broken),))
    with pytest.raises(RuntimeError, match="render failed"):
        plots.write_plots(results["seed"], tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make", [f for _, f in plots.PLOT_FILES], ids=[n for n, _ in plots.PLOT_FILES])
def test_every_axis_is_labelled_with_its_unit(case, make):
    name, result = case
    fig = make(result)
    main = fig.axes[0]
    labels = [main.get_xlabel(), main.get_ylabel()]
    if hasattr(main, "get_zlabel"):
        labels.append(main.get_zlabel())
    for ax in fig.axes[1:]:  # colour bars: whichever axis carries the label
        labels.append(ax.get_ylabel() or ax.get_xlabel())
    for label in labels:
        assert UNIT.search(label), f"{make.__name__}: axis label {label!r} names no unit"
    unit = "km" if SCALE[name] == 1000.0 else "m"
    if make is not plots.mission_map_figure:
        assert main.get_xlabel().endswith(f"({unit})")


def test_chosen_path_line_is_the_plan_path(case):
    name, result = case
    line = _line(plots.threat_field_figure(result), plots.GID_CHOSEN_PATH)
    xy = np.vstack(line.get_data()) * SCALE[name]
    np.testing.assert_allclose(xy, result.plan.path_m, rtol=1e-12, atol=1e-9)


def test_threat_field_shows_every_candidate(case):
    _, result = case
    fig = plots.threat_field_figure(result)
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    for c in result.plan.candidates:
        sig = "(" + ",".join(map(str, c.signature)) + ")"
        assert any(f"class {sig}" in lab for lab in labels), (sig, labels)


def test_sweep_minimum_marker_is_the_plan_optimum(case):
    name, result = case
    plan = result.plan
    x, y = _line(plots.sweep_figure(result), plots.GID_SWEEP_MINIMUM).get_data()
    assert y[0] == pytest.approx(plan.line_integral, rel=1e-12)
    assert x[0] * SCALE[name] == pytest.approx(plan.path_length_m, rel=1e-12)


def test_sweep_failed_solves_are_hollow_and_converged_filled(case):
    _, result = case
    fig = plots.sweep_figure(result)
    points = {"converged": 0, "failed": 0}
    for ln in fig.axes[0].get_lines():
        label = ln.get_label()
        kind = "failed" if label.endswith("failed") else "converged" if label.endswith("converged") else None
        if kind is None:
            continue
        assert (ln.get_markerfacecolor() == "none") == (kind == "failed"), label
        points[kind] += len(ln.get_xdata())
    sweep = result.plan.sweep
    assert points == {"converged": sum(s.converged for s in sweep), "failed": sum(not s.converged for s in sweep)}


def test_profile_plots_the_flown_altitude_over_horizontal_distance(case):
    name, result = case
    traj = result.trajectory
    x, z = _line(plots.profile_figure(result), plots.GID_TRAJECTORY).get_data()
    np.testing.assert_allclose(z, traj.xyz_m[2])
    np.testing.assert_allclose(np.asarray(x) * SCALE[name], traj.horizontal_distance_m)


def test_trajectory_3d_line_is_the_trajectory(case):
    name, result = case
    fig = plots.trajectory_3d_figure(result)
    line = _line(fig, plots.GID_TRAJECTORY)
    x, y, z = line.get_data_3d()
    np.testing.assert_allclose(np.vstack((np.asarray(x) * SCALE[name], np.asarray(y) * SCALE[name], z)),
                               result.trajectory.xyz_m, atol=1e-9)


def test_mission_map_labels_every_positioned_item_and_the_speed(case):
    _, result = case
    mission = result.built.mission
    ax = plots.mission_map_figure(result).axes[0]
    labelled = {int(q) for t in ax.texts for q in t.get_text().split(",")}
    positioned = {it.seq for it in mission.items if it.has_position and (it.lat_deg, it.lon_deg) != (0.0, 0.0)}
    assert labelled == positioned
    plotted = sum(len(ln.get_xdata()) for ln in ax.get_lines() if ln.get_label().startswith("frame "))
    assert plotted == len(positioned)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"planned speed {result.plan.speed_m_s:g} m/s" in legend
    # Longitude on x: the first item's longitude lies within the x limits, its latitude within y.
    lon0, lat0 = mission.items[0].lon_deg, mission.items[0].lat_deg
    assert ax.get_xlim()[0] < lon0 < ax.get_xlim()[1] and ax.get_ylim()[0] < lat0 < ax.get_ylim()[1]


def test_importing_plots_selects_no_backend_and_no_pyplot():
    code = "import sys, gcsplan.plots; sys.exit('matplotlib.pyplot' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_write_bytes_atomic_replaces_whole_files(tmp_path):
    target = tmp_path / "sub" / "a.png"
    assert write_bytes_atomic(target, b"old") == target
    write_bytes_atomic(target, b"\x00new\xff")
    assert target.read_bytes() == b"\x00new\xff"
    assert [p.name for p in target.parent.iterdir()] == ["a.png"]
