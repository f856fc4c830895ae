"""The waypoint simplification against the exact optimum of a dynamic programme.

On a level track over flat terrain far below the clearance, a leg between stations i and j
is admissible exactly when every station between them lies within the tolerance of the
segment; the fewest legs is then a shortest path over stations, which a dynamic programme
over all pairs finds exactly.  gcsplan's greedy farthest reach must come within a few percent.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gcsplan.mission.build import simplify_trajectory
from gcsplan.terrain import FlatTerrain


def wiggly_track(n, seed, amplitude_m=60.0, length_m=3000.0):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    y = sum(amplitude_m / k * np.sin(2 * math.pi * k * s + rng.uniform(0, 2 * math.pi)) for k in range(1, 6))
    return np.vstack((length_m * s, y, np.full(n, 200.0)))


def feasible(xyz, i, j, tol):
    a, b = xyz[:2, i], xyz[:2, j]
    d = b - a
    inner = xyz[:2, i + 1 : j]
    if inner.shape[1] == 0:
        return True
    u = np.clip(((inner[0] - a[0]) * d[0] + (inner[1] - a[1]) * d[1]) / (d @ d), 0.0, 1.0)
    dist = np.hypot(inner[0] - a[0] - u * d[0], inner[1] - a[1] - u * d[1])
    return bool(np.max(dist) <= tol)


def fewest_legs(xyz, tol):
    n = xyz.shape[1]
    best = [0] + [math.inf] * (n - 1)
    for j in range(1, n):
        for i in range(j - 1, -1, -1):
            if best[i] + 1 < best[j] and feasible(xyz, i, j, tol):
                best[j] = best[i] + 1
    return best[-1]


@pytest.mark.parametrize("seed, tol", [(1, 2.0), (2, 5.0), (3, 1.0), (4, 10.0)])
def test_greedy_is_within_a_few_percent_of_the_exact_optimum(seed, tol):
    xyz = wiggly_track(160, seed)
    simp = simplify_trajectory(xyz, FlatTerrain(elevation_m=0.0), clearance_m=50.0, tolerance_m=tol)
    legs = simp.indices.size - 1
    optimum = fewest_legs(xyz, tol)
    assert optimum <= legs <= math.ceil(1.05 * optimum)
    # Every chosen leg is admissible by the independent test.
    for i, j in itertools.pairwise(simp.indices):
        assert feasible(xyz, int(i), int(j), tol + 1e-6)
