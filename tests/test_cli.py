"""The command line: one error funnel, exit codes, no tracebacks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import gcsplan
from gcsplan.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"gcsplan {gcsplan.__version__}"


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for command in ("plan", "demo", "validate", "export", "upload", "download"):
        assert command in out


def test_no_command_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "usage: gcsplan" in capsys.readouterr().err


def test_bad_arguments_go_through_the_funnel(capsys):
    assert main(["plan"]) == 2
    err = capsys.readouterr().err
    assert err == "gcsplan: error: gcsplan plan: the following arguments are required: SCENARIO\n"


def test_bad_scenario_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((EXAMPLES / "seed-example.toml").read_text().replace("b = 1.0", "b = -5.0", 1))
    assert main(["plan", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == f"gcsplan: error: {bad}: threats[0].b: must be > 0, got -5.0\n"
    assert not (tmp_path / "out").exists()


def test_missing_scenario_exits_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "none.toml")]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: {tmp_path / 'none.toml'}: no such scenario\n"


def test_unexpected_errors_have_no_traceback(monkeypatch, capsys):
    import gcsplan.cli as cli

    def boom(args):
        raise RuntimeError("kaboom")

    real_build_parser = cli.build_parser

    def build_parser_with_a_bug():
        parser = real_build_parser()
        parser.parse_args(["demo"])  # sanity: the command exists
        for action in parser._subparsers._group_actions:
            action.choices["demo"].set_defaults(func=boom)
        return parser

    monkeypatch.setattr(cli, "build_parser", build_parser_with_a_bug)
    monkeypatch.delenv("GCSPLAN_DEBUG", raising=False)
    assert main(["demo"]) == 1
    err = capsys.readouterr().err
    assert err == "gcsplan: error: internal error: RuntimeError: kaboom (set GCSPLAN_DEBUG=1 for the traceback)\n"
    monkeypatch.setenv("GCSPLAN_DEBUG", "1")
    with pytest.raises(RuntimeError, match="kaboom"):
        main(["demo"])


def test_plan_writes_the_summary_with_every_documented_field(tmp_path, capsys):
    import json
    import math

    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    for key in ("line_integral", "path_length_m", "terminal_miss_m", "speed_m_s", "flight_time_s", "risk",
                "success_probability", "sweep", "candidates", "path_xy_m", "active_bound", "risk_by_speed"):
        assert key in summary, key
    # The 3D trajectory climbs, so the 2D bound is tightened until the flown length fits 14.561.
    assert summary["path_length_m"] <= 14.561 and summary["length_3d_m"] <= 14.561 * (1 + 1e-6)
    assert summary["line_integral"] < 5.865
    assert summary["risk"] == pytest.approx(summary["line_integral"] / summary["speed_m_s"])
    assert summary["flight_time_s"] == pytest.approx(summary["length_3d_m"] / summary["speed_m_s"])
    assert summary["mission_items"] == 13 and summary["altitude_frame"] == "relative"
    assert summary["max_deviation_m"] <= 0.1 + 1e-6 and summary["min_leg_clearance_m"] >= 0.5 - 1e-6
    for name in ("mission.waypoints", "mission.plan", "mission.geojson", "trajectory.csv"):
        assert (out / name).stat().st_size > 0, name
    assert summary["success_probability"] == pytest.approx(math.exp(-summary["risk"]))
    assert summary["active_bound"] == "max_length"
    assert {"specified_speed", "j_aux", "product", "terminal_miss_m", "converged"} <= set(summary["sweep"][0])
    assert summary["path_xy_m"][0] == [-3.0, -4.0] and summary["path_xy_m"][-1] == pytest.approx([3.0, 3.0])
    assert f"{summary['length_3d_m'] / 1000:.3f} km flown" in text and f"{summary['risk_3d']:.4g}" in text
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_the_sweep_is_computed_only_when_asked_for_and_changes_nothing_else(tmp_path, capsys):
    plain, swept = tmp_path / "plain", tmp_path / "swept"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(plain), "--quiet"]) == 0
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(swept), "--quiet", "--sweep"]) == 0
    a = json.loads((plain / "summary.json").read_text())
    b = json.loads((swept / "summary.json").read_text())
    assert a["sweep_computed"] is False and b["sweep_computed"] is True
    # Without the sweep only each class's optimum is solved; with it, 8 samples per class more.
    assert len(b["sweep"]) > len(a["sweep"]) >= 1
    assert a["line_integral"] == b["line_integral"] and a["path_xy_m"] == b["path_xy_m"]
    assert (plain / "mission.waypoints").read_text() == (swept / "mission.waypoints").read_text()


def test_demo_writes_the_mission_plots_and_report(tmp_path, capsys):
    import json

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"mission.waypoints", "mission.plan", "mission.geojson", "trajectory.csv", "summary.json",
            "report.html", "threat_field.png", "sweep.png", "profile.png", "trajectory_3d.png",
            "mission_map.png"} <= names
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "demo" and summary["mission_items"] >= 5
    assert "mission" in capsys.readouterr().out


def test_validate_and_export_round_trip(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(out), "--quiet"]) == 0
    assert main(["validate", str(out / "mission.waypoints"), "--scenario", str(EXAMPLES / "seed-example.toml")]) == 0
    assert capsys.readouterr().out == f"{out / 'mission.waypoints'}: 13 items, no violations\n"
    assert main(["export", str(out / "mission.plan"), "--to", str(tmp_path / "back.waypoints"), "--quiet"]) == 0
    assert (tmp_path / "back.waypoints").read_text() == (out / "mission.waypoints").read_text()
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t99\t16\t0\t0\t0\t0\t36.5\t-84.2\t300\t1\n")
    assert main(["validate", str(bad)]) == 1
    assert "frame" in capsys.readouterr().out
    assert main(["validate", str(tmp_path / "missing.plan")]) == 2


def test_plan_sweep_only_prints_the_table_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--sweep-only", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["Ṽ", "(m)"]
    marked = [line for line in lines if line.endswith("<- minimum")]
    assert len(marked) == 1 and marked[0].split()[0] == "14.561"
    assert not out.exists()


@pytest.mark.parametrize("points", [0, 3])
def test_plan_sweep_points_sets_the_table_length(points, capsys):
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--sweep-only", "--sweep-points", str(points), "--json"]) == 0
    sweep = json.loads(capsys.readouterr().out)
    speeds = sorted({round(row["specified_speed"], 9) for row in sweep})
    # The seed's two classes, each at its optimum (the bound 14.561) and at the N samples.
    assert len(speeds) == max(points, 1) and speeds[-1] == pytest.approx(14.561)
    assert len(sweep) == 2 * len(speeds) and all(row["converged"] for row in sweep)


@pytest.mark.parametrize("text", ["-1", "x", "1001", "1000000000"])
def test_plan_sweep_points_must_be_a_count(text, tmp_path, capsys):
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--sweep-points", text, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gcsplan: error: gcsplan plan: argument --sweep-points: expected an integer in [0, 1000], got ")
    assert err.count("\n") == 1 and not (tmp_path / "o").exists()


def test_plan_infeasible_limits_exit_2_naming_the_numbers(tmp_path, capsys):
    bad = tmp_path / "short.toml"
    bad.write_text((EXAMPLES / "seed-example.toml").read_text().replace("speed_m_s = [2.0, 4.0]",
                                                                        "speed_m_s = [2.0, 4.0]\nflight_time_s = [0.0, 2.0]"))
    assert main(["plan", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {bad}: vehicle.flight_time_s: the straight distance |AB| = 9.21954 m exceeds V2*T2 = "
        "4 m/s * 2 s = 8 m, the longest path the top speed flies in the longest flight time\n")
    assert not (tmp_path / "out").exists()


def test_upload_verify_download_clear_over_udp_against_the_fake_vehicle(tmp_path, capsys):
    from sitl_fixtures import ARDUPILOT, FakeVehicle, UdpVehicle

    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(out), "--quiet"]) == 0
    mission = out / "mission.plan"
    with UdpVehicle(FakeVehicle(ARDUPILOT)) as vehicle:
        assert main(["upload", str(mission), "--connect", vehicle.url, "--verify", "--timeout", "0.6"]) == 0
        text = capsys.readouterr().out
        assert "13 items accepted by system 1" in text and "verify: 13 items match" in text
        assert len(vehicle.holds(0)) == 13
        back = tmp_path / "back.waypoints"
        assert main(["download", "--connect", vehicle.url, "--out", str(back), "--quiet"]) == 0
        assert len(back.read_text().splitlines()) == 14
        assert main(["upload", "--clear", "--connect", vehicle.url, "--json"]) == 0
        assert vehicle.holds(0) == ()
        assert vehicle.error is None


def test_upload_to_nobody_fails_with_one_line_and_exit_1(tmp_path, capsys):
    from sitl_fixtures import free_udp_port

    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    assert main(["upload", str(out / "mission.plan"), "--connect", url, "--timeout", "0.3"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("gcsplan: error: ") and err.count("\n") == 1 and "heartbeat" in err


def test_upload_needs_a_mission_or_clear(capsys):
    assert main(["upload", "--connect", "udpout:127.0.0.1:9"]) == 2
    assert capsys.readouterr().err == "gcsplan: error: gcsplan upload: MISSION is required (or --clear)\n"


def test_upload_from_the_command_line_to_mavsdks_mission_server(tmp_path, capsys):
    from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason

    reason = mavsdk_unavailable_reason()
    if reason:
        pytest.skip(reason)
    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    with MavsdkMissionServer() as server:
        assert main(["upload", str(out / "mission.plan"), "--connect", server.url, "--verify"]) == 0
        text = capsys.readouterr().out
        assert server.wait_for_mission(1, timeout_s=5.0)
        _result, items = server.incoming[-1]
        assert len(items) == 13
        assert "13 items accepted" in text and "verify: 13 items match" in text
        # MAVSDK's peer is a GENERIC autopilot: the download is a PX4-style mission without a
        # known home, which a .plan cannot hold (plannedHomePosition): use .waypoints.
        back = tmp_path / "back.waypoints"
        assert main(["download", "--connect", server.url, "--out", str(back), "--json"]) == 0
        assert '"items": 13' in capsys.readouterr().out
        assert len(back.read_text().splitlines()) == 14


def test_verbose_logs_each_stage_with_its_timing(tmp_path, capsys):
    assert main(["plan", str(EXAMPLES / "seed-example.toml"), "--out", str(tmp_path / "o"), "--quiet",
                 "--verbose"]) == 0
    err = capsys.readouterr().err.splitlines()
    stages = [line.split(": ")[1] for line in err]
    assert stages[0] == "load scenario" and "plan" in stages and "trajectory" in stages and "mission" in stages
    assert stages[-1] == "write files"
    for line in err:
        assert line.startswith("gcsplan: ") and line.endswith(" s") and float(line.split(": ")[2][:-2]) >= 0.0


def test_output_files_get_the_usual_permissions(tmp_path):
    import os
    import stat

    from gcsplan.atomicio import write_text_atomic

    old = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert path.read_text() == "x\n"


def test_export_names_the_input_file_and_line_of_an_item_no_writer_takes(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.36\t149.16\t584\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t-35.36\t190.5\t50\t1\n")
    assert main(["export", str(bad), "--to", str(tmp_path / "o.plan")]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: {bad}:3: lon_deg: must be within [-180, 180] degrees, got 190.5\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.waypoints"]
