"""Viewsheds over a regular height grid: which cells a sensor sees, and a smooth 0..1 field of it.

The method, a radial sweep vectorised in numpy (the idea of the R2 family of viewshed
algorithms: lines of sight are not traced to every cell but read off rays):

1. From the site, ``N = ceil(2 pi R / h)`` rays (``R`` the range, ``h`` the finer grid step:
   neighbouring rays are at most one cell apart at the range) are cut with every grid line
   they cross (the R3/GDAL habit of reading the terrain on cell edges).  On a grid line the
   bilinear terrain is the linear interpolation of the line's two nearest nodes, so the
   height at each crossing is exact, and a crest on a grid line is never missed.
2. At each crossing the elevation slope ``(h(s) - s^2 / (2 R_e) - z_0) / s`` is formed
   (``s`` the distance from the site, ``z_0`` the sensor's altitude AMSL, ``R_e`` the
   effective earth radius, infinite for a flat earth) and its running maximum, the horizon,
   by ``np.maximum.accumulate``, separately for the crossings of the vertical and of the
   horizontal lines (a maximum needs no merge of the two sequences).
3. A cell at distance ``d`` and bearing ``phi`` is visible when the slope to its target (the
   cell's own height plus ``target_height_m``) is at least the horizon of the crossings
   closer than ``d - h / 2``, interpolated linearly in bearing between the two rays either
   side.

The horizon is exact for the bilinear terrain at the crossings (between them, inside one cell,
a bilinear surface along a line can bulge above its ends only by a quarter of the cell's
twist ``|h00 - h10 - h01 + h11|``); a cell's line of sight differs from its rays by at most half
a cell sideways, and the last half cell before the target is not tested, so the viewshed is
the true one (bilinear terrain, straight lines of sight) to the grid's resolution: a cell is
misjudged only when its line of sight clears or meets the terrain by less than about one cell
times the local slope (``tests/test_viewshed.py`` checks this against an independent
brute-force line of sight).  Cost: about ``2 pi R^2 / h^2`` crossings and one look-up per
cell, no Python loop over rays or cells.  The horizons do not depend on the target height:
:func:`visible_heights` gives, from the same sweep, the least target height at which each cell
is seen, the viewshed at every height at once.

:func:`soft_visibility` turns a boolean viewshed into a smooth 0..1 field by a Gaussian blur
whose standard deviation is ``width_m`` metres (truncated at 4 standard deviations, so the
field is exactly 0 beyond that distance from every visible cell); the blur is what gives a
site's threat field its gradient and Hessian across the shadow edges.

:func:`line_of_sight` tests straight segments from the sensor to 3D points (an altitude
actually flown) against the same bilinear terrain, at the segment's crossings with the grid lines;
:func:`sight_thresholds` gives, per horizontal point, the altitude above which it is seen, so
that one computation judges a point at every altitude.

Grids: ``x_m`` ``(nx,)`` and ``y_m`` ``(ny,)`` strictly increasing, evenly spaced node
coordinates (metres, local frame), ``heights_m`` ``(ny, nx)`` metres AMSL with
``heights_m[j, i]`` at ``(x_m[i], y_m[j])``.  Points are component-major ``(2, n)``.  Pure
functions: no I/O, no state.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter

__all__ = [
    "STANDARD_EFFECTIVE_EARTH_RADIUS_M",
    "check_grid",
    "bilinear",
    "viewshed",
    "visible_heights",
    "soft_visibility",
    "softening_radius_m",
    "line_of_sight",
    "sight_thresholds",
]

#: The effective earth radius of the standard atmosphere's refraction for radio waves, 4/3 of
#: 6 371 km (metres): a line of sight bends down with the earth's curvature times 1 - 1/(4/3).
STANDARD_EFFECTIVE_EARTH_RADIUS_M = 4.0 / 3.0 * 6_371_000.0

# Points per chunk of the ray sweep and of the segment tests: the temporaries stay a few MiB.
_CHUNK_SAMPLES = 1 << 18
# A Gaussian blur's kernel reaches this many standard deviations (scipy's default truncate).
_TRUNCATE = 4.0


def _axis(values: ArrayLike, name: str) -> tuple[NDArray[np.float64], float]:
    a = np.asarray(values, dtype=float)
    if a.ndim != 1 or a.size < 2:
        raise ValueError(f"{name}: expected a 1-D axis of at least 2 nodes, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: must be finite")
    step = (a[-1] - a[0]) / (a.size - 1)
    if not step > 0.0:
        raise ValueError(f"{name}: must be strictly increasing, got {float(a[0])!r} ... {float(a[-1])!r}")
    if np.max(np.abs(np.diff(a) - step)) > 1e-6 * step:
        raise ValueError(f"{name}: must be evenly spaced (step {float(step)!r} m)")
    return a, float(step)


def check_grid(
    x_m: ArrayLike, y_m: ArrayLike, heights_m: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, float]:
    """``(x, y, heights, dx, dy)`` as float arrays and steps (metres), or ``ValueError``.

    ``x_m`` ``(nx,)``, ``y_m`` ``(ny,)``: regular, strictly increasing, at least 2 nodes;
    ``heights_m`` ``(ny, nx)``, finite (voids must be filled before a viewshed).
    """
    x, dx = _axis(x_m, "x_m")
    y, dy = _axis(y_m, "y_m")
    h = np.asarray(heights_m, dtype=float)
    if h.shape != (y.size, x.size):
        raise ValueError(f"heights_m: expected shape (ny, nx) = {(y.size, x.size)}, got {h.shape}")
    bad = ~np.isfinite(h)
    if bad.any():
        raise ValueError(f"heights_m: {int(bad.sum())} of {h.size} heights are not finite (fill voids first)")
    return x, y, h, dx, dy


def bilinear(
    heights_m: NDArray[np.float64], x0_m: float, y0_m: float, dx_m: float, dy_m: float,
    x: NDArray[np.float64], y: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Bilinear heights (metres) of the grid at points ``x``, ``y`` (any equal shapes, metres).

    ``heights_m`` ``(ny, nx)`` has node ``(0, 0)`` at ``(x0_m, y0_m)`` and steps ``dx_m``,
    ``dy_m``.  Points outside the grid are clamped onto its edge.
    """
    ny, nx = heights_m.shape
    u = np.clip((x - x0_m) / dx_m, 0.0, nx - 1.0)
    v = np.clip((y - y0_m) / dy_m, 0.0, ny - 1.0)
    i = np.minimum(u.astype(np.intp), nx - 2)
    j = np.minimum(v.astype(np.intp), ny - 2)
    u -= i
    v -= j
    flat = heights_m.reshape(-1)
    k = j * nx + i
    h00 = flat[k]
    h10 = flat[k + 1]
    h01 = flat[k + nx]
    h11 = flat[k + nx + 1]
    south = h00 + u * (h10 - h00)
    north = h01 + u * (h11 - h01)
    return south + v * (north - south)


