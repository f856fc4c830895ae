"""Terrain heights: one interface, several interpolators (the seed's section IV.A).

Every terrain answers the same questions about points of the local frame
(``x`` east, ``y`` north, metres; see :mod:`gcsplan.geo`):

* ``height_m(xy_m)``: the terrain height in metres above mean sea level (AMSL)
  at each point of ``xy_m``, a component-major ``(2, n)`` array, as an
  ``(n,)`` float64 array.  A single point may be given as a ``(2,)`` array; its
  height is then a 0-d array (``shape == ()``).
* ``contains(xy_m)``: an ``(n,)`` bool array, True where ``height_m`` would
  return a height (inside the data and not touching a void).
* ``extent_m``: ``(x_min, x_max, y_min, y_max)`` metres, an axis-aligned
  rectangle of the local frame in which every point has data (apart from
  voids), or None for an unbounded terrain (an analytic function).
* ``name`` and ``describe()``: a label and a one-line description for reports.

The implementations are :class:`FunctionTerrain` (an analytic ``h(x, y)``,
eq. (2); :func:`seed_terrain` is the seed's model relief), :class:`FlatTerrain`,
:class:`GridTerrain` (a regular grid in local metres), :class:`GeographicGridTerrain`
(a grid regular in latitude/longitude, e.g. SRTM), :class:`ProjectedGridTerrain`
(a grid regular in any other CRS, e.g. UTM, interpolated on that grid after a
pyproj transform of the query points) and :class:`DelaunayTerrain`
(scattered points, the seed's Delaunay triangulation ``DT(P)`` with barycentric
weights).  On a grid, ``method="triangles"`` is the seed's own scheme on the
"vertexes of rectangular mesh": each cell is split into two triangles along its
south-west to north-east diagonal and the height is the convex combination
``h = a1 h_A + a2 h_B + a3 h_C`` with ``a1 + a2 + a3 = 1``; ``"bilinear"`` is
the usual bilinear interpolation of the cell's four corners.  Both reproduce a
plane ``h = a + b x + c y`` exactly.

Policy for points without data.  A height is never extrapolated and never
returned as NaN: if any point lies outside the data (outside the grid
rectangle, outside the convex hull of scattered points, outside a function's
declared extent) ``height_m`` raises :class:`~gcsplan.errors.OutOfTerrainError`
naming the first offending point, how many points are outside and the data
extent, e.g.::

    terrain: xy_m[:, 17]: (1234.0, -50.2) m is outside the terrain data x in [-500.0, 500.0], y in [-500.0, 500.0] m (3 of 1000 points)

Points exactly on the boundary are inside.  A point whose grid cell (bilinear)
or triangle (triangles) has a void (NaN) corner raises the same error with
``touches a void (no-data) sample of the terrain data``.  Non-finite or
mis-shaped ``xy_m`` is a misuse and raises a plain ``ValueError``.  Use
``contains`` to test points first.

Grids read from files carry two more fields: ``cells_read`` (how many cells the
reader took from the files: the planning window, not the whole file) and
``vertical_reference`` (the datum of the heights, e.g. ``"EGM96 height (SRTM)"``);
``describe()`` ends with both.  :func:`planning_window_m` is the local rectangle a
route can reach, which is what a reader needs to read.

This module does no I/O; :mod:`gcsplan.rasters` (gridded files, through GDAL) and
:mod:`gcsplan.demfiles` (CSV points) read the data files.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from gcsplan.errors import OutOfTerrainError
from gcsplan.geo import LocalFrame

if TYPE_CHECKING:
    from scipy.spatial import Delaunay

__all__ = [
    "Terrain",
    "Interpolation",
    "FunctionTerrain",
    "FlatTerrain",
    "seed_terrain",
    "GridTerrain",
    "GeographicGridTerrain",
    "ProjectedGridTerrain",
    "DelaunayTerrain",
    "planning_window_m",
]

Extent = tuple[float, float, float, float]


@runtime_checkable
class Terrain(Protocol):
    """Terrain heights in metres AMSL at points of the local frame (metres).

    See the module docstring for the shapes and the out-of-data policy.
    """

    @property
    def name(self) -> str:
        """A short label for reports (read-only: the terrains are frozen)."""
        ...

    @property
    def extent_m(self) -> Extent | None:
        """``(x_min, x_max, y_min, y_max)`` metres in which every point has data, or None if unbounded."""
        ...

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Heights (m AMSL), ``(n,)`` for ``xy_m`` of shape ``(2, n)``, 0-d for ``(2,)``."""
        ...

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True where ``height_m`` would return a height, shape ``(n,)`` (0-d for ``(2,)``)."""
        ...

    def describe(self) -> str:
        """A one-line description for reports."""
        ...


class Interpolation(StrEnum):
    """Interpolation inside a grid cell."""

    BILINEAR = "bilinear"
    TRIANGLES = "triangles"


# --------------------------------------------------------------------------- helpers


def _points(xy_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Validate query points: ``(2, n)`` or ``(2,)`` -> ``(x (n,), y (n,), single)``."""
    xy = np.asarray(xy_m, dtype=float)
    single = xy.shape == (2,)
    if single:
        xy = xy.reshape(2, 1)
    elif xy.ndim != 2 or xy.shape[0] != 2:
        raise ValueError(f"terrain: xy_m: expected shape (2, n) or (2,), got {xy.shape}")
    finite = np.isfinite(xy)
    if not finite.all():
        i = int(np.flatnonzero(~finite.all(axis=0))[0])
        raise ValueError(f"terrain: {_label(i, single)}: must be finite, got ({float(xy[0, i])!r}, {float(xy[1, i])!r})")
    return xy[0], xy[1], single


