"""The command line's one rule for exit codes, and its outputs all together or not at all.

2 for bad input (the user's files and arguments), 1 for runtime faults (an output that cannot
be written, whichever file it is; the link), 130/143 for SIGINT/SIGTERM, each with one line on
stderr naming the file.  A full disk at any output file, Ctrl-C or SIGTERM leaves the old set of
files (or no directory) and no temporary file.  Faults are injected in-process (a full disk at
the k-th write) and with real signals to a real ``python -m gcsplan`` process.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import gcsplan.atomicio as atomicio
import gcsplan.cli as cli
from gcsplan.atomicio import STAGING_PREFIX, OutputSet
from gcsplan.cli import main

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "examples" / "seed-example.toml"
FILES = ("mission.waypoints", "mission.plan", "mission.geojson", "trajectory.csv", "summary.json")
PLOT_FILES = ("threat_field.png", "sweep.png", "profile.png", "trajectory_3d.png", "mission_map.png", "report.html")
FILES_WITH_PLOTS = FILES[:4] + PLOT_FILES + FILES[4:]


@pytest.fixture(scope="module")
def seed_result():
    """The seed example planned once (with its sweep, for the report), for tests that only write."""
    from gcsplan.pipeline import plan_mission
    from gcsplan.planner import PlannerOptions
    from gcsplan.scenario import load_scenario

    return plan_mission(load_scenario(SEED), planner_options=PlannerOptions())


@pytest.fixture
def planned(monkeypatch, seed_result):
    """``main(["plan", ...])`` with the planning replaced by the cached seed result; counts the plans."""
    calls = []

    def run_pipeline(path, args):
        calls.append(path)
        return seed_result

    monkeypatch.setattr(cli, "_run_pipeline", run_pipeline)
    return calls


def _listing(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _no_staging_under(root: Path) -> bool:
    return not [p for p in root.rglob("*") if p.name.startswith(STAGING_PREFIX) or p.name.endswith(".tmp")]


def _full_disk_after(monkeypatch, writes: int) -> None:
    real = atomicio._write_all
    calls = []

    def write_all(fd, data):
        calls.append(fd)
        if len(calls) > writes:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd, data)

    monkeypatch.setattr(atomicio, "_write_all", write_all)


# ---------------------------------------------------------------- the rule, class by class


# Every class of gcsplan.errors and its exit status: bad input 2, runtime faults 1.
ERROR_STATUS = {
    "InputError": 2, "ScenarioError": 2, "TerrainDataError": 2, "OutOfTerrainError": 2, "MissionFormatError": 2,
    "InfeasibleError": 2,
    "PlanningError": 1, "LinkError": 1, "LinkTimeoutError": 1, "RehearsalError": 1, "RehearsalTimeoutError": 1,
}


@pytest.mark.parametrize(("error", "status"), sorted(ERROR_STATUS.items()))
def test_each_error_class_has_its_exit_status_and_one_line(tmp_path, monkeypatch, capsys, error, status):
    import gcsplan.errors as errors

    def run_pipeline(path, args):
        raise getattr(errors, error)(f"s.toml: key: {error} happened")

    monkeypatch.setattr(cli, "_run_pipeline", run_pipeline)
    assert main(["plan", str(SEED), "--out", str(tmp_path / "out")]) == status
    assert capsys.readouterr().err == f"gcsplan: error: s.toml: key: {error} happened\n"
    assert list(tmp_path.iterdir()) == []


def test_every_error_class_has_its_status_decided():
    import gcsplan.errors as errors

    assert set(errors.__all__) - {"GcsplanError"} == set(ERROR_STATUS), "a new class needs its exit status"


def test_an_os_error_reading_is_exit_1_naming_the_file(tmp_path, monkeypatch, capsys):
    def run_pipeline(path, args):
        raise OSError(errno.EIO, os.strerror(errno.EIO), "/dev/sdz")

    monkeypatch.setattr(cli, "_run_pipeline", run_pipeline)
    assert main(["plan", str(SEED), "--out", str(tmp_path / "out")]) == 1
    assert capsys.readouterr().err == "gcsplan: error: /dev/sdz: Input/output error\n"


# ---------------------------------------------------------------- a full disk: exit 1, naming the file


@pytest.mark.parametrize(("plot", "k"), [(False, k) for k in range(len(FILES))]
                         + [(True, k) for k in range(len(FILES_WITH_PLOTS))])
def test_a_full_disk_at_any_file_exits_1_naming_it_and_keeps_the_old_set(tmp_path, monkeypatch, capsys, planned,
                                                                          plot, k):
    out = tmp_path / "out"
    flags = ["--plot"] if plot else []
    assert main(["plan", str(SEED), "--out", str(out), "--quiet", *flags]) == 0
    (out / "notes.txt").write_text("the user's own file")
    before = _listing(out)
    names = FILES_WITH_PLOTS if plot else FILES
    _full_disk_after(monkeypatch, k)
    assert main(["plan", str(SEED), "--out", str(out), "--quiet", *flags]) == 1
    assert capsys.readouterr().err == f"gcsplan: error: {out / names[k]}: cannot write: No space left on device\n"
    assert _listing(out) == before and _no_staging_under(tmp_path)


@pytest.mark.parametrize("k", range(len(FILES)))
def test_a_full_disk_at_any_file_leaves_no_new_directory(tmp_path, monkeypatch, capsys, planned, k):
    out = tmp_path / "new" / "out"
    _full_disk_after(monkeypatch, k)
    assert main(["plan", str(SEED), "--out", str(out)]) == 1
    assert capsys.readouterr().err == f"gcsplan: error: {out / FILES[k]}: cannot write: No space left on device\n"
    assert list(tmp_path.iterdir()) == []


def test_a_new_set_replaces_only_the_files_it_writes(tmp_path, capsys, planned):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mission.plan").write_text("old")
    (out / "notes.txt").write_text("mine")
    assert main(["plan", str(SEED), "--out", str(out), "--json"]) == 0
    import json

    assert json.loads(capsys.readouterr().out)["files"] == [str(out / n) for n in FILES]
    assert sorted(p.name for p in out.iterdir()) == sorted((*FILES, "notes.txt"))
    assert (out / "notes.txt").read_text() == "mine" and (out / "mission.plan").read_text() != "old"


def test_export_on_a_full_disk_exits_1_not_2(tmp_path, monkeypatch, capsys, planned):
    out = tmp_path / "out"
    assert main(["plan", str(SEED), "--out", str(out), "--quiet"]) == 0
    target = tmp_path / "back.waypoints"
    target.write_text("old")
    _full_disk_after(monkeypatch, 0)
    assert main(["export", str(out / "mission.plan"), "--to", str(target)]) == 1
    assert capsys.readouterr().err == f"gcsplan: error: {target}: cannot write: No space left on device\n"
    assert target.read_text() == "old" and _no_staging_under(tmp_path)


def test_a_writer_refusal_names_the_final_file_not_the_staging(tmp_path):
    from gcsplan.errors import MissionFormatError
    from gcsplan.mission.formats import read_mission

    fenced = read_mission(ROOT / "tests" / "golden" / "fenced.plan")
    with pytest.raises(MissionFormatError) as info, OutputSet(tmp_path) as outputs:
        cli._stage_mission(outputs, "m.waypoints", fenced)  # a .waypoints cannot hold a fence
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'm.waypoints'}: ") and STAGING_PREFIX not in message
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- bad output paths: refused before any work


def test_out_naming_a_file_exits_2_before_planning(tmp_path, capsys, planned):
    target = tmp_path / "out"
    target.write_text("x")
    assert main(["plan", str(SEED), "--out", str(target)]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: --out: {target}: not a directory\n"
    assert main(["demo", "--out", str(target / "sub")]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: --out: {target / 'sub'}: not a directory ({target} is a file)\n"
    assert planned == [] and target.read_text() == "x"


def test_an_unwritable_out_exits_1_before_planning(tmp_path, capsys, planned):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert main(["plan", str(SEED), "--out", str(locked / "out")]) == 1
    finally:
        locked.chmod(0o755)
    assert capsys.readouterr().err == f"gcsplan: error: {locked}: cannot write: Permission denied\n"
    assert planned == []


def test_export_to_a_directory_exits_2(tmp_path, capsys, planned):
    out = tmp_path / "out"
    assert main(["plan", str(SEED), "--out", str(out), "--quiet"]) == 0
    (tmp_path / "d.plan").mkdir()
    assert main(["export", str(out / "mission.waypoints"), "--to", str(tmp_path / "d.plan")]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: --to: {tmp_path / 'd.plan'}: is a directory, expected a file\n"


def test_download_to_a_directory_exits_2_before_the_link_is_opened(tmp_path, capsys):
    (tmp_path / "d.plan").mkdir()
    started = time.monotonic()
    assert main(["download", "--connect", "udpout:127.0.0.1:9", "--out", str(tmp_path / "d.plan")]) == 2
    assert time.monotonic() - started < 2.0  # no heartbeat was waited for
    assert capsys.readouterr().err == f"gcsplan: error: --out: {tmp_path / 'd.plan'}: is a directory, expected a file\n"


@pytest.mark.parametrize("command", [["plan", str(SEED), "--out"], ["demo", "--out"], ["export", "m.plan", "--to"],
                                     ["download", "--connect", "udpout:127.0.0.1:9", "--out"]])
def test_an_empty_output_name_exits_2(tmp_path, monkeypatch, capsys, planned, command):
    monkeypatch.chdir(tmp_path)  # "" would have been the current directory
    (tmp_path / "m.plan").write_text("x")
    assert main([*command, ""]) == 2
    err = capsys.readouterr().err
    assert err.endswith(": must not be empty\n") or "extension" in err  # export/download check the extension first
    assert err.count("\n") == 1 and sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"] and planned == []


def test_an_output_name_too_long_exits_2_cut_to_a_sane_length(tmp_path, capsys, planned):
    long = str(tmp_path / ("x" * 300))
    assert main(["plan", str(SEED), "--out", long]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gcsplan: error: --out: '") and err.endswith("characters): file name too long\n")
    assert len(err) < 130 and planned == []  # the 363-character name cut to 60


@pytest.mark.parametrize(("flag", "value"), [("--speedup", "-1"), ("--speedup", "nan"), ("--time-limit", "0")])
def test_rehearse_numbers_name_the_flag_before_any_file_is_read(tmp_path, capsys, flag, value):
    assert main(["rehearse", str(tmp_path / "none.plan"), "--scenario", str(tmp_path / "none.toml"),
                 "--sitl", "/bin/true", flag, value]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: {flag}: must be a finite number > 0, got {float(value)!r}\n"


# ---------------------------------------------------------------- interrupts in-process


@pytest.mark.parametrize(("exc", "status", "line"), [
    (KeyboardInterrupt, 130, "gcsplan: error: interrupted\n"),
    (cli._Terminated, 143, "gcsplan: error: terminated (SIGTERM)\n"),
])
def test_an_interrupt_while_writing_leaves_the_old_set(tmp_path, monkeypatch, capsys, planned, exc, status, line):
    out = tmp_path / "out"
    assert main(["plan", str(SEED), "--out", str(out), "--quiet"]) == 0
    before = _listing(out)
    real = atomicio._write_all
    calls = []

    def write_all(fd, data):
        calls.append(fd)
        if len(calls) == 3:
            raise exc
        real(fd, data)

    monkeypatch.setattr(atomicio, "_write_all", write_all)
    assert main(["plan", str(SEED), "--out", str(out), "--quiet"]) == status
    assert capsys.readouterr().err == line
    assert _listing(out) == before and _no_staging_under(tmp_path)


def test_main_restores_the_sigterm_handler(tmp_path, planned):
    before = signal.getsignal(signal.SIGTERM)
    assert main(["plan", str(SEED), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


def test_the_help_states_the_exit_status_rule(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "exit status:" in out and "2    bad input" in out and "1    a runtime fault" in out
    assert "130  interrupted (Ctrl-C); 143 terminated (SIGTERM)" in out


# ---------------------------------------------------------------- real signals to a real process

# Runs gcsplan's main in a child process, announcing on stdout when its k-th output write starts
# and then waiting there, so that the signal lands in the middle of the write phase.
_PAUSED_AT_A_WRITE = """
import sys, time
import gcsplan.atomicio as atomicio
from gcsplan.cli import main
k, calls, real = int(sys.argv[1]), [], atomicio._write_all
def write_all(fd, data):
    calls.append(fd)
    if len(calls) == k:
        print("writing", flush=True)
        time.sleep(60)
    real(fd, data)