def _check_number(name: str, value: float, *, minimum: float = 0.0, strict: bool = True) -> float:
    v = float(value)
    ok = v > minimum if strict else v >= minimum
    if not (math.isfinite(v) or (name == "earth_radius_m" and v == math.inf)) or not ok:
        sign = ">" if strict else ">="
        raise ValueError(f"{name}: must be a finite number {sign} {minimum:g}, got {value!r}")
    return v


def _site(site_xy_m: ArrayLike, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float]:
    s = np.asarray(site_xy_m, dtype=float)
    if s.shape != (2,) or not np.isfinite(s).all():
        raise ValueError(f"site_xy_m: expected 2 finite coordinates (x, y) in metres, got {s.tolist()!r}")
    sx, sy = float(s[0]), float(s[1])
    if not (x[0] <= sx <= x[-1] and y[0] <= sy <= y[-1]):
        raise ValueError(
            f"site_xy_m: ({sx:.6g}, {sy:.6g}) m is outside the grid x in [{x[0]:.6g}, {x[-1]:.6g}],"
            f" y in [{y[0]:.6g}, {y[-1]:.6g}] m"
        )
    return sx, sy


def viewshed(
    x_m: ArrayLike, y_m: ArrayLike, heights_m: ArrayLike, site_xy_m: ArrayLike, *,
    sensor_height_m: float, target_height_m: float, max_range_m: float,
    earth_radius_m: float = math.inf, rays_per_cell: float = 1.0,
) -> NDArray[np.bool_]:
    """The cells a sensor sees: ``(ny, nx)`` bool, True where the line of sight clears the terrain.

    The sensor is ``sensor_height_m`` (>= 0) above the terrain at ``site_xy_m`` ``(2,)``
    (metres, inside the grid); a cell's target is ``target_height_m`` (>= 0) above the cell's
    terrain.  Only cells within ``max_range_m`` (> 0, horizontal distance) can be True; the
    site's own cell is True.  ``earth_radius_m`` is the effective earth radius for the
    curvature drop ``s^2 / (2 R_e)`` (``inf``: a flat earth;
    :data:`STANDARD_EFFECTIVE_EARTH_RADIUS_M` for radio with standard refraction).
    ``rays_per_cell`` (0.25 ... 8) scales the number of rays, ``2 pi R / h`` by default
    (neighbouring rays one cell ``h`` apart at the range ``R``).  See the module docstring for
    the method and its accuracy.
    """
    x, y, h, dx, dy = check_grid(x_m, y_m, heights_m)
    ht = _check_number("target_height_m", target_height_m, strict=False)
    out = np.zeros(h.shape, dtype=bool)
    re = _check_number("earth_radius_m", earth_radius_m)
    for rows, cols, d, blocking, z0 in _blocking(x, y, h, dx, dy, site_xy_m, sensor_height_m, max_range_m, earth_radius_m,
                                                 rays_per_cell):
        target = (h[rows, cols] + (ht - z0) - d * d / (2.0 * re)) / np.maximum(d, 1e-300)
        out[rows, cols] = (d <= float(max_range_m)) & (target >= blocking)
    return out