def _label(i: int, single: bool) -> str:
    return "xy_m" if single else f"xy_m[:, {i}]"


def _shape_out(values: NDArray, single: bool) -> NDArray:
    return values.reshape(()) if single else values


def _fmt_extent(extent: Extent) -> str:
    x0, x1, y0, y1 = extent
    return f"x in [{x0:.1f}, {x1:.1f}], y in [{y0:.1f}, {y1:.1f}] m"


def _raise_bad(
    x: NDArray, y: NDArray, bad: NDArray[np.bool_], single: bool, reason: str, where_else: str = ""
) -> None:
    """Raise OutOfTerrainError for the first True of ``bad`` (n,)."""
    idx = np.flatnonzero(bad)
    i = int(idx[0])
    raise OutOfTerrainError(
        f"terrain: {_label(i, single)}: ({x[i]:.1f}, {y[i]:.1f}) m{where_else} {reason}"
        f" ({idx.size} of {x.size} points)"
    )


def _check_extent(extent: Iterable[float], where: str) -> Extent:
    """``extent`` as a finite ``(x_min, x_max, y_min, y_max)``, or ``ValueError`` naming ``where``.

    The field's type is not enforced at run time: a non-iterable, a wrong length or a value
    ``float`` refuses is reported too.
    """
    try:
        x0, x1, y0, y1 = (float(v) for v in extent)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: extent_m: expected (x_min, x_max, y_min, y_max), got {extent!r}") from None
    if not all(math.isfinite(v) for v in (x0, x1, y0, y1)) or x0 > x1 or y0 > y1:
        raise ValueError(f"{where}: extent_m: expected finite x_min <= x_max, y_min <= y_max, got {extent!r}")
    return (x0, x1, y0, y1)


def _in_rectangle(x: NDArray, y: NDArray, extent: Extent) -> NDArray[np.bool_]:
    x0, x1, y0, y1 = extent
    inside = x >= x0
    inside &= x <= x1
    inside &= y >= y0
    inside &= y <= y1
    return inside


def _readonly(a: NDArray) -> NDArray:
    """``a`` as a read-only C-contiguous array, copied if the caller could still write to it."""
    if a.flags.writeable or not a.flags.c_contiguous:
        a = np.array(a, order="C", copy=True)
    a.flags.writeable = False
    return a


def _regular_axis(values: ArrayLike, where: str, name: str) -> tuple[NDArray[np.float64], float, float]:
    """Validate a strictly increasing, evenly spaced axis -> ``(axis (k,), start, step)``.

    Spacing may deviate from the mean step by 1e-6 of a step (rounding in files);
    node ``k`` is then taken at ``start + k * step``.
    """
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{where}: {name}: expected a 1-D array, got shape {a.shape}")
    if a.size < 2:
        raise ValueError(f"{where}: {name}: expected at least 2 values, got {a.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where}: {name}[{i}]: must be finite, got {float(a[i])!r}")
    d = np.diff(a)
    if not (d > 0).all():
        i = int(np.flatnonzero(d <= 0)[0])
        raise ValueError(
            f"{where}: {name}: expected strictly increasing values, got {float(a[i])!r} then {float(a[i + 1])!r} at index {i}"
        )
    step = (a[-1] - a[0]) / (a.size - 1)
    dev = np.abs(d - step)
    i = int(np.argmax(dev))
    if dev[i] > 1e-6 * step:
        raise ValueError(
            f"{where}: {name}: expected evenly spaced values (step {step:.9g}), got step {d[i]:.9g} at index {i}"
        )
    return _readonly(a), float(a[0]), float(step)


def _interpolation(value: object, where: str) -> Interpolation:
    """``value`` as an :class:`Interpolation`, or ``ValueError`` naming ``where`` and the value."""
    if isinstance(value, str):
        try:
            return Interpolation(value)
        except ValueError:
            pass
    raise ValueError(f"{where}: method: expected 'bilinear' or 'triangles', got {value!r}")


def _grid_heights(heights: ArrayLike, shape: tuple[int, int], where: str) -> NDArray[np.float64]:
    """Validate ``(ny, nx)`` heights: finite or NaN (voids), not all voids."""
    h = np.asarray(heights, dtype=float)
    if h.shape != shape:
        raise ValueError(f"{where}: heights_m: expected shape (ny, nx) = {shape}, got {h.shape}")
    if np.isinf(h).any():
        j, i = (int(v) for v in np.argwhere(np.isinf(h))[0])
        raise ValueError(f"{where}: heights_m[{j}, {i}]: must be finite or NaN (void), got {float(h[j, i])!r}")
    if np.isnan(h).all():
        raise ValueError(f"{where}: heights_m: every sample is a void (NaN)")
    return _readonly(h)


