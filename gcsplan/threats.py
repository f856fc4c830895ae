"""Stationary threat fields: hazard rates f(x, y) per second, their gradients and Hessians.

The field is the sum of independent sources, the seed's eq. (1),
``f(x, y) = sum_i f_i(x, y)``.  Each source is one of the models of the seed's
section II.A, written here with ``dx = x - x_i``, ``dy = y - y_i`` and
``rho = hypot(dx, dy)``; every length is in metres and every rate per second:

``gaussian``
    ``alpha * exp(-(beta dx^2 + gamma dy^2))`` (the seed prints ``dx^2`` twice;
    its second term is ``gamma dy^2``).  ``beta``, ``gamma`` in 1/m^2.
``rational``
    ``alpha * v^m / rho``.
``modified_rational``
    ``alpha * v^m / rho^n``.
``rational_smooth``
    ``a / (b + c dx^2 + d dy^2)^n``.  ``c``, ``d`` in 1/m^2, ``b`` dimensionless.

``site``
    a sensor site with line of sight (:class:`~gcsplan.site_threat.SiteThreat`): a range
    law (one of the models above centred on the site, or the radar-like
    ``a / (1 + (rho / r0)^4)``) times the softened viewshed of the site over the terrain, a
    C2 bicubic spline on a grid, exactly 0 beyond the site's range (issue 15).

The two rational models are singular at their centre.  gcsplan regularises them
with a minimum distance ``rho_0 > 0`` (``min_distance_m``): ``rho`` is replaced by
``sqrt(rho^2 + rho_0^2)``, so the rate is finite (``alpha v^m / rho_0^n`` at the
centre), smooth, and within a relative ``n rho_0^2 / (2 rho^2)`` of the printed
model at distance ``rho``.  No model returns inf or NaN for finite input.

Point arrays are component-major: ``xy`` has shape ``(2, n)`` (row 0 east ``x``,
row 1 north ``y``, metres); values are ``(n,)``, gradients ``(2, n)`` and
Hessians ``(2, 2, n)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, ClassVar, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .far_field import FarField, FarFieldOptions
    from .site_threat import BicubicField, SiteThreat

__all__ = [
    "ThreatModel",
    "GaussianThreat",
    "RationalThreat",
    "ModifiedRationalThreat",
    "RationalSmoothThreat",
    "Threat",
    "Source",
    "ThreatField",
    "FINEST_SIMPSON_SAMPLES",
    "peak_rate_per_s",
    "peak_parameter",
    "max_field_rate_per_s",
    "coefficient_overflow",
]


class ThreatModel(StrEnum):
    """The threat models of the seed's section II.A, by their scenario-file names."""

    GAUSSIAN = "gaussian"
    RATIONAL = "rational"
    MODIFIED_RATIONAL = "modified_rational"
    RATIONAL_SMOOTH = "rational_smooth"
    SITE = "site"


def _check(name: str, value: float, *, positive: bool = True, allow_zero: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    if positive:
        if allow_zero and value < 0.0:
            raise ValueError(f"{name}: must be >= 0, got {value!r}")
        if not allow_zero and value <= 0.0:
            raise ValueError(f"{name}: must be > 0, got {value!r}")
    return value


@dataclass(frozen=True, slots=True, kw_only=True)
class GaussianThreat:
    """``alpha * exp(-(beta (x-x_m)^2 + gamma (y-y_m)^2))``; ``beta``, ``gamma`` in 1/m^2."""

    model: ClassVar[ThreatModel] = ThreatModel.GAUSSIAN
    x_m: float
    y_m: float
    alpha: float
    beta: float
    gamma: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name), positive=False))
        for name in ("alpha", "beta", "gamma"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))

    def scaled(self, factor: float) -> GaussianThreat:
        """The same source with every length multiplied by ``factor``: ``f'(factor p) = f(p)``."""
        k = _check("factor", factor)
        return GaussianThreat(x_m=self.x_m * k, y_m=self.y_m * k, alpha=self.alpha, beta=self.beta / (k * k), gamma=self.gamma / (k * k))


