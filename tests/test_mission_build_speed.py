"""The mission builder's fast leg search against a plain reference, and its error bounds at dense samples.

``simplify_trajectory`` caches the legs' horizontal figures and terrain, tests the exponential
search's legs as one run (their terrain in one call), rejects legs on the station that rejected
the last one and works out the deviations of the kept legs only.  :func:`reference_simplify` here
is the same search written plainly: every leg tested from scratch, one at a time, every station
and terrain sample looked at.  Both evaluate the same float expressions, so the waypoints must be
the same to the last bit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcsplan import load_scenario
from gcsplan.errors import OutOfTerrainError
from gcsplan.mission import build as mb
from gcsplan.mission.build import POSITION_ERROR_M, simplify_trajectory
from gcsplan.pipeline import plan_mission
from gcsplan.terrain import GridTerrain
from gcsplan.threats import ThreatField
from gcsplan.trajectory import lift_path

ROOT = Path(__file__).resolve().parent.parent


def reference_simplify(xyz, terrain, *, clearance_m, tolerance_m, max_climb_gradient=None, max_descent_gradient=None,
                       ceiling_m=None, small_descent_m=None, lookahead=True):
    """The builder's search (module docstring of gcsplan.mission.build) with nothing cached or batched:
    ``(station indices, (3, k) waypoints)``."""
    tol = float(tolerance_m)
    step = max(min(tol, 2.0), 0.25)
    shrink = 2.0 * POSITION_ERROR_M
    keep = np.concatenate(([True], np.hypot(*np.diff(xyz[:2], axis=1)) > 0.0))
    keep[-1] = True
    station = np.flatnonzero(keep)
    pts = xyz[:, station]
    m = pts.shape[1]

    def leg(i, j, z_i, lift=0.0):
        """The end altitude of the leg i -> j from z_i, None when infeasible."""
        a, b = pts[:2, i], pts[:2, j]
        d = b - a
        length2 = float(d @ d)
        ax, ay, dx, dy = float(a[0]), float(a[1]), float(d[0]), float(d[1])
        inner = pts[:2, i + 1 : j]
        u = np.minimum(np.maximum(((inner[0] - ax) * dx + (inner[1] - ay) * dy) / length2, 0.0), 1.0)
        if inner.shape[1] and float(np.hypot(inner[0] - (ax + u * dx), inner[1] - (ay + u * dy)).max()) > tol + 1e-9:
            return None
        length = math.sqrt(length2)
        z_track = float(pts[2, j])
        lo, hi = z_track, z_track + tol
        run = max(0.0, length - shrink)
        if max_climb_gradient is not None:
            hi = min(hi, z_i + max_climb_gradient * run)
        if max_descent_gradient is not None:
            lo = max(lo, z_i - max_descent_gradient * run)
        pos = u > 1e-12
        if pos.any():
            uu, zz = u[pos], pts[2, i + 1 : j][pos]
            lo = max(lo, float(((zz - tol - z_i * (1.0 - uu)) / uu).max()))
            hi = min(hi, float(((zz + tol - z_i * (1.0 - uu)) / uu).min()))
        n = max(2, math.ceil(length / step) + 1)
        t = np.linspace(0.0, 1.0, 4 * (n - 1) + 1)[1:]
        try:
            ground = terrain.height_m(np.vstack((a[0] + t * d[0], a[1] + t * d[1])))
        except OutOfTerrainError:
            return None
        start_share = z_i * (1.0 - t)
        lo = max(lo, float(((ground + clearance_m - start_share) / t).max()))
        if ceiling_m is not None:
            hi = min(hi, float(((ground + ceiling_m - start_share) / t).min()))
        if lo > hi + 1e-9:
            return None
        z_j = min(lo, hi) + lift * max(0.0, hi - lo)
        if small_descent_m is not None and z_i - small_descent_m < z_j < z_i:
            floor = float(ground.max()) + clearance_m
            if floor > z_j:
                if floor > hi + 1e-9:
                    return None
                z_j = min(floor, hi)
        return z_j

    def farthest(i, z_i, ok):
        """Exponential then binary search for the farthest j whose leg passes ``ok``, from the first
        that does among the next 64 stations (only the next one when ``ok`` asks for on-track ends)."""
        first = range(i + 1, min(i + 65, m)) if ok is None else range(i + 1, i + 2)
        check = (lambda j, r: r is not None) if ok is None else ok
        best_j, best = i, None
        for j in first:
            r = leg(i, j, z_i)
            if check(j, r):
                best_j, best = j, r
                break
        if best is None:
            return i, None
        span, hi_j = 1, None
        while best_j < m - 1:
            span *= 2
            j = min(best_j + span, m - 1)
            r = leg(i, j, z_i)
            if not check(j, r):
                hi_j = j
                break
            best_j, best = j, r
        while hi_j is not None and hi_j - best_j > 1:
            mid = (best_j + hi_j) // 2
            r = leg(i, mid, z_i)
            if check(mid, r):
                best_j, best = mid, r
            else:
                hi_j = mid
        return best_j, best

    def on_track(j, r):
        return r is not None and r <= pts[2, j] + 1e-9

    chosen, zs = [0], [float(pts[2, 0])]
    i, on_track_until, retried = 0, -1, set()
    while i < m - 1:
        z_i = zs[-1]
        best_j, best = farthest(i, z_i, on_track if i < on_track_until else None)
        if best is None:
            back = [k for k in range(len(chosen) - 1) if zs[k] <= pts[2, chosen[k]] + 1e-9]
            assert i not in retried and back, "the reference dead-ends"
            retried.add(i)
            on_track_until = max(on_track_until, i + 1)
            del chosen[back[-1] + 1 :], zs[back[-1] + 1 :]
            i = chosen[-1]
            continue
        if lookahead and best_j < m - 1 and i >= on_track_until:
            span = best_j - i
            options = [(best_j, best), (best_j, leg(i, best_j, z_i, 0.5)), (best_j, leg(i, best_j, z_i, 1.0))]
            for j in sorted({best_j - span // 8, best_j - span // 4} - {best_j, i}, reverse=True):
                options.append((j, leg(i, j, z_i)))
            score = [farthest(j, r, None)[0] if r is not None else -1 for j, r in options]
            best_j, best = options[int(np.argmax(score))]
        chosen.append(best_j)
        zs.append(best)
        i = best_j
    return station[np.array(chosen)], np.vstack((pts[:2, chosen], np.array(zs)))


def rugged_grid():
    """A 25 m bilinear grid of crossing ridges 60-140 m high (no voids)."""
    x = np.arange(-3000.0, 3000.0 + 1, 25.0)
    y = np.arange(-2000.0, 2000.0 + 1, 25.0)
    gx, gy = np.meshgrid(x, y)
    h = 300.0 + 80.0 * np.sin(gx / 400.0) * np.cos(gy / 300.0) + 60.0 * np.sin((gx + gy) / 170.0)
    return GridTerrain(x_m=x, y_m=y, heights_m=h)


@pytest.fixture(scope="module")
def cases():
    """(name, xyz, terrain, simplify_trajectory keyword arguments) for planned and synthetic trajectories."""
    out = []
    for name, path in (("seed", ROOT / "examples" / "seed-example.toml"), ("demo", ROOT / "gcsplan" / "data" / "demo.toml"),
                       ("ridge-valley", ROOT / "examples" / "ridge-valley.toml")):
        sc = load_scenario(path)
        traj = plan_mission(sc).trajectory
        kw = dict(clearance_m=sc.altitude.clearance_m, tolerance_m=sc.mission.tolerance_m,
                  max_climb_gradient=traj.climb_gradient_limit, max_descent_gradient=traj.descent_gradient_limit,
                  ceiling_m=sc.altitude.ceiling_m)
        out.append((name, traj.xyz_m, sc.terrain, kw))
        if name == "seed":  # as pipeline step 6 builds it for ArduPlane (GLIDE_SLOPE_MIN 15 m)
            out.append(("seed-glide-slope", traj.xyz_m, sc.terrain, dict(kw, small_descent_m=15.0)))
    terrain = rugged_grid()
    traj = lift_path(np.array([[-2700.0, 2700.0], [-1500.0, 1300.0]]), terrain, speed_m_s=22.0, clearance_m=50.0,
                     ceiling_m=300.0, max_climb_m_s=4.0, max_descent_m_s=3.0, threats=ThreatField(()))
    kw = dict(clearance_m=50.0, tolerance_m=5.0, max_climb_gradient=traj.climb_gradient_limit,
              max_descent_gradient=traj.descent_gradient_limit, ceiling_m=300.0)
    out.append(("rugged", traj.xyz_m, terrain, kw))
    out.append(("rugged-no-lookahead", traj.xyz_m, terrain, dict(kw, lookahead=False)))
    return out


def case(cases, name):
    return next(c for c in cases if c[0] == name)


NAMES = ["seed", "seed-glide-slope", "demo", "ridge-valley", "rugged", "rugged-no-lookahead"]


@pytest.mark.parametrize("name", NAMES)
def test_the_fast_search_gives_the_reference_waypoints_to_the_last_bit(cases, name):
    _, xyz, terrain, kw = case(cases, name)
    idx, want = reference_simplify(xyz, terrain, **kw)
    got = simplify_trajectory(xyz, terrain, **kw)
    assert got.indices.tolist() == idx.tolist()
    assert np.array_equal(got.xyz_m, want)
    # Again with every cache warm (the flown-clearance rebuilds of the same stations).
    again = simplify_trajectory(xyz, terrain, **kw)
    assert np.array_equal(again.indices, got.indices) and np.array_equal(again.xyz_m, got.xyz_m)
    assert again.max_vertical_deviation_m == got.max_vertical_deviation_m
    assert again.min_leg_clearance_m == got.min_leg_clearance_m


@pytest.mark.parametrize("name", NAMES)
def test_the_legs_keep_their_bounds_at_every_station_and_at_dense_samples(cases, name):
    _, xyz, terrain, kw = case(cases, name)
    simp = simplify_trajectory(xyz, terrain, **kw)
    tol, clearance = kw["tolerance_m"], kw["clearance_m"]
    legs = simp.xyz_m
    worst_h = worst_v = 0.0
    lowest = lowest_dense = math.inf
    for k in range(legs.shape[1] - 1):
        a, b = legs[:, k], legs[:, k + 1]
        d = b - a
        # Every trajectory station between the leg's ends, against the leg (its projection on it).
        p = xyz[:, simp.indices[k] : simp.indices[k + 1] + 1]
        u = np.clip(((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / (d[:2] @ d[:2]), 0.0, 1.0)
        worst_h = max(worst_h, float(np.hypot(p[0] - a[0] - u * d[0], p[1] - a[1] - u * d[1]).max()))
        worst_v = max(worst_v, float(np.abs(a[2] + u * d[2] - p[2]).max()))
        length = float(np.hypot(d[0], d[1]))
        # The clearance where a validator at the check step looks, and ten times as densely.
        for spacing, dense in ((simp.check_step_m, False), (simp.check_step_m / 10.0, True)):
            s = np.linspace(0.0, 1.0, max(2, math.ceil(length / spacing) + 1))
            q = a[:, None] + s * d[:, None]
            low = float((q[2] - terrain.height_m(q[:2])).min())
            if dense:
                lowest_dense = min(lowest_dense, low)
            else:
                lowest = min(lowest, low)
        if kw.get("max_climb_gradient") is not None:
            run = length - 2.0 * POSITION_ERROR_M
            assert d[2] <= kw["max_climb_gradient"] * run * (1 + 1e-12) + 1e-12
            assert -d[2] <= kw["max_descent_gradient"] * run * (1 + 1e-12) + 1e-12
    assert worst_h <= tol + 1e-9 and worst_v <= tol + 1e-9
    assert simp.max_horizontal_deviation_m <= tol + 1e-9 and simp.max_vertical_deviation_m <= tol + 1e-9
    assert lowest >= clearance - 1e-9
    # Between the builder's samples (four per check step) a bilinear cell's kink or the seed hill's
    # curvature takes a little: a few millimetres of 50-60 m, micrometres of the seed's 0.5.
    assert lowest_dense >= clearance * (1 - 1e-4)
    if kw.get("ceiling_m") is not None:
        q = np.hstack([legs[:, k : k + 1] + np.linspace(0.0, 1.0, 200) * (legs[:, k + 1 : k + 2] - legs[:, k : k + 1])
                       for k in range(legs.shape[1] - 1)])
        assert float((q[2] - terrain.height_m(q[:2])).max()) <= kw["ceiling_m"] * (1 + 1e-3)


def test_terrain_fetched_for_a_run_of_legs_is_the_terrain_of_each_leg_alone(cases):
    # The exponential search's legs have their terrain in one call: each height must be the same
    # figure as when its leg is fetched alone (the terrain models are pointwise).
    for name in ("demo", "rugged", "seed"):
        _, xyz, terrain, _ = case(cases, name)
        a = np.ascontiguousarray(xyz[:2, 3])
        ends = [np.ascontiguousarray(xyz[:2, j]) for j in (5, 40, 200, 900)]
        ts = [mb._fractions(n)[0] for n in (7, 60, 333, 1200)]
        mb._ground_cache.clear()
        mb._prefetch_ground(terrain, a, ends, ts)
        batched = [mb._ground(terrain, a, b, t) for b, t in zip(ends, ts, strict=True)]
        mb._ground_cache.clear()
        alone = [mb._ground(terrain, a, b, t) for b, t in zip(ends, ts, strict=True)]
        for x, y in zip(batched, alone, strict=True):
            assert x is not None and y is not None and np.array_equal(x, y)
