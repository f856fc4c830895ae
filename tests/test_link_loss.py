"""Uploads and downloads over a lossy, duplicating, reordering link (in-process, simulated clock).

The issue's bar: with 10% random loss each way, a 200-item upload succeeds within the retry
budget (the default :class:`~gcsplan.LinkOptions`) in at least 99 of 100 seeded runs, and
every success leaves exactly the intended mission on board.  MAVSDK's own lossy system test
(``src/system_tests/mission_transfer_lossy.cpp``) drops about 5% of a 20-item mission.
"""

from __future__ import annotations

import dataclasses

import pytest

import gcsplan
from sitl_fixtures import ARDUPILOT, PX4, UNCHECKED_SEQ, FakeVehicle, SimulatedLink
from sitl_fixtures.missions import expected_wire, sample_mission, wire_keys

UP_S = 60.0  # the fake booted a minute before the link: its mission store is ready

PROFILES = {"ardupilot": ARDUPILOT, "px4": PX4}


def _flavour(profile) -> str:
    return "ardupilot" if profile.home_item else "px4"


def _uploads(profile, n_items, seeds, **link):
    mission = sample_mission(n_items, _flavour(profile))
    expected = wire_keys(expected_wire(mission))
    outcomes = []
    for seed in seeds:
        vehicle = FakeVehicle(profile, seed=seed, uptime_s=UP_S)
        try:
            result = gcsplan.upload_mission(SimulatedLink(vehicle, seed=seed, **link), mission)
        except gcsplan.LinkError as exc:
            outcomes.append(("failed", str(exc), vehicle))
            continue
        # a success must mean exactly this mission on board
        assert wire_keys(vehicle.holds(0)) == expected, f"seed {seed}: success claimed, but the vehicle holds another mission"
        outcomes.append(("ok", result, vehicle))
    return outcomes


@pytest.mark.parametrize("name", PROFILES)
def test_200_items_with_10_percent_loss_each_way_succeed_in_99_of_100_seeded_runs(name):
    outcomes = _uploads(PROFILES[name], 200, range(100), loss=0.10)
    ok = [r for status, r, _ in outcomes if status == "ok"]
    failures = [r for status, r, _ in outcomes if status == "failed"]
    assert len(ok) >= 99, failures
    # the link really was lossy, and the losses were recovered by repeats or items pushed unasked
    assert sum(r.requests + 2 * r.pushes for r in ok) > 1.1 * 200 * len(ok)
    assert sum(r.pushes for r in ok) > 0
    assert max(r.requests / (r.item_count * r.attempts) for r in ok) < 1.6


def test_items_pushed_to_a_server_that_stores_them_anywhere_never_give_a_false_success():
    # MAVSDK's server before July 2026 took an item it did not request in the place of the one it
    # waited for: a push there can leave a wrong mission.  gcsplan reads back after pushing to any
    # autopilot but ArduPilot and PX4, and uploads again without pushing when the read-back differs.
    outcomes = _uploads(UNCHECKED_SEQ, 200, range(30), loss=0.10)  # _uploads checks every success's mission
    ok = [r for status, r, _ in outcomes if status == "ok"]
    # (a few end in a refusal such as an early ACCEPTED: failures, never a false success)
    assert len(ok) >= 25, [r for status, r, _ in outcomes if status == "failed"]
    corrupted = [v for status, _, v in outcomes if any("unchecked seq" in line for line in v.log)]
    assert corrupted  # pushes really did store items in the wrong place
    again = [r for r in ok if any("uploading again without pushing" in note for note in r.notes)]
    assert again and all(r.attempts >= 2 for r in again)


def test_items_pushed_to_a_generic_autopilot_are_confirmed_by_reading_back():
    checks_seq = dataclasses.replace(PX4, name="generic", autopilot=0)  # MAVSDK's server since July 2026
    outcomes = _uploads(checks_seq, 200, range(10), loss=0.10)
    ok = [r for status, r, _ in outcomes if status == "ok"]
    assert len(ok) >= 9
    assert all(r.attempts == 1 for r in ok)
    assert all(r.notes[-1].endswith("items sent unasked; the mission read back is the one uploaded")
               for r in ok if r.pushes)


@pytest.mark.parametrize("name", PROFILES)
def test_duplicated_and_delayed_messages_with_loss(name):
    # 20% of frames duplicated, 20% delayed by 50-500 ms (so they overtake each other), 5% lost.
    outcomes = _uploads(PROFILES[name], 50, range(40), loss=0.05, duplicate=0.2, delay=0.2)
    failures = [r for status, r, _ in outcomes if status == "failed"]
    assert len(failures) <= 1, failures
    ok = [r for status, r, _ in outcomes if status == "ok"]
    assert any(r.ignored_acks or r.notes for r in ok)  # stale copies were seen and survived


@pytest.mark.parametrize("name", PROFILES)
def test_mavsdk_style_lossy_round_trip(name):
    # MAVSDK's mission_transfer_lossy: ~5% of mission messages dropped, 20 items, download equals upload.
    profile = PROFILES[name]
    mission = sample_mission(20, _flavour(profile))
    for seed in range(20):
        vehicle = FakeVehicle(profile, seed=seed, uptime_s=UP_S)
        link = SimulatedLink(vehicle, loss=0.05, seed=seed)
        result = gcsplan.upload_mission(link, mission)
        check = gcsplan.verify_mission(link, mission, opaque_id=result.opaque_id)
        assert check.ok, check.message
        assert wire_keys(vehicle.holds(0)) == wire_keys(expected_wire(mission))


@pytest.mark.parametrize("name", PROFILES)
def test_200_item_download_with_10_percent_loss(name):
    profile = PROFILES[name]
    mission = sample_mission(200, _flavour(profile))
    wire = expected_wire(mission)
    ok = 0
    for seed in range(50):
        vehicle = FakeVehicle(profile, preload={0: wire}, seed=seed, uptime_s=UP_S)
        try:
            back = gcsplan.download_mission(SimulatedLink(vehicle, loss=0.10, seed=seed))
        except gcsplan.LinkError:
            continue
        assert [it.seq for it in back.items] == list(range(200))
        assert [round(it.lat_deg * 1e7) for it in back.items[1:]] == [w.x for w in wire[1:]]
        ok += 1
    assert ok >= 49


def test_failures_under_total_loss_claim_nothing():
    mission = sample_mission(30)
    vehicle = FakeVehicle(ARDUPILOT, preload={0: expected_wire(sample_mission(5))})
    with pytest.raises(gcsplan.LinkTimeoutError):
        gcsplan.upload_mission(SimulatedLink(vehicle, loss_down=1.0), mission)
    assert vehicle.stats["uploads accepted"] == 0
