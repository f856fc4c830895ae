"""The ``gcsplan`` command line: a thin shell over the public API.

``main(argv) -> int`` is the whole program.  Every error reaches one funnel that prints one
line, ``gcsplan: error: <file>: <key>: <reason>``, on stderr and returns the exit status by
one rule:

* **2, bad input**: what the user gave is wrong -- :class:`~gcsplan.errors.InputError` (a
  scenario, mission, terrain or key file that cannot be read or holds a bad value, a bad
  option value such as ``--timeout -1``), :class:`~gcsplan.errors.InfeasibleError` (limits in
  the user's files that no mission can meet), a usage error, an output path that cannot be one
  (a file where ``--out`` wants a directory).
* **1, runtime fault**: the environment failed -- an ``OSError`` while writing an output (a
  full disk, permissions: the message names the output file, whichever it is), the link
  (:class:`~gcsplan.errors.LinkError`), the planner (:class:`~gcsplan.errors.PlanningError`),
  SITL (:class:`~gcsplan.errors.RehearsalError`); and a check that found problems (validate's
  violations, ``upload --verify``'s mismatch, rehearse's missed waypoints).
* **130 / 143**: interrupted by SIGINT (Ctrl-C) / SIGTERM.  SIGTERM is turned into an exception
  like Ctrl-C's KeyboardInterrupt, so the same clean-up runs: the link is closed, SITL stopped,
  staged outputs removed.

Output files are put in place all together or not at all (:class:`gcsplan.atomicio.OutputSet`):
a failure or a signal leaves the old set of files (or none) and no temporary file.  Set
``GCSPLAN_DEBUG=1`` to get the traceback of an unexpected error (reported as ``internal
error``, exit 1) instead.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import gc
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from . import __version__
from .atomicio import OutputSet
from .errors import GcsplanError, InfeasibleError, InputError

__all__ = ["main"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a process killed by it
EXIT_TERMINATED = 143  # 128 + SIGTERM

_EXIT_STATUS_EPILOG = """\
exit status:
  0    success
  2    bad input: a scenario, mission, terrain or key file that cannot be read or has a bad
       value, limits in it that no mission can meet, a bad argument or option (a file where
       --out wants a directory, say)
  1    a runtime fault: an output file that cannot be written (a full disk, permissions), the
       link (no vehicle, timeouts, refused transfers), the planner failing to converge, SITL;
       also a check that finds problems: validate's violations, upload --verify's mismatch,
       rehearse's missed waypoints
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM)
Errors are one line on stderr, "gcsplan: error: <file>: <key>: <reason>".  Files are written
all together or not at all: an error or a signal leaves the old output files (or none) and no
temporary file.
"""


class _UsageError(Exception):
    """A command-line usage error raised by the argument parser."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse hook
        raise _UsageError(f"{self.prog}: {message}")


#: Most ``--sweep-points``: each is one BVP solve per homotopy class (100 points add 1.3 s on
#: the seed example's two classes), so 1000 is a table of seconds to minutes; more is a typo.
MAX_SWEEP_POINTS = 1000


