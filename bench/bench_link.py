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

Real peers (``--only sitl``, ``--only lossy``): ArduPlane SITL (``GCSPLAN_SITL_BINARY``,
``GCSPLAN_SITL_DEFAULTS``) loss-free at 50, 200 and 655 items against its floor of one item
per 50 Hz loop; and 200 items with verify through :class:`sitl_fixtures.proxy.LossyUdpProxy`
(``--loss``, default 10 % each way) to MAVSDK's server and to ArduPlane, ``--lossy-runs``
runs each, a new mission every run, every success re-checked against what the peer holds
(MAVSDK: the mission its server reported; ArduPlane: a loss-free read-back).

Targets: 1000 items uploaded and verified over loopback in under 2 s without loss; ArduPlane
loss-free within 1.1x of its floor; through 10 % loss, 200 items with verify: at least 99 of
100 runs succeed against each real peer with no false success, median under 15 s (MAVSDK)
and 30 s (ArduPlane).

Run from the repository root: ``python bench/bench_link.py`` (loopback about ten seconds;
``--only lossy`` minutes).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # for sitl_fixtures

import gcsplan
from gcsplan import Autopilot, LinkOptions
from sitl_fixtures import ARDUPILOT, PX4, FakeVehicle, SimulatedLink, UdpVehicle
from sitl_fixtures.ardupilot_sitl import ArduPilotSitl, sitl_binary
from sitl_fixtures.links import free_udp_port
from sitl_fixtures.mavsdk_peer import MavsdkMissionServer, mavsdk_unavailable_reason
from sitl_fixtures.missions import sample_mission
from sitl_fixtures.proxy import LossyUdpProxy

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


@contextmanager
def _arduplane(port: int):
    """ArduPlane SITL sending to ``port`` (``GCSPLAN_SITL_BINARY``), in a temporary directory; None without it."""
    binary = sitl_binary()
    if binary is None:
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="gcsplan-bench-sitl-") as workdir, \
            ArduPilotSitl(binary, Path(workdir), port=port) as sitl:
        yield sitl


def _ready(link) -> None:
    """Wait (bounded) until the freshly booted SITL accepts missions, so timings exclude its boot."""
    gcsplan.upload_mission(link, _plane_mission(3, 0), LinkOptions(heartbeat_timeout_s=60.0, boot_wait_s=30.0))


def _plane_mission(n: int, seed: int):
    """``n`` items around the SITL home, altitudes with arbitrary decimals (a new mission per seed)."""
    import random

    from gcsplan.mission.items import Mission, MissionItem

    rng = random.Random(seed)
    lat0, lon0 = -35.3632621, 149.1652374
    items = [MissionItem(seq=0, frame=0, command=16, lat_deg=lat0, lon_deg=lon0, z_m=584.0)]
    items += [MissionItem(seq=i, frame=3, command=16, lat_deg=lat0 + rng.uniform(-0.01, 0.01),
                          lon_deg=lon0 + rng.uniform(-0.01, 0.01), z_m=round(rng.uniform(20, 300), 3)) for i in range(1, n)]
    return Mission(items=tuple(items), autopilot=Autopilot.ARDUPILOT)


def bench_sitl(sizes, repeats: int) -> None:
    """Loss-free upload and verify to ArduPlane SITL (its floor: one item per 50 Hz loop, 20 ms)."""
    port = free_udp_port()
    with _arduplane(port) as sitl:
        if sitl is None:
            print(f"{'arduplane-sitl':<16} skipped: GCSPLAN_SITL_BINARY is not set")
            return
        with gcsplan.open_connection(sitl.url, LinkOptions(heartbeat_timeout_s=60.0)) as link:
            _ready(link)
            for n in sizes:
                best_up = best_verify = float("inf")
                for r in range(repeats):
                    mission = _plane_mission(n, r)
                    t0 = time.perf_counter()
                    result = gcsplan.upload_mission(link, mission, OPTIONS)
                    t1 = time.perf_counter()
                    check = gcsplan.verify_mission(link, mission, OPTIONS)
                    t2 = time.perf_counter()
                    if not check.ok:
                        raise SystemExit(f"arduplane-sitl: {check.message}")
                    best_up, best_verify = min(best_up, t1 - t0), min(best_verify, t2 - t1)
                _row("arduplane-sitl", n, best_up, best_verify, result,
                     f"floor {0.02 * n:.2f} s upload (20 ms/item); upload/floor {best_up / (0.02 * n):.2f}")


def _lossy_runs(peer: str, link, holds, n: int, runs: int, loss: float, options: LinkOptions = OPTIONS,
                progress: bool = False) -> None:
    """``runs`` uploads with ``--verify`` of new ``n``-item missions; each success checked with ``holds``.

    Prints the runs that succeeded, the median of the whole (upload + verify) and of each part
    (seconds, wall clock), the worst, the false successes and up to three failures; ``progress``
    also prints each run.
    """
    times, uploads, verifies, failures, false_successes = [], [], [], [], 0
    for run in range(runs):
        mission = _plane_mission(n, 1000 + run)
        t0 = time.perf_counter()
        t1 = math.nan
        try:
            result = gcsplan.upload_mission(link, mission, options)
            t1 = time.perf_counter()
            check = gcsplan.verify_mission(link, mission, options, opaque_id=result.opaque_id)
        except gcsplan.LinkError as exc:
            failures.append(f"{time.perf_counter() - t0:.0f} s: {exc}")
            continue
        elapsed = time.perf_counter() - t0
        if not check.ok:
            failures.append(f"{elapsed:.0f} s: {check.message}")
            continue
        if not holds(mission):
            false_successes += 1
        times.append(elapsed)
        uploads.append(t1 - t0)
        verifies.append(elapsed - (t1 - t0))
        if progress:
            print(f"{peer} run {run + 1}/{runs}: upload {t1 - t0:.1f} s, verify {elapsed - (t1 - t0):.1f} s", flush=True)
    if times:
        median = (f"median {statistics.median(times):.1f} s (upload {statistics.median(uploads):.1f} s, "
                  f"verify {statistics.median(verifies):.1f} s), worst {max(times):.1f} s")
    else:
        median = "no success"
    print(f"{peer:<16} {n:>5}  {len(times)}/{runs} succeeded at {loss:.0%} loss each way, {median}, "
          f"{false_successes} false successes", flush=True)
    for failure in failures[:3]:
        print(f"{'':<23}failed after {failure[:200]}", flush=True)