atomicio._write_all = write_all
sys.exit(main(sys.argv[2:]))
"""


def _wait_for_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    import selectors

    stdout = proc.stdout
    assert stdout is not None, "the child is started with stdout=subprocess.PIPE"
    with selectors.DefaultSelector() as sel:
        sel.register(stdout, selectors.EVENT_READ)
        if not sel.select(timeout_s):
            proc.kill()
            pytest.fail(f"the child did not reach its write within {timeout_s} s")
    return stdout.readline().strip()


@pytest.mark.parametrize(("signum", "status", "line"), [
    (signal.SIGTERM, 143, "gcsplan: error: terminated (SIGTERM)"),
    (signal.SIGINT, 130, "gcsplan: error: interrupted"),
])
@pytest.mark.parametrize("fresh", [True, False], ids=["new-dir", "existing-dir"])
@pytest.mark.parametrize("k", [1, 4])
def test_a_signal_in_the_write_phase_of_a_real_process(tmp_path, signum, status, line, fresh, k):
    out = tmp_path / "out"
    if not fresh:
        out.mkdir()
        (out / "mission.waypoints").write_text("old")
        (out / "notes.txt").write_text("mine")
    before = _listing(out) if not fresh else None
    proc = subprocess.Popen([sys.executable, "-c", _PAUSED_AT_A_WRITE, str(k), "plan", str(SEED), "--out", str(out),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        assert _wait_for_line(proc, 120.0) == "writing"
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == status and err == line + "\n"
    if fresh:
        assert sorted(p.name for p in tmp_path.iterdir()) == []
    else:
        assert _listing(out) == before
    assert _no_staging_under(tmp_path)


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_python_m_gcsplan_signalled_while_it_writes_leaves_all_or_nothing(tmp_path, signum, status):
    """``python -m gcsplan plan --plot``, signalled as soon as its staging directory appears."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "gcsplan", "plan", str(SEED), "--out", str(out), "--plot",
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120.0
        while proc.poll() is None and time.monotonic() < deadline:
            if any(p.name.startswith(STAGING_PREFIX) for p in tmp_path.iterdir()):
                proc.send_signal(signum)
                break
            time.sleep(0.005)
        else:
            pytest.fail("the staging directory never appeared" if proc.poll() is None else
                        f"gcsplan ended before it was signalled: {proc.returncode}")
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in err and _no_staging_under(tmp_path)
    if proc.returncode == 0:  # the signal came after the commit: the complete set
        assert set(FILES_WITH_PLOTS) <= {p.name for p in out.iterdir()}
    else:  # rendering the plots takes ~1 s: nearly always here
        # Or killed by SIGINT itself, which a shell reports as the same 130: measured from a fresh
        # non-editable install (CI's), about 1 run in 5 printed the one line, returned 130 from main
        # and ignored further signals, and the process still ended by SIGINT: CPython's exit path
        # re-raises SIGINT when its "unhandled KeyboardInterrupt" flag is set (bpo-1054041); which
        # code set it although gcsplan caught the interrupt was not found (a suspect: code run by
        # the PyRun_* entry points, whose KeyboardInterrupt sets the flag even when caught later).
        allowed = {status, -signal.SIGINT} if signum == signal.SIGINT else {status}
        assert proc.returncode in allowed and err.count("\n") == 1, (proc.returncode, err)
        assert not out.exists() or set(FILES_WITH_PLOTS) <= {p.name for p in out.iterdir()}


