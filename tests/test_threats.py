"""Threat fields: values against the seed's formulas, derivatives against finite differences."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from gcsplan.threats import (
    GaussianThreat,
    ModifiedRationalThreat,
    RationalSmoothThreat,
    RationalThreat,
    ThreatField,
)

SEED_FIELD = ThreatField(
    (
        RationalSmoothThreat(x_m=-1.3, y_m=-1.3, a=4.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=1.9, y_m=1.6, a=2.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.4, y_m=0.1, a=1.0, b=1.0, c=1.0, d=1.0, n=1),
        RationalSmoothThreat(x_m=0.6, y_m=0.1, a=1.0, b=0.5, c=1.0, d=1.0, n=1),
    )
)


def seed_formula(x, y):
    """The seed's section III.E field, typed from the paper."""
    return (
        4.0 / ((x + 1.3) ** 2 + (y + 1.3) ** 2 + 1.0)
        + 2.0 / ((x - 1.9) ** 2 + (y - 1.6) ** 2 + 1.0)
        + 1.0 / ((x - 0.4) ** 2 + (y - 0.1) ** 2 + 1.0)
        + 1.0 / ((y - 0.1) ** 2 + (x - 0.6) ** 2 + 0.5)
    )


ONE_OF_EACH = {
    "gaussian": GaussianThreat(x_m=1.0, y_m=-2.0, alpha=3.0, beta=0.4, gamma=1.7),
    "rational": RationalThreat(x_m=-0.5, y_m=0.5, alpha=2.0, v=3.0, m=1.5, min_distance_m=0.3),
    "modified_rational": ModifiedRationalThreat(x_m=0.2, y_m=1.1, alpha=0.7, v=2.0, m=2.0, n=4.0, min_distance_m=0.5),
    "rational_smooth": RationalSmoothThreat(x_m=-1.0, y_m=-1.0, a=5.0, b=2.0, c=0.3, d=1.4, n=2.5),
}


def closed_form(threat, x, y):
    dx, dy = x - threat.x_m, y - threat.y_m
    if isinstance(threat, GaussianThreat):
        return threat.alpha * np.exp(-(threat.beta * dx**2 + threat.gamma * dy**2))
    if isinstance(threat, RationalSmoothThreat):
        return threat.a / (threat.b + threat.c * dx**2 + threat.d * dy**2) ** threat.n
    rho = np.sqrt(dx**2 + dy**2 + threat.min_distance_m**2)
    n = 1.0 if isinstance(threat, RationalThreat) else threat.n
    return threat.alpha * threat.v**threat.m / rho**n


@pytest.fixture
def points():
    rng = np.random.default_rng(7)
    return rng.uniform(-4.0, 4.0, size=(2, 200))


def test_seed_field_matches_the_printed_formula(points):
    np.testing.assert_allclose(SEED_FIELD.value(points), seed_formula(*points), rtol=1e-13)


@pytest.mark.parametrize("model", sorted(ONE_OF_EACH))
def test_each_model_matches_its_closed_form(model, points):
    threat = ONE_OF_EACH[model]
    np.testing.assert_allclose(ThreatField((threat,)).value(points), closed_form(threat, *points), rtol=1e-13)


def _central_difference(fun, xy, h=1e-6):
    cols = []
    for k in range(2):
        e = np.zeros((2, 1))
        e[k] = h
        cols.append((fun(xy + e) - fun(xy - e)) / (2.0 * h))
    return np.stack(cols)


@pytest.mark.parametrize("model", sorted(ONE_OF_EACH) + ["mixed"])
def test_gradient_and_hessian_match_finite_differences(model, points):
    field = ThreatField(tuple(ONE_OF_EACH.values())) if model == "mixed" else ThreatField((ONE_OF_EACH[model],))
    f, grad, hess = field.derivatives(points)
    np.testing.assert_allclose(f, field.value(points), rtol=1e-15)
    np.testing.assert_allclose(grad, field.gradient(points), rtol=1e-15)
    scale = np.abs(grad).max()
    np.testing.assert_allclose(grad, _central_difference(field.value, points), atol=1e-7 * scale)
    hscale = np.abs(hess).max()
    np.testing.assert_allclose(hess, _central_difference(field.gradient, points), atol=1e-6 * hscale)
    np.testing.assert_array_equal(hess[0, 1], hess[1, 0])


def test_scaling_preserves_the_field(points):
    field = ThreatField(tuple(ONE_OF_EACH.values()))
    scaled = field.scaled(1000.0)
    np.testing.assert_allclose(scaled.value(points * 1000.0), field.value(points), rtol=1e-12)


@pytest.mark.parametrize("model", ["rational", "modified_rational"])
def test_singular_models_are_finite_at_their_centre(model):
    threat = ONE_OF_EACH[model]
    centre = np.array([[threat.x_m], [threat.y_m]])
    f, grad, hess = ThreatField((threat,)).derivatives(centre)
    n = 1.0 if model == "rational" else threat.n
    assert f[0] == pytest.approx(threat.alpha * threat.v**threat.m / threat.min_distance_m**n, rel=1e-14)
    assert np.all(np.isfinite(hess)) and np.all(grad == 0.0)


def test_regularised_rational_approaches_the_printed_model_far_away():
    threat = RationalThreat(x_m=0.0, y_m=0.0, alpha=1.0, v=1.0, m=1.0, min_distance_m=0.01)
    f = ThreatField((threat,)).value(np.array([[10.0], [0.0]]))[0]
    assert f == pytest.approx(0.1, rel=0.5 * 0.01**2 / 10.0**2 * 1.01)


def test_zero_field_is_zero(points):
    field = ThreatField()
    assert len(field) == 0
    f, grad, hess = field.derivatives(points)
    assert not f.any() and not grad.any() and not hess.any()


def test_large_inputs_are_chunked_consistently():
    rng = np.random.default_rng(1)
    field = ThreatField(tuple(RationalSmoothThreat(x_m=x, y_m=y, a=1.0, b=1.0, c=1.0, d=1.0, n=1) for x, y in rng.normal(size=(300, 2))))
    xy = rng.uniform(-3, 3, size=(2, 20_000))
    whole = field.value(xy)
    parts = np.concatenate([field.value(xy[:, i : i + 999]) for i in range(0, xy.shape[1], 999)])
    np.testing.assert_allclose(whole, parts, rtol=1e-14)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: RationalSmoothThreat(x_m=0, y_m=0, a=1, b=-5.0, c=1, d=1, n=1), "b: must be > 0, got -5.0"),
        (lambda: GaussianThreat(x_m=0, y_m=0, alpha=1, beta=0, gamma=1), "beta: must be > 0, got 0.0"),
        (lambda: RationalThreat(x_m=0, y_m=0, alpha=1, v=1, m=1, min_distance_m=0), "min_distance_m: must be > 0, got 0.0"),
        (lambda: GaussianThreat(x_m=math.nan, y_m=0, alpha=1, beta=1, gamma=1), "x_m: must be a finite number, got nan"),
    ],
)
def test_invalid_parameters_are_refused(make, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z"):
        make()


def test_points_must_be_component_major():
    with pytest.raises(ValueError, match=r"xy_m: expected shape \(2, n\), got \(5, 2\)"):
        SEED_FIELD.value(np.zeros((5, 2)))