def peer_timer_floor_s(n: int, loss: float, rerequest_s: float) -> float:
    """Expected seconds an ``n``-item upload spends on the vehicle's re-request timer when nothing is pushed.

    With ``loss`` each way an item's round trip (item out, next request back) fails with
    probability ``q = 1 - (1 - loss)**2``; the attempts per item are geometric, so an item
    costs ``q / (1 - q)`` failures on average, each one ``rerequest_s`` (MAVSDK's server:
    0.5 s, ``mavlink_mission_transfer_server.cpp``; ArduPilot: about 1 s).
    """
    q = 1.0 - (1.0 - loss) ** 2
    return n * q / (1.0 - q) * rerequest_s


def bench_lossy_mavsdk(n: int, runs: int, loss: float, options: LinkOptions = OPTIONS, progress: bool = False) -> None:
    """MAVSDK's mission server behind the lossy proxy (gcsplan upload with verify)."""
    reason = mavsdk_unavailable_reason()
    if reason:
        print(f"{'lossy-mavsdk':<16} skipped: {reason}")
        return
    with MavsdkMissionServer() as server, LossyUdpProxy(("127.0.0.1", server.port), loss=loss, seed=1) as proxy, \
            gcsplan.open_connection(f"udpout:127.0.0.1:{proxy.front_port}", OPTIONS) as link:
        def holds(mission) -> bool:
            server.wait_for_mission(len(server.incoming), timeout_s=1.0)
            if not server.incoming:
                return False
            _result, items = server.incoming[-1]
            return [(it[0], it[9], it[10]) for it in items] == [
                (it.seq, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7)) for it in mission.items]

        _lossy_runs("lossy-mavsdk", link, holds, n, runs, loss, options, progress)


def bench_lossy_sitl(n: int, runs: int, loss: float, options: LinkOptions = OPTIONS, progress: bool = False) -> None:
    """ArduPlane SITL behind the lossy proxy; each success re-checked by a loss-free download."""
    gcs_port = free_udp_port()
    with LossyUdpProxy(("127.0.0.1", gcs_port), loss=0.0, seed=2) as proxy, _arduplane(proxy.front_port) as sitl:
        if sitl is None:
            print(f"{'lossy-arduplane':<16} skipped: GCSPLAN_SITL_BINARY is not set")
            return
        with gcsplan.open_connection(f"udpin:127.0.0.1:{gcs_port}", LinkOptions(heartbeat_timeout_s=60.0)) as link:
            _ready(link)

            def holds(mission) -> bool:
                proxy.loss.update({"to back": 0.0, "to front": 0.0})
                try:
                    return gcsplan.verify_mission(link, mission, OPTIONS).ok
                finally:
                    proxy.loss.update({"to back": loss, "to front": loss})

            proxy.loss.update({"to back": loss, "to front": loss})
            _lossy_runs("lossy-arduplane", link, holds, n, runs, loss, options, progress)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=9)
    parser.add_argument("--lossy-runs", type=int, default=10, help="runs per real peer behind the lossy proxy")
    parser.add_argument("--loss", type=float, default=0.10, help="datagram loss each way through the proxy")
    parser.add_argument("--only", choices=("all", "loopback", "sitl", "lossy"), default="all")
    args = parser.parse_args()
    sizes = (100, 1000)
    print(f"{'peer':<16} {'items':>5}  {'upload s':>8}  {'verify s':>8}  {'total s':>8}  {'req/item':>8}  {'msg/item':>8}  {'att':>3}")
    if args.only in ("all", "loopback"):
        bench_mavsdk(sizes, args.repeats)
        bench_fake_udp(sizes, args.repeats)
        bench_simulated_loss(sizes, 0.10, args.seeds)
    if args.only in ("all", "sitl"):
        bench_sitl((50, 200, 655), args.repeats)
    if args.only in ("all", "lossy"):
        bench_lossy_mavsdk(200, args.lossy_runs, args.loss)
        bench_lossy_sitl(200, args.lossy_runs, args.loss)
    if args.only in ("all", "lossy"):
        for peer, timer_s in (("MAVSDK", 0.5), ("ArduPilot", 1.0)):
            print(f"{peer}'s own re-request timer ({timer_s:g} s) alone: 200 items at {args.loss:.0%} loss each way "
                  f"wait {peer_timer_floor_s(200, args.loss, timer_s):.1f} s on average (uploads that push nothing)")
    print("spec minimum: 1.00 request and 2.00 messages per item (+ MISSION_COUNT and MISSION_ACK); "
          "target: 1000 items uploaded and verified over loopback in under 2 s without loss")


if __name__ == "__main__":
    main()
