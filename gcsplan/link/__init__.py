"""The MAVLink link: upload, download, clear and verify missions.

Layers, from the wire up: :mod:`.pymavlink_transport` (any pymavlink connection string,
MAVLink 2, heartbeats, target selection, signing; the only place where socket and pymavlink
errors become :class:`~gcsplan.errors.LinkError`), the seam :class:`Connection`
(:mod:`.connection`), the mission protocol state machines (:mod:`.protocol`), the
comparison of a mission read back (:mod:`.verify`) and the public functions (:mod:`.api`).
"""

from .api import clear_mission, download_mission, upload_mission, verify_mission
from .codec import MissionResult
from .connection import Connection
from .home import HomeCheck, HomeMismatchError, VehicleHome
from .options import LinkOptions, read_signing_key
from .params import read_parameters
from .protocol import ClearResult, DownloadResult, UploadResult
from .pymavlink_transport import PymavlinkConnection, open_connection
from .verify import ItemMismatch, VerifyResult

__all__ = [
    "Connection",
    "PymavlinkConnection",
    "LinkOptions",
    "read_signing_key",
    "open_connection",
    "upload_mission",
    "download_mission",
    "clear_mission",
    "verify_mission",
    "UploadResult",
    "DownloadResult",
    "ClearResult",
    "VerifyResult",
    "ItemMismatch",
    "MissionResult",
    "read_parameters",
    "HomeCheck",
    "HomeMismatchError",
    "VehicleHome",
]