@dataclass(frozen=True, slots=True, kw_only=True)
class RationalThreat:
    """``alpha * v^m / rho``, regularised as ``rho -> sqrt(rho^2 + min_distance_m^2)``."""

    model: ClassVar[ThreatModel] = ThreatModel.RATIONAL
    x_m: float
    y_m: float
    alpha: float
    v: float
    m: float
    min_distance_m: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name), positive=False))
        for name in ("alpha", "v", "m", "min_distance_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))

    def scaled(self, factor: float) -> RationalThreat:
        """The same source with every length multiplied by ``factor``: ``f'(factor p) = f(p)``."""
        k = _check("factor", factor)
        return RationalThreat(x_m=self.x_m * k, y_m=self.y_m * k, alpha=self.alpha * k, v=self.v, m=self.m, min_distance_m=self.min_distance_m * k)


@dataclass(frozen=True, slots=True, kw_only=True)
class ModifiedRationalThreat:
    """``alpha * v^m / rho^n`` (n = 2 passive sensor, n = 4 radar), regularised as :class:`RationalThreat`."""

    model: ClassVar[ThreatModel] = ThreatModel.MODIFIED_RATIONAL
    x_m: float
    y_m: float
    alpha: float
    v: float
    m: float
    n: float
    min_distance_m: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name), positive=False))
        for name in ("alpha", "v", "m", "n", "min_distance_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))

    def scaled(self, factor: float) -> ModifiedRationalThreat:
        """The same source with every length multiplied by ``factor``: ``f'(factor p) = f(p)``."""
        k = _check("factor", factor)
        try:
            alpha = self.alpha * k**self.n
        except OverflowError:
            raise ValueError(f"alpha: alpha * factor^n = {self.alpha!r} * {k!r}^{self.n!r} overflows a double") from None
        return ModifiedRationalThreat(
            x_m=self.x_m * k, y_m=self.y_m * k, alpha=alpha, v=self.v, m=self.m, n=self.n,
            min_distance_m=self.min_distance_m * k,
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class RationalSmoothThreat:
    """``a / (b + c (x-x_m)^2 + d (y-y_m)^2)^n``, the seed's smoothed model; ``c``, ``d`` in 1/m^2."""

    model: ClassVar[ThreatModel] = ThreatModel.RATIONAL_SMOOTH
    x_m: float
    y_m: float
    a: float
    b: float
    c: float
    d: float
    n: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m"):
            object.__setattr__(self, name, _check(name, getattr(self, name), positive=False))
        for name in ("a", "b", "c", "d", "n"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))

    def scaled(self, factor: float) -> RationalSmoothThreat:
        """The same source with every length multiplied by ``factor``: ``f'(factor p) = f(p)``."""
        k = _check("factor", factor)
        return RationalSmoothThreat(x_m=self.x_m * k, y_m=self.y_m * k, a=self.a, b=self.b, c=self.c / (k * k), d=self.d / (k * k), n=self.n)


Threat = GaussianThreat | RationalThreat | ModifiedRationalThreat | RationalSmoothThreat

#: A source of a :class:`ThreatField`: a radial model, or a site with line of sight.
Source: TypeAlias = "Threat | SiteThreat"


def _site_type() -> type[SiteThreat]:
    # site_threat builds on this module: imported when first needed, not at import time.
    from .site_threat import SiteThreat

    return SiteThreat


def _combine_splines(splines: tuple[BicubicField, ...]) -> tuple[BicubicField, ...]:
    from .site_threat import combine_splines

    return combine_splines(splines)


def _rational_form(t: Threat) -> tuple[float, float, float, float, float]:
    """``(A, B, C, D, N)`` with ``f = A / (B + C dx^2 + D dy^2)^N`` for the rational-type models.

    Raises ``ValueError`` naming the parameter when ``alpha v^m`` or ``rho_0^2`` leaves the
    range of a double (overflows to inf or underflows to 0).
    """
    if isinstance(t, RationalSmoothThreat):
        return t.a, t.b, t.c, t.d, t.n
    if isinstance(t, GaussianThreat):
        raise TypeError("_rational_form: a gaussian source has no rational form")
    n = 1.0 if isinstance(t, RationalThreat) else t.n
    try:
        a = t.alpha * t.v**t.m
    except OverflowError:
        a = math.inf
    if not (math.isfinite(a) and a > 0.0):
        raise ValueError(f"m: alpha v^m = {t.alpha!r} * {t.v!r}^{t.m!r} is out of the range of a double")
    b = t.min_distance_m * t.min_distance_m  # inf, not OverflowError, beyond a double
    if not (math.isfinite(b) and b > 0.0):
        raise ValueError(f"min_distance_m: its square {b!r} is out of the range of a double")
    return a, b, 1.0, 1.0, n / 2.0


#: Simpson samples per segment of the planner's finest line integral (the straight segment A-B
#: is checked with this many): its weights sum to ``3 * 4096``, the largest factor a rate is
#: multiplied by in a sum before the sum is scaled back (see :func:`max_field_rate_per_s`).
FINEST_SIMPSON_SAMPLES = 4096


def peak_rate_per_s(t: Source) -> float:
    """The largest rate of the source (at its centre), per second; ``inf`` when a double cannot hold it.

    ``alpha`` (gaussian), ``alpha v^m / rho_0^n`` (regularised rationals), ``a / b^n``
    (rational smooth), computed with logarithms so that no intermediate overflows; a site's
    largest spline coefficient (its field never exceeds it).
    """
    if not isinstance(t, (GaussianThreat, RationalThreat, ModifiedRationalThreat, RationalSmoothThreat)):
        return t.peak_rate_per_s
    if isinstance(t, GaussianThreat):
        return t.alpha
    if isinstance(t, RationalSmoothThreat):
        log_peak = math.log(t.a) - t.n * math.log(t.b)
    else:
        n = 1.0 if isinstance(t, RationalThreat) else t.n
        log_peak = math.log(t.alpha) + t.m * math.log(t.v) - n * math.log(t.min_distance_m)
    return math.exp(log_peak) if log_peak < math.log(np.finfo(float).max) else math.inf


def peak_parameter(t: Source) -> str:
    """The name of the parameter that scales the source's rate (``a`` or ``alpha``; a site's law's)."""
    if not isinstance(t, (GaussianThreat, RationalThreat, ModifiedRationalThreat, RationalSmoothThreat)):
        return "alpha" if isinstance(t.law, (GaussianThreat, RationalThreat, ModifiedRationalThreat)) else "a"
    return "a" if isinstance(t, RationalSmoothThreat) else "alpha"


def max_field_rate_per_s(length_m: float) -> float:
    """The largest peak rate (per second) of a field the planner evaluates without overflow.

    The planner sums rates with Simpson weights that total ``3 * FINEST_SIMPSON_SAMPLES`` and
    multiplies rates by lengths up to ``length_m`` (the longest path it considers, metres):
    ``f_max * 3 * 4096 * max(1, length_m / 1 m)`` must stay below the largest double
    (1.8e308).  Measured: the planner's path is the same to 4e-15 m with every rate scaled by
    1e-300 ... 1e303 on the seed's example, and the first overflow appears at a peak of
    5.7e304 /s there (|AB| 9.2 m) and 3.0e303 /s on the demo (14.6 km), above this bound
    (1.0e303 and 1.0e300).
    """
    return float(np.finfo(float).max) / (3.0 * FINEST_SIMPSON_SAMPLES * max(1.0, float(length_m)))


def coefficient_overflow(t: Source) -> str | None:
    """``None``, or ``"name: reason"`` when a coefficient of the source's derivatives overflows.

    :class:`ThreatField` forms ``4 a c^2`` (gaussian, ``c`` = ``beta``, ``gamma``) and
    ``4 p (p + 1) a c^2`` (rationals, ``c`` = ``c``, ``d``; 1 for the regularised models) for
    the Hessian; a source so strong or so narrow (far narrower than a metre) that one is
    infinite would turn the planner's derivatives into inf and NaN.  Names are the dataclass
    fields (lengths in metres).  A site's derivatives are its spline's, finite wherever its
    coefficients are: ``None``.
    """
    if not isinstance(t, (GaussianThreat, RationalThreat, ModifiedRationalThreat, RationalSmoothThreat)):
        return None
    widths: tuple[tuple[str, float], ...]
    if isinstance(t, GaussianThreat):
        a, q = t.alpha, 4.0
        widths = (("beta", t.beta), ("gamma", t.gamma))
    else:
        a, _b, c, d, p = _rational_form(t)
        q = 4.0 * p * (p + 1.0)
        widths = (("c", c), ("d", d)) if isinstance(t, RationalSmoothThreat) else ()
    if not math.isfinite(q * a):
        return f"{peak_parameter(t)}: the Hessian coefficient of this source overflows a double"
    log_max = math.log(float(np.finfo(float).max))
    for name, c in widths:
        # 4 p (p+1) a c^2 <= DBL_MAX  <=>  log c <= (log DBL_MAX - log(4 p (p+1) a)) / 2.
        log_c_max = 0.5 * (log_max - math.log(q * a))
        if math.log(c) > log_c_max:
            return (f"{name}: the Hessian coefficient of this source overflows a double"
                    f" (needs {name} <= {math.exp(min(log_c_max, log_max)):.3g} in metres)")
    return None


# Points are processed in chunks so that the (sources, points) temporaries stay small (measured:
# 2^14 elements, 128 KiB, is about 1.7x faster than one large block for 1000 points x 100 sources;
# re-measured at 1000 sources and 150 or 1000 points: 2^12 .. 2^20 are all slower).
_CHUNK_ELEMENTS = 1 << 14

#: From this many radial sources on, a field evaluates them by :class:`~gcsplan.far_field.FarField`
#: (exact near sums plus bounded Chebyshev far fields) unless told otherwise (``far_field=False``).
#: Measured (bench/bench_many_threats.py --crossover, plan_path on random 20 km fields): the
#: method takes 2.1x the exact time at 100 threats, 1.2x at 200, 0.8x at 400, 0.5x at 700 and
#: 0.4x at 1000.
FAR_FIELD_MIN_SOURCES = 300


@dataclass(frozen=True, slots=True, eq=False)
class ThreatField:
    """The threat field ``f = sum_i f_i`` of the seed's eq. (1), vectorised over points and sources.

    ``sources`` is a tuple of threats in metres; an empty tuple is the zero field.  The radial
    models are evaluated together from parameter tables; each
    :class:`~gcsplan.site_threat.SiteThreat` adds its own spline.

    ``far_field``: how the radial sources are summed.  ``None`` (default): exactly below
    :data:`FAR_FIELD_MIN_SOURCES` radial sources, else by :class:`~gcsplan.far_field.FarField`
    with its default options (value within ``1e-10`` of the largest source peak, gradient and
    Hessian within that over 10 m and (10 m)^2, proven: see :mod:`gcsplan.far_field`);
    ``False``: always exactly; ``True`` or a :class:`~gcsplan.far_field.FarFieldOptions`: by
    :class:`~gcsplan.far_field.FarField` whatever the number of sources.
    """

    sources: tuple[Source, ...] = ()
    far_field: FarFieldOptions | bool | None = None
    _sites: tuple[SiteThreat, ...] = field(init=False, repr=False)
    _splines: tuple[BicubicField, ...] = field(init=False, repr=False)
    _gauss: NDArray[np.float64] = field(init=False, repr=False)
    _rational: NDArray[np.float64] = field(init=False, repr=False)
    _integer_power: int = field(init=False, repr=False)
    _far: list[FarField] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sources = tuple(self.sources)
        kinds = (GaussianThreat, RationalThreat, ModifiedRationalThreat, RationalSmoothThreat)
        radial = [s for s in sources if isinstance(s, kinds)]
        sites: tuple[SiteThreat, ...] = ()
        if len(radial) < len(sources):  # site_threat (scipy.ndimage) only for a field that has sites
            site = _site_type()
            for i, s in enumerate(sources):
                if not isinstance(s, (*kinds, site)):
                    raise TypeError(f"sources[{i}]: expected a threat, got {type(s).__name__}")
            sites = tuple(s for s in sources if isinstance(s, site))
        object.__setattr__(self, "sources", sources)
        object.__setattr__(self, "_sites", sites)
        # Sites on one lattice share one spline: one evaluation however many sites there are.
        object.__setattr__(self, "_splines", _combine_splines(tuple(s.spline for s in sites)) if sites else ())
        gauss = [(s.x_m, s.y_m, s.alpha, s.beta, s.gamma) for s in radial if isinstance(s, GaussianThreat)]
        rational = [(s.x_m, s.y_m, *_rational_form(s)) for s in radial if not isinstance(s, GaussianThreat)]
        # Parameter tables, one row per parameter and one column per source: (5, Mg) and (7, Mr).
        g = np.array(gauss, dtype=float).reshape(-1, 5).T.copy()
        r = np.array(rational, dtype=float).reshape(-1, 7).T.copy()
        g.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "_gauss", g)
        object.__setattr__(self, "_rational", r)
        # A common integer exponent (N = 1 for most models) is evaluated by products, not pow.
        powers = np.unique(r[6]) if r.shape[1] else np.array([1.0])
        common = int(powers[0]) if powers.size == 1 and powers[0] == int(powers[0]) and 1 <= powers[0] <= 8 else 0
        object.__setattr__(self, "_integer_power", common)
        ff = self.far_field
        if not (ff is None or isinstance(ff, bool)):
            from .far_field import FarFieldOptions

            if not isinstance(ff, FarFieldOptions):
                raise TypeError(f"far_field: expected None, a bool or FarFieldOptions, got {type(ff).__name__}")
        # The far-field evaluator, built at the first evaluation (it caches its boxes).
        object.__setattr__(self, "_far", [])

    def _far_field(self) -> FarField | None:
        ff = self.far_field
        m = self._gauss.shape[1] + self._rational.shape[1]
        if ff is False or m == 0 or (ff is None and m < FAR_FIELD_MIN_SOURCES):
            return None
        if not self._far:
            from .far_field import FarField

            self._far.append(FarField(self._gauss, self._rational, None if isinstance(ff, bool) or ff is None else ff))
        return self._far[0]

    def __len__(self) -> int:
        return len(self.sources)

    @property
    def centres_m(self) -> NDArray[np.float64]:
        """Source centres, shape ``(2, M)``, metres."""
        return np.array([[s.x_m for s in self.sources], [s.y_m for s in self.sources]], dtype=float).reshape(2, -1)

    def scaled(self, factor: float) -> ThreatField:
        """The field with every length multiplied by ``factor`` (see each threat's ``scaled``)."""
        return ThreatField(tuple(s.scaled(factor) for s in self.sources), far_field=self.far_field)

    def value(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Hazard rate f (per second) at points ``xy_m`` of shape ``(2, n)``; returns ``(n,)``."""
        return self._evaluate(xy_m, order=0)[0]

    def gradient(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Gradient of f (per second per metre) at ``xy_m`` ``(2, n)``; returns ``(2, n)``."""
        return self._evaluate(xy_m, order=1)[1]

    def value_and_gradient(self, xy_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(f, grad f)`` with shapes ``(n,)`` and ``(2, n)`` in one pass."""
        f, g, _ = self._evaluate(xy_m, order=1)
        return f, g

    def hessian(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Hessian of f (per second per square metre) at ``xy_m`` ``(2, n)``; returns ``(2, 2, n)``."""
        return self._evaluate(xy_m, order=2)[2]

    def derivatives(self, xy_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(f, grad f, Hessian f)`` with shapes ``(n,)``, ``(2, n)``, ``(2, 2, n)`` in one pass."""
        return self._evaluate(xy_m, order=2)

    @property
    def sites(self) -> tuple[SiteThreat, ...]:
        """The sources that are sites with line of sight, in order."""
        return self._sites

    def rate_at(self, xy_m: ArrayLike, z_amsl_m: ArrayLike) -> NDArray[np.float64]:
        """The rate (per second) at 3D points: ``f`` of the radial sources, sites judged at the altitude flown.

        ``xy_m`` ``(2, n)`` metres, ``z_amsl_m`` ``(n,)`` metres AMSL; each site adds
        :meth:`~gcsplan.site_threat.SiteThreat.rate_at` (its law where it sees the point, unsoftened)
        instead of its planning field.  Returns ``(n,)``.
        """
        xy = np.asarray(xy_m, dtype=float)
        radial = ThreatField(tuple(s for s in self.sources if not isinstance(s, _site_type())), far_field=self.far_field)
        out = radial.value(xy)
        for site in self._sites:
            out += site.rate_at(xy, z_amsl_m)
        return out

    def _evaluate(self, xy_m: ArrayLike, order: int):
        xy = np.asarray(xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[0] != 2:
            raise ValueError(f"xy_m: expected shape (2, n), got {xy.shape}")
        far = self._far_field() if xy.shape[1] else None
        if far is not None:
            handled, f, grad, hess = far.evaluate(xy[0], xy[1], order)
            if not handled.all():
                rest = np.flatnonzero(~handled)
                fr, gr, hr = self._exact_radial(xy[:, rest], order)
                f[rest] = fr
                if grad is not None and gr is not None:
                    grad[:, rest] = gr
                if hess is not None and hr is not None:
                    hess[:, :, rest] = hr
        else:
            f, grad, hess = self._exact_radial(xy, order)
        for spline in self._splines:
            fs, gs, hs = spline.evaluate(xy, order)
            f += fs
            if grad is not None and gs is not None:
                grad += gs
            if hess is not None and hs is not None:
                hess += hs
        return f, grad, hess

    def _exact_radial(self, xy: NDArray[np.float64], order: int):
        """The radial sources summed exactly at ``xy`` ``(2, n)``: ``(f, grad or None, hess or None)``."""
        n = xy.shape[1]
        f = np.zeros(n)
        grad = np.zeros((2, n)) if order >= 1 else None
        hess = np.zeros((2, 2, n)) if order >= 2 else None
        m = max(1, self._gauss.shape[1] + self._rational.shape[1])
        step = max(1, _CHUNK_ELEMENTS // m)
        for lo in range(0, n if self._gauss.shape[1] + self._rational.shape[1] else 0, step):
            sl = slice(lo, min(n, lo + step))
            x = xy[0, sl]
            y = xy[1, sl]
            self._add_gaussian(x, y, order, f[sl], None if grad is None else grad[:, sl], None if hess is None else hess[:, :, sl])
            self._add_rational(x, y, order, f[sl], None if grad is None else grad[:, sl], None if hess is None else hess[:, :, sl])
        return f, grad, hess

    def _add_gaussian(self, x, y, order, f, grad, hess) -> None:
        # f_i = a exp(-(c dx^2 + d dy^2)); the sums over sources are matrix products.
        if self._gauss.shape[1] == 0:
            return
        xi, yi, a, c, d = self._gauss
        dx = x[None, :] - xi[:, None]
        dy = y[None, :] - yi[:, None]
        e = dx * dx
        e *= c[:, None]
        t = dy * dy
        t *= d[:, None]
        e += t
        np.negative(e, out=e)
        np.exp(e, out=e)
        f += a @ e
        if order >= 1:
            ex = dx * e
            ey = dy * e
            grad[0] += (-2.0 * a * c) @ ex
            grad[1] += (-2.0 * a * d) @ ey
            if order >= 2:
                hxx = (4.0 * a * c * c) @ (dx * ex) - (2.0 * a * c) @ e
                hxy = (4.0 * a * c * d) @ (dx * ey)
                hyy = (4.0 * a * d * d) @ (dy * ey) - (2.0 * a * d) @ e
                hess[0, 0] += hxx
                hess[0, 1] += hxy
                hess[1, 0] += hxy
                hess[1, 1] += hyy

    def _add_rational(self, x, y, order, f, grad, hess) -> None:
        # f_i = a q^-p with q = b + c dx^2 + d dy^2; r = q^-(p+1) gives the derivatives:
        # df/dx = -2 p a c dx r, d2f/dx2 = 4 p (p+1) a c^2 dx^2 r/q - 2 p a c r, ...
        if self._rational.shape[1] == 0:
            return
        xi, yi, a, b, c, d, p = self._rational
        dx = x[None, :] - xi[:, None]
        dy = y[None, :] - yi[:, None]
        q = dx * dx
        q *= c[:, None]
        t = dy * dy
        t *= d[:, None]
        q += t
        q += b[:, None]
        inv = np.reciprocal(q)
        if self._integer_power:
            w = inv.copy()
            for _ in range(self._integer_power - 1):
                w *= inv
        else:
            w = np.power(q, -p[:, None])
        f += a @ w
        if order >= 1:
            r = w * inv
            rx = dx * r
            ry = dy * r
            grad[0] += (-2.0 * p * a * c) @ rx
            grad[1] += (-2.0 * p * a * d) @ ry
            if order >= 2:
                k = 4.0 * p * (p + 1.0) * a
                rx *= inv
                ry *= inv
                hxx = (k * c * c) @ (dx * rx) - (2.0 * p * a * c) @ r
                hxy = (k * c * d) @ (dx * ry)
                hyy = (k * d * d) @ (dy * ry) - (2.0 * p * a * d) @ r
                hess[0, 0] += hxx
                hess[0, 1] += hxy
                hess[1, 0] += hxy
                hess[1, 1] += hyy