def _count(text: str) -> int:
    """argparse type: an integer in [0, :data:`MAX_SWEEP_POINTS`]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, {MAX_SWEEP_POINTS}], got {text!r}") from None
    if not 0 <= value <= MAX_SWEEP_POINTS:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, {MAX_SWEEP_POINTS}], got {value}")
    return value


class _Progress:
    """A one-line progress indicator on stderr, silent unless stderr is a terminal."""

    def __init__(self, label: str, enabled: bool):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _output_dir(text: str, flag: str) -> Path:
    """The output directory ``text`` of ``flag``, refused before any work when it cannot be one.

    An empty name, a name too long for the filesystem, or a file where the directory (or one of
    its parents) should be is bad input (InputError, exit 2); a directory the user may not
    write in is a runtime fault (exit 1).  The directory itself is made only when the outputs
    are put in place.
    """
    from .inputfiles import quote_value

    if not text:
        raise InputError(f"{flag}: must not be empty")
    path = Path(text)
    probe = path
    while True:
        try:
            os.lstat(probe)
            break
        except (FileNotFoundError, NotADirectoryError):  # missing, or under a file: look further up
            if probe.parent == probe:
                break
            probe = probe.parent
        except OSError as exc:
            if exc.errno == errno.ENAMETOOLONG:
                raise InputError(f"{flag}: {quote_value(text)}: file name too long") from None
            raise _OutputFault(f"{probe}: cannot write: {exc.strerror or exc}") from None
    if os.path.lexists(probe) and not probe.is_dir():
        where = "" if probe == path else f" ({probe} is a file)"
        raise InputError(f"{flag}: {text}: not a directory{where}")
    if probe.is_dir() and not os.access(probe, os.W_OK | os.X_OK):
        raise _OutputFault(f"{probe}: cannot write: {os.strerror(errno.EACCES)}")
    return path


def _output_file(text: str, flag: str) -> Path:
    """The output file ``text`` of ``flag``; refused before any work when it is a directory or its directory cannot be."""
    from .inputfiles import quote_value

    if not text:
        raise InputError(f"{flag}: must not be empty")
    path = Path(text)
    try:
        os.lstat(path)
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise InputError(f"{flag}: {quote_value(text)}: file name too long") from None
    if path.is_dir():
        raise InputError(f"{flag}: {text}: is a directory, expected a file")
    _output_dir(str(path.parent), flag)
    return path


class _OutputFault(GcsplanError):
    """An output file that could not be written (a full disk, permissions): a runtime fault, exit 1."""


@contextlib.contextmanager
def _writing_outputs(directory: Path) -> Iterator[OutputSet]:
    """An :class:`~gcsplan.atomicio.OutputSet` in ``directory`` whose OSErrors become one-line faults naming the file."""
    try:
        with OutputSet(directory) as outputs:
            yield outputs
    except OSError as exc:
        raise _OutputFault(f"{exc.filename or directory}: cannot write: {exc.strerror or exc}") from None


def _stage_mission(outputs: OutputSet, name: str, mission, **kwargs) -> Path:
    """Write ``mission`` as ``name`` of ``outputs`` through :func:`~gcsplan.mission.formats.write_mission`.

    The writer sees the staged path: a refusal it reports (MissionFormatError, bad input) is
    re-worded to name the final file, and an OSError -- raised, or wrapped in a
    MissionFormatError as the writer's ``cannot write`` -- is raised as the OSError it was (a
    runtime fault), naming the final file.
    """
    from .errors import MissionFormatError
    from .mission.formats import write_mission

    staged, final = outputs.path(name), outputs.final_path(name)
    try:
        write_mission(mission, staged, **kwargs)
    except OSError as exc:  # a writer that lets it through
        if exc.errno is None:
            raise
        raise type(exc)(exc.errno, exc.strerror or os.strerror(exc.errno), str(final)) from None
    except MissionFormatError as exc:
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, OSError) and cause.errno is not None:
            raise type(cause)(cause.errno, cause.strerror or os.strerror(cause.errno), str(final)) from None
        raise type(exc)(str(exc).replace(str(staged), str(final))) from None
    return final


def _write_outputs(result, outputs: OutputSet, plot: bool) -> list[Path]:
    """Stage every output file of a pipeline run in ``outputs`` and put them in place together; return their paths."""
    import numpy as np

    from .summary import mission_summary
    from .trajectory import trajectory_csv

    scenario = result.scenario
    traj = result.trajectory
    mission = result.built.mission
    lat, lon = scenario.frame.enu_to_geodetic(traj.xyz_m[0], traj.xyz_m[1])
    flown = np.vstack((lat, lon, traj.xyz_m[2]))
    summary = mission_summary(result, version=__version__)
    # The scenario's vehicle type, geofence and rally points go where a format holds them; a
    # .waypoints file holds mission items only (the .plan next to it has the rest).
    extra = {"geofence": scenario.geofence, "rally_points": scenario.rally_points}
    _stage_mission(outputs, "mission.waypoints", mission)
    _stage_mission(outputs, "mission.plan", mission, vehicle_type=scenario.vehicle.kind.mav_type, **extra)
    _stage_mission(outputs, "mission.geojson", mission, path_lat_lon_alt=flown, **extra)
    outputs.write_text("trajectory.csv", trajectory_csv(traj, scenario.frame))
    if plot:
        from .plots import PLOT_FILES, render_plots
        from .report import report_html

        images = render_plots(result)
        for name, _make in PLOT_FILES:
            outputs.write_bytes(name, images[name])
        outputs.write_text("report.html", report_html(result, images, version=__version__))
        summary["plots"] = [name for name, _make in PLOT_FILES]
    outputs.write_text("summary.json", json.dumps(summary, indent=2) + "\n")
    return outputs.commit()


def _planner_options(args: argparse.Namespace):
    from .planner import PlannerOptions

    # The sweep table (the seed's Fig. 2) is computed only where an output shows it: --sweep,
    # --sweep-only, --plot (the report and its plot), demo; the optimum does not depend on it.
    points = getattr(args, "sweep_points", None)
    if points is None:
        wanted = (getattr(args, "sweep", False) or getattr(args, "sweep_only", False)
                  or getattr(args, "plot", False) or args.command == "demo")
        points = PlannerOptions().sweep_points if wanted else 0
    return PlannerOptions(sweep_points=points)


def _run_pipeline(scenario_path, args: argparse.Namespace):
    from .pipeline import plan_mission
    from .scenario import load_scenario

    stages = _Stages(args.verbose)
    scenario = load_scenario(scenario_path)
    stages.log("load scenario" + (f" ({n} terrain cells read)" if (n := getattr(scenario.terrain, "cells_read", None)) is not None else ""))
    scenario, response, notes = _autopilot_model(scenario, args)
    if response is not None:
        stages.log("autopilot model")
    progress = _Progress("sweep", not args.quiet)
    try:
        result = plan_mission(scenario, planner_options=_planner_options(args), progress=progress,
                              altitude_response=response)
    except InfeasibleError as exc:
        raise InfeasibleError(f"{scenario.source}: {exc}") from None
    finally:
        progress.close()
    if notes:
        result = dataclasses.replace(result, notes=tuple(notes) + result.notes)
    for name, seconds in result.timings_s:
        stages.log(name, seconds)
    return result


def _autopilot_model(scenario, args: argparse.Namespace):
    """``(scenario, response, notes)``: the model of the autopilot's altitude control the plan is placed for.

    For an ArduPilot fixed wing, unless ``--straight-legs``: the limits from ``--autopilot-params
    FILE`` or read over ``--autopilot URL``, else ArduPlane's defaults (said in a note).  Scenario
    limits beyond the autopilot's (from a file or the vehicle) are a note each, or with
    ``--autopilot-limits cap`` the vehicle is capped to them.
    """
    from .altitude_response import arduplane_response
    from .autopilot_limits import (
        ARDUPLANE_DEFAULTS,
        capped_vehicle,
        compare_with_scenario,
        fetch_autopilot_limits,
        limits_from_parameters,
        limits_from_parm_file,
    )
    from .flown_clearance import flown_clearance_applies

    params, url = getattr(args, "autopilot_params", None), getattr(args, "autopilot", None)
    if getattr(args, "straight_legs", False):
        return scenario, None, []
    if not flown_clearance_applies(scenario):
        if params is not None or url is not None:
            raise InputError(f"{scenario.source}: mission.autopilot / vehicle.type: the autopilot's altitude model is "
                             f"for ArduPilot fixed wings; this scenario is {scenario.mission.autopilot} "
                             f"{scenario.vehicle.kind}")
        return scenario, None, []
    notes: list[str] = []
    if params is not None:
        limits = limits_from_parm_file(params)
    elif url is not None:
        from .link import LinkOptions

        limits = fetch_autopilot_limits(url, options=LinkOptions())
    else:
        limits = limits_from_parameters(ARDUPLANE_DEFAULTS, "ArduPlane's defaults")
        notes.append("altitudes placed for ArduPlane's default parameters (TECS_CLMB_MAX, TECS_HDEM_TCONST, "
                     "ALT_SLOPE_MIN, WP_RADIUS, ...); --autopilot-params FILE or --autopilot URL gives the vehicle's own")
        return scenario, arduplane_response(limits), notes
    if limits.assumed:
        notes.append(f"{limits.source}: not given, ArduPlane's defaults assumed: {', '.join(limits.assumed)}")
    mismatches = compare_with_scenario(limits, scenario.vehicle)
    if mismatches and getattr(args, "autopilot_limits", "warn") == "cap":
        scenario = dataclasses.replace(scenario, vehicle=capped_vehicle(limits, scenario.vehicle))
        notes.extend(f"planned with the autopilot's limit: {m.message}" for m in mismatches)
    else:
        notes.extend(f"the autopilot will not fly this: {m.message} (--autopilot-limits cap plans with it)"
                     for m in mismatches)
    return scenario, arduplane_response(limits), notes


def _autopilot_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--autopilot-params", metavar="FILE",
                   help="the autopilot's parameters (ArduPilot .parm / .param, QGC .params): the altitude model "
                        "the climbs are placed for, and the limits the scenario is checked against")
    g.add_argument("--autopilot", metavar="URL",
                   help="read the autopilot's parameters from the vehicle over MAVLink (e.g. udpin:127.0.0.1:14550)")
    g.add_argument("--straight-legs", action="store_true",
                   help="no model of the autopilot: legs that keep the clearance, climbs where the terrain rises")
    p.add_argument("--autopilot-limits", choices=("warn", "cap"), default="warn",
                   help="a scenario limit beyond the autopilot's: a note (warn, the default) or planned with the "
                        "autopilot's (cap)")


def _report(result, written: list[Path], args: argparse.Namespace) -> None:
    from .summary import mission_human_summary, mission_summary

    if args.json:
        summary = mission_summary(result, version=__version__)
        summary.pop("path_xy_m")
        summary["files"] = [str(p) for p in written]
        print(json.dumps(summary, indent=2))
    elif not args.quiet:
        print(f"{result.scenario.name}: wrote {', '.join(p.name for p in written)} to {written[0].parent}")
        print(mission_human_summary(result))
        for note in result.notes + result.built.mission.notes:
            print(f"note: {note}")


def _cmd_plan(args: argparse.Namespace) -> int:
    from .planner import plan_path, problem_from_scenario
    from .scenario import load_scenario
    from .summary import plan_summary, sweep_table

    if args.sweep_only:
        scenario = load_scenario(args.scenario)
        progress = _Progress("sweep", not args.quiet)
        try:
            plan = plan_path(problem_from_scenario(scenario), _planner_options(args), progress=progress)
        except InfeasibleError as exc:
            raise InfeasibleError(f"{scenario.source}: {exc}") from None
        finally:
            progress.close()
        summary = plan_summary(plan, scenario_name=scenario.name, version=__version__)
        print(json.dumps(summary["sweep"], indent=2) if args.json else sweep_table(plan))
        return EXIT_OK
    out = _output_dir(args.out, "--out")
    result = _run_pipeline(args.scenario, args)
    stages = _Stages(args.verbose)
    with _writing_outputs(out) as outputs:
        written = _write_outputs(result, outputs, args.plot)
    stages.log("write files")
    _report(result, written, args)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    out = _output_dir(args.out, "--out")
    result = _run_pipeline(site_scenario_path() if args.site else default_scenario_path(), args)
    stages = _Stages(args.verbose)
    with _writing_outputs(out) as outputs:
        written = _write_outputs(result, outputs, not args.no_plot)
    stages.log("write files and plots")
    _report(result, written, args)
    return EXIT_OK


def default_scenario_path() -> Path:
    """The embedded default scenario (``gcsplan/data/demo.toml``) that ``gcsplan demo`` plans."""
    return Path(__file__).resolve().parent / "data" / "demo.toml"


def site_scenario_path() -> Path:
    """The embedded scenario with a line-of-sight site (``gcsplan/data/demo-site.toml``), ``gcsplan demo --site``."""
    return Path(__file__).resolve().parent / "data" / "demo-site.toml"


def _cmd_validate(args: argparse.Namespace) -> int:
    from .mission.formats import read_mission
    from .mission.validate import format_violations, validate_mission
    from .scenario import load_scenario

    mission = read_mission(args.mission)
    scenario = load_scenario(args.scenario) if args.scenario else None
    violations = validate_mission(mission, scenario)
    if args.json:
        print(json.dumps({"mission": args.mission, "items": len(mission), "clean": not violations,
                          "violations": [{"seq": v.seq, "field": v.field, "message": v.message} for v in violations]},
                         indent=2))
    elif violations:
        print(format_violations(violations, args.mission))
    elif not args.quiet:
        print(f"{args.mission}: {len(mission)} items, no violations")
    return EXIT_FAILURE if violations else EXIT_OK


def _drop_list(text: str) -> frozenset[str]:
    """argparse type of ``export --drop``: a comma-separated subset of ``fence,rally``."""
    from .mission.formats.convert import DROPPABLE

    names = frozenset(part.strip() for part in text.split(",") if part.strip())
    unknown = sorted(names - set(DROPPABLE))
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(DROPPABLE)}, got {text!r}")
    return names


def _home_position(text: str):
    """argparse type of ``export --home``: ``LAT,LON,ALT`` in degrees, degrees and metres AMSL."""
    from .mission.formats import HomePosition

    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (degrees, degrees, metres AMSL), got {text!r}") from None
    try:
        return HomePosition(lat_deg=lat, lon_deg=lon, amsl_m=alt)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _scenario_home(scenario):
    """The scenario's home: the start, at ``altitude.home_amsl_m`` or else the terrain there (as the mission builder has it)."""
    from .mission.formats import HomePosition

    x, y = scenario.start_xy_m
    lat, lon = scenario.frame.enu_to_geodetic(x, y)
    amsl = scenario.altitude.home_amsl_m
    if amsl is None:
        import numpy as np

        amsl = float(scenario.terrain.height_m(np.array([x, y])))
    return HomePosition(lat_deg=float(lat), lon_deg=float(lon), amsl_m=float(amsl))