def _interpolate_regular(
    h_flat: NDArray[np.float64],
    nx: int,
    ny: int,
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    method: Interpolation,
) -> NDArray[np.float64]:
    """Interpolate a regular grid at fractional node indices.

    ``h_flat`` is the C-order ravel of the ``(ny, nx)`` heights; ``u`` (n,) and
    ``v`` (n,) are fractional column and row indices (``u = (x - x0) / dx``),
    overwritten.  Points outside ``[0, nx - 1] x [0, ny - 1]`` are extrapolated
    from the nearest cell (the callers reject them).  A NaN corner of the cell
    (bilinear) or triangle (triangles) gives NaN.  Returns ``(n,)`` heights.
    """
    # Clamped with maximum/minimum in place: np.clip's Python wrapper costs more than the work on
    # the few points of a mission builder's leg (the same values).
    i = np.floor(u)
    np.maximum(i, 0, out=i)
    np.minimum(i, nx - 2, out=i)
    j = np.floor(v)
    np.maximum(j, 0, out=j)
    np.minimum(j, ny - 2, out=j)
    u -= i
    v -= j
    k = j.astype(np.intp)
    k *= nx
    k += i.astype(np.intp)
    del i, j
    h00 = h_flat.take(k)
    if method is Interpolation.BILINEAR:
        h10 = h_flat.take(k + 1)  # east neighbour
        h01 = h_flat.take(k + nx)  # north neighbour
        h11 = h_flat.take(k + (nx + 1))
        # h00 + u (h10 - h00) + v (h01 - h00) + u v (h11 - h01 - h10 + h00)
        h10 -= h00
        h11 -= h01
        h11 -= h10
        h11 *= v
        h11 += h10
        h11 *= u
        h01 -= h00
        h01 *= v
        h11 += h01
        h11 += h00
        return h11
    # Triangles (0,0)-(1,0)-(1,1) where u >= v and (0,0)-(0,1)-(1,1) where u < v:
    # with p = max(u, v), q = min(u, v) and B the middle vertex the barycentric
    # weights are (1 - p, p - q, q), so h = h00 + p (hB - h00) + q (h11 - hB).
    lower = u >= v
    kb = np.where(lower, k + 1, k + nx)
    hb = h_flat.take(kb)
    h11 = h_flat.take(k + (nx + 1))
    p = np.maximum(u, v)
    q = np.minimum(u, v, out=u)
    h11 -= hb
    h11 *= q
    hb -= h00
    hb *= p
    h11 += hb
    h11 += h00
    return h11


# --------------------------------------------------------------------------- analytic terrains


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FunctionTerrain:
    """An analytic relief ``h = func(x_m, y_m)`` (eq. (2)), heights in metres AMSL.

    ``func`` takes two ``(n,)`` arrays of metres and returns ``(n,)`` heights
    (a scalar broadcasts).  ``extent_m`` (metres) limits where it may be asked,
    None for everywhere.  A non-finite result raises OutOfTerrainError.
    """

    func: Callable[[NDArray[np.float64], NDArray[np.float64]], ArrayLike]
    extent_m: Extent | None = None
    name: str = "function"

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise ValueError(f"FunctionTerrain: func: must be callable, got {type(self.func).__name__}")
        if self.extent_m is not None:
            object.__setattr__(self, "extent_m", _check_extent(self.extent_m, "FunctionTerrain"))

    def _evaluate(self, x: NDArray, y: NDArray) -> NDArray[np.float64]:
        h = np.asarray(self.func(x, y), dtype=float)
        try:
            return np.array(np.broadcast_to(h, x.shape), dtype=float)
        except ValueError:
            raise ValueError(f"terrain: func: expected heights of shape {x.shape}, got {h.shape}") from None

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Heights (m AMSL), ``(n,)`` for ``xy_m`` (2, n) metres, 0-d for ``(2,)``."""
        x, y, single = _points(xy_m)
        if self.extent_m is not None:
            outside = ~_in_rectangle(x, y, self.extent_m)
            if outside.any():
                _raise_bad(x, y, outside, single, f"is outside the terrain data {_fmt_extent(self.extent_m)}")
        h = self._evaluate(x, y)
        bad = ~np.isfinite(h)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            _raise_bad(x, y, bad, single, f"has no height (the terrain function returned {float(h[i])!r})")
        return _shape_out(h, single)

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True inside ``extent_m`` where the function is finite, ``(n,)`` (0-d for ``(2,)``)."""
        x, y, single = _points(xy_m)
        inside = np.ones(x.shape, dtype=bool) if self.extent_m is None else _in_rectangle(x, y, self.extent_m)
        if inside.any():
            inside[inside] = np.isfinite(self._evaluate(x[inside], y[inside]))
        return _shape_out(inside, single)

    def describe(self) -> str:
        where = "everywhere" if self.extent_m is None else _fmt_extent(self.extent_m)
        return f"{self.name}: analytic terrain, {where}"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FlatTerrain:
    """A level terrain at ``elevation_m`` metres AMSL everywhere (``extent_m`` is None)."""

    elevation_m: float = 0.0
    name: str = "flat"

    def __post_init__(self) -> None:
        e = float(self.elevation_m)
        if not math.isfinite(e):
            raise ValueError(f"FlatTerrain: elevation_m: must be finite, got {self.elevation_m!r}")
        object.__setattr__(self, "elevation_m", e)

    @property
    def extent_m(self) -> None:
        return None

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """``elevation_m`` at every point, ``(n,)`` for ``xy_m`` (2, n), 0-d for ``(2,)``."""
        x, _, single = _points(xy_m)
        return _shape_out(np.full(x.shape, self.elevation_m), single)

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """All True, ``(n,)`` (0-d for ``(2,)``)."""
        x, _, single = _points(xy_m)
        return _shape_out(np.ones(x.shape, dtype=bool), single)

    def describe(self) -> str:
        return f"{self.name}: flat terrain at {self.elevation_m:.1f} m AMSL"


