"""Upload, verify, download and clear against a real ArduPilot SITL, when one is given.

Runs only when ``GCSPLAN_SITL_BINARY`` names an ArduPilot SITL executable (see
:mod:`sitl_fixtures.ardupilot_sitl`); skipped otherwise, with the reason.
"""

from __future__ import annotations

import pytest

import gcsplan
from gcsplan import LinkOptions
from gcsplan.mission.items import Mission, MissionItem
from sitl_fixtures.ardupilot_sitl import ArduPilotSitl, sitl_binary

BINARY = sitl_binary()
pytestmark = pytest.mark.skipif(BINARY is None, reason="GCSPLAN_SITL_BINARY is not set (path of an ArduPilot SITL "
                                                        "binary; .ci/run sets it when ../shared/sitl/arduplane exists)")


def _mission() -> Mission:
    # Only fields every ArduPilot vehicle stores as given: Copter drops a waypoint's param2
    # (acceptance radius) and Plane packs params 2/3 into a byte each (REFERENCES.md).
    lat0, lon0 = -35.3632621, 149.1652374
    items = [MissionItem(seq=0, frame=0, command=16, lat_deg=lat0, lon_deg=lon0, z_m=584.0),
             MissionItem(seq=1, frame=3, command=22, lat_deg=lat0, lon_deg=lon0, z_m=30.0)]
    for seq in range(2, 9):
        items.append(MissionItem(seq=seq, frame=3, command=16, lat_deg=lat0 + seq * 2.3456789e-4,
                                 lon_deg=lon0 + seq * 1.2345678e-4, z_m=40.0 + seq * 1.234))
    items.append(MissionItem(seq=9, frame=2, command=20))
    return Mission(items=tuple(items), autopilot="ardupilot")


def test_round_trip_with_ardupilot_sitl(tmp_path):
    options = LinkOptions(heartbeat_timeout_s=60.0)
    mission = _mission()
    with ArduPilotSitl(BINARY, tmp_path) as sitl:
        try:
            with gcsplan.open_connection(sitl.url, options) as link:
                assert link.target_autopilot == 3
                result = gcsplan.upload_mission(link, mission, options)
                assert result.item_count == 10
                check = gcsplan.verify_mission(link, mission, options, opaque_id=result.opaque_id)
                assert check.ok, check.message
                back = gcsplan.download_mission(link, options=options)
                assert back.autopilot == "ardupilot" and len(back.items) == 10
                gcsplan.clear_mission(link, options=options)
                assert len(gcsplan.download_mission(link, options=options).items) <= 1  # home only
        except gcsplan.LinkError as exc:
            pytest.fail(f"{exc}\n--- SITL output ---\n{sitl.log_tail()}")