def _cmd_export(args: argparse.Namespace) -> int:
    from .mission.formats import format_of, prepare_conversion, read_mission
    from .scenario import load_scenario

    kind = format_of(args.to)
    target = _output_file(args.to, "--to")
    mission = read_mission(args.mission, writable=True)  # a refused item names this file and its line
    scenario = load_scenario(args.scenario) if args.scenario else None
    home = args.home if args.home is not None else (_scenario_home(scenario) if scenario is not None else None)
    conversion = prepare_conversion(
        mission, kind, target=args.to, drop=args.drop or frozenset(), home=home, home_is_explicit=args.home is not None,
        vehicle_type=None if scenario is None else scenario.vehicle.kind.mav_type,
        vehicle_type_source=f"{args.scenario}: vehicle.type {scenario.vehicle.kind.value!r}" if scenario is not None else "vehicle_type",
    )
    with _writing_outputs(target.parent) as outputs:
        _stage_mission(outputs, target.name, conversion.mission)
        (path,) = outputs.commit()
    for what in conversion.dropped:
        print(f"gcsplan: note: {path}: dropped {what} of {args.mission} (--drop)", file=sys.stderr)
    if not args.quiet:
        for what in conversion.unrecorded:
            print(f"gcsplan: note: {path}: does not record the {what}", file=sys.stderr)
    if args.json:
        print(json.dumps({"from": args.mission, "to": str(path), "items": len(mission), "dropped": list(conversion.dropped),
                          "unrecorded": list(conversion.unrecorded)}))
    elif not args.quiet:
        print(f"{args.mission}: wrote {len(mission)} items to {path}")
    return EXIT_OK


