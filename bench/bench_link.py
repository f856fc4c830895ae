"""Benchmark of mission transfers: upload and verify (download and compare) over loopback.

Peers:

* ``mavsdk``: MAVSDK's MissionRawServer (the native library of the ``mavsdk`` package) on
  ``udpin://127.0.0.1:PORT``, gcsplan on ``udpout`` through pymavlink;
* ``fake-ardupilot``, ``fake-px4``: the sitl_fixtures fake vehicle on a loopback UDP port,
  served by a thread of this process (capacity raised to 2000 items);
* ``sim-ardupilot``, ``sim-px4`` with 10% loss each way: the fake vehicle behind the
  in-process simulated link.  Its times are simulated seconds, i.e. what the protocol's
  timeouts and the vehicle's re-request timers cost on a link that loses 10% of the frames
  in each direction (CPU time excluded); the wall-clock time is shown beside them.

For each peer and size (100 and 1000 items) it prints the upload and verify times (best
of ``--repeats``), the item requests answered per item and the messages of the upload per
item.  The spec's minimum is one request/item exchange per item (1.0 requests and 2.0
messages per item, plus MISSION_COUNT and MISSION_ACK).

Target: 1000 items uploaded and verified over loopback in under 2 s without loss.

Run from the repository root: ``python bench/bench_link.py`` (about ten seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # for sitl_fixtures

import gcsplan  # noqa: E402
from gcsplan import LinkOptions  # noqa: E402
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, SimulatedLink, UdpVehicle  # noqa: E402
from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason  # noqa: E402
from sitl_fixtures.missions import sample_mission  # noqa: E402

UP_S = 60.0  # the fake booted a minute before the link: its mission store is ready

OPTIONS = LinkOptions(heartbeat_timeout_s=5.0)
BIG = {"ardupilot": dataclasses.replace(ARDUPILOT, capacity=2000), "px4": dataclasses.replace(PX4, capacity=2000)}


def _row(peer: str, n: int, upload_s: float, verify_s: float, result, note: str = "") -> None:
    per_item_msgs = (result.messages_sent + result.messages_received) / n
    print(f"{peer:<16} {n:>5}  {upload_s:8.3f}  {verify_s:8.3f}  {upload_s + verify_s:8.3f}  "
          f"{result.requests_per_item:8.2f}  {per_item_msgs:8.2f}  {result.attempts:>3}  {note}")


def _over(link, flavour: str, n: int, repeats: int, peer: str) -> None:
    mission = sample_mission(n, flavour)
    best_up = best_verify = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = gcsplan.upload_mission(link, mission, OPTIONS)
        t1 = time.perf_counter()
        check = gcsplan.verify_mission(link, mission, OPTIONS, opaque_id=result.opaque_id)
        t2 = time.perf_counter()
        if not check.ok:
            raise SystemExit(f"{peer}: {check.message}")
        best_up, best_verify = min(best_up, t1 - t0), min(best_verify, t2 - t1)
    _row(peer, n, best_up, best_verify, result)


def bench_mavsdk(sizes, repeats: int) -> None:
    reason = mavsdk_unavailable_reason()
    if reason:
        print(f"{'mavsdk':<16} skipped: {reason}")
        return
    with MavsdkMissionServer() as server, gcsplan.open_connection(server.url, OPTIONS) as link:
        for n in sizes:
            _over(link, "px4", n, repeats, "mavsdk")


def bench_fake_udp(sizes, repeats: int) -> None:
    for flavour, profile in BIG.items():
        with UdpVehicle(FakeVehicle(profile, uptime_s=UP_S)) as vehicle, gcsplan.open_connection(vehicle.url, OPTIONS) as link:
            for n in sizes:
                _over(link, flavour, n, repeats, f"fake-{flavour}")


def bench_simulated_loss(sizes, loss: float, seeds: int) -> None:
    for flavour, profile in BIG.items():
        for n in sizes:
            mission = sample_mission(n, flavour)
            runs, failures = [], []
            for seed in range(seeds):
                link = SimulatedLink(FakeVehicle(profile, seed=seed, uptime_s=UP_S), loss=loss, seed=seed)
                w0 = time.perf_counter()
                try:
                    result = gcsplan.upload_mission(link, mission)
                    t_up = link.clock()
                    check = gcsplan.verify_mission(link, mission, opaque_id=result.opaque_id)
                except gcsplan.LinkError as exc:
                    failures.append(str(exc))
                    continue
                if not check.ok:
                    raise SystemExit(f"sim-{flavour}: {check.message}")
                runs.append((t_up + (link.clock() - t_up), t_up, link.clock() - t_up, time.perf_counter() - w0, result))
            if not runs:
                print(f"sim-{flavour:<12} {n:>5}  every run failed: {failures[0]}")
                continue
            runs.sort(key=lambda r: r[0])
            _, up, verify, wall, result = runs[len(runs) // 2]
            failed = f", {len(failures)} of {seeds} failed: {failures[0]}" if failures else ""
            _row(f"sim-{flavour}", n, up, verify, result,
                 f"median of {len(runs)} seeds, {loss:.0%} loss each way, simulated s (wall {wall:.2f} s){failed}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=9)
    args = parser.parse_args()
    sizes = (100, 1000)
    print(f"{'peer':<16} {'items':>5}  {'upload s':>8}  {'verify s':>8}  {'total s':>8}  {'req/item':>8}  {'msg/item':>8}  {'att':>3}")
    bench_mavsdk(sizes, args.repeats)
    bench_fake_udp(sizes, args.repeats)
    bench_simulated_loss(sizes, 0.10, args.seeds)
    print("spec minimum: 1.00 request and 2.00 messages per item (+ MISSION_COUNT and MISSION_ACK); "
          "target: 1000 items uploaded and verified over loopback in under 2 s without loss")


if __name__ == "__main__":
    main()
