"""Test fixtures for gcsplan's MAVLink link: fake vehicles and real peers.

* :mod:`.vehicle`: :class:`FakeVehicle`, the vehicle side of the mission protocol with
  ArduPilot-like and PX4-like profiles and scripted faults;
* :mod:`.links`: :class:`SimulatedLink` (in-process, simulated clock, seeded loss,
  duplication and delay) and :class:`UdpVehicle` (the fake on a loopback UDP port);
* :mod:`.mavsdk_peer`: MAVSDK's MissionRawServer as an independent vehicle;
* :mod:`.ardupilot_sitl`: an ArduPilot SITL binary on a loopback port.

Not part of the gcsplan package: tests import it from the repository root.
"""

from .links import SimulatedLink, UdpVehicle, free_udp_port
from .vehicle import ARDUPILOT, ARDUPILOT_NO_TERRAIN, PX4, UNCHECKED_SEQ, FakeVehicle, Fault, Profile, WireItem

__all__ = [
    "FakeVehicle",
    "Fault",
    "Profile",
    "WireItem",
    "ARDUPILOT",
    "ARDUPILOT_NO_TERRAIN",
    "PX4",
    "UNCHECKED_SEQ",
    "SimulatedLink",
    "UdpVehicle",
    "free_udp_port",
]
