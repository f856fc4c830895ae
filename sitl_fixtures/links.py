"""Links to a :class:`~sitl_fixtures.vehicle.FakeVehicle`: in-process with a simulated clock, or loopback UDP.

:class:`SimulatedLink` implements gcsplan's connection seam (``mav``, ``send``, ``receive``,
``clock``, ``close`` and the target ids) around a fake vehicle, as a discrete-event
simulation: every frame is packed to bytes by pymavlink, may be lost, duplicated or delayed
(seeded, independently in each direction), and is parsed by pymavlink on the other side;
``receive(timeout_s)`` advances simulated time, so a transfer with seconds of timeouts takes
milliseconds.

:class:`UdpVehicle` puts the same fake vehicle on a loopback UDP socket (127.0.0.1, a port
chosen by the OS) in a thread, for real pymavlink connections: ``udpout:127.0.0.1:PORT``
by default (the vehicle answers whoever writes to it), or, given ``peer``, sending its
heartbeats to a GCS listening with ``udpin``.

:class:`PtyVehicle` puts it behind a pseudo-terminal (POSIX), so that gcsplan's serial
connection strings (``serial:/dev/pts/N:57600``, ``/dev/pts/N,57600``) run over pyserial
against it.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import random
import select
import socket
import threading
import time
from collections import Counter, deque

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .vehicle import FakeVehicle

__all__ = ["SimulatedLink", "UdpVehicle", "PtyVehicle", "free_udp_port"]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that the OS reports free (bound and released at once)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class _Faults:
    """Loss, duplication and delay of one direction, from one seeded generator."""

    def __init__(self, rng: random.Random, loss: float, duplicate: float, delay: float, delay_s: tuple[float, float]):
        self.rng, self.loss, self.duplicate, self.delay, self.delay_s = rng, loss, duplicate, delay, delay_s
        self.lost = self.duplicated = self.delayed = self.passed = 0

    def copies(self) -> list[float]:
        """Extra delays (seconds) of the copies of one frame that get through (empty: lost)."""
        if self.loss and self.rng.random() < self.loss:
            self.lost += 1
            return []
        self.passed += 1
        extra = []
        for i in range(2 if self.duplicate and self.rng.random() < self.duplicate else 1):
            d = 0.0
            if self.delay and self.rng.random() < self.delay:
                d = self.rng.uniform(*self.delay_s)
                self.delayed += 1
            extra.append(d + i * 1e-4)
        self.duplicated += len(extra) - 1
        return extra


class SimulatedLink:
    """gcsplan's connection seam around a fake vehicle, on a simulated clock (see the module docstring).

    ``loss``: probability that a frame is lost, both directions (``loss_up``/``loss_down``
    override one); ``duplicate``: probability of a second copy; ``delay``: probability of an
    extra delay drawn from ``delay_s`` (frames then overtake each other); ``latency_s``: one-way
    latency; ``seed``: the faults' seed.
    """

    def __init__(self, vehicle: FakeVehicle, *, loss: float = 0.0, loss_up: float | None = None,
                 loss_down: float | None = None, duplicate: float = 0.0, delay: float = 0.0,
                 delay_s: tuple[float, float] = (0.05, 0.5), latency_s: float = 0.002, seed: int = 0,
                 source_system: int = 255, source_component: int = 190):
        self.vehicle = vehicle
        self.mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._parser = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._parser.robust_parsing = True
        self.target_system = vehicle.system_id
        self.target_component = vehicle.component_id
        self.target_autopilot = vehicle.profile.autopilot
        self.target_type = 2  # the fake's heartbeat: MAV_TYPE_QUADROTOR
        self.latency_s = latency_s
        self.up = _Faults(random.Random(f"{seed}/up"), loss if loss_up is None else loss_up, duplicate, delay, delay_s)
        self.down = _Faults(random.Random(f"{seed}/down"), loss if loss_down is None else loss_down, duplicate, delay, delay_s)
        self._now = 0.0
        self._heap: list = []
        self._n = 0
        self._inbox: deque = deque()
        self.closed = False
        self.sent: list = []       # message types gcsplan sent, in order
        self.received: list = []   # message types delivered to gcsplan, in order

    def clock(self) -> float:
        """Simulated seconds since the link was made."""
        return self._now

    def send(self, msg) -> None:
        """Pack ``msg`` and put it on the wire to the vehicle."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sent.append(msg.get_type())
        self._put(buf, self.up, to_vehicle=True)

    def _put(self, buf: bytes, faults: _Faults, to_vehicle: bool) -> None:
        for extra in faults.copies():
            heapq.heappush(self._heap, (self._now + self.latency_s + extra, self._n, to_vehicle, buf))
            self._n += 1

    def receive(self, timeout_s: float):
        """Advance simulated time until a message for gcsplan arrives (or ``timeout_s`` passes)."""
        deadline = self._now + max(0.0, timeout_s)
        while True:
            if self._inbox:
                msg = self._inbox.popleft()
                self.received.append(msg.get_type())
                return msg
            t_event = self._heap[0][0] if self._heap else float("inf")
            t_wake = self.vehicle.next_wakeup()
            t = min(t_event, t_wake)
            if t > deadline:
                self._now = deadline
                return None
            self._now = max(self._now, t)
            if t_wake <= t_event:
                out = self.vehicle.tick(self._now)
            else:
                _, _, to_vehicle, buf = heapq.heappop(self._heap)
                if not to_vehicle:
                    self._inbox.extend(m for m in (self._parser.parse_buffer(buf) or ()) if m.get_type() != "BAD_DATA")
                    continue
                out = self.vehicle.feed(buf, self._now)
            for frame in out:
                self._put(frame, self.down, to_vehicle=False)

    def run_for(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass, discarding what reaches gcsplan."""
        end = self._now + seconds
        while self.receive(end - self._now) is not None:
            pass

    def close(self) -> None:
        """Mark the link closed (nothing to release)."""
        self.closed = True


class UdpVehicle:
    """A fake vehicle on a loopback UDP port, served by a thread; a context manager.

    ``port`` 0 lets the OS choose (see ``.port`` and ``.url``).  ``peer``: an address to send
    to before anyone has written (for a GCS on ``udpin``).  ``loss``/``seed``: random loss of
    received and sent datagrams.  All calls into the vehicle hold ``.lock``; read its state
    with :meth:`holds` or under the lock.
    """

    def __init__(self, vehicle: FakeVehicle, *, host: str = "127.0.0.1", port: int = 0,
                 peer: tuple[str, int] | None = None, loss: float = 0.0, seed: int = 0):
        self.vehicle = vehicle
        self.lock = threading.Lock()
        self.peer = peer
        self._rng = random.Random(seed)
        self.loss = loss
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self.host, self.port = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"fake-vehicle-{self.port}", daemon=True)
        self.datagrams_in = self.datagrams_out = 0
        self.first_bytes: Counter = Counter()  # 0xFD MAVLink 2, 0xFE MAVLink 1
        self.error: BaseException | None = None

    @property
    def url(self) -> str:
        """The connection string gcsplan uses to reach this vehicle."""
        return f"udpout:{self.host}:{self.port}"

    def start(self) -> UdpVehicle:
        """Start serving."""
        self._thread.start()
        return self

    def __enter__(self) -> UdpVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the thread (bounded wait) and close the socket."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._sock.close()

    def holds(self, mission_type: int = 0) -> tuple:
        """What the vehicle stores for ``mission_type``."""
        with self.lock:
            return self.vehicle.holds(mission_type)

    def _send(self, frames: list[bytes]) -> None:
        if self.peer is None:
            return
        for frame in frames:
            if self.loss and self._rng.random() < self.loss:
                continue
            try:
                self._sock.sendto(frame, self.peer)
                self.datagrams_out += 1
            except OSError:
                pass  # nobody listening (yet): UDP drops it

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                with self.lock:
                    if now >= self.vehicle.next_wakeup():
                        self._send(self.vehicle.tick(now))
                    wait = self.vehicle.next_wakeup() - time.monotonic()
                readable, _, _ = select.select([self._sock], [], [], min(max(wait, 0.0), 0.02))
                if not readable:
                    continue
                while True:
                    try:
                        data, addr = self._sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    self.datagrams_in += 1
                    self.first_bytes[data[:1].hex()] += 1
                    if addr != self.peer:
                        self.peer = addr
                        with self.lock:
                            self.vehicle.announce(time.monotonic())
                    if self.loss and self._rng.random() < self.loss:
                        continue
                    with self.lock:
                        self._send(self.vehicle.feed(data, time.monotonic()))
        except BaseException as exc:  # surfaced to the test through .error
            self.error = exc


class PtyVehicle:
    """A fake vehicle behind a pseudo-terminal, served by a thread; a context manager (POSIX only).

    ``.device`` is the terminal gcsplan opens as a serial port (the baud rate is ignored).
    It sends heartbeats from the start, as a flight controller on a serial port does.
    """

    def __init__(self, vehicle: FakeVehicle):
        import tty

        self.vehicle = vehicle
        self.lock = threading.Lock()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.device = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-vehicle-pty", daemon=True)
        self.bytes_in = 0
        self.error: BaseException | None = None

    def __enter__(self) -> PtyVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the thread (bounded wait) and close both ends of the terminal."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def holds(self, mission_type: int = 0) -> tuple:
        """What the vehicle stores for ``mission_type``."""
        with self.lock:
            return self.vehicle.holds(mission_type)

    def _write(self, frames: list[bytes]) -> None:
        for frame in frames:
            os.write(self._master, frame)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                with self.lock:
                    now = time.monotonic()
                    if now >= self.vehicle.next_wakeup():
                        self._write(self.vehicle.tick(now))
                    wait = self.vehicle.next_wakeup() - time.monotonic()
                readable, _, _ = select.select([self._master], [], [], min(max(wait, 0.0), 0.02))
                if readable:
                    data = os.read(self._master, 4096)
                    self.bytes_in += len(data)
                    with self.lock:
                        self._write(self.vehicle.feed(data, time.monotonic()))
        except BaseException as exc:  # surfaced to the test through .error
            self.error = exc