def test_sigterm_while_waiting_for_a_vehicle_exits_143_at_once(tmp_path):
    """The link's waits are interrupted too: SIGTERM during the heartbeat wait of an upload to nobody."""
    from gcsplan.mission.formats import write_mission
    from sitl_fixtures import free_udp_port
    from sitl_fixtures.missions import sample_mission

    mission = write_mission(sample_mission(5), tmp_path / "m.waypoints")
    ready = "import sys; from gcsplan.cli import main; import gcsplan.link; print('ready', flush=True); sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", ready, "upload", str(mission), "--connect",
                             f"udpout:127.0.0.1:{free_udp_port()}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT)
    try:
        assert _wait_for_line(proc, 60.0) == "ready"
        time.sleep(1.0)  # into the 5 s heartbeat wait
        signalled = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143 and err == "gcsplan: error: terminated (SIGTERM)\n"
    assert time.monotonic() - signalled < 2.0


def test_a_closed_stdout_is_one_line_exit_1():
    proc = subprocess.Popen([sys.executable, "-m", "gcsplan", "plan", str(SEED), "--sweep-only"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # as `gcsplan ... | head -0` does
    try:
        err = proc.stderr.read()
        assert proc.wait(timeout=60) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert err == "gcsplan: error: stdout: Broken pipe (its reader closed it)\n"