def visible_heights(
    x_m: ArrayLike, y_m: ArrayLike, heights_m: ArrayLike, site_xy_m: ArrayLike, *,
    sensor_height_m: float, max_range_m: float, earth_radius_m: float = math.inf, rays_per_cell: float = 1.0,
) -> NDArray[np.float64]:
    """The least target height (metres above the terrain) at which the sensor sees each cell, ``(ny, nx)``.

    The same sweep as :func:`viewshed` (same arguments but the target height): a cell is seen at
    target height ``t`` when ``t`` is at least this height, so ``viewshed(..., target_height_m=t)``
    is ``visible_heights(...) <= t`` up to rounding where the two are equal.  ``-inf`` where nothing
    can hide the cell (the site's own), ``+inf`` beyond ``max_range_m``.  The horizons do not
    depend on the target height: one sweep judges the site at every height.
    """
    x, y, h, dx, dy = check_grid(x_m, y_m, heights_m)
    out = np.full(h.shape, np.inf)
    re = _check_number("earth_radius_m", earth_radius_m)
    for rows, cols, d, blocking, z0 in _blocking(x, y, h, dx, dy, site_xy_m, sensor_height_m, max_range_m, earth_radius_m,
                                                 rays_per_cell):
        # target >= blocking, with target = (h + t - z0 - d^2 / (2 R_e)) / d, solved for t.
        with np.errstate(invalid="ignore"):
            need = np.where(blocking == -np.inf, -np.inf, blocking * d + (z0 + d * d / (2.0 * re)) - h[rows, cols])
        out[rows, cols] = np.where(d <= float(max_range_m), need, np.inf)
    return out


