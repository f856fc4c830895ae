"""The figures of a rehearsal, as pure functions on arrays: flown clearance, time below it, track deviation.

Inputs are the flown track sampled at ``n`` instants (``GLOBAL_POSITION_INT``) in the
scenario's local frame: ``xy_m`` of shape ``(2, n)`` (metres east, north), ``amsl_m`` of
shape ``(n,)`` (metres AMSL), ``time_s`` of shape ``(n,)`` (seconds of simulated time,
non-decreasing), and the terrain height under each sample, ``terrain_m`` ``(n,)`` (metres
AMSL, NaN where the terrain has no data).  The planned track is the mission's positions in
order, ``planned_xyz_m`` of shape ``(3, m)`` (east, north metres; metres AMSL).

Nothing here reads a file, a socket or the clock; the run (:mod:`.run`) records the arrays
and these functions turn them into what a pilot reads.  Misuse (wrong shapes) raises
``ValueError`` naming expected and actual shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ClearanceMinimum",
    "along_track_m",
    "clearance_minimum",
    "flown_clearance_m",
    "leg_deviation_m",
    "time_fraction_below",
]


def _vector(name: str, value: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=float)
    if a.ndim != 1 or (n is not None and a.shape[0] != n):
        want = "(n,)" if n is None else f"({n},)"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    return a


def _points(name: str, value: ArrayLike, k: int) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or a.shape[0] != k:
        raise ValueError(f"{name}: expected shape ({k}, n), got {a.shape}")
    return a


def along_track_m(xy_m: ArrayLike) -> NDArray[np.float64]:
    """Horizontal distance flown from the first sample to each, metres, shape ``(n,)``; ``xy_m`` is ``(2, n)``."""
    xy = _points("xy_m", xy_m, 2)
    if xy.shape[1] == 0:
        return np.zeros(0)
    step = np.hypot(np.diff(xy[0]), np.diff(xy[1]))
    return np.concatenate(([0.0], np.cumsum(step)))


def flown_clearance_m(amsl_m: ArrayLike, terrain_m: ArrayLike) -> NDArray[np.float64]:
    """Height above the terrain of each sample, metres, ``(n,)``: ``amsl_m - terrain_m`` (NaN where the terrain is)."""
    amsl = _vector("amsl_m", amsl_m)
    return amsl - _vector("terrain_m", terrain_m, amsl.shape[0])


@dataclass(frozen=True, slots=True, kw_only=True)
class ClearanceMinimum:
    """The lowest flown clearance and where: sample ``index``, ``clearance_m`` (m above terrain),
    ``distance_m`` (horizontal distance along the flown track from its first sample), ``time_s``
    (simulated seconds, as the track's), ``amsl_m`` and ``terrain_m`` (metres AMSL)."""

    index: int
    clearance_m: float
    distance_m: float
    time_s: float
    amsl_m: float
    terrain_m: float


def clearance_minimum(clearance_m: ArrayLike, mask: ArrayLike, *, distance_m: ArrayLike, time_s: ArrayLike,
                      amsl_m: ArrayLike) -> ClearanceMinimum | None:
    """The sample of least clearance among those where ``mask`` (bool ``(n,)``) holds and the clearance is known.

    None if there is none.  All arrays are ``(n,)``.
    """
    c = _vector("clearance_m", clearance_m)
    n = c.shape[0]
    m = np.asarray(mask, dtype=bool)
    if m.shape != (n,):
        raise ValueError(f"mask: expected shape ({n},), got {m.shape}")
    d, t, z = (_vector(k, v, n) for k, v in (("distance_m", distance_m), ("time_s", time_s), ("amsl_m", amsl_m)))
    ok = m & np.isfinite(c)
    if not ok.any():
        return None
    i = int(np.flatnonzero(ok)[np.argmin(c[ok])])
    return ClearanceMinimum(index=i, clearance_m=float(c[i]), distance_m=float(d[i]), time_s=float(t[i]),
                            amsl_m=float(z[i]), terrain_m=float(z[i] - c[i]))


def time_fraction_below(time_s: ArrayLike, clearance_m: ArrayLike, requested_m: float, mask: ArrayLike) -> float:
    """The fraction of the time spanned by the ``mask``-ed samples during which clearance was below ``requested_m``.

    Each sample stands for the interval up to the next one (the last sample, which has no
    next, weighs nothing); only intervals that start at a masked sample with a known
    clearance count.  0.0 when they span no time.  Arrays ``(n,)``, times in seconds.
    """
    c = _vector("clearance_m", clearance_m)
    n = c.shape[0]
    t = _vector("time_s", time_s, n)
    m = np.asarray(mask, dtype=bool)
    if m.shape != (n,):
        raise ValueError(f"mask: expected shape ({n},), got {m.shape}")
    if n < 2:
        return 0.0
    dt = np.diff(t)
    use = m[:-1] & np.isfinite(c[:-1])
    total = float(dt[use].sum())
    if total <= 0.0:
        return 0.0
    return float(dt[use & (c[:-1] < requested_m)].sum() / total)


def leg_deviation_m(xy_m: ArrayLike, amsl_m: ArrayLike, leg: ArrayLike,
                    planned_xyz_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Deviation of each flown sample from the leg it was flying: ``(horizontal_m, vertical_m, planned_amsl_m)``.

    ``leg`` (int ``(n,)``): for each sample the index ``k`` in ``planned_xyz_m`` (``(3, m)``)
    of the position the vehicle was flying to, so the leg runs from position ``k - 1`` to
    ``k``; samples with ``k < 1`` or ``k >= m`` get NaN.  The sample is projected on the leg
    in the horizontal plane (clamped to its ends); ``horizontal_m`` is the distance to that
    point (>= 0), ``planned_amsl_m`` the leg's altitude there, interpolated linearly between
    its ends as an autopilot's altitude target is, and ``vertical_m`` the flown altitude
    minus it (negative: below the plan).  All returned arrays are ``(n,)``, metres.
    """
    xy = _points("xy_m", xy_m, 2)
    n = xy.shape[1]
    z = _vector("amsl_m", amsl_m, n)
    k = np.asarray(leg)
    if k.shape != (n,):
        raise ValueError(f"leg: expected shape ({n},), got {k.shape}")
    k = k.astype(int)
    plan = _points("planned_xyz_m", planned_xyz_m, 3)
    m = plan.shape[1]
    horizontal = np.full(n, np.nan)
    vertical = np.full(n, np.nan)
    planned = np.full(n, np.nan)
    ok = (k >= 1) & (k < m)
    if not ok.any():
        return horizontal, vertical, planned
    kk = k[ok]
    a, b = plan[:, kk - 1], plan[:, kk]
    d = b[:2] - a[:2]
    p = xy[:, ok] - a[:2]
    length2 = (d * d).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(length2 > 0.0, (p * d).sum(axis=0) / length2, 0.0)
    s = np.clip(s, 0.0, 1.0)
    foot = a[:2] + s * d
    horizontal[ok] = np.hypot(*(xy[:, ok] - foot))
    planned[ok] = a[2] + s * (b[2] - a[2])
    vertical[ok] = z[ok] - planned[ok]
    return horizontal, vertical, planned