# The flag that sets each LinkOptions field (--timeout sets two: the item timeout is a sixth).
_LINK_FLAGS = {"timeout_s": "--timeout", "item_timeout_s": "--timeout", "retries": "--retries",
               "target_system": "--target-system", "boot_wait_s": "--boot-wait"}


def _link_options(args: argparse.Namespace):
    """The :class:`~gcsplan.link.LinkOptions` of the link flags; a refused value names the flag the user typed."""
    from .link import LinkOptions, read_signing_key
    from .link.options import LinkOptionError

    kw: dict[str, Any] = {}
    if args.timeout is not None:
        # Keep the spec's 1500 ms / 250 ms ratio between the message and item timeouts.
        kw.update(timeout_s=args.timeout, item_timeout_s=args.timeout / 6.0)
    if args.retries is not None:
        kw["retries"] = args.retries
    if args.target_system is not None:
        kw["target_system"] = args.target_system
    if args.boot_wait is not None:
        kw["boot_wait_s"] = args.boot_wait
    if args.signing_key_file:
        kw["signing_key"] = read_signing_key(args.signing_key_file)
    try:
        return LinkOptions(**kw)
    except LinkOptionError as exc:
        flag = _LINK_FLAGS.get(exc.field)
        if flag is None:  # not a field the command line sets
            raise
        value = getattr(args, flag[2:].replace("-", "_"))
        if exc.field == "item_timeout_s":  # a --timeout so small that its sixth is 0
            raise InputError(f"--timeout: must be a number whose sixth (the item timeout) is > 0, got {value!r}") from None
        raise InputError(f"{flag}: {exc.reason}, got {value!r}") from None