def _blocking(
    x: NDArray[np.float64], y: NDArray[np.float64], h: NDArray[np.float64], dx: float, dy: float, site_xy_m: ArrayLike,
    sensor_height_m: float, max_range_m: float, earth_radius_m: float, rays_per_cell: float,
) -> Iterator[tuple[slice, slice, NDArray[np.float64], NDArray[np.float64], float]]:
    """The sweep of :func:`viewshed` over the range's bounding box, by chunks of rows: ``(rows, cols, d, blocking, z0)``.

    ``d`` the cells' distances to the site (m), ``blocking`` the horizon slope their lines of
    sight must reach (``-inf``: nothing before them), ``z0`` the sensor's altitude (m AMSL).
    """
    sx, sy = _site(site_xy_m, x, y)
    hs = _check_number("sensor_height_m", sensor_height_m, strict=False)
    rng = _check_number("max_range_m", max_range_m)
    re = _check_number("earth_radius_m", earth_radius_m)
    density = _check_number("rays_per_cell", rays_per_cell)
    if not 0.25 <= density <= 8.0:
        raise ValueError(f"rays_per_cell: must be in 0.25 ... 8, got {rays_per_cell!r}")
    x0, y0 = float(x[0]), float(y[0])
    z0 = float(bilinear(h, x0, y0, dx, dy, np.array([sx]), np.array([sy]))[0]) + hs
    cell = min(dx, dy)
    # Rays need not reach beyond the farthest grid corner.
    reach = min(rng, math.hypot(max(sx - x0, x[-1] - sx), max(sy - y0, y[-1] - sy)))
    n_rays = max(8, math.ceil(density * 2.0 * math.pi * max(reach, cell) / cell))
    theta = (2.0 * math.pi / n_rays) * np.arange(n_rays)
    cos, sin = np.cos(theta), np.sin(theta)
    # Crossings of the vertical grid lines x = x_i, and of the horizontal ones (the grid transposed).
    vertical = _line_horizons(h, x0, dx, y0, dy, sx, sy, cos, sin, reach, z0, re)
    horizontal = _line_horizons(h.T, y0, dy, x0, dx, sy, sx, sin, cos, reach, z0, re)

    # Cells in the bounding box of the range circle.
    i0, i1 = max(0, math.floor((sx - rng - x0) / dx)), min(x.size - 1, math.ceil((sx + rng - x0) / dx))
    j0, j1 = max(0, math.floor((sy - rng - y0) / dy)), min(y.size - 1, math.ceil((sy + rng - y0) / dy))
    if i0 > i1 or j0 > j1:
        return
    ex = x[i0 : i1 + 1] - sx
    rows = max(1, _CHUNK_SAMPLES // ex.size)
    for jlo in range(j0, j1 + 1, rows):
        jhi = min(j1 + 1, jlo + rows)
        ey = (y[jlo:jhi] - sy)[:, None]
        d = np.hypot(ex[None, :], ey)
        u = np.arctan2(ey, ex[None, :]) * (n_rays / (2.0 * math.pi)) % n_rays
        r0 = u.astype(np.intp)
        w = u - r0
        r0 %= n_rays
        r1 = (r0 + 1) % n_rays
        # Only the terrain closer than half a cell before the target can hide it.
        near = d - 0.5 * cell
        b0 = np.maximum(_lookup(vertical, r0, near), _lookup(horizontal, r0, near))
        b1 = np.maximum(_lookup(vertical, r1, near), _lookup(horizontal, r1, near))
        with np.errstate(invalid="ignore"):
            blocking = np.where(np.isfinite(b0) & np.isfinite(b1), (1.0 - w) * b0 + w * b1, np.maximum(b0, b1))
        yield slice(jlo, jhi), slice(i0, i1 + 1), d, blocking, z0


@dataclass(frozen=True, slots=True, eq=False)
class _Horizons:
    """Running maxima of the elevation slope at one family of grid-line crossings, ragged per ray.

    Ray ``r`` crosses its lines at ``s_k = (offset[r] + k step) / rate[r]`` metres, ``k <
    count[r]``; ``flat[start[r] + k]`` is the largest slope of crossings ``0 ... k``.
    """

    flat: NDArray[np.float64]
    start: NDArray[np.intp]
    count: NDArray[np.intp]
    offset: NDArray[np.float64]
    rate: NDArray[np.float64]
    step: float


def _line_horizons(
    h: NDArray[np.float64], x0: float, dx: float, y0: float, dy: float, sx: float, sy: float,
    cos: NDArray[np.float64], sin: NDArray[np.float64], reach: float, z0: float, re: float,
) -> _Horizons:
    """Horizons at the crossings of rays ``(cos, sin)`` ``(N,)`` with the grid lines ``x = x0 + i dx``.

    ``h`` ``(ny, nx)``.  On such a line the bilinear terrain is the linear interpolation of the
    line's nodes, so each crossing's height is exact.  Crossings closer than a millionth of a
    step to the site are skipped (the slope there is 0/0).
    """
    ny, nx = h.shape
    rate = np.abs(cos)
    u = (sx - x0) / dx
    ahead = cos > 0.0
    first = np.where(ahead, math.floor(u) + 1, math.ceil(u) - 1).astype(np.intp)
    offset = np.abs(x0 + first * dx - sx)
    tiny = offset < 1e-6 * dx
    first = np.where(tiny, first + np.where(ahead, 1, -1), first)
    offset = np.where(tiny, offset + dx, offset)
    lines_left = np.where(ahead, nx - first, first + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        in_reach = np.floor((reach * rate - offset) / dx).astype(np.intp) + 1
    count = np.clip(np.minimum(lines_left, in_reach), 0, None)
    count[rate < 1e-12] = 0
    start = np.zeros(count.size, dtype=np.intp)
    np.cumsum(count[:-1], out=start[1:])
    flat = np.empty(int(count.sum()))
    sign = np.where(ahead, 1, -1)
    kmax = int(count.max()) if count.size else 0
    per = max(1, _CHUNK_SAMPLES // max(1, kmax))
    for lo in range(0, count.size, per):
        sl = slice(lo, lo + per)
        k_len = int(count[sl].max())
        if k_len == 0:
            continue
        k = np.arange(k_len)
        valid = k[None, :] < count[sl, None]
        s = (offset[sl, None] + k[None, :] * dx) / np.where(rate[sl] > 0.0, rate[sl], 1.0)[:, None]
        i = np.clip(first[sl, None] + sign[sl, None] * k[None, :], 0, nx - 1)
        v = np.clip((sy + s * sin[sl, None] - y0) / dy, 0.0, ny - 1.0)
        j = np.minimum(v.astype(np.intp), ny - 2)
        v -= j
        south = h[j, i]
        z = south + v * (h[j + 1, i] - south)
        z -= z0
        z -= s * s / (2.0 * re)
        z /= s
        z[~valid] = -np.inf
        np.maximum.accumulate(z, axis=1, out=z)
        flat[start[lo] : start[lo] + int(count[sl].sum())] = z[valid]
    return _Horizons(flat=flat, start=start, count=count, offset=offset, rate=rate, step=dx)


def _lookup(hz: _Horizons, ray: NDArray[np.intp], before_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """The horizon of ``ray`` over its crossings closer than ``before_m`` metres (``-inf`` if none); same shapes."""
    n = np.ceil((before_m * hz.rate[ray] - hz.offset[ray]) / hz.step)
    n = np.minimum(n, hz.count[ray]).astype(np.intp)
    got = n > 0
    out = np.full(ray.shape, -np.inf)
    out[got] = hz.flat[hz.start[ray[got]] + n[got] - 1]
    return out


def softening_radius_m(width_m: float) -> float:
    """The reach (metres) of :func:`soft_visibility`'s blur: ``4 width_m``, beyond which it adds nothing."""
    return _TRUNCATE * float(width_m)


def soft_visibility(visible: ArrayLike, dx_m: float, dy_m: float, width_m: float) -> NDArray[np.float64]:
    """A smooth 0..1 field ``(ny, nx)`` of the boolean viewshed ``visible`` ``(ny, nx)``.

    A Gaussian blur of standard deviation ``width_m`` metres (> 0; grid steps ``dx_m``,
    ``dy_m`` metres), truncated at :func:`softening_radius_m`; cells off the grid count as
    unseen.  A shadow edge becomes a ramp from about 0.02 to 0.98 over ``4 width_m``.
    """
    v = np.asarray(visible)
    if v.ndim != 2:
        raise ValueError(f"visible: expected a 2-D (ny, nx) array, got shape {v.shape}")
    dx = _check_number("dx_m", dx_m)
    dy = _check_number("dy_m", dy_m)
    w = _check_number("width_m", width_m)
    out = gaussian_filter(v.astype(float), sigma=(w / dy, w / dx), mode="constant", cval=0.0, truncate=_TRUNCATE)
    np.clip(out, 0.0, 1.0, out=out)
    return out


def sight_thresholds(
    x_m: ArrayLike, y_m: ArrayLike, heights_m: ArrayLike, sensor_xyz_m: ArrayLike, points_xy_m: ArrayLike, *,
    earth_radius_m: float = math.inf,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """What altitude each horizontal point must be flown at for the sensor to see it: ``(ground (n,), sight (n,))``.

    ``sensor_xyz_m`` ``(3,)`` is ``(x, y, z)`` with ``z`` metres AMSL (the sensor inside the
    grid), ``points_xy_m`` ``(2, n)`` metres.  ``ground`` is the bilinear terrain under each point
    (metres AMSL); ``sight`` the altitude (metres AMSL) the point's line of sight must exceed to
    clear the terrain where the straight segment from the sensor crosses the grid lines strictly
    between its ends, with the earth's curvature (the terrain lowered by ``s^2 / (2 earth_radius_m)``
    along the segment): ``-inf`` where it crosses none.  A point at altitude ``z`` is seen when
    ``z >= ground`` and ``z > sight`` (:func:`line_of_sight`); the thresholds depend on ``x, y``
    only, so one computation judges a point at every altitude.  Only the grid's lines are tested,
    so a point off the grid is judged over the part of the segment inside it.
    """
    x, y, h, dx, dy = check_grid(x_m, y_m, heights_m)
    s = np.asarray(sensor_xyz_m, dtype=float)
    if s.shape != (3,) or not np.isfinite(s).all():
        raise ValueError(f"sensor_xyz_m: expected 3 finite numbers (x, y, z) in metres, got {s.tolist()!r}")
    _site(s[:2], x, y)
    p = np.asarray(points_xy_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 2:
        raise ValueError(f"points_xy_m: expected shape (2, n), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("points_xy_m: must be finite")
    re = _check_number("earth_radius_m", earth_radius_m)
    n = p.shape[1]
    x0, y0 = float(x[0]), float(y[0])
    d2 = (p[0] - s[0]) ** 2 + (p[1] - s[1]) ** 2
    ground = bilinear(h, x0, y0, dx, dy, p[0], p[1])
    # The line of sight to altitude z in the frame of the curved earth: z_s + t (z - d^2 / (2 R_e) - z_s)
    # at the fraction t of the way.  It clears the terrain T(t) (curvature drop included) at t when
    # z > z_s + d^2 / (2 R_e) + (T(t) - z_s) / t: the threshold is the largest of these.
    worst = np.full(n, -np.inf)
    # Each family of grid lines, the horizontal ones as the vertical lines of the transposed grid.
    for hh, a0, da, b0, db, sa, sb, pa, pb in (
        (h, x0, dx, y0, dy, s[0], s[1], p[0], p[1]),
        (h.T, y0, dy, x0, dx, s[1], s[0], p[1], p[0]),
    ):
        na = hh.shape[1]
        lo = np.maximum(np.floor((np.minimum(sa, pa) - a0) / da) + 1, 0).astype(np.intp)
        hi = np.minimum(np.ceil((np.maximum(sa, pa) - a0) / da) - 1, na - 1).astype(np.intp)
        count = np.maximum(hi - lo + 1, 0)
        per = max(1, _CHUNK_SAMPLES // max(1, int(count.max()) if n else 1))
        for c0 in range(0, n, per):
            sl = slice(c0, c0 + per)
            cnt = count[sl]
            total = int(cnt.sum())
            if total == 0:
                continue
            owner = np.repeat(np.arange(cnt.size), cnt)
            first = np.concatenate(([0], np.cumsum(cnt)[:-1]))
            line_i = lo[sl][owner] + (np.arange(total) - first[owner])
            t = (a0 + line_i * da - sa) / (pa[sl][owner] - sa)
            b = sb + t * (pb[sl][owner] - sb)
            v = np.clip((b - b0) / db, 0.0, hh.shape[0] - 1.0)
            j = np.minimum(v.astype(np.intp), hh.shape[0] - 2)
            v -= j
            south = hh[j, line_i]
            terrain = south + v * (hh[j + 1, line_i] - south) - t * t * d2[sl][owner] / (2.0 * re)
            # The crossings of one point are consecutive: the largest per point by reduceat.
            some = cnt > 0
            need = np.maximum.reduceat((terrain - s[2]) / t, first[some])
            block = worst[sl]
            block[some] = np.maximum(block[some], need)
    sight = s[2] + d2 / (2.0 * re) + worst
    return ground, sight


def line_of_sight(
    x_m: ArrayLike, y_m: ArrayLike, heights_m: ArrayLike, sensor_xyz_m: ArrayLike, points_xyz_m: ArrayLike, *,
    earth_radius_m: float = math.inf,
) -> NDArray[np.bool_]:
    """Whether each straight segment from the sensor to a point clears the terrain, ``(n,)`` bool.

    ``sensor_xyz_m`` ``(3,)`` and ``points_xyz_m`` ``(3, n)`` are ``(x, y, z)`` with ``z``
    metres AMSL (the sensor inside the grid).  The segment is tested where it crosses the grid
    lines strictly between its ends (where the bilinear terrain is exact, as in
    :func:`viewshed`), against the terrain lowered by the curvature drop
    ``s^2 / (2 earth_radius_m)``: it clears when it is above the terrain at every crossing
    and the point is not below its own terrain (:func:`sight_thresholds`).  Only the grid's
    lines are tested, so a point off the grid is judged over the part of the segment inside it.
    """
    p = np.asarray(points_xyz_m, dtype=float)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError(f"points_xyz_m: expected shape (3, n), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("points_xyz_m: must be finite")
    ground, sight = sight_thresholds(x_m, y_m, heights_m, sensor_xyz_m, p[:2], earth_radius_m=earth_radius_m)
    return (p[2] >= ground) & (p[2] > sight)
