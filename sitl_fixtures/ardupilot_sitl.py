"""An ArduPilot SITL binary on loopback, for the test that runs only when ``GCSPLAN_SITL_BINARY`` is set.

``GCSPLAN_SITL_BINARY``: path of an ArduPilot SITL executable (``build/sitl/bin/arducopter``,
``arduplane``, ...).  Optional: ``GCSPLAN_SITL_MODEL`` (``--model``, default ``+`` for a copter,
``plane`` for arduplane), ``GCSPLAN_SITL_DEFAULTS`` (a ``--defaults`` parameter file).

The binary runs in a temporary directory with a wiped EEPROM (``-w``), its first serial port
sending MAVLink to ``udpclient:127.0.0.1:PORT``; gcsplan listens there with
``udpin:127.0.0.1:PORT``.  The process is terminated (then killed) on close.
"""

from __future__ import annotations

import os
import random
import subprocess
from pathlib import Path

from .links import free_udp_port

__all__ = ["ArduPilotSitl", "sitl_binary"]

HOME = "-35.363261,149.165230,584,353"  # ArduPilot's usual SITL home (lat, lon, alt AMSL, heading)


def sitl_binary() -> str | None:
    """The binary named by ``GCSPLAN_SITL_BINARY``, or None."""
    return os.environ.get("GCSPLAN_SITL_BINARY") or None


class ArduPilotSitl:
    """ArduPilot SITL as a context manager; ``.url`` is gcsplan's connection string."""

    def __init__(self, binary: str, workdir: Path, port: int | None = None):
        self.binary = binary
        self.workdir = Path(workdir)
        self.port = port or free_udp_port()
        self.instance = random.Random(self.port).randrange(20, 90)  # its TCP ports 5760+10*I stay out of the way
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        """gcsplan listens where SITL sends."""
        return f"udpin:127.0.0.1:{self.port}"

    def command(self) -> list[str]:
        """The SITL command line."""
        name = Path(self.binary).name
        model = os.environ.get("GCSPLAN_SITL_MODEL") or ("plane" if "plane" in name else "+")
        cmd = [self.binary, "--model", model, "--speedup", "1", "-I", str(self.instance), "--home", HOME,
               "--sim-address=127.0.0.1", "-w", "--serial0", f"udpclient:127.0.0.1:{self.port}"]
        defaults = os.environ.get("GCSPLAN_SITL_DEFAULTS")
        if defaults:
            cmd += ["--defaults", defaults]
        return cmd

    def start(self) -> ArduPilotSitl:
        """Start the process (its output goes to ``sitl.log`` in the work directory)."""
        self.workdir.mkdir(parents=True, exist_ok=True)
        with open(self.workdir / "sitl.log", "wb") as log:
            self.process = subprocess.Popen(self.command(), cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL)
        return self

    def log_tail(self, lines: int = 20) -> str:
        """The last lines SITL printed."""
        try:
            return "\n".join((self.workdir / "sitl.log").read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def close(self) -> None:
        """Terminate the process, killing it if it does not stop within 10 s."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)

    def __enter__(self) -> ArduPilotSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