def seed_terrain(unit_m: float) -> FunctionTerrain:
    """The seed's model relief (section IV.B) ``h(x, y) = 1 / (1 + 0.5 x^2 + (y + 1)^2)``.

    The seed works in dimensionless frame units; one unit is ``unit_m`` metres,
    and heights scale with the same unit: ``h_m = unit_m * h(x_m / unit_m, y_m / unit_m)``,
    so the hill top is ``unit_m`` metres high at ``(0, -unit_m)``.  Unbounded extent.
    """
    u = float(unit_m)
    if not (math.isfinite(u) and u > 0):
        raise ValueError(f"seed_terrain: unit_m: must be finite and > 0, got {unit_m!r}")

    def h(x_m: NDArray[np.float64], y_m: NDArray[np.float64]) -> NDArray[np.float64]:
        x = x_m / u
        y = y_m / u + 1.0
        return u / (1.0 + 0.5 * x * x + y * y)

    return FunctionTerrain(func=h, name=f"seed relief 1/(1 + 0.5x^2 + (y+1)^2), unit {u:g} m")



def _inscribed(west_x: NDArray, east_x: NDArray, south_y: NDArray, north_y: NDArray, where: str, axes: str,
               frame: LocalFrame, margin_m: float = 1e-3) -> Extent:
    """The axis-aligned local rectangle inside a grid's footprint, from its four edges in local metres.

    Each argument is ``(k,)``: the local x of points along the west and east edges,
    the local y along the south and north edges.  Valid for footprints whose edges
    are close to the local axes (grids within a few degrees of north-up), shrunk by
    ``margin_m``.  Raises ValueError when the grid does not project or is too small.
    """
    edges = np.concatenate([west_x, east_x, south_y, north_y])
    if not np.isfinite(edges).all():
        raise ValueError(f"{where}: frame: the grid does not project into the local frame {frame!r}")
    x0, x1 = float(west_x.max()) + margin_m, float(east_x.min()) - margin_m
    y0, y1 = float(south_y.max()) + margin_m, float(north_y.min()) - margin_m
    if x0 >= x1 or y0 >= y1:
        raise ValueError(f"{where}: {axes}: the grid is too small to hold a local rectangle")
    return (x0, x1, y0, y1)


def _provenance(cells_read: int | None, vertical_reference: str) -> str:
    """The describe() tail of a grid read from a file: cells read and the heights' datum."""
    tail = "" if cells_read is None else f", {cells_read} cells read"
    return tail + (f", heights: {vertical_reference}" if vertical_reference else "")


def planning_window_m(
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
    max_length_m: float,
    area_m: Extent | None = None,
    margin_m: float = 0.0,
) -> Extent:
    """The local rectangle a route can reach, widened by ``margin_m`` metres: the terrain a plan needs.

    Every path from start A to goal B of length at most ``max_length_m`` (metres,
    >= |AB|, finite) lies in the ellipse ``|PA| + |PB| <= L``; its bounding box,
    intersected with ``area_m`` (metres) when given, is returned as
    ``(x_min, x_max, y_min, y_max)`` with ``margin_m`` added on every side.
    """
    a = np.asarray(start_xy_m, dtype=float)
    b = np.asarray(goal_xy_m, dtype=float)
    d = float(np.hypot(*(b - a)))
    length = float(max_length_m)
    if not (math.isfinite(length) and length >= d and d > 0.0):
        raise ValueError(f"planning_window_m: max_length_m: expected finite >= |AB| = {d!r}, got {max_length_m!r}")
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise ValueError(f"planning_window_m: margin_m: must be finite and >= 0, got {margin_m!r}")
    c = 0.5 * (a + b)
    semi_major = 0.5 * length
    semi_minor = math.sqrt(max(semi_major**2 - (0.5 * d) ** 2, 0.0))
    cos, sin = (b - a) / d
    ex = math.hypot(semi_major * cos, semi_minor * sin)
    ey = math.hypot(semi_major * sin, semi_minor * cos)
    box = (float(c[0] - ex), float(c[0] + ex), float(c[1] - ey), float(c[1] + ey))
    if area_m is not None:
        box = (max(box[0], area_m[0]), min(box[1], area_m[1]), max(box[2], area_m[2]), min(box[3], area_m[3]))
    return (box[0] - margin_m, box[1] + margin_m, box[2] - margin_m, box[3] + margin_m)


