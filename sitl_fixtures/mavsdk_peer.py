"""MAVSDK's vehicle-side mission server as an independent peer, in this process.

The ``mavsdk`` package from 4.0 on is the native MAVSDK library (``libcmavsdk.so``) behind
ctypes: there is no separate ``mavsdk_server`` process or gRPC any more (that wrapper lives
on as ``mavsdk-grpc``).  A ``Mavsdk`` configured as an AUTOPILOT component, with a
``udpin://127.0.0.1:PORT`` connection and the ``MissionRawServer`` plugin on its server
component, is a vehicle that accepts uploads, serves downloads and clears, in MAVSDK's own
threads.  It sends heartbeats (MAV_TYPE_GENERIC, MAV_AUTOPILOT_GENERIC, system 1, component
1) once a GCS has written to it, so gcsplan connects with ``udpout:127.0.0.1:PORT``.
"""

from __future__ import annotations

import threading
from typing import Any

from .links import free_udp_port

__all__ = ["MavsdkMissionServer", "mavsdk_unavailable_reason"]


def mavsdk_unavailable_reason() -> str | None:
    """None if MAVSDK's native library loads and has MissionRawServer, else why not."""
    try:
        import mavsdk  # noqa: F401
        from mavsdk.plugins.mission_raw_server import MissionRawServer  # noqa: F401
    except Exception as exc:  # ImportError, or the native library failing to load
        return f"mavsdk is not usable here: {type(exc).__name__}: {exc}"
    return None


class MavsdkMissionServer:
    """A MAVSDK ``MissionRawServer`` on ``udpin://127.0.0.1:PORT``; a context manager.

    ``.url`` is gcsplan's connection string; ``.incoming`` the missions MAVSDK reported
    through ``subscribe_incoming_mission``, each ``(result name, [item tuples])`` with the
    item fields ``(seq, frame, command, current, autocontinue, param1..4, x, y, z,
    mission_type)``; ``.clears`` counts ``subscribe_clear_all`` callbacks; ``.log`` keeps
    MAVSDK's log lines (not printed).
    """

    def __init__(self, port: int | None = None):
        self.port = port or free_udp_port()
        self.incoming: list = []
        self.clears = 0
        self.log: list[str] = []
        self._event = threading.Condition()
        self._mavsdk: Any = None  # mavsdk has no type hints
        self._server: Any = None

    @property
    def url(self) -> str:
        """The connection string gcsplan uses to reach this server."""
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> MavsdkMissionServer:
        """Create the MAVSDK instance, its connection and the mission server plugin."""
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk, log_subscribe
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        def keep(level: Any, message: str, file: str, line: int) -> bool:
            self.log.append(f"{level.name}: {message}")
            return True  # handled: MAVSDK prints nothing

        log_subscribe(keep)
        config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        self._mavsdk = Mavsdk(config)
        result = self._mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        if result != ConnectionResult.SUCCESS:
            self.close()
            raise RuntimeError(f"MAVSDK could not listen on udpin://127.0.0.1:{self.port}: {result.name}")
        self._server = MissionRawServer(self._mavsdk.server_component())
        self._server.subscribe_incoming_mission(self._on_mission)
        self._server.subscribe_clear_all(self._on_clear)
        return self

    def _on_mission(self, result, plan, _user_data) -> None:
        items = [(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2, i.param3, i.param4,
                  i.x, i.y, i.z, i.mission_type) for i in plan.mission_items]
        with self._event:
            self.incoming.append((result.name, items))
            self._event.notify_all()

    def _on_clear(self, *_args) -> None:
        with self._event:
            self.clears += 1
            self._event.notify_all()

    def wait_for_mission(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait until ``count`` incoming missions were reported."""
        with self._event:
            return self._event.wait_for(lambda: len(self.incoming) >= count, timeout_s)

    def close(self) -> None:
        """Destroy the MAVSDK instance (its threads and socket)."""
        from mavsdk import log_unsubscribe

        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
            self._server = None
        log_unsubscribe()

    def __enter__(self) -> MavsdkMissionServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
