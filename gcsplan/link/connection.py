"""The narrow seam between the mission protocol and whatever carries its messages.

The protocol state machines (:mod:`.protocol`) run over any object with this shape: the
pymavlink transport (:mod:`.pymavlink_transport`) is one, the in-process fake vehicle of
``sitl_fixtures`` another.  Messages are pymavlink message objects, built with the
connection's own ``mav`` encoder so that they carry its system and component ids.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

__all__ = ["Connection"]


@runtime_checkable
class Connection(Protocol):
    """A MAVLink link to one vehicle, as the mission protocol sees it.

    ``mav``: a pymavlink ``MAVLink`` object whose ``*_encode`` methods build messages and
    whose ``srcSystem``/``srcComponent`` are gcsplan's own ids.  ``target_system``,
    ``target_component``: the vehicle's ids (from its heartbeat); ``target_autopilot``: its
    MAV_AUTOPILOT (3 ArduPilot, 12 PX4, 0 generic).

    ``send(msg)`` sends one message; ``receive(timeout_s)`` returns the next message received
    (from anyone: filtering is the protocol's business) or None once ``timeout_s`` seconds
    have passed on ``clock()``; ``clock()`` is a monotonic time in seconds (a simulated link
    returns simulated time); ``close()`` releases the link.  Errors are raised as
    :class:`~gcsplan.errors.LinkError`, never as socket or pymavlink exceptions.
    """

    mav: Any
    target_system: int
    target_component: int
    target_autopilot: int

    def send(self, msg: Any) -> None: ...

    def receive(self, timeout_s: float) -> Any | None: ...

    def clock(self) -> float: ...

    def close(self) -> None: ...