# --------------------------------------------------------------------------- grids


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GridTerrain:
    """Heights on a regular grid of the local frame.

    ``x_m`` (nx,) and ``y_m`` (ny,) are strictly increasing, evenly spaced node
    coordinates in metres (at least 2 each); ``heights_m`` (ny, nx) metres AMSL
    with ``heights_m[j, i]`` at ``(x_m[i], y_m[j])`` (row 0 southernmost) and
    NaN for voids.  ``method`` is ``"bilinear"`` or ``"triangles"`` (the seed's
    triangles on the rectangular mesh, see the module docstring).  ``extent_m``
    is the node rectangle.  ``vertical_reference`` and ``cells_read`` describe
    a grid read from a file (module docstring).  Arrays are stored read-only;
    misuse raises ValueError.
    """

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    method: Interpolation = Interpolation.BILINEAR
    name: str = "grid"
    vertical_reference: str = ""
    cells_read: int | None = None
    _x0: float = field(init=False, repr=False)
    _dx: float = field(init=False, repr=False)
    _y0: float = field(init=False, repr=False)
    _dy: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = "GridTerrain"
        x, x0, dx = _regular_axis(self.x_m, where, "x_m")
        y, y0, dy = _regular_axis(self.y_m, where, "y_m")
        h = _grid_heights(self.heights_m, (y.size, x.size), where)
        method = _interpolation(self.method, where)
        for name, value in (("x_m", x), ("y_m", y), ("heights_m", h), ("method", method)):
            object.__setattr__(self, name, value)
        for name, number in (("_x0", x0), ("_dx", dx), ("_y0", y0), ("_dy", dy)):
            object.__setattr__(self, name, number)

    @property
    def extent_m(self) -> Extent:
        """``(x_m[0], x_m[-1], y_m[0], y_m[-1])`` metres."""
        return (float(self.x_m[0]), float(self.x_m[-1]), float(self.y_m[0]), float(self.y_m[-1]))

    def _evaluate(self, x: NDArray, y: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        inside = _in_rectangle(x, y, self.extent_m)
        u = x - self._x0
        u /= self._dx
        v = y - self._y0
        v /= self._dy
        h = _interpolate_regular(self.heights_m.reshape(-1), self.x_m.size, self.y_m.size, u, v, self.method)
        return h, inside

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Interpolated heights (m AMSL), ``(n,)`` for ``xy_m`` (2, n) metres, 0-d for ``(2,)``.

        Raises OutOfTerrainError outside ``extent_m`` or next to a void.
        """
        x, y, single = _points(xy_m)
        h, inside = self._evaluate(x, y)
        if not inside.all():
            _raise_bad(x, y, ~inside, single, f"is outside the terrain data {_fmt_extent(self.extent_m)}")
        void = np.isnan(h)
        if void.any():
            _raise_bad(x, y, void, single, "touches a void (no-data) sample of the terrain data")
        return _shape_out(h, single)

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True inside ``extent_m`` and away from voids, ``(n,)`` (0-d for ``(2,)``)."""
        x, y, single = _points(xy_m)
        h, inside = self._evaluate(x, y)
        inside &= ~np.isnan(h)
        return _shape_out(inside, single)

    def describe(self) -> str:
        ny, nx = self.heights_m.shape
        return (
            f"{self.name}: {nx} x {ny} grid, step {self._dx:g} x {self._dy:g} m, {self.method.value},"
            f" {_fmt_extent(self.extent_m)}{_provenance(self.cells_read, self.vertical_reference)}"
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class GeographicGridTerrain:
    """Heights on a grid regular in WGS84 latitude and longitude (SRTM, geographic ESRI grids).

    ``lat_deg`` (ny,) and ``lon_deg`` (nx,) are strictly increasing, evenly
    spaced node coordinates in degrees; ``heights_m`` (ny, nx) metres AMSL with
    ``heights_m[j, i]`` at ``(lat_deg[j], lon_deg[i])`` (row 0 southernmost) and
    NaN for voids.  Queries in the local frame ``frame`` are unprojected with
    one vectorised :meth:`LocalFrame.enu_to_geodetic` call, then interpolated in
    (lon, lat) index space with ``method`` (``"bilinear"`` or ``"triangles"``).
    A point has data when its latitude and longitude lie within the grid.

    ``extent_m`` is an axis-aligned local rectangle inside the grid's projected
    footprint, found from the projection of a densely sampled boundary and
    shrunk by 1 mm (so conservative by about that much); points of the
    footprint outside it still have data.  Grids straddling the antimeridian
    are not supported.  ``vertical_reference`` and ``cells_read`` describe a
    grid read from a file (module docstring).
    """

    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    frame: LocalFrame
    method: Interpolation = Interpolation.BILINEAR
    name: str = "geographic grid"
    vertical_reference: str = ""
    cells_read: int | None = None
    _lat0: float = field(init=False, repr=False)
    _dlat: float = field(init=False, repr=False)
    _lon0: float = field(init=False, repr=False)
    _dlon: float = field(init=False, repr=False)
    _extent_m: Extent = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = "GeographicGridTerrain"
        lat, lat0, dlat = _regular_axis(self.lat_deg, where, "lat_deg")
        lon, lon0, dlon = _regular_axis(self.lon_deg, where, "lon_deg")
        if lat[0] < -90.0 or lat[-1] > 90.0:
            raise ValueError(f"{where}: lat_deg: must be within [-90, 90], got [{float(lat[0])!r}, {float(lat[-1])!r}]")
        if lon[0] < -180.0 or lon[-1] > 180.0:
            raise ValueError(f"{where}: lon_deg: must be within [-180, 180], got [{float(lon[0])!r}, {float(lon[-1])!r}]")
        h = _grid_heights(self.heights_m, (lat.size, lon.size), where)
        method = _interpolation(self.method, where)
        if not isinstance(self.frame, LocalFrame):
            raise ValueError(f"{where}: frame: expected a LocalFrame, got {type(self.frame).__name__}")
        for name, value in (("lat_deg", lat), ("lon_deg", lon), ("heights_m", h), ("method", method)):
            object.__setattr__(self, name, value)
        for name, number in (("_lat0", lat0), ("_dlat", dlat), ("_lon0", lon0), ("_dlon", dlon)):
            object.__setattr__(self, name, number)
        object.__setattr__(self, "_extent_m", self._inscribed_rectangle())

    def _inscribed_rectangle(self, samples: int = 4097) -> Extent:
        """The local rectangle bounded by the innermost projected points of each grid edge."""
        lat = np.linspace(self.lat_deg[0], self.lat_deg[-1], samples)
        lon = np.linspace(self.lon_deg[0], self.lon_deg[-1], samples)
        west_x, _ = self.frame.geodetic_to_enu(lat, np.full(samples, lon[0]))
        east_x, _ = self.frame.geodetic_to_enu(lat, np.full(samples, lon[-1]))
        _, south_y = self.frame.geodetic_to_enu(np.full(samples, lat[0]), lon)
        _, north_y = self.frame.geodetic_to_enu(np.full(samples, lat[-1]), lon)
        return _inscribed(west_x, east_x, south_y, north_y, "GeographicGridTerrain", "lat_deg, lon_deg", self.frame)

    @property
    def extent_m(self) -> Extent:
        """``(x_min, x_max, y_min, y_max)`` metres, a rectangle inside the projected grid."""
        return self._extent_m

    def _fmt_geo_extent(self) -> str:
        return (
            f"lat in [{self.lat_deg[0]:.6f}, {self.lat_deg[-1]:.6f}],"
            f" lon in [{self.lon_deg[0]:.6f}, {self.lon_deg[-1]:.6f}] deg"
        )

    def _evaluate(self, lat: NDArray, lon: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        inside = lat >= self.lat_deg[0]
        inside &= lat <= self.lat_deg[-1]
        inside &= lon >= self.lon_deg[0]
        inside &= lon <= self.lon_deg[-1]
        u = lon - self._lon0
        u /= self._dlon
        v = lat - self._lat0
        v /= self._dlat
        h = _interpolate_regular(self.heights_m.reshape(-1), self.lon_deg.size, self.lat_deg.size, u, v, self.method)
        return h, inside

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Interpolated heights (m AMSL), ``(n,)`` for ``xy_m`` (2, n) local metres, 0-d for ``(2,)``.

        Raises OutOfTerrainError where the latitude/longitude is outside the grid or next to a void.
        """
        x, y, single = _points(xy_m)
        lat, lon = self.frame.enu_to_geodetic(x, y)
        h, inside = self._evaluate(lat, lon)
        if not inside.all():
            self._raise_bad(x, y, lat, lon, ~inside, single, f"is outside the terrain data {self._fmt_geo_extent()}")
        void = np.isnan(h)
        if void.any():
            self._raise_bad(x, y, lat, lon, void, single, "touches a void (no-data) sample of the terrain data")
        return _shape_out(h, single)

    @staticmethod
    def _raise_bad(x: NDArray, y: NDArray, lat: NDArray, lon: NDArray, bad: NDArray[np.bool_], single: bool,
                   reason: str) -> None:
        i = int(np.flatnonzero(bad)[0])
        _raise_bad(x, y, bad, single, reason, where_else=f" = ({lat[i]:.6f}, {lon[i]:.6f}) deg")

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True where the point's lat/lon is inside the grid and away from voids, ``(n,)`` (0-d for ``(2,)``)."""
        x, y, single = _points(xy_m)
        lat, lon = self.frame.enu_to_geodetic(x, y)
        h, inside = self._evaluate(lat, lon)
        inside &= ~np.isnan(h)
        return _shape_out(inside, single)

    def height_at_geodetic(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> NDArray[np.float64]:
        """Interpolated heights (m AMSL) at WGS84 ``lat_deg``, ``lon_deg`` (degrees, equal shapes), same shape.

        Raises OutOfTerrainError outside the grid or next to a void, ValueError for mismatched or non-finite input.
        """
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        if lat.shape != lon.shape:
            raise ValueError(f"terrain: lat_deg and lon_deg: shapes differ, {lat.shape} vs {lon.shape}")
        shape = lat.shape
        lat, lon = lat.reshape(-1), lon.reshape(-1)
        finite = np.isfinite(lat) & np.isfinite(lon)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            raise ValueError(f"terrain: (lat_deg, lon_deg)[{i}]: must be finite, got ({float(lat[i])!r}, {float(lon[i])!r})")
        h, inside = self._evaluate(lat, lon)
        for bad, reason in ((~inside, f"is outside the terrain data {self._fmt_geo_extent()}"),
                            (np.isnan(h), "touches a void (no-data) sample of the terrain data")):
            if bad.any():
                idx = np.flatnonzero(bad)
                i = int(idx[0])
                raise OutOfTerrainError(
                    f"terrain: (lat_deg, lon_deg)[{i}]: ({lat[i]:.6f}, {lon[i]:.6f}) deg {reason}"
                    f" ({idx.size} of {lat.size} points)"
                )
        return h.reshape(shape)

    def describe(self) -> str:
        ny, nx = self.heights_m.shape
        return (
            f"{self.name}: {nx} x {ny} geographic grid, step {self._dlon * 3600:g}\" x {self._dlat * 3600:g}\","
            f" {self.method.value}, {self._fmt_geo_extent()}, local {_fmt_extent(self.extent_m)}"
            f"{_provenance(self.cells_read, self.vertical_reference)}"
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ProjectedGridTerrain:
    """Heights on a grid regular in the coordinates of any CRS (UTM, national grids, other datums).

    ``x_src`` (nx,) and ``y_src`` (ny,) are strictly increasing, evenly spaced node
    coordinates in the units of ``crs`` (a 2D :class:`pyproj.CRS`: eastings and
    northings in metres, or longitude and latitude in degrees of another datum);
    ``heights_m`` (ny, nx) metres AMSL, ``heights_m[j, i]`` at ``(x_src[i], y_src[j])``
    (row 0 southernmost), NaN for voids.  A query in the local frame ``frame`` is
    unprojected to WGS84 (:meth:`LocalFrame.enu_to_geodetic`), carried into ``crs``
    by one vectorised pyproj transform (axis order x, y), and interpolated there on
    the file's own grid with ``method``: the heights are never resampled.  A point
    has data when its ``crs`` coordinates lie within the grid.

    ``extent_m`` is an axis-aligned local rectangle inside the grid's footprint,
    found as for :class:`GeographicGridTerrain` (the footprint's edges are within
    a few degrees of the local axes: grid convergence); ``transform_accuracy_m``
    is pyproj's stated accuracy of the datum transformation (None when exact or unknown).
    """

    x_src: NDArray[np.float64]
    y_src: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    crs: CRS
    frame: LocalFrame
    method: Interpolation = Interpolation.BILINEAR
    name: str = "projected grid"
    vertical_reference: str = ""
    cells_read: int | None = None
    _x0: float = field(init=False, repr=False)
    _dx: float = field(init=False, repr=False)
    _y0: float = field(init=False, repr=False)
    _dy: float = field(init=False, repr=False)
    _to_src: Transformer = field(init=False, repr=False)
    _extent_m: Extent = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = "ProjectedGridTerrain"
        x, x0, dx = _regular_axis(self.x_src, where, "x_src")
        y, y0, dy = _regular_axis(self.y_src, where, "y_src")
        h = _grid_heights(self.heights_m, (y.size, x.size), where)
        method = _interpolation(self.method, where)
        if not isinstance(self.frame, LocalFrame):
            raise ValueError(f"{where}: frame: expected a LocalFrame, got {type(self.frame).__name__}")
        try:
            crs = CRS.from_user_input(self.crs)
        except CRSError as exc:
            raise ValueError(f"{where}: crs: not a CRS pyproj knows: {exc}") from None
        if len(crs.axis_info) != 2:
            raise ValueError(f"{where}: crs: expected a 2D horizontal CRS, got {crs.name!r} with {len(crs.axis_info)} axes")
        for name, value in (("x_src", x), ("y_src", y), ("heights_m", h), ("method", method), ("crs", crs)):
            object.__setattr__(self, name, value)
        for name, number in (("_x0", x0), ("_dx", dx), ("_y0", y0), ("_dy", dy)):
            object.__setattr__(self, name, number)
        object.__setattr__(self, "_to_src", Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True))
        object.__setattr__(self, "_extent_m", self._inscribed_rectangle())

    def _inscribed_rectangle(self, samples: int = 4097) -> Extent:
        xs = np.linspace(self.x_src[0], self.x_src[-1], samples)
        ys = np.linspace(self.y_src[0], self.y_src[-1], samples)
        local = []
        for ex, ey in ((np.full(samples, xs[0]), ys), (np.full(samples, xs[-1]), ys),
                       (xs, np.full(samples, ys[0])), (xs, np.full(samples, ys[-1]))):
            lon, lat = self._to_src.transform(ex, ey, direction="INVERSE")
            local.append(self.frame.geodetic_to_enu(np.asarray(lat), np.asarray(lon)))
        (west_x, _), (east_x, _), (_, south_y), (_, north_y) = local
        return _inscribed(west_x, east_x, south_y, north_y, "ProjectedGridTerrain", "x_src, y_src", self.frame)

    @property
    def extent_m(self) -> Extent:
        """``(x_min, x_max, y_min, y_max)`` metres, a rectangle inside the grid's footprint."""
        return self._extent_m

    @property
    def transform_accuracy_m(self) -> float | None:
        """pyproj's accuracy of the WGS84 -> ``crs`` transformation, metres (None: exact or unknown)."""
        acc = float(self._to_src.accuracy)
        return acc if acc > 0.0 else None

    def to_source(self, xy_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Local ``xy_m`` (2, n) metres -> ``(x_src (n,), y_src (n,))`` in the units of ``crs``."""
        x, y, _ = _points(xy_m)
        lat, lon = self.frame.enu_to_geodetic(x, y)
        u, v = self._to_src.transform(lon, lat)
        return np.asarray(u, dtype=float), np.asarray(v, dtype=float)

    def _fmt_src_extent(self) -> str:
        return (f"x in [{self.x_src[0]:.3f}, {self.x_src[-1]:.3f}], y in [{self.y_src[0]:.3f}, {self.y_src[-1]:.3f}]"
                f" of {self.crs.name}")

    def _evaluate(self, u: NDArray, v: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        inside = u >= self.x_src[0]
        inside &= u <= self.x_src[-1]
        inside &= v >= self.y_src[0]
        inside &= v <= self.y_src[-1]
        inside &= np.isfinite(u) & np.isfinite(v)
        fu = np.where(np.isfinite(u), u, self._x0) - self._x0
        fu /= self._dx
        fv = np.where(np.isfinite(v), v, self._y0) - self._y0
        fv /= self._dy
        h = _interpolate_regular(self.heights_m.reshape(-1), self.x_src.size, self.y_src.size, fu, fv, self.method)
        return h, inside

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Heights (m AMSL) interpolated on the source grid, ``(n,)`` for ``xy_m`` (2, n) local metres, 0-d for ``(2,)``.

        Raises OutOfTerrainError where the point's ``crs`` coordinates are outside the grid or next to a void.
        """
        x, y, single = _points(xy_m)
        u, v = self.to_source(np.vstack((x, y)))
        h, inside = self._evaluate(u, v)
        # The messages are formatted only for a point that needs one.
        for bad, reason in ((~inside, None), (np.isnan(h), "touches a void (no-data) sample of the terrain data")):
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                why = reason or f"is outside the terrain data {self._fmt_src_extent()}"
                _raise_bad(x, y, bad, single, why, where_else=f" = ({u[i]:.3f}, {v[i]:.3f})")
        return _shape_out(h, single)

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True where the point lies inside the grid in ``crs`` and away from voids, ``(n,)`` (0-d for ``(2,)``)."""
        x, y, single = _points(xy_m)
        u, v = self.to_source(np.vstack((x, y)))
        h, inside = self._evaluate(u, v)
        inside &= ~np.isnan(h)
        return _shape_out(inside, single)

    def describe(self) -> str:
        ny, nx = self.heights_m.shape
        return (
            f"{self.name}: {nx} x {ny} grid in {self.crs.name}, step {self._dx:g} x {self._dy:g},"
            f" {self.method.value}, {self._fmt_src_extent()}, local {_fmt_extent(self.extent_m)}"
            f"{_provenance(self.cells_read, self.vertical_reference)}"
        )


# --------------------------------------------------------------------------- scattered points


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class DelaunayTerrain:
    """Heights at scattered points, interpolated on their Delaunay triangulation (section IV.A).

    ``xy_m`` (2, n) local metres, ``heights_m`` (n,) metres AMSL, finite, at
    least 3 points not all collinear (duplicate points are ignored by Qhull).
    The triangulation is built once.  A query point ``p`` in triangle ABC gets
    barycentric weights from ``p = a1 A + a2 B + a3 C``, ``a1 + a2 + a3 = 1``
    (through the triangulation's affine ``transform``) and the height
    ``h = a1 h_A + a2 h_B + a3 h_C``.

    ``contains`` is True inside the convex hull (boundary included).
    ``extent_m`` is the points' bounding box, which is larger than the hull:
    points of the box outside the hull still raise OutOfTerrainError.
    """

    xy_m: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    name: str = "scattered points"
    _tri: Delaunay = field(init=False, repr=False)
    _vertex_h: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = "DelaunayTerrain"
        xy = np.asarray(self.xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[0] != 2:
            raise ValueError(f"{where}: xy_m: expected shape (2, n), got {xy.shape}")
        n = xy.shape[1]
        h = np.asarray(self.heights_m, dtype=float)
        if h.shape != (n,):
            raise ValueError(f"{where}: heights_m: expected shape ({n},), got {h.shape}")
        if n < 3:
            raise ValueError(f"{where}: xy_m: expected at least 3 points, got {n}")
        bad = ~np.isfinite(xy).all(axis=0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: xy_m[:, {i}]: must be finite, got ({float(xy[0, i])!r}, {float(xy[1, i])!r})")
        bad = ~np.isfinite(h)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: heights_m[{i}]: must be finite, got {float(h[i])!r}")
        from scipy.spatial import Delaunay, QhullError  # ~0.03 s of import, for scattered terrain only

        try:
            tri = Delaunay(xy.T)
        except QhullError:
            raise ValueError(f"{where}: xy_m: the {n} points are collinear (no triangle)") from None
        object.__setattr__(self, "xy_m", _readonly(xy))
        object.__setattr__(self, "heights_m", _readonly(h))
        object.__setattr__(self, "_tri", tri)
        vh = h[tri.simplices]
        vh.flags.writeable = False
        object.__setattr__(self, "_vertex_h", vh)

    @property
    def extent_m(self) -> Extent:
        """The points' bounding box ``(x_min, x_max, y_min, y_max)`` metres (larger than the hull)."""
        lo = self.xy_m.min(axis=1)
        hi = self.xy_m.max(axis=1)
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    @property
    def triangulation(self) -> Delaunay:
        """The scipy Delaunay triangulation of ``xy_m.T`` (do not modify)."""
        return self._tri

    def _simplex(self, x: NDArray, y: NDArray) -> NDArray[np.intp]:
        return self._tri.find_simplex(np.column_stack((x, y)))

    def height_m(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Barycentric heights (m AMSL), ``(n,)`` for ``xy_m`` (2, n) metres, 0-d for ``(2,)``.

        Raises OutOfTerrainError outside the convex hull.
        """
        x, y, single = _points(xy_m)
        s = self._simplex(x, y)
        outside = s < 0
        if outside.any():
            _raise_bad(
                x, y, outside, single,
                f"is outside the convex hull of the terrain data points (bounding box {_fmt_extent(self.extent_m)})",
            )
        t = self._tri.transform
        dx = x - t[s, 2, 0]
        dy = y - t[s, 2, 1]
        a1 = t[s, 0, 0] * dx
        a1 += t[s, 0, 1] * dy
        a2 = t[s, 1, 0] * dx
        a2 += t[s, 1, 1] * dy
        del dx, dy
        vh = self._vertex_h
        h3 = vh[s, 2]
        # a1 h1 + a2 h2 + (1 - a1 - a2) h3 = h3 + a1 (h1 - h3) + a2 (h2 - h3)
        h = vh[s, 0] - h3
        h *= a1
        a2 *= vh[s, 1] - h3
        h += a2
        h += h3
        return _shape_out(h, single)

    def contains(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """True inside the convex hull of the points (boundary included), ``(n,)`` (0-d for ``(2,)``)."""
        x, y, single = _points(xy_m)
        return _shape_out(self._simplex(x, y) >= 0, single)

    def describe(self) -> str:
        return (
            f"{self.name}: Delaunay triangulation of {self.xy_m.shape[1]} points"
            f" ({self._tri.nsimplex} triangles), {_fmt_extent(self.extent_m)}"
        )