def _as_json(value) -> str:
    import dataclasses

    def default(obj):
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            return dataclasses.asdict(obj)
        return str(obj)

    plain = dataclasses.asdict(value) if dataclasses.is_dataclass(value) and not isinstance(value, type) else value
    return json.dumps(plain, indent=2,
                      default=default)


def _check_vehicle_home(link, mission, options, args):
    """The vehicle's home (or None) before a mission with relative altitudes; refuses one planned from another home."""
    from .link.home import HomeCheck, check_vehicle_home

    check = HomeCheck(altitude_tolerance_m=args.home_tolerance, distance_m=args.home_distance,
                      allow_mismatch=args.allow_home_mismatch)
    home, note = check_vehicle_home(link, mission, options, check, hint="; --allow-home-mismatch uploads anyway",
                                    without_plan=True)
    if note is not None:
        why = "; uploading as --allow-home-mismatch asks" if home is not None else ""
        print(f"gcsplan: warning: upload: {note}{why}", file=sys.stderr)
    return home


_CLEAR_TYPES = {"auto": 0, "mission": 0, "fence": 1, "rally": 2, "all": 255}


def _cmd_upload(args: argparse.Namespace) -> int:
    from .link import clear_mission, open_connection, upload_mission, verify_mission
    from .link.api import check_mission
    from .mission.fence_items import uploads_for
    from .mission.formats import read_mission

    options = _link_options(args)
    if args.clear:
        if args.mission:
            raise _UsageError("gcsplan upload: --clear takes no MISSION")
        result = clear_mission(args.connect, _CLEAR_TYPES[args.type], options=options)
        what = {"auto": "mission", "all": "mission, fence and rally points"}.get(args.type, args.type)
        print(_as_json(result) if args.json else f"{args.connect}: {what} cleared")
        return EXIT_OK
    if not args.mission:
        raise _UsageError("gcsplan upload: MISSION is required (or --clear)")
    stages = _Stages(args.verbose)
    mission = check_mission(read_mission(args.mission), args.mission)  # before any byte goes on the link
    for flag, value in (("--home-tolerance", args.home_tolerance), ("--home-distance", args.home_distance)):
        if not (value >= 0.0):
            raise InputError(f"{flag}: must be a number >= 0, got {value}")
    # The fence and rally points first, so the mission is never flown against an old fence.
    transfers, left_out = uploads_for(mission, args.type, args.mission)
    for note in left_out:
        if not args.quiet:
            print(f"gcsplan: note: {note}", file=sys.stderr)
    for piece in transfers:
        check_mission(piece, args.mission)
    results = []
    with open_connection(args.connect, options) as link:
        stages.log("connect (heartbeat)")
        home = _check_vehicle_home(link, mission, options, args)
        for piece in transfers:
            kind = _TYPE_NAMES[piece.mission_type]
            progress = _Progress(f"upload {kind}", not args.quiet and not args.json)
            try:
                uploaded = upload_mission(link, piece, options, progress, home_check=None)  # checked above
            finally:
                progress.close()
            stages.log(f"upload {kind}")
            verified = None
            if args.verify:
                progress = _Progress(f"verify {kind}", not args.quiet and not args.json)
                try:
                    verified = verify_mission(link, piece, options, progress, opaque_id=uploaded.opaque_id)
                finally:
                    progress.close()
                stages.log(f"verify {kind}")
            results.append((kind, uploaded, verified))
    failed = [v for _k, _u, v in results if v is not None and not v.ok]
    if args.json:
        out = {"vehicle_home": home, "transfers": [{"type": k, "upload": u, "verify": v} for k, u, v in results]}
        mission_part = [(u, v) for k, u, v in results if k == "mission"]
        if mission_part:  # the mission's own figures stay where they were
            out["upload"], out["verify"] = mission_part[0]
        print(_as_json(out))
    elif not args.quiet:
        for kind, uploaded, verified in results:
            what = "items" if kind == "mission" else f"{kind} items"
            print(f"{args.mission}: {uploaded.item_count} {what} accepted by system {uploaded.target_system}"
                  f" in {uploaded.elapsed_s:.2f} s")
            if verified is not None:
                print(verified.message)
    if failed:
        if args.json or args.quiet:
            for verified in failed:
                print(f"gcsplan: error: {verified.message}", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}


