"""The model of the autopilot's altitude response (gcsplan.altitude_response) on legs whose flight is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcsplan.altitude_response import AltitudeResponse, predict_altitudes

RESPONSE = AltitudeResponse(climb_max_m_s=5.0, sink_max_m_s=5.0, demand_time_constant_s=3.0, glide_slope_min_m=15.0,
                            waypoint_radius_m=50.0, tracking_lag_s=0.5)


def _straight(*lengths_and_alts: tuple[float, float], start_alt: float = 100.0):
    x, z = [0.0], [start_alt]
    for length, alt in lengths_and_alts:
        x.append(x[-1] + length)
        z.append(alt)
    return np.vstack((np.array(x), np.zeros(len(x)))), np.array(z)


def test_a_steady_climb_is_flown_behind_its_target_by_the_ramp_lag():
    # 6000 m climbing 240 m at 20 m/s: 300 s at 0.8 m/s, many time constants.
    xy, z = _straight((6000.0, 340.0))
    p = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0, dt_s=0.1)
    mid = (p.time_s > 60) & (p.time_s < 240)
    rate = 240.0 / 300.0
    # The target is the straight line between the waypoints ...
    assert np.allclose(p.target_m[mid], 100.0 + rate * p.time_s[mid], atol=0.05)
    # ... and the flight trails it by rate * (time constant + tracking lag) once the lag has settled.
    lag_m = p.target_m[mid] - p.flown_m[mid]
    assert np.allclose(lag_m, rate * RESPONSE.ramp_lag_s, atol=0.1 * rate)


def test_a_small_descent_is_flown_at_the_start_of_its_leg():
    # 10 m down over 2 km: under GLIDE_SLOPE_MIN (15 m), so the target is the end altitude at once.
    xy, z = _straight((2000.0, 90.0))
    p = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0)
    assert np.all(p.target_m == 90.0)
    # After five time constants the aircraft is within 1 % of the step, 1.9 km before the waypoint.
    t = RESPONSE.tracking_lag_s + 5 * RESPONSE.demand_time_constant_s + 10.0 / RESPONSE.sink_max_m_s
    assert p.flown_at(20.0 * t) == pytest.approx(90.0, abs=0.1)


def test_a_descent_over_the_glide_slope_minimum_is_a_straight_line():
    xy, z = _straight((2000.0, 80.0))
    p = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0)
    assert np.allclose(p.target_m, 100.0 - 20.0 * p.distance_m / 2000.0, atol=1e-9)


def test_a_climb_near_home_is_flown_at_once():
    # At most 20 m above home ArduPlane climbs straight to the next altitude (no glide slope).
    xy, z = _straight((3000.0, 150.0), start_alt=110.0)
    low = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=95.0)
    high = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0)
    assert np.all(low.target_m == 150.0)
    assert high.target_m[1] < 111.0


def test_the_climb_rate_limit_holds_the_demand():
    xy, z = _straight((100.0, 200.0))  # 100 m up in 5 s: far over 5 m/s
    p = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0)
    rates = np.diff(p.demand_m) / np.diff(p.time_s)
    assert rates.max() <= RESPONSE.climb_max_m_s + 1e-9
    assert p.flown_m[-1] < 200.0  # the waypoint comes before the climb is done


def test_the_next_leg_starts_at_the_acceptance_distance():
    # A right angle: the next leg (and its target) starts WP_RADIUS before the corner.
    xy = np.array([[0.0, 1000.0, 1000.0], [0.0, 0.0, 1000.0]])
    z = np.array([100.0, 100.0, 140.0])
    p = predict_altitudes(xy, z, 20.0, RESPONSE, home_amsl_m=0.0)
    first = float(p.distance_m[np.argmax(p.leg == 2)])
    assert first == pytest.approx(1000.0 - RESPONSE.waypoint_radius_m, abs=20.0 * 0.1)
    # A straight continuation: the next leg starts at the waypoint itself.
    xy2 = np.array([[0.0, 1000.0, 2000.0], [0.0, 0.0, 0.0]])
    p2 = predict_altitudes(xy2, z, 20.0, RESPONSE, home_amsl_m=0.0)
    assert float(p2.distance_m[np.argmax(p2.leg == 2)]) == pytest.approx(1000.0, abs=2.0)


@pytest.mark.parametrize("field, value", [("climb_max_m_s", 0.0), ("sink_max_m_s", math.nan),
                                          ("demand_time_constant_s", -1.0), ("waypoint_radius_m", math.inf)])
def test_bad_parameters_are_refused_naming_them(field, value):
    kwargs = dict(climb_max_m_s=5.0, sink_max_m_s=5.0, demand_time_constant_s=3.0, glide_slope_min_m=15.0,
                  waypoint_radius_m=50.0)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        AltitudeResponse(**kwargs)
