"""An ArduPilot SITL process on loopback, started and stopped by gcsplan.

:class:`SitlProcess` runs a user's ArduPilot SITL executable (``arduplane``, ``arducopter``,
...) in a working directory of its own, with a wiped EEPROM (``-w``), at a given home
(``--home LAT,LON,ALT,HEADING``: degrees, degrees, metres AMSL, degrees clockwise from
north), at a simulation ``--speedup``, its first serial port sending MAVLink to
``udpclient:127.0.0.1:PORT``.  gcsplan listens there with ``udpin:127.0.0.1:PORT``
(:attr:`SitlProcess.url`).  ``-I N`` moves its TCP ports (5760 + 10 N, which listen on
every interface) away from other instances.

The process is always stopped on :meth:`SitlProcess.close` (SIGTERM, then SIGKILL after
``stop_timeout_s``), which a ``with`` block calls whatever happens; nothing of it outlives
the block.  A missing or non-executable binary is an :class:`~gcsplan.errors.InputError`,
a process that cannot be started or dies early a :class:`~gcsplan.errors.RehearsalError`.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, RehearsalError

__all__ = ["SitlHome", "SitlProcess", "check_sitl_binary", "free_udp_port"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SitlHome:
    """Where SITL boots: ``lat_deg``, ``lon_deg`` (WGS84 degrees), ``amsl_m`` (metres AMSL), ``heading_deg`` (from north, clockwise)."""

    lat_deg: float
    lon_deg: float
    amsl_m: float
    heading_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, limit in (("lat_deg", 90.0), ("lon_deg", 180.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) <= limit):
                raise InputError(f"sitl: home.{name}: must be a finite number within ±{limit:g}, got {value!r}")
        if not math.isfinite(self.amsl_m):
            raise InputError(f"sitl: home.amsl_m: must be finite, got {self.amsl_m!r}")
        if not math.isfinite(self.heading_deg):
            raise InputError(f"sitl: home.heading_deg: must be finite, got {self.heading_deg!r}")

    def argument(self) -> str:
        """``--home``'s value: ``LAT,LON,ALT,HEADING`` (1e-7 degree, centimetre, 0.1 degree resolution)."""
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.amsl_m:.2f},{self.heading_deg % 360.0:.1f}"


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that the OS reports free (bound, read and released at once)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def check_sitl_binary(binary: str | os.PathLike[str], where: str = "sitl") -> Path:
    """``binary`` as a path if it is an executable file, else :class:`InputError` naming it."""
    path = Path(binary)
    if not path.exists():
        raise InputError(f"{where}: {path}: no such file (the ArduPilot SITL executable, e.g. build/sitl/bin/arduplane)")
    if not path.is_file():
        raise InputError(f"{where}: {path}: not a file")
    if not os.access(path, os.X_OK):
        raise InputError(f"{where}: {path}: not executable")
    return path


def _default_model(binary: Path) -> str:
    name = binary.name.lower()
    if "plane" in name:
        return "plane"
    if "rover" in name:
        return "rover"
    return "+"


class SitlProcess:
    """An ArduPilot SITL process as a context manager (see the module docstring).

    ``binary``: the SITL executable; ``workdir``: an existing or new directory it runs in
    (it writes ``eeprom.bin``, ``terrain/`` and logs there; its output goes to
    ``sitl.log``); ``home``: where it boots; ``speedup``: simulated seconds per wall
    second (> 0); ``defaults``: a parameter file (``--defaults``) or None; ``model``:
    ``--model`` (default ``plane`` for a binary named ``*plane*``, ``rover`` for
    ``*rover*``, else ``+``); ``port``: the loopback UDP port it sends MAVLink to (default:
    one the OS reports free); ``instance``: ``-I`` (default from the port, 20..89);
    ``extra_args``: more arguments, appended; ``stop_timeout_s``: the wait after SIGTERM
    before SIGKILL.
    """

    def __init__(self, binary: str | os.PathLike[str], workdir: str | os.PathLike[str], *, home: SitlHome,
                 speedup: float = 1.0, defaults: str | os.PathLike[str] | None = None, model: str | None = None,
                 port: int | None = None, instance: int | None = None, extra_args: Sequence[str] = (),
                 stop_timeout_s: float = 10.0):
        if isinstance(speedup, bool) or not isinstance(speedup, (int, float)) or not (math.isfinite(speedup) and speedup > 0):
            raise InputError(f"sitl: speedup: must be a finite number > 0, got {speedup!r}")
        self.binary = check_sitl_binary(binary)
        if defaults is not None and not Path(defaults).is_file():
            raise InputError(f"sitl: defaults: {defaults}: no such file (an ArduPilot parameter file, e.g. plane.parm)")
        self.workdir = Path(workdir)
        self.home = home
        self.speedup = float(speedup)
        self.defaults = None if defaults is None else Path(defaults).resolve()
        self.model = model or _default_model(self.binary)
        self.port = int(port) if port is not None else free_udp_port()
        self.instance = int(instance) if instance is not None else 20 + self.port % 70
        self.extra_args = tuple(extra_args)
        self.stop_timeout_s = float(stop_timeout_s)
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        """gcsplan's connection string: it listens where SITL sends."""
        return f"udpin:127.0.0.1:{self.port}"

    @property
    def pid(self) -> int | None:
        """The process id once started, else None."""
        return None if self.process is None else self.process.pid

    def command(self) -> list[str]:
        """The SITL command line."""
        cmd = [str(self.binary.resolve()), "--model", self.model, "--speedup", f"{self.speedup:g}",
               "-I", str(self.instance), "--home", self.home.argument(), "--sim-address=127.0.0.1", "-w",
               "--serial0", f"udpclient:127.0.0.1:{self.port}"]
        if self.defaults is not None:
            cmd += ["--defaults", str(self.defaults)]
        return cmd + list(self.extra_args)

    def start(self) -> SitlProcess:
        """Start the process; :class:`RehearsalError` if the OS refuses."""
        self.workdir.mkdir(parents=True, exist_ok=True)
        try:
            with open(self.workdir / "sitl.log", "wb") as log:
                self.process = subprocess.Popen(self.command(), cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL)
        except OSError as exc:
            raise RehearsalError(f"sitl: {self.binary}: cannot start: {exc.strerror or exc}") from None
        return self

    def exited(self) -> int | None:
        """The exit status if the process has ended, else None."""
        return None if self.process is None else self.process.poll()

    def log_tail(self, lines: int = 20) -> str:
        """The last ``lines`` lines SITL printed."""
        try:
            text = (self.workdir / "sitl.log").read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def close(self) -> None:
        """Stop the process: SIGTERM, then SIGKILL if it has not exited within ``stop_timeout_s``."""
        process = self.process
        if process is None or process.poll() is not None:
            return
        process.terminate()
        try:
            process.wait(timeout=self.stop_timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=self.stop_timeout_s)

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