def _cmd_download(args: argparse.Namespace) -> int:
    import dataclasses

    from .link import download_mission, open_connection
    from .link.home import read_home
    from .mission.fence_items import with_downloads
    from .mission.formats import format_of
    from .scenario import Autopilot

    if args.type not in ("mission", "all"):
        raise _UsageError(f"gcsplan download: --type: expected 'mission' or 'all', got {args.type!r}")
    format_of(args.out)  # an unwritable extension or place is refused before the link is opened
    target = _output_file(args.out, "--out")
    options = _link_options(args)
    home = None
    extra: dict[int, object] = {}
    with open_connection(args.connect, options) as link:
        for mission_type in ((0, 1, 2) if args.type == "all" else (0,)):
            progress = _Progress(f"download {_TYPE_NAMES[mission_type]}", not args.quiet and not args.json)
            try:
                got = download_mission(link, mission_type, options=options, progress=progress)
            finally:
                progress.close()
            if mission_type == 0:
                mission = got
            else:
                extra[mission_type] = got
        if mission.autopilot is Autopilot.PX4 and mission.mission_type == 0 and not math.isfinite(mission.home_amsl_m):
            home = read_home(link, options)  # PX4 has no home item: ask for HOME_POSITION
            if home is not None:
                mission = dataclasses.replace(mission, home_lat_deg=home.lat_deg, home_lon_deg=home.lon_deg,
                                              home_amsl_m=home.amsl_m)
    if extra:
        mission = with_downloads(mission, extra.get(1), extra.get(2), args.connect)  # type: ignore[arg-type]
    with _writing_outputs(target.parent) as outputs:
        _stage_mission(outputs, target.name, mission)
        (path,) = outputs.commit()
    if args.json:
        print(_as_json({"connect": args.connect, "out": str(path), "items": len(mission), "vehicle_home": home,
                        "fence_items": len(extra[1]) if 1 in extra else None,  # type: ignore[arg-type]
                        "rally_items": len(extra[2]) if 2 in extra else None}))  # type: ignore[arg-type]
    elif not args.quiet:
        more = "".join(f", {len(m)} {_TYPE_NAMES[t]} items" for t, m in sorted(extra.items()))  # type: ignore[arg-type]
        print(f"{args.connect}: wrote {len(mission)} items{more} to {path}")
    return EXIT_OK


def _link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--timeout", metavar="S", type=float, help="seconds to wait for the vehicle before repeating (default 1.5)")
    p.add_argument("--retries", metavar="N", type=int, help="repeats before giving up (default 5)")
    p.add_argument("--target-system", metavar="ID", type=int, help="talk only to this MAVLink system id")
    p.add_argument("--signing-key-file", metavar="FILE", help="sign messages with this 32-byte MAVLink 2 key")
    p.add_argument("--boot-wait", metavar="S", type=float,
                   help="seconds to wait for a vehicle that has just booted to accept a mission (default 15)")
    if p.prog.split()[-1] == "upload":
        p.add_argument("--home-tolerance", metavar="M", type=float, default=5.0,
                       help="refuse a mission with relative altitudes when the vehicle's home altitude differs "
                            "from the planned home by more than M metres (default 5)")
        p.add_argument("--home-distance", metavar="M", type=float, default=50.0,
                       help="refuse a mission with relative altitudes when the vehicle's home is more than M metres "
                            "away from the planned home, horizontally (default 50)")
        p.add_argument("--allow-home-mismatch", action="store_true",
                       help="upload even when the vehicle's home differs from the planned home")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a machine-readable result on stdout")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors, no progress")
    p.add_argument("--verbose", action="store_true", help="log each stage with its timing on stderr")


