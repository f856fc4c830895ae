"""``gcsplan export``: everything carried, or a one-line refusal naming what would be lost, or an explicit --drop said on stderr."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from mission_samples import small_mission

from gcsplan.cli import main
from gcsplan.geofence import GeoFence
from gcsplan.mission.formats import qgc_plan, read_mission, waypoints

GOLDEN = Path(__file__).resolve().parent / "golden"


def _fenced_plan(tmp_path) -> Path:
    path = tmp_path / "fenced.plan"
    path.write_text((GOLDEN / "fenced.plan").read_text())
    return path


def test_plan_to_plan_carries_everything_byte_for_byte(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "copy.plan"
    assert main(["export", str(src), "--to", str(out)]) == 0
    assert out.read_text() == src.read_text()
    captured = capsys.readouterr()
    assert captured.out == f"{src}: wrote 5 items to {out}\n"
    assert captured.err == ""


def test_fence_to_waypoints_is_refused_with_what_would_be_lost(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: geofence: a .waypoints file cannot hold the fence (2 polygons, 2 circles and a return point);"
        " write a .plan, or pass --drop fence to leave it out\n"
    )
    assert main(["export", str(src), "--to", str(out), "--drop", "fence"]) == 2
    assert capsys.readouterr().err == (
        f"gcsplan: error: {out}: rally_points: a .waypoints file cannot hold the 2 rally points;"
        " write a .plan, or pass --drop rally to leave it out\n"
    )
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["fenced.plan"]


@pytest.mark.parametrize("flags", [["--quiet"], ["--json"], []], ids=["quiet", "json", "plain"])
def test_explicit_drop_writes_the_mission_and_says_so_on_stderr(tmp_path, capsys, flags):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out), "--drop", "fence,rally", *flags]) == 0
    mission = read_mission(src)
    assert out.read_text() == waypoints.dumps(dataclasses.replace(mission, geofence=GeoFence(), rally_points=()))
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert err[:2] == [
        f"gcsplan: note: {out}: dropped the fence (2 polygons, 2 circles and a return point) of {src} (--drop)",
        f"gcsplan: note: {out}: dropped the 2 rally points of {src} (--drop)",
    ]
    if "--quiet" in flags:
        assert len(err) == 2 and captured.out == ""
    else:
        assert err[2:] == [f"gcsplan: note: {out}: does not record the cruise speed 18.5 m/s",
                           f"gcsplan: note: {out}: does not record the vehicle type 1 (MAV_TYPE)"]
    if "--json" in flags:
        doc = json.loads(captured.out)
        assert doc["dropped"] == ["the fence (2 polygons, 2 circles and a return point)", "the 2 rally points"]
        assert doc["unrecorded"] == ["cruise speed 18.5 m/s", "vehicle type 1 (MAV_TYPE)"]


def test_drop_of_something_absent_changes_nothing(tmp_path, capsys):
    src = tmp_path / "small.plan"
    src.write_text(qgc_plan.dumps(small_mission()))
    out = tmp_path / "m.waypoints"
    assert main(["export", str(src), "--to", str(out), "--drop", "fence", "--quiet"]) == 0
    assert out.read_text() == waypoints.dumps(small_mission())
    assert capsys.readouterr().err == ""


def test_fence_to_geojson_is_carried(tmp_path):
    src = _fenced_plan(tmp_path)
    out = tmp_path / "m.geojson"
    assert main(["export", str(src), "--to", str(out), "--quiet"]) == 0
    kinds = [f["properties"]["kind"] for f in json.loads(out.read_text())["features"]]
    assert kinds.count("fence_polygon") == 2 and kinds.count("rally_point") == 2


def test_drop_names_must_be_known(tmp_path, capsys):
    src = _fenced_plan(tmp_path)
    assert main(["export", str(src), "--to", str(tmp_path / "m.waypoints"), "--drop", "fence,speed"]) == 2
    assert capsys.readouterr().err == (
        "gcsplan: error: gcsplan export: argument --drop: expected a comma-separated list of fence, rally, got 'fence,speed'\n"
    )
