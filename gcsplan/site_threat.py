"""Threat sites with line of sight: a range law masked by the terrain's shadows (issue 15).

A site (a radar, an observer, an air-defence post) at ``(x_m, y_m)`` has a sensor
``sensor_height_m`` above the terrain and sees a vehicle flying ``target_height_m`` above the
terrain (the height the 3D stage flies where it can, the scenario's clearance) only where the
line of sight clears the terrain.  Its hazard rate (per second) is

    ``f(x, y) = law(x - x_m, y - y_m) * v(x, y)``

with ``law`` a range law (any radial model of :mod:`gcsplan.threats`, centred on the site, or
the radar-like :class:`RadarLaw` ``a / (1 + (r / r0)^4)``) and ``v`` the softened viewshed.
Built once, on a regular height grid:

1. the boolean viewshed at ``target_height_m`` (:func:`gcsplan.viewshed.viewshed`, earth
   curvature with ``earth_radius_m``), cut to the cells closer than ``max_range_m`` minus the
   reach of the two smoothings below, so that ``f`` is exactly 0 beyond ``max_range_m``;
2. softened by a Gaussian of standard deviation ``softening_m`` (default two grid steps)
   into a 0..1 field (:func:`gcsplan.viewshed.soft_visibility`);
3. multiplied by the law at the grid nodes, and
4. represented by the uniform bicubic B-spline whose coefficients are these node values
   (the Schoenberg quasi-interpolant, not the interpolating spline): a cubic B-spline is C2,
   so ``f``, its gradient and Hessian are continuous everywhere; with non-negative
   coefficients and basis functions summing to 1 it never undershoots 0 nor overshoots the
   largest node value (an interpolating spline rings at the shadow edges), it is exactly 0
   where the 4 x 4 nodes around a point are 0, and building it needs no linear solve.  It
   smooths the node values by the kernel ``[1, 4, 1] / 6`` per axis (a further blur of
   standard deviation ``step / sqrt(3)``), which is why the law's core should span several
   grid steps (a peak of radius ``r`` is lowered by about ``step^2 / (3 r^2)`` of itself).

The field is zero outside the grid (beyond two grid steps from its edge).

:meth:`SiteThreat.visibility_at` judges visibility at an altitude actually flown (a straight
line of sight from the sensor to each 3D point against the bilinear terrain), and
:meth:`SiteThreat.rate_at` is the law there times that visibility, unsoftened: what the 3D
risk of a trajectory should integrate.

Lengths are metres, heights metres AMSL, rates per second; points ``(2, n)``, values ``(n,)``,
gradients ``(2, n)``, Hessians ``(2, 2, n)``, as in :class:`gcsplan.threats.ThreatField`.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass, field, fields
from typing import ClassVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcsplan.threats import (
    GaussianThreat,
    ModifiedRationalThreat,
    RationalSmoothThreat,
    RationalThreat,
    ThreatField,
    ThreatModel,
)
from gcsplan.viewshed import (
    STANDARD_EFFECTIVE_EARTH_RADIUS_M,
    bilinear,
    check_grid,
    sight_thresholds,
    soft_visibility,
    softening_radius_m,
    viewshed,
    visible_heights,
)

__all__ = [
    "RadarLaw",
    "RangeLaw",
    "SiteThreat",
    "BicubicField",
    "combine_splines",
    "range_law_value",
    "polyline_pieces",
    "visible_time_s",
    "risk_3d_along",
    "height_flown_m",
]


def _number(name: str, value: float, *, minimum: float | None = 0.0, strict: bool = True,
            allow_inf: bool = False) -> float:
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    if minimum is not None and not (v > minimum if strict else v >= minimum):
        raise ValueError(f"{name}: must be {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return v


@dataclass(frozen=True, slots=True, kw_only=True)
class RadarLaw:
    """The radar-like range law ``a / (1 + (r / r0_m)^4)`` per second, ``r`` metres from the site.

    ``a`` (> 0, per second) is the rate at the site and ``r0_m`` (> 0) the range at which it is
    halved; beyond ``r0_m`` it falls as ``a r0^4 / r^4``, the radar equation's 1/r^4 of the
    echo's power, regularised at the site as ``rational_smooth`` regularises 1/r^n.
    """

    a: float
    r0_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _number("a", self.a))
        object.__setattr__(self, "r0_m", _number("r0_m", self.r0_m))

    def scaled(self, factor: float) -> RadarLaw:
        """The same law with lengths multiplied by ``factor``."""
        return RadarLaw(a=self.a, r0_m=self.r0_m * _number("factor", factor))


RangeLaw = GaussianThreat | RationalThreat | ModifiedRationalThreat | RationalSmoothThreat | RadarLaw


def range_law_value(law: RangeLaw, x_m: float, y_m: float, px: NDArray[np.float64],
                    py: NDArray[np.float64]) -> NDArray[np.float64]:
    """The law's rate (per second) at points ``px``, ``py`` (equal shapes, metres) of a site at ``(x_m, y_m)``.

    A :mod:`gcsplan.threats` law is evaluated by :class:`~gcsplan.threats.ThreatField` itself
    (its centre is the site's), so the formulas are the threat models' own.
    """
    if isinstance(law, RadarLaw):
        q = np.hypot(px - x_m, py - y_m) / law.r0_m
        q *= q
        q *= q
        return law.a / (1.0 + q)
    flat = np.stack([np.ravel(px), np.ravel(py)])
    return ThreatField((law,)).value(flat).reshape(np.shape(px))


# Points per chunk of a spline evaluation: 16 gathered coefficients each, about 2 MiB.
_CHUNK_POINTS = 1 << 14
# Zero coefficients around the grid, so that every point's 4 x 4 neighbourhood exists.
_PAD = 3
# Point sets whose sight thresholds a site keeps (SiteThreat.sight_thresholds_m): the 3D stage judges a
# path at several speeds and raised clearances (the same stations), and the re-planned path's too.
# Measured on a 48 km route with three 15 km sites: 51 line-of-sight calls of 3 point sets per site.
_SIGHT_CACHE = 8
# ... of at most this many points each (2 MiB of thresholds): larger sets (a map's) are not kept.
_SIGHT_CACHE_POINTS = 1 << 17


# The uniform cubic B-spline's four weights and their first and second derivatives as
# polynomials in t in [0, 1): rows k = 0..3 (nodes i-1 .. i+2), columns the powers 1, t, t^2, t^3.
_BSPLINE = np.array([
    [[1, -3, 3, -1], [4, 0, -6, 3], [1, 3, 3, -3], [0, 0, 0, 1]],
    [[-3, 6, -3, 0], [0, -12, 9, 0], [3, 6, -9, 0], [0, 0, 3, 0]],
    [[6, -6, 0, 0], [-12, 18, 0, 0], [6, -18, 0, 0], [0, 6, 0, 0]],
], dtype=float) / 6.0
_BSPLINE.setflags(write=False)


@functools.lru_cache(maxsize=8)
def _offsets(nx: int) -> NDArray[np.intp]:
    """The flat offsets ``(16, 1)`` of a point's 4 x 4 coefficients in a row-major lattice ``nx`` wide (read-only)."""
    out = (np.arange(4)[:, None] * nx + np.arange(4)[None, :]).reshape(16, 1)
    out.setflags(write=False)
    return out


def _read_only(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True, eq=False)
class BicubicField:
    """A uniform bicubic B-spline ``f(x, y) = sum_ij c_ij B((x - x_i) / dx) B((y - y_j) / dy)``, zero off its support.

    ``coef`` ``(ny + 6, nx + 6)``: the coefficients of nodes ``x_i = x0_m + i dx_m``,
    ``y_j = y0_m + j dy_m`` (``i`` in 0 .. nx - 1, ``j`` in 0 .. ny - 1) with three rows and
    columns of zeros around them, read-only; ``B`` the centred cubic B-spline (support
    ``[-2, 2]``), so ``f`` is C2 and zero beyond two steps from the nodes.  Metres; ``f`` in
    whatever unit the coefficients have (per second for a threat).
    """

    coef: NDArray[np.float64]
    x0_m: float
    y0_m: float
    dx_m: float
    dy_m: float

    def __post_init__(self) -> None:
        c = np.asarray(self.coef, dtype=float)
        if c.ndim != 2 or min(c.shape) < 2 * _PAD + 1:
            raise ValueError(f"coef: expected a 2-D array of at least {2 * _PAD + 1} x {2 * _PAD + 1}, got shape {c.shape}")
        if c is self.coef and c.flags.writeable:
            c = c.copy()
        c.setflags(write=False)
        object.__setattr__(self, "coef", c)
        for name in ("x0_m", "y0_m"):
            object.__setattr__(self, name, _number(name, getattr(self, name), minimum=None))
        for name in ("dx_m", "dy_m"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))

    def evaluate(
        self, xy_m: NDArray[np.float64], order: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """``(f (n,), grad (2, n) or None, Hessian (2, 2, n) or None)`` at ``xy_m`` ``(2, n)`` up to ``order``."""
        n = xy_m.shape[1]
        ny, nx = self.coef.shape
        u = (xy_m[0] - self.x0_m) / self.dx_m + _PAD
        v = (xy_m[1] - self.y0_m) / self.dy_m + _PAD
        # Outside [1, n - 2) every coefficient a point touches is padding (and NaN is outside).
        ok = (u >= 1.0) & (u < nx - 2.0) & (v >= 1.0) & (v < ny - 2.0)
        if 0 < n <= _CHUNK_POINTS and ok.all():
            # Every point inside, one chunk (the planner's calls along a path): no gather, no scatter.
            return self._pieces(u, v, order)
        f = np.zeros(n)
        grad = np.zeros((2, n)) if order >= 1 else None
        hess = np.zeros((2, 2, n)) if order >= 2 else None
        inside = np.flatnonzero(ok)
        for lo in range(0, inside.size, _CHUNK_POINTS):
            idx = inside[lo : lo + _CHUNK_POINTS]
            fc, gc, hc = self._pieces(u[idx], v[idx], order)
            f[idx] = fc
            if grad is not None and gc is not None:
                grad[:, idx] = gc
            if hess is not None and hc is not None:
                hess[:, :, idx] = hc
        return f, grad, hess

    def _pieces(
        self, uu: NDArray[np.float64], vv: NDArray[np.float64], order: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """:meth:`evaluate` at points ``(uu, vv)`` ``(m,)`` in padded node units, each inside ``[1, n - 2)``."""
        m = uu.size
        nx = self.coef.shape[1]
        i = uu.astype(np.intp)
        j = vv.astype(np.intp)
        base = (j - 1) * nx + (i - 1)
        c = self.coef.reshape(-1)[base + _offsets(nx)].reshape(4, 4, m)  # (row a in y, column b in x, m)
        powers = np.empty((8, m))
        tu, tv = powers[1], powers[5]
        np.subtract(uu, i, out=tu)
        np.subtract(vv, j, out=tv)
        powers[0] = 1.0
        powers[4] = 1.0
        np.multiply(tu, tu, out=powers[2])
        np.multiply(powers[2], tu, out=powers[3])
        np.multiply(tv, tv, out=powers[6])
        np.multiply(powers[6], tv, out=powers[7])
        poly = _BSPLINE[: order + 1].reshape(-1, 4)
        w = np.matmul(poly, powers.reshape(2, 4, -1)).reshape(2, order + 1, 4, -1)  # (axis, derivative, node, m)
        # einsum: no (order + 1, 4, 4, m) temporaries (25-30 % less time per call; the same sums, bit-identical
        # on bench_viewshed's plans).
        rows = np.einsum("dbm,abm->dam", w[0], c)  # (d/dx order, a, m)
        # out[e, d]: the e-th derivative in y of the d-th in x, per step^(e + d).
        out = np.einsum("eam,dam->edm", w[1], rows)
        f = out[0, 0]
        if order < 1:
            return f, None, None
        grad = np.empty((2, m))
        np.divide(out[0, 1], self.dx_m, out=grad[0])
        np.divide(out[1, 0], self.dy_m, out=grad[1])
        if order < 2:
            return f, grad, None
        hess = np.empty((2, 2, m))
        np.divide(out[0, 2], self.dx_m * self.dx_m, out=hess[0, 0])
        np.divide(out[1, 1], self.dx_m * self.dy_m, out=hess[0, 1])
        hess[1, 0] = hess[0, 1]
        np.divide(out[2, 0], self.dy_m * self.dy_m, out=hess[1, 1])
        return f, grad, hess

    def scaled(self, factor: float) -> BicubicField:
        """The same field with lengths multiplied by ``factor``: ``f'(factor p) = f(p)``."""
        return BicubicField(self.coef, self.x0_m * factor, self.y0_m * factor, self.dx_m * factor, self.dy_m * factor)


def combine_splines(splines: tuple[BicubicField, ...]) -> tuple[BicubicField, ...]:
    """Sum the splines that share a lattice (equal steps, nodes offset by whole steps) into one each.

    A sum of B-splines on one lattice is the B-spline of the summed coefficients, so a field
    of several sites costs one evaluation per lattice.  The order of the others is kept.
    """
    groups: list[list[BicubicField]] = []
    for s in splines:
        for g in groups:
            ref = g[0]
            same = ref.dx_m == s.dx_m and ref.dy_m == s.dy_m
            if same:
                ox, oy = (s.x0_m - ref.x0_m) / s.dx_m, (s.y0_m - ref.y0_m) / s.dy_m
                same = abs(ox - round(ox)) < 1e-9 and abs(oy - round(oy)) < 1e-9
            if same:
                g.append(s)
                break
        else:
            groups.append([s])
    out: list[BicubicField] = []
    for g in groups:
        if len(g) == 1:
            out.append(g[0])
            continue
        ref = g[0]
        offs = [(round((s.x0_m - ref.x0_m) / ref.dx_m), round((s.y0_m - ref.y0_m) / ref.dy_m)) for s in g]
        i0 = min(o[0] for o in offs)
        j0 = min(o[1] for o in offs)
        i1 = max(o[0] + s.coef.shape[1] for o, s in zip(offs, g, strict=True))
        j1 = max(o[1] + s.coef.shape[0] for o, s in zip(offs, g, strict=True))
        coef = np.zeros((j1 - j0, i1 - i0))
        for (oi, oj), s in zip(offs, g, strict=True):
            coef[oj - j0 : oj - j0 + s.coef.shape[0], oi - i0 : oi - i0 + s.coef.shape[1]] += s.coef
        coef.setflags(write=False)
        out.append(BicubicField(coef, ref.x0_m + i0 * ref.dx_m, ref.y0_m + j0 * ref.dy_m, ref.dx_m, ref.dy_m))
    return tuple(out)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SiteThreat:
    """A sensor site whose hazard rate is a range law masked by the terrain (module docstring).

    ``x_m``, ``y_m``: the site (metres, local frame, inside the grid).  ``law``: a
    :data:`RangeLaw`; a :mod:`gcsplan.threats` law must be centred on the site.
    ``sensor_height_m`` (>= 0) above the terrain at the site; ``target_height_m`` (>= 0) the
    height above the terrain at which visibility is judged; ``max_range_m`` (> 0) the
    horizontal range beyond which the site sees nothing.  ``grid_x_m`` ``(nx,)``,
    ``grid_y_m`` ``(ny,)``, ``grid_heights_m`` ``(ny, nx)``: the regular height grid (metres,
    AMSL, no voids) it is built on.  ``softening_m``: the standard deviation of the
    visibility's blur (default ``2 max(dx, dy)``).  ``earth_radius_m``: the effective earth
    radius (default 4/3 of the earth's, standard radio refraction; ``inf`` for a flat earth).
    ``rays_per_cell``: the viewshed's ray density (:func:`gcsplan.viewshed.viewshed`).
    ``judged_where_flown``: the planning pipeline may judge the site again at the height the
    trajectory flies above the terrain in its range (``target_height_m = "flown"`` in a scenario,
    :func:`gcsplan.pipeline.plan_mission`); ``target_height_m`` is then the first judging height.
    The arrays are stored read-only; misuse raises ``ValueError`` naming the field.
    """

    model: ClassVar[ThreatModel] = ThreatModel.SITE
    x_m: float
    y_m: float
    law: RangeLaw
    sensor_height_m: float
    target_height_m: float
    max_range_m: float
    grid_x_m: NDArray[np.float64]
    grid_y_m: NDArray[np.float64]
    grid_heights_m: NDArray[np.float64]
    softening_m: float | None = None
    earth_radius_m: float = STANDARD_EFFECTIVE_EARTH_RADIUS_M
    rays_per_cell: float = 1.0
    judged_where_flown: bool = False
    _visible: NDArray[np.bool_] = field(init=False, repr=False)
    _visibility: NDArray[np.float64] = field(init=False, repr=False)
    _spline: BicubicField = field(init=False, repr=False)
    _sensor_z_m: float = field(init=False, repr=False)
    _window: tuple[int, int, int, int] = field(init=False, repr=False)
    _sight_cache: dict[bytes, tuple[NDArray[np.float64], NDArray[np.float64]]] = field(init=False, repr=False)
    _heights_cache: dict[str, NDArray[np.float64]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._build(None)

    def _build(self, seen: NDArray[np.bool_] | None) -> None:
        """Check the fields and build the field from the viewshed ``seen`` (``None``: computed here)."""
        x, y, h, dx, dy = check_grid(self.grid_x_m, self.grid_y_m, self.grid_heights_m)
        x, y, h = x.copy(), y.copy(), h.copy()
        sx = _number("x_m", self.x_m, minimum=None)
        sy = _number("y_m", self.y_m, minimum=None)
        if not (x[0] <= sx <= x[-1] and y[0] <= sy <= y[-1]):
            raise ValueError(f"x_m, y_m: the site ({sx:.6g}, {sy:.6g}) m is outside the grid x in [{x[0]:.6g}, {x[-1]:.6g}],"
                             f" y in [{y[0]:.6g}, {y[-1]:.6g}] m")
        law = self.law
        if not isinstance(law, (GaussianThreat, RationalThreat, ModifiedRationalThreat, RationalSmoothThreat, RadarLaw)):
            raise ValueError(f"law: expected a range law (a threats model or RadarLaw), got {type(law).__name__}")
        if not isinstance(law, RadarLaw) and (law.x_m != sx or law.y_m != sy):
            raise ValueError(f"law: must be centred on the site ({sx:.6g}, {sy:.6g}) m, got ({law.x_m:.6g}, {law.y_m:.6g}) m")
        hs = _number("sensor_height_m", self.sensor_height_m, strict=False)
        ht = _number("target_height_m", self.target_height_m, strict=False)
        rng = _number("max_range_m", self.max_range_m)
        cell = max(dx, dy)
        soft = 2.0 * cell if self.softening_m is None else _number("softening_m", self.softening_m)
        re = _number("earth_radius_m", self.earth_radius_m, allow_inf=True)
        if not isinstance(self.judged_where_flown, bool):
            raise ValueError(f"judged_where_flown: expected True or False, got {self.judged_where_flown!r}")
        # The blur reaches int(4 sigma / step + 0.5) nodes per axis, the spline 2 more.
        blur_nodes = max(int(softening_radius_m(soft) / dx + 0.5), int(softening_radius_m(soft) / dy + 0.5))
        margin = math.sqrt(2.0) * (blur_nodes + 2) * cell
        if not rng > margin:
            raise ValueError(f"max_range_m: must exceed the reach of the softening and the spline, {margin:.6g} m"
                             f" (softening {soft:.6g} m, grid step {cell:.6g} m), got {rng!r}")
        heights_cache: dict[str, NDArray[np.float64]] = {}
        if seen is None and self.judged_where_flown:
            # To be judged at other heights: the least visible height of every cell, from one sweep.
            least = visible_heights(x, y, h, (sx, sy), sensor_height_m=hs, max_range_m=rng, earth_radius_m=re,
                                    rays_per_cell=self.rays_per_cell)
            least.setflags(write=False)
            heights_cache["least"] = least
            seen = least <= ht
        elif seen is None:
            seen = viewshed(x, y, h, (sx, sy), sensor_height_m=hs, target_height_m=ht, max_range_m=rng,
                            earth_radius_m=re, rays_per_cell=self.rays_per_cell)
        # Only the nodes of the range's bounding box can be non-zero.
        i0, i1 = max(0, math.floor((sx - rng - x[0]) / dx)), min(x.size - 1, math.ceil((sx + rng - x[0]) / dx))
        j0, j1 = max(0, math.floor((sy - rng - y[0]) / dy)), min(y.size - 1, math.ceil((sy + rng - y[0]) / dy))
        wx, wy = x[i0 : i1 + 1], y[j0 : j1 + 1]
        gx, gy = np.meshgrid(wx, wy)
        inner = seen[j0 : j1 + 1, i0 : i1 + 1] & (np.hypot(gx - sx, gy - sy) <= rng - margin)
        vis = soft_visibility(inner, dx, dy, soft)
        rate = range_law_value(law, sx, sy, gx, gy) * vis
        coef = np.zeros((rate.shape[0] + 2 * _PAD, rate.shape[1] + 2 * _PAD))
        coef[_PAD:-_PAD, _PAD:-_PAD] = rate
        z0 = float(bilinear(h, float(x[0]), float(y[0]), dx, dy, np.array([sx]), np.array([sy]))[0]) + hs
        for a in (x, y, h, seen, vis, coef):
            a.setflags(write=False)
        values: dict[str, object] = {
            "x_m": sx, "y_m": sy, "sensor_height_m": hs, "target_height_m": ht, "max_range_m": rng,
            "softening_m": soft, "earth_radius_m": re, "grid_x_m": x, "grid_y_m": y, "grid_heights_m": h,
            "_visible": seen, "_visibility": vis, "_spline": BicubicField(coef, float(wx[0]), float(wy[0]), dx, dy),
            "_sensor_z_m": z0, "_window": (i0, i1, j0, j1), "_sight_cache": {}, "_heights_cache": heights_cache,
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    # -- what the site sees ---------------------------------------------------------------------

    @property
    def visible(self) -> NDArray[np.bool_]:
        """The boolean viewshed at ``target_height_m`` over the whole grid, ``(ny, nx)`` (to ``max_range_m``)."""
        return self._visible

    @property
    def shadow(self) -> NDArray[np.bool_]:
        """The masked cells, ``(ny, nx)`` over the whole grid: within ``max_range_m`` but hidden at ``target_height_m``."""
        gx, gy = np.meshgrid(self.grid_x_m - self.x_m, self.grid_y_m - self.y_m, sparse=True)
        return (np.hypot(gx, gy) <= self.max_range_m) & ~self._visible

    @property
    def visibility(self) -> NDArray[np.float64]:
        """The softened 0..1 visibility on :attr:`window_axes_m`, ``(nwy, nwx)``."""
        return self._visibility

    @property
    def window_axes_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The node axes ``(x (nwx,), y (nwy,))`` metres of the range's bounding box on the grid."""
        i0, i1, j0, j1 = self._window
        return self.grid_x_m[i0 : i1 + 1], self.grid_y_m[j0 : j1 + 1]

    @property
    def grid_steps_m(self) -> tuple[float, float]:
        """The grid's steps ``(dx, dy)``, metres."""
        return (self._spline.dx_m, self._spline.dy_m)

    @property
    def sensor_altitude_m(self) -> float:
        """The sensor's altitude, metres AMSL (terrain at the site plus ``sensor_height_m``)."""
        return self._sensor_z_m

    @property
    def spline(self) -> BicubicField:
        """The field as its bicubic B-spline (:func:`combine_splines` sums those of sites on one lattice)."""
        return self._spline

    @property
    def peak_rate_per_s(self) -> float:
        """An upper bound of the rate (per second): the largest spline coefficient."""
        return float(self._spline.coef.max())

    @property
    def centre_m(self) -> tuple[float, float]:
        """The site ``(x_m, y_m)``, metres."""
        return (self.x_m, self.y_m)

    def with_target_height(self, height_m: float) -> SiteThreat:
        """The same site judged ``height_m`` (metres, >= 0) above the terrain.

        The viewshed at that height is read off the least visible height of every cell
        (:func:`gcsplan.viewshed.visible_heights`, one sweep kept with the site and its copies:
        computed when the site is built with ``judged_where_flown``, else on the first call),
        then softened and splined again.  The sight thresholds (:meth:`sight_thresholds_m`) do
        not depend on the judging height and are shared with the new site.
        """
        cache = self._heights_cache
        least = cache.get("least")
        if least is None:
            least = visible_heights(self.grid_x_m, self.grid_y_m, self.grid_heights_m, (self.x_m, self.y_m),
                                    sensor_height_m=self.sensor_height_m, max_range_m=self.max_range_m,
                                    earth_radius_m=self.earth_radius_m, rays_per_cell=self.rays_per_cell)
            least.setflags(write=False)
            cache["least"] = least
        ht = _number("target_height_m", height_m, strict=False)
        out = object.__new__(SiteThreat)
        for f in fields(self):
            if f.init:
                object.__setattr__(out, f.name, getattr(self, f.name))
        object.__setattr__(out, "target_height_m", ht)
        out._build(least <= ht)
        object.__setattr__(out, "_sight_cache", self._sight_cache)
        object.__setattr__(out, "_heights_cache", cache)
        return out

    def scaled(self, factor: float) -> SiteThreat:
        """The same site with every length (heights too) multiplied by ``factor``: ``f'(factor p) = f(p)``.

        The viewshed is unchanged by a uniform scaling, so nothing is recomputed.
        """
        k = _number("factor", factor)
        out = object.__new__(SiteThreat)
        lengths = {"x_m", "y_m", "sensor_height_m", "target_height_m", "max_range_m", "softening_m",
                   "earth_radius_m", "_sensor_z_m"}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in lengths:
                value = float(value) * k
            elif f.name in ("grid_x_m", "grid_y_m", "grid_heights_m"):
                value = value * k
                value.setflags(write=False)
            elif f.name in ("law", "_spline"):
                value = value.scaled(k)
            elif f.name == "_sight_cache":
                value = {}  # thresholds of points in the other unit
            elif f.name == "_heights_cache":
                value = {name: _read_only(least * k) for name, least in value.items()}  # heights scale too
            object.__setattr__(out, f.name, value)
        return out

    # -- the planning field ---------------------------------------------------------------------

    def value(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Hazard rate (per second) at ``xy_m`` ``(2, n)`` metres; returns ``(n,)``."""
        return self.evaluate(xy_m, order=0)[0]

    def gradient(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Gradient (per second per metre) at ``xy_m`` ``(2, n)``; returns ``(2, n)``."""
        return cast(NDArray[np.float64], self.evaluate(xy_m, order=1)[1])

    def hessian(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Hessian (per second per square metre) at ``xy_m`` ``(2, n)``; returns ``(2, 2, n)``."""
        return cast(NDArray[np.float64], self.evaluate(xy_m, order=2)[2])

    def evaluate(
        self, xy_m: ArrayLike, order: int = 2
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """``(f (n,), grad (2, n) or None, Hessian (2, 2, n) or None)`` up to derivative ``order`` (0, 1, 2)."""
        xy = np.asarray(xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[0] != 2:
            raise ValueError(f"xy_m: expected shape (2, n), got {xy.shape}")
        if order not in (0, 1, 2):
            raise ValueError(f"order: must be 0, 1 or 2, got {order!r}")
        return self._spline.evaluate(xy, order)

    # -- at the altitude flown ------------------------------------------------------------------

    def sight_thresholds_m(self, xy_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The altitudes (metres AMSL) at which the sensor sees each horizontal point: ``(ground (n,), sight (n,))``.

        ``xy_m`` ``(2, n)`` metres.  A point flown at altitude ``z`` is seen when ``z >= ground``
        and ``z > sight`` (:func:`gcsplan.viewshed.sight_thresholds`: the straight line of sight
        from the sensor against the bilinear terrain at its grid-line crossings, with the earth's
        curvature); both are ``+inf`` beyond ``max_range_m`` and off the grid.  The thresholds
        depend on ``x, y`` only: the site keeps those of its last 8 point sets of up to 131072
        points (keyed by their exact coordinates), so judging the same path at other altitudes
        (the 3D stage's lifts at several speeds and clearances) costs no new line of sight.
        Read-only arrays.
        """
        xy = np.ascontiguousarray(xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[0] != 2:
            raise ValueError(f"xy_m: expected shape (2, n), got {xy.shape}")
        if not np.isfinite(xy).all():
            raise ValueError("xy_m: must be finite")
        key = hashlib.blake2b(xy.tobytes(), digest_size=20, person=b"gcsplan-sight").digest()
        cache = self._sight_cache
        hit = cache.get(key)
        if hit is not None:
            return hit
        x, y = self.grid_x_m, self.grid_y_m
        ok = ((np.hypot(xy[0] - self.x_m, xy[1] - self.y_m) <= self.max_range_m)
              & (xy[0] >= x[0]) & (xy[0] <= x[-1]) & (xy[1] >= y[0]) & (xy[1] <= y[-1]))
        ground = np.full(xy.shape[1], np.inf)
        sight = np.full(xy.shape[1], np.inf)
        idx = np.flatnonzero(ok)
        if idx.size:
            ground[idx], sight[idx] = sight_thresholds(x, y, self.grid_heights_m, (self.x_m, self.y_m, self._sensor_z_m),
                                                       xy[:, idx], earth_radius_m=self.earth_radius_m)
        ground.setflags(write=False)
        sight.setflags(write=False)
        if xy.shape[1] <= _SIGHT_CACHE_POINTS:
            while len(cache) >= _SIGHT_CACHE:
                cache.pop(next(iter(cache)))
            cache[key] = (ground, sight)
        return ground, sight

    def visibility_at(self, xy_m: ArrayLike, z_amsl_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether the sensor sees each 3D point, ``(n,)`` bool: in range and a clear line of sight.

        ``xy_m`` ``(2, n)`` metres, ``z_amsl_m`` ``(n,)`` metres AMSL (the altitude flown).
        The straight line from the sensor must clear the bilinear terrain wherever it crosses a
        grid line (:func:`gcsplan.viewshed.line_of_sight`, with the earth's curvature); points
        beyond ``max_range_m`` or off the grid are not seen (:meth:`sight_thresholds_m`).
        """
        xy = np.asarray(xy_m, dtype=float)
        z = np.asarray(z_amsl_m, dtype=float)
        if xy.ndim != 2 or xy.shape[0] != 2:
            raise ValueError(f"xy_m: expected shape (2, n), got {xy.shape}")
        if z.shape != (xy.shape[1],):
            raise ValueError(f"z_amsl_m: expected shape ({xy.shape[1]},), got {z.shape}")
        if not (np.isfinite(xy).all() and np.isfinite(z).all()):
            raise ValueError("xy_m, z_amsl_m: must be finite")
        ground, sight = self.sight_thresholds_m(xy)
        return (z >= ground) & (z > sight)

    def rate_at(self, xy_m: ArrayLike, z_amsl_m: ArrayLike) -> NDArray[np.float64]:
        """The unsoftened rate (per second) at 3D points: the law times :meth:`visibility_at`, ``(n,)``."""
        seen = self.visibility_at(xy_m, z_amsl_m)
        xy = np.asarray(xy_m, dtype=float)
        return np.where(seen, range_law_value(self.law, self.x_m, self.y_m, xy[0], xy[1]), 0.0)


def polyline_pieces(xyz_m: ArrayLike, t_s: ArrayLike, max_step_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A flown polyline cut into pieces no longer than ``max_step_m`` horizontally: ``(midpoints (3, m), durations (m,))``.

    ``xyz_m`` ``(3, n)`` (x, y metres, z metres AMSL) and ``t_s`` ``(n,)`` non-decreasing times
    (seconds) of its vertices; each segment is split into equal pieces, each piece timed
    linearly.  Sums of ``durations * g(midpoints)`` are the midpoint rule for ``∫ g dt``, which a
    visibility that switches on and off along the path needs (Simpson's rule assumes smoothness).
    """
    xyz = np.asarray(xyz_m, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if xyz.ndim != 2 or xyz.shape[0] != 3 or xyz.shape[1] < 2:
        raise ValueError(f"xyz_m: expected shape (3, n) with n >= 2, got {xyz.shape}")
    if t.shape != (xyz.shape[1],):
        raise ValueError(f"t_s: expected shape ({xyz.shape[1]},), got {t.shape}")
    if not (np.isfinite(xyz).all() and np.isfinite(t).all()):
        raise ValueError("xyz_m, t_s: must be finite")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("t_s: must be non-decreasing")
    step = _number("max_step_m", max_step_m)
    d = np.diff(xyz, axis=1)
    counts = np.maximum(1, np.ceil(np.hypot(d[0], d[1]) / step)).astype(np.intp)
    seg = np.repeat(np.arange(counts.size), counts)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    frac = (np.arange(seg.size) - first[seg] + 0.5) / counts[seg]
    mid = xyz[:, seg] + d[:, seg] * frac
    dur = np.diff(t)[seg] / counts[seg]
    return mid, dur


def visible_time_s(site: SiteThreat, xyz_m: ArrayLike, t_s: ArrayLike, max_step_m: float | None = None) -> float:
    """How long (seconds) the site sees the vehicle flying ``xyz_m`` ``(3, n)`` at times ``t_s`` ``(n,)``.

    Visibility at the altitude flown (:meth:`SiteThreat.visibility_at`) at the midpoints of
    pieces of at most ``max_step_m`` (default: the site's grid step); see :func:`polyline_pieces`.
    """
    step = min(site.grid_steps_m) if max_step_m is None else max_step_m
    mid, dur = polyline_pieces(xyz_m, t_s, step)
    return float(np.dot(dur, site.visibility_at(mid[:2], mid[2])))


def height_flown_m(site: SiteThreat, xyz_m: ArrayLike, t_s: ArrayLike, max_step_m: float | None = None) -> float | None:
    """The mean height (metres) above the terrain at which the flight ``xyz_m`` ``(3, n)`` at times ``t_s`` passes the site.

    Time-weighted over the pieces (:func:`polyline_pieces`, of at most ``max_step_m``, default
    the site's grid step) whose midpoints lie within ``max_range_m`` and on the site's grid, the
    terrain the site's own (bilinear); ``None`` when the flight never comes within range.
    """
    step = min(site.grid_steps_m) if max_step_m is None else max_step_m
    mid, dur = polyline_pieces(xyz_m, t_s, step)
    x, y = site.grid_x_m, site.grid_y_m
    near = ((np.hypot(mid[0] - site.x_m, mid[1] - site.y_m) <= site.max_range_m)
            & (mid[0] >= x[0]) & (mid[0] <= x[-1]) & (mid[1] >= y[0]) & (mid[1] <= y[-1]))
    weight = float(dur[near].sum())
    if not weight > 0.0:
        return None
    dx, dy = site.grid_steps_m
    ground = bilinear(site.grid_heights_m, float(x[0]), float(y[0]), dx, dy, mid[0, near], mid[1, near])
    return float(np.dot(dur[near], mid[2, near] - ground) / weight)


def risk_3d_along(site: SiteThreat, xyz_m: ArrayLike, t_s: ArrayLike, max_step_m: float | None = None) -> float:
    """The site's share of the risk ``∫ f dt`` (dimensionless) of the flight, visibility judged at the altitude flown.

    ``f`` is :meth:`SiteThreat.rate_at` (the law where the sensor sees the vehicle, 0 where the
    terrain hides it), integrated as in :func:`visible_time_s`.
    """
    step = min(site.grid_steps_m) if max_step_m is None else max_step_m
    mid, dur = polyline_pieces(xyz_m, t_s, step)
    return float(np.dot(dur, site.rate_at(mid[:2], mid[2])))