class _Stages:
    """``--verbose``: one stderr line per stage, ``gcsplan: STAGE: SECONDS s``."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def log(self, stage: str, seconds: float | None = None) -> None:
        if not self.enabled:
            return
        if seconds is None:
            now = time.perf_counter()
            seconds, self.t0 = now - self.t0, now
        print(f"gcsplan: {stage}: {seconds:.3f} s", file=sys.stderr)

    def reset(self) -> None:
        self.t0 = time.perf_counter()


def _cmd_rehearse(args: argparse.Namespace) -> int:
    from .mission.formats import read_mission
    from .rehearsal import rehearse_mission
    from .scenario import load_scenario

    for flag, value in (("--speedup", args.speedup), ("--time-limit", args.time_limit)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(f"{flag}: must be a finite number > 0, got {value!r}")
    mission = read_mission(args.mission)
    scenario = load_scenario(args.scenario)
    plot = None
    if args.plot is not None:  # refused before SITL starts
        plot = _output_file(args.plot, "--plot")
        if not plot.resolve().parent.is_dir():
            raise InputError(f"--plot: {args.plot}: no such directory")
    stages = _Stages(args.verbose)
    current = ["check the mission"]

    def stage_started(name: str) -> None:  # --verbose logs each stage when the next one starts
        stages.log(f"rehearse: {current[0]}")
        current[0] = name

    result = rehearse_mission(mission, scenario, sitl=args.sitl, defaults=args.defaults, speedup=args.speedup,
                              time_limit_s=args.time_limit, progress=stage_started)
    stages.log(f"rehearse: {current[0]}")
    summary = {"mission": args.mission, "scenario": args.scenario, **result.summary()}
    if plot is not None:
        from .rehearsal.plot import rehearsal_profile_png

        with _writing_outputs(plot.parent) as outputs:
            outputs.write_bytes(plot.name, rehearsal_profile_png(result))
            summary["plot"] = str(outputs.commit()[0])
        stages.log("plot")
    missing = [w for w in result.waypoints if w not in result.reached]
    if args.json:
        print(json.dumps(summary, indent=2))
    elif not args.quiet:
        reached = len(result.waypoints) - len(missing)
        print(f"{args.mission}: {reached}/{len(result.waypoints)} waypoints reached"
              f"{' in order' if result.all_reached else ''}, flight {result.flight_time_s:.0f} s, "
              f"wall {result.wall_time_s:.0f} s at {result.speedup:g}x")
        low, where = result.minimum, result.minimum_lat_lon_deg
        if low is not None and where is not None:
            lat, lon = where
            print(f"lowest clearance past the first waypoint: {low.clearance_m:.1f} m (requested "
                  f"{result.requested_clearance_m:g} m) at {low.distance_m / 1000:.2f} km along the track "
                  f"({lat:.6f}, {lon:.6f}), t = {low.time_s:.1f} s")
        stretches = result.below_requested_stretches()
        print(f"below {result.requested_clearance_m:g} m: {100 * result.fraction_below:.1f} % of the flight past the "
              f"first waypoint" + (", at " + ", ".join(f"{a / 1000:.2f}-{b / 1000:.2f} km ({c:.1f} m)"
                                                      for a, b, c in stretches) if stretches else ""))
        dev = summary["horizontal_deviation_m"], summary["vertical_deviation_m"]
        print(f"deviation from the legs: horizontal median {dev[0]['median']} m, max {dev[0]['max']} m; vertical "
              f"median {dev[1]['median']} m, max {dev[1]['max']} m (most below the plan {dev[1]['most_below_plan']} m)")
        pred = summary["from_prediction_m"]
        if pred is not None:
            print(f"against the autopilot model's prediction: median {pred['median']} m, p95 {pred['p95']} m "
                  f"(most below {pred['most_below']} m, most above {pred['most_above']} m)")
        for note in result.notes:
            print(f"note: {note}")
        if args.plot is not None:
            print(f"wrote {summary['plot']}")
    if missing or not result.all_reached:
        what = f"waypoints {', '.join(map(str, missing))} not reached" if missing else "waypoints reached out of order"
        print(f"gcsplan: error: rehearse: flight: {what} (reached: {', '.join(map(str, result.reached))})",
              file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``gcsplan`` and its subcommands."""
    parser = _Parser(
        prog="gcsplan",
        description="Plan a risk-optimal UAV path through a threat field and export it as a MAVLink mission.",
        epilog=_EXIT_STATUS_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"gcsplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("plan", help="plan a scenario and write the results to a directory")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario file (TOML)")
    p.add_argument("--out", metavar="DIR", default="gcsplan-out", help="output directory (default: gcsplan-out)")
    p.add_argument("--sweep-only", action="store_true", help="print the sweep over specified speeds as a table, write nothing")
    p.add_argument("--plot", action="store_true", help="also write the plots (PNG) and report.html")
    p.add_argument("--sweep", action="store_true",
                   help="also compute the sweep over specified speeds (implied by --plot and --sweep-only)")
    p.add_argument("--sweep-points", metavar="N", type=_count, default=None,
                   help="specified speeds in the sweep table, 0..1000 (default 8 when the sweep is computed, else 0)")
    _autopilot_arguments(p)
    _common(p)
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("demo", help="run the whole pipeline on the embedded default scenario")
    p.add_argument("--out", metavar="DIR", default="gcsplan-demo", help="output directory (default: gcsplan-demo)")
    p.add_argument("--no-plot", action="store_true", help="do not write the plots and report.html")
    p.add_argument("--site", action="store_true",
                   help="plan the embedded scenario with a radar behind the ridges (a line-of-sight site) instead")
    _autopilot_arguments(p)
    _common(p)
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("validate", help="check a mission file and list every violation")
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints or .plan)")
    p.add_argument("--scenario", metavar="S", help="scenario for terrain, speed and ceiling checks")
    _common(p)
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("export", help="convert a mission file to another format")
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints or .plan)")
    p.add_argument("--to", metavar="FILE", required=True, help="output file (.waypoints, .plan or .geojson)")
    p.add_argument("--drop", metavar="WHAT", type=_drop_list, default=None,
                   help="leave out what the output cannot hold: fence, rally or fence,rally (said on stderr)")
    p.add_argument("--home", metavar="LAT,LON,ALT", type=_home_position, default=None,
                   help="home position (degrees, degrees, metres AMSL) of a mission without one (PX4) written as .plan")
    p.add_argument("--scenario", metavar="S",
                   help="scenario giving the vehicle type and the home of a mission without one (its start)")
    _common(p)
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("upload", help="upload a mission to a vehicle over MAVLink")
    p.add_argument("mission", metavar="MISSION", nargs="?", help="mission file (.waypoints or .plan)")
    p.add_argument("--connect", metavar="URL", required=True, help="pymavlink connection string, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--verify", action="store_true", help="read the mission back and compare it item by item")
    p.add_argument("--clear", action="store_true", help="clear the vehicle's mission instead of uploading")
    p.add_argument("--type", choices=("auto", "mission", "fence", "rally", "all"), default="auto",
                   help="what to upload (or clear): auto (default) what the file holds, fence and rally points first;"
                        " all also clears the vehicle's of a type the file lacks")
    _link_arguments(p)
    _common(p)
    p.set_defaults(func=_cmd_upload)

    p = sub.add_parser("download", help="download the vehicle's mission over MAVLink")
    p.add_argument("--connect", metavar="URL", required=True, help="pymavlink connection string")
    p.add_argument("-o", "--out", metavar="FILE", required=True, help="mission file to write (.waypoints or .plan)")
    p.add_argument("--type", choices=("mission", "all"), default="mission",
                   help="mission (default) or all: also the fence and rally points (a .plan holds them)")
    _link_arguments(p)
    _common(p)
    p.set_defaults(func=_cmd_download)

    p = sub.add_parser("rehearse", help="fly a mission in an ArduPilot SITL and measure the flown clearance and track")
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints or .plan) with its home")
    p.add_argument("--scenario", metavar="S", required=True, help="scenario giving the terrain and the requested clearance")
    p.add_argument("--sitl", metavar="BINARY", required=True, help="ArduPilot SITL executable, e.g. build/sitl/bin/arduplane")
    p.add_argument("--defaults", metavar="PARM", help="SITL parameter defaults file (--defaults), e.g. plane.parm")
    p.add_argument("--speedup", metavar="X", type=float, default=10.0, help="simulation speed-up (default 10)")
    p.add_argument("--time-limit", metavar="S", type=float, default=None,
                   help="wall seconds for the whole run (default: 60 + twice the planned flight time / speed-up)")
    p.add_argument("--plot", metavar="FILE", help="write the flown against the planned profile over the terrain (PNG)")
    _common(p)
    p.set_defaults(func=_cmd_rehearse)
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt so every clean-up runs."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise _Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`_Terminated` for the block (main thread, default handler only), then the old handler is back."""
    sigterm = getattr(signal, "SIGTERM", None)
    if (sigterm is None or threading.current_thread() is not threading.main_thread()
            or signal.getsignal(sigterm) is not signal.SIG_DFL):
        yield
        return
    before = signal.signal(sigterm, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(sigterm, before)


def run() -> None:
    """The ``gcsplan`` program (console script and ``python -m gcsplan``): :func:`main`, then exit with its status.

    Once ``main`` has returned, the outputs are in place and the status is decided: a Ctrl-C or
    SIGTERM arriving while the interpreter shuts down is ignored instead of killing a finished
    command (which would report a complete, successful run as interrupted).
    """
    status = main()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)
    # The outputs are in place: the interpreter's last collections would walk every object numpy and
    # scipy made (~0.07 s of a 0.9 s plan); frozen, they are skipped (finalizers and atexit still run).
    gc.freeze()
    sys.exit(status)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gcsplan`` with ``argv`` (default: ``sys.argv[1:]``) and return the exit status (see the module docstring)."""
    parser = build_parser()
    try:
        with _sigterm_as_interrupt():
            args = parser.parse_args(None if argv is None else list(argv))
            if args.command is None:
                parser.print_help(sys.stderr)
                return EXIT_BAD_INPUT
            return int(args.func(args))
    except _UsageError as exc:
        print(f"gcsplan: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (InputError, InfeasibleError) as exc:  # infeasible limits are a scenario's fault
        print(f"gcsplan: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GcsplanError as exc:
        print(f"gcsplan: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except BrokenPipeError:  # the reader of stdout went away (gcsplan ... | head)
        with contextlib.suppress(OSError, ValueError):  # no second error when Python flushes stdout at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print("gcsplan: error: stdout: Broken pipe (its reader closed it)", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"gcsplan: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILURE
    except _Terminated:
        print("gcsplan: error: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("gcsplan: error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # the funnel: no traceback for the user unless asked
        if os.environ.get("GCSPLAN_DEBUG"):
            raise
        print(f"gcsplan: error: internal error: {type(exc).__name__}: {exc} (set GCSPLAN_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
