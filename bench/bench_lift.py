"""Benchmark of lifting a 2D path into a 3D trajectory over an SRTM-sized terrain grid.

Times :func:`gcsplan.lift_path` for a path of 10^5 samples (a random smooth curve
about 400 km long, winding across the grid) over a 3601 x 3601
:class:`gcsplan.terrain.GridTerrain` (30 m cells, about 108 km a side, a smooth
synthetic relief of a few hundred metres) with four threats, at 25 m/s with
climb/descent rates 4/3 m/s, clearance 60 m and ceiling 400 m.  The path is
denser than ``TrajectoryOptions.min_samples`` asks for, so the trajectory has
the path's 10^5 stations.  Each profile method (``spline``, the default;
``polynomial``; ``none``, the exact envelope) is timed.

For each method it prints the best of ``--repeats`` wall-clock times in
seconds, microseconds per sample, and figures of the result (profile method
used, stations, 3D length, minimum clearance, risk) to show the work was done.
It also prints the time of the exact envelope alone (:func:`gcsplan.altitude_profile`,
the two linear passes) on the same stations.

Target: the whole lift of 10^5 samples in well under a second (under 5 µs per
sample), the envelope alone in a few milliseconds.  Measured on the
development machine: about 0.06 s (0.6 µs per sample) with the spline, 0.04 s
with the exact envelope, 3.5 ms for the envelope alone.

Run from the repository root: ``python bench/bench_lift.py`` (a few seconds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numpy.typing import NDArray

from gcsplan import (
    GaussianThreat,
    GridTerrain,
    ProfileSmoothing,
    RationalSmoothThreat,
    ThreatField,
    TrajectoryOptions,
    lift_path,
)
from gcsplan.trajectory import altitude_profile

N_NODES = 3601
CELL_M = 30.0
N_SAMPLES = 100_000
LIMITS = dict(speed_m_s=25.0, clearance_m=60.0, ceiling_m=400.0, max_climb_m_s=4.0, max_descent_m_s=3.0)


def synthetic_heights_m(n: int) -> NDArray[np.float64]:
    """A smooth relief (m AMSL) on an ``n x n`` grid of node indices, built from separable terms."""
    u = np.arange(n, dtype=float)
    h = np.multiply.outer(np.cos(u / 400.0), np.sin(u / 300.0))
    h *= 250.0
    h += 400.0
    h += 30.0 * np.multiply.outer(np.cos(u / 131.0), np.sin(u / 97.0))
    h += 30.0 * np.multiply.outer(np.sin(u / 131.0), np.cos(u / 97.0))
    return h


def winding_path(rng: np.random.Generator, half_width_m: float, n: int) -> NDArray[np.float64]:
    """``n`` points (2, n) metres on a random smooth curve within 90 % of ``[-half_width_m, half_width_m]^2``."""
    t = np.linspace(0.0, 1.0, n)
    xy = np.empty((2, n))
    for k in range(2):
        s = np.zeros(n)
        for f, p, a in zip(rng.integers(1, 5, size=4), rng.uniform(0, 2 * np.pi, size=4), rng.uniform(0.3, 1.0, size=4), strict=True):
            s += a * np.sin(2.0 * np.pi * f * t + p)
        xy[k] = 0.9 * half_width_m * s / np.abs(s).max()
    return xy


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per method (best is reported)")
    parser.add_argument("--samples", type=int, default=N_SAMPLES, help="samples of the 2D path")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    axis_m = CELL_M * (np.arange(N_NODES, dtype=np.float64) - (N_NODES - 1) / 2)
    heights = synthetic_heights_m(N_NODES)
    heights.flags.writeable = False
    terrain = GridTerrain(x_m=axis_m, y_m=axis_m, heights_m=heights, name="synthetic 30 m")
    path = winding_path(np.random.default_rng(2024), float(axis_m[-1]), args.samples)
    threats = ThreatField((
        RationalSmoothThreat(x_m=-13e3, y_m=-13e3, a=0.004, b=1.0, c=1e-8, d=1e-8, n=1),
        RationalSmoothThreat(x_m=19e3, y_m=16e3, a=0.002, b=1.0, c=1e-8, d=1e-8, n=1),
        GaussianThreat(x_m=4e3, y_m=1e3, alpha=0.001, beta=1e-8, gamma=1e-8),
        GaussianThreat(x_m=-30e3, y_m=25e3, alpha=0.002, beta=4e-9, gamma=4e-9),
    ))
    length_km = float(np.hypot(*np.diff(path, axis=1)).sum()) / 1e3
    print(f"terrain: {terrain.describe()}")
    print(f"path: {args.samples} samples, {length_km:.1f} km (built in {time.perf_counter() - t0:.1f} s)")
    print(f"{'method':<11} {'best s':>8} {'us/sample':>10}  result")

    for method in ProfileSmoothing:
        options = TrajectoryOptions(smoothing=method)
        best = float("inf")
        for _ in range(args.repeats):
            t1 = time.perf_counter()
            traj = lift_path(path, terrain, threats=threats, options=options, **LIMITS)
            best = min(best, time.perf_counter() - t1)
        print(
            f"{method:<11} {best:8.3f} {1e6 * best / traj.t_s.size:10.2f}  used {traj.profile_method.value},"
            f" {traj.t_s.size} stations, L = {traj.length_3d_m / 1e3:.3f} km,"
            f" min clearance {traj.min_clearance_m:.2f} m, risk {traj.risk_3d:.5f}"
        )

    s, h = traj.horizontal_distance_m, traj.terrain_m
    best = float("inf")
    for _ in range(args.repeats):
        t1 = time.perf_counter()
        altitude_profile(s, h, clearance_m=LIMITS["clearance_m"], ceiling_m=LIMITS["ceiling_m"],
                         max_climb_gradient=4.0 / 25.0, max_descent_gradient=3.0 / 25.0)
        best = min(best, time.perf_counter() - t1)
    print(f"{'envelope':<11} {best:8.4f} {1e6 * best / s.size:10.3f}  altitude_profile alone, {s.size} stations")


if __name__ == "__main__":
    main()
