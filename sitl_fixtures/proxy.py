"""A lossy UDP proxy on loopback: real peers (ArduPilot SITL, MAVSDK) behind seeded datagram loss.

:class:`LossyUdpProxy` listens on ``front`` (127.0.0.1, a port the OS chooses unless
given) and forwards every datagram to ``back`` from a second socket; whatever arrives on
that second socket goes to the last address heard on the front.  Each direction drops a
datagram with its own probability, from its own seeded generator.  It carries either
layout of a MAVLink link:

* gcsplan writes first (``udpout`` to MAVSDK's ``udpin``): gcsplan connects to
  ``udpout:127.0.0.1:FRONT``, ``back`` is MAVSDK's port;
* the vehicle writes first (ArduPilot SITL's ``udpclient``): SITL sends to FRONT,
  ``back`` is where gcsplan listens with ``udpin``.

One thread serves both sockets; ``close()`` stops it within a bounded wait.
"""

from __future__ import annotations

import contextlib
import random
import select
import socket
import threading

__all__ = ["LossyUdpProxy"]


class LossyUdpProxy:
    """A UDP proxy dropping datagrams at random (see the module docstring); a context manager.

    ``back``: ``(host, port)`` to forward to; ``loss``: probability that a datagram is
    dropped, each way (``loss_to_back``/``loss_to_front`` override one); ``seed``: the
    generators' seed; ``front_port``: 0 lets the OS choose (see ``.front_port``).
    ``.passed``/``.dropped``: datagrams per direction, keys ``"to back"``/``"to front"``.
    """

    def __init__(self, back: tuple[str, int], *, loss: float = 0.0, loss_to_back: float | None = None,
                 loss_to_front: float | None = None, seed: int = 0, front_port: int = 0):
        self.back = back
        self.loss = {"to back": loss if loss_to_back is None else loss_to_back,
                     "to front": loss if loss_to_front is None else loss_to_front}
        self._rng = {"to back": random.Random(f"{seed}/to back"), "to front": random.Random(f"{seed}/to front")}
        self.passed = {"to back": 0, "to front": 0}
        self.dropped = {"to back": 0, "to front": 0}
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", front_port))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind(("127.0.0.1", 0))
        self.front_port = self._front.getsockname()[1]
        self._front_peer: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"lossy-proxy-{self.front_port}", daemon=True)
        self.error: BaseException | None = None

    def __enter__(self) -> LossyUdpProxy:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the thread (bounded wait) and close both sockets."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._front.close()
        self._back.close()

    def _keep(self, direction: str) -> bool:
        if self.loss[direction] and self._rng[direction].random() < self.loss[direction]:
            self.dropped[direction] += 1
            return False
        self.passed[direction] += 1
        return True

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                readable, _, _ = select.select([self._front, self._back], [], [], 0.05)
                for sock in readable:
                    try:
                        data, addr = sock.recvfrom(65535)
                    except OSError:
                        continue
                    if sock is self._front:
                        self._front_peer = addr
                        if self._keep("to back"):
                            self._send(self._back, data, self.back)
                    elif self._front_peer is not None and self._keep("to front"):
                        self._send(self._front, data, self._front_peer)
        except BaseException as exc:  # surfaced to the caller through .error
            self.error = exc

    @staticmethod
    def _send(sock: socket.socket, data: bytes, to: tuple[str, int]) -> None:
        with contextlib.suppress(OSError):  # nobody listening there (yet): UDP drops it
            sock.sendto(data, to)
