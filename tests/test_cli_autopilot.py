"""`gcsplan plan` with the autopilot's parameters: the altitude model, the limits check, the flags' errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import gcsplan
from gcsplan.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
RIDGE = EXAMPLES / "ridge-valley.toml"
PARM = "TECS_CLMB_MAX 5\nTECS_SINK_MAX 5\nTECS_HDEM_TCONST 3\nALT_SLOPE_MIN 15\nWP_RADIUS 50\nROLL_LIMIT_DEG 65\n"


def _plan(tmp_path: Path, capsys, *flags: str) -> tuple[int, dict, str]:
    code = main(["plan", str(RIDGE), "--out", str(tmp_path / "out"), "--json", *flags])
    captured = capsys.readouterr()
    return code, (json.loads(captured.out) if code == 0 else {}), captured.err


def test_a_parameter_file_places_the_climbs_and_checks_the_limits(tmp_path, capsys):
    (tmp_path / "plane.parm").write_text(PARM)
    code, summary, _ = _plan(tmp_path, capsys, "--autopilot-params", str(tmp_path / "plane.parm"))
    assert code == 0
    clearance = gcsplan.load_scenario(RIDGE).altitude.clearance_m
    assert summary["predicted_min_clearance_m"] >= clearance
    assert summary["predicted_fraction_below_requested"] == 0.0
    assert any(n.startswith("climbs placed earlier") for n in summary["notes"])
    # The file leaves the TECS pitch limits out: assumed at ArduPlane's defaults, and said.
    assert any("not given, ArduPlane's defaults assumed: " in n and "TECS_PITCH_MAX" in n for n in summary["notes"])
    # The scenario sets no bank limit; the file's ROLL_LIMIT_DEG is the autopilot's.
    assert any(n.startswith("the autopilot will not fly this: vehicle.max_bank_deg") for n in summary["notes"])


def test_straight_legs_plans_without_a_model(tmp_path, capsys):
    code, summary, _ = _plan(tmp_path, capsys, "--straight-legs")
    assert code == 0
    assert summary["predicted_min_clearance_m"] is None
    assert not any("climbs placed earlier" in n for n in summary["notes"])
    assert summary["min_leg_clearance_m"] == pytest.approx(60.0, abs=0.5)


def test_cap_plans_with_the_autopilots_climb_limit(tmp_path, capsys):
    (tmp_path / "slow.parm").write_text(PARM.replace("TECS_CLMB_MAX 5", "TECS_CLMB_MAX 2.5"))
    code, summary, _ = _plan(tmp_path, capsys, "--autopilot-params", str(tmp_path / "slow.parm"),
                             "--autopilot-limits", "cap")
    assert code == 0
    assert summary["max_climb_rate_m_s"] <= 2.5 + 1e-6  # the scenario says 4 m/s
    assert any(n.startswith("planned with the autopilot's limit: vehicle.max_climb_m_s") for n in summary["notes"])


def test_a_bad_parameter_file_is_one_line_naming_file_and_line(tmp_path, capsys):
    (tmp_path / "bad.parm").write_text("TECS_CLMB_MAX 5\nWP_RADIUS fifty\n")
    code, _, err = _plan(tmp_path, capsys, "--autopilot-params", str(tmp_path / "bad.parm"))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"gcsplan: error: {tmp_path / 'bad.parm'}:2: ")
    assert not (tmp_path / "out").exists()


def test_a_model_for_a_vehicle_it_does_not_fit_is_refused(tmp_path, capsys):
    text = RIDGE.read_text().replace('autopilot = "ardupilot"', 'autopilot = "px4"')
    assert text != RIDGE.read_text()
    (tmp_path / "px4.toml").write_text(text)
    (tmp_path / "ridge-valley.asc").write_bytes((EXAMPLES / "ridge-valley.asc").read_bytes())
    (tmp_path / "plane.parm").write_text(PARM)
    code = main(["plan", str(tmp_path / "px4.toml"), "--out", str(tmp_path / "out"),
                 "--autopilot-params", str(tmp_path / "plane.parm")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "the autopilot's altitude model is for ArduPilot fixed wings" in err and err.count("\n") == 1


def test_the_two_sources_exclude_each_other(tmp_path, capsys):
    (tmp_path / "plane.parm").write_text(PARM)
    code = main(["plan", str(RIDGE), "--autopilot-params", str(tmp_path / "plane.parm"), "--straight-legs"])
    assert code == 2
    err = capsys.readouterr().err
    assert err == "gcsplan: error: gcsplan plan: argument --straight-legs: not allowed with argument --autopilot-params\n"
