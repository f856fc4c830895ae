"""The 3D trajectory: exact envelope, limits at every sample, constant-speed timing, risk, dynamics, codecs."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import linprog

from gcsplan import (
    DelaunayTerrain,
    FlatTerrain,
    GaussianThreat,
    GridTerrain,
    InfeasibleError,
    LocalFrame,
    OutOfTerrainError,
    ProfileSmoothing,
    ThreatField,
    TrajectoryOptions,
    altitude_profile,
    lift_path,
    load_scenario,
    parse_scenario,
    seed_terrain,
    trajectory_csv,
    trajectory_from_plan,
    trajectory_summary,
)
from gcsplan.planner import line_integral_of_polyline, plan_path, problem_from_scenario
from gcsplan.trajectory import (
    STANDARD_GRAVITY_M_S2,
    constant_speed_times,
    lowest_profile,
    path_curvature,
    smooth_profile,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
NO_THREATS = ThreatField(())


# --------------------------------------------------------------------------- cases


@pytest.fixture(scope="module")
def seed():
    scenario = load_scenario(EXAMPLES / "seed-example.toml")
    return scenario, plan_path(problem_from_scenario(scenario))


@pytest.fixture(scope="module")
def dem():
    scenario = load_scenario(EXAMPLES / "ridge-valley.toml")
    return scenario, plan_path(problem_from_scenario(scenario))


def steep_ridge() -> GridTerrain:
    """A 10 m grid with a ridge 400 m high whose flanks (slope up to about 3) are far steeper than the vehicle climbs."""
    x = np.arange(0.0, 4000.0 + 1.0, 10.0)
    y = np.arange(-1000.0, 1000.0 + 1.0, 10.0)
    gx, gy = np.meshgrid(x, y)
    h = 200.0 + 400.0 * np.exp(-(((gx - 2000.0) / 100.0) ** 2)) * (1.0 + 0.3 * np.cos(gy / 300.0))
    h += 20.0 * np.sin(gx / 150.0)
    return GridTerrain(x_m=x, y_m=y, heights_m=h, name="steep ridge")


def ridge_path() -> np.ndarray:
    u = np.linspace(0.0, 1.0, 301)
    return np.vstack([100.0 + 3800.0 * u, -500.0 + 1100.0 * u + 200.0 * np.sin(2.0 * np.pi * u)])


def seed_delaunay() -> DelaunayTerrain:
    """The seed's relief sampled at the vertices of a rectangular mesh, triangulated (section IV.A)."""
    g = np.linspace(-6.0, 6.0, 49)
    gx, gy = np.meshgrid(g, g)
    xy = np.vstack([gx.ravel(), gy.ravel()])
    return DelaunayTerrain(xy_m=xy, heights_m=seed_terrain(1.0).height_m(xy))


def _case(name, seed, dem):
    """``(path (2, n), terrain, lift keyword arguments)`` of a named case."""
    if name in ("seed", "seed-delaunay"):
        s, p = seed
        terrain = s.terrain if name == "seed" else seed_delaunay()
        return p.path_m, terrain, _limits(s, p.speed_m_s)
    if name == "dem":
        s, p = dem
        return p.path_m, s.terrain, _limits(s, p.speed_m_s)
    kw = dict(speed_m_s=25.0, clearance_m=50.0, ceiling_m=600.0, max_climb_m_s=5.0, max_descent_m_s=3.0,
              threats=NO_THREATS)
    return ridge_path(), steep_ridge(), kw


def _limits(s, speed):
    v = s.vehicle
    return dict(speed_m_s=speed, clearance_m=s.altitude.clearance_m, ceiling_m=s.altitude.ceiling_m,
                max_climb_m_s=v.max_climb_m_s, max_descent_m_s=v.max_descent_m_s, threats=s.threats)


CASES = ["seed", "seed-delaunay", "ridge", "dem"]
METHODS = [ProfileSmoothing.SPLINE, ProfileSmoothing.POLYNOMIAL, ProfileSmoothing.NONE]


def _polyline_points(xyz: np.ndarray, per_segment: int) -> np.ndarray:
    """``per_segment - 1`` evenly spaced points inside each segment of the polyline ``xyz`` (3, n)."""
    f = np.arange(1, per_segment) / per_segment
    a, d = xyz[:, :-1, None], np.diff(xyz, axis=1)[:, :, None]
    return (a + d * f).reshape(3, -1)


@pytest.mark.parametrize("method", METHODS, ids=[m.value for m in METHODS])
@pytest.mark.parametrize("case", CASES)
def test_limits_hold_at_every_sample_and_speed_is_constant(case, method, seed, dem):
    path, terrain, kw = _case(case, seed, dem)
    traj = lift_path(path, terrain, options=TrajectoryOptions(smoothing=method), **kw)
    xyz = traj.xyz_m
    v, clearance, ceiling = kw["speed_m_s"], kw["clearance_m"], kw["ceiling_m"]

    # Clearance and ceiling at every station, with heights asked of the terrain again ...
    h = terrain.height_m(xyz[:2])
    np.testing.assert_array_equal(traj.terrain_m, h)
    assert np.all(xyz[2] - h >= clearance - 1e-6)
    assert np.all(xyz[2] - h <= ceiling + 1e-6)
    # ... and 0.1 m of it along the flown polyline between stations (sampled 8x more densely).
    inner = _polyline_points(xyz, 8)
    hi = terrain.height_m(inner[:2])
    assert np.all(inner[2] - hi >= clearance - 0.1)
    assert np.all(inner[2] - hi <= ceiling + 0.1)

    # Slopes over the horizontal distance, computed from the points.
    ds = np.hypot(*np.diff(xyz[:2], axis=1))
    grad = np.diff(xyz[2]) / ds
    c, d = kw["max_climb_m_s"] / v, kw["max_descent_m_s"] / v
    assert grad.max() <= c * (1 + 1e-9) and -grad.min() <= d * (1 + 1e-9)
    assert traj.max_climb_gradient == pytest.approx(max(grad.max(), 0.0), rel=1e-12, abs=1e-15)
    assert traj.max_descent_gradient == pytest.approx(max(-grad.min(), 0.0), rel=1e-12, abs=1e-15)
    # The vertical rates follow: V sin(atan(g)) <= V g.
    assert traj.max_climb_rate_m_s <= kw["max_climb_m_s"] * (1 + 1e-9)
    assert traj.max_descent_rate_m_s <= kw["max_descent_m_s"] * (1 + 1e-9)

    # Constant speed after re-timing (eq. (24)), T = L / V.
    step = np.sqrt((np.diff(xyz, axis=1) ** 2).sum(axis=0))
    speed = step / np.diff(traj.t_s)
    assert np.max(np.abs(speed / v - 1.0)) <= 1e-6
    assert traj.t_s[0] == 0.0
    assert traj.length_3d_m == pytest.approx(step.sum(), rel=1e-12)
    assert traj.flight_time_s == pytest.approx(step.sum() / v, rel=1e-12)

    # The horizontal track is the given path: every vertex is a station, and the stations'
    # polyline is no longer than the path's (any station off the path would lengthen it).
    length_2d = np.hypot(*np.diff(path, axis=1)).sum()
    assert np.hypot(*np.diff(xyz[:2], axis=1)).sum() == pytest.approx(length_2d, rel=1e-12)
    stations = {tuple(p) for p in np.round(xyz[:2].T, 9)}
    assert all(tuple(p) in stations for p in np.round(path.T, 9))
    assert xyz.shape[1] >= TrajectoryOptions().min_samples

    # The smooth profile lies on or above the exact envelope, which is the lowest admissible.
    assert np.all(xyz[2] >= traj.envelope_m - 1e-9)
    expected = ProfileSmoothing.NONE if method is ProfileSmoothing.NONE else method
    assert traj.profile_method is expected
    if method is ProfileSmoothing.NONE:
        np.testing.assert_array_equal(xyz[2], traj.envelope_m)


def _vertical_curvature_per_m(traj) -> np.ndarray:
    """``|d²z/ds²|`` (1/m) between stations: the vertical acceleration is ``V²`` times it."""
    g = np.diff(traj.xyz_m[2]) / np.diff(traj.horizontal_distance_m)
    return np.abs(np.diff(g)) / np.diff(traj.horizontal_distance_m)[1:]


@pytest.mark.parametrize("case, factor, raise_m", [("ridge", 0.05, 3.0), ("dem", 0.5, 1.5)])
def test_the_spline_rounds_the_kinks_of_the_envelope_at_little_height(case, factor, raise_m, seed, dem):
    path, terrain, kw = _case(case, seed, dem)
    exact = lift_path(path, terrain, options=TrajectoryOptions(smoothing="none"), **kw)
    smooth = lift_path(path, terrain, **kw)
    assert smooth.profile_method is ProfileSmoothing.SPLINE
    # The envelope bends at single stations (an impulse of vertical acceleration); the spline does not.
    assert _vertical_curvature_per_m(smooth).max() < factor * _vertical_curvature_per_m(exact).max()
    # Lower is safer: on average the smooth curve flies only a little above the lowest profile.
    assert np.mean(smooth.xyz_m[2] - exact.xyz_m[2]) < raise_m


def test_where_the_smooth_curve_would_break_the_ceiling_it_is_clipped_and_corrected():
    # A tent at the slope limits with the ceiling 0.5 m above it: the spline's rounded top
    # (and its bump over the apex) would rise higher.
    s = np.linspace(0.0, 1000.0, 1001)
    floor = np.zeros(1001)
    floor[500] = 100.0
    env = lowest_profile(s, floor, max_climb_gradient=0.2, max_descent_gradient=0.2)
    upper = env + 0.5
    options = TrajectoryOptions(smoothing_length_m=100.0)
    unclipped, _, _ = smooth_profile(s, env, env + 100.0, max_climb_gradient=0.2, max_descent_gradient=0.2,
                                     options=options)
    assert np.max(unclipped - upper) > 1.0
    z, method, corrected = smooth_profile(s, env, upper, max_climb_gradient=0.2, max_descent_gradient=0.2,
                                          options=options)
    assert method is ProfileSmoothing.SPLINE and corrected > 0
    assert np.all(z >= env - 1e-9) and np.all(z <= upper + 1e-6)
    g = np.diff(z) / np.diff(s)
    assert g.max() <= 0.2 + 1e-9 and g.min() >= -0.2 - 1e-9


def test_station_spacing_and_terrain_extent_are_honoured():
    terrain = _wall(lambda x: 0.1 * x)
    path = np.array([[0.0, 400.0, 1000.0], [0.0, 30.0, 0.0]])
    kw = dict(speed_m_s=20.0, clearance_m=50.0, ceiling_m=300.0, max_climb_m_s=3.0, max_descent_m_s=3.0,
              threats=NO_THREATS)
    traj = lift_path(path, terrain, options=TrajectoryOptions(min_samples=10, max_step_m=0.75), **kw)
    assert np.diff(traj.horizontal_distance_m).max() <= 0.75 * (1 + 1e-12)
    with pytest.raises(OutOfTerrainError, match=r"^terrain: xy_m\[:, \d+\]: \(\d+\.\d, 1\d\d\.\d\) m is outside"):
        lift_path(path + np.array([[0.0], [80.0]]), terrain, **kw)


# --------------------------------------------------------------------------- the exact envelope


def test_the_envelope_is_the_lowest_profile_a_linear_program_finds():
    rng = np.random.default_rng(7)
    n = 60
    ds = rng.uniform(5.0, 40.0, n - 1)
    ds[17] = 0.0  # a repeated station must get one altitude
    s = np.concatenate(([0.0], np.cumsum(ds))) + 1234.0
    terrain = 300.0 + np.cumsum(rng.normal(0.0, 25.0, n))
    c, d = 0.3, 0.15
    z = altitude_profile(s, terrain, clearance_m=30.0, ceiling_m=1e4, max_climb_gradient=c, max_descent_gradient=d)

    # min sum z  s.t.  z >= terrain + 30,  z[i+1] - z[i] <= c ds,  z[i] - z[i+1] <= d ds.
    rows = np.zeros((2 * (n - 1), n))
    i = np.arange(n - 1)
    rows[i, i], rows[i, i + 1] = -1.0, 1.0
    rows[n - 1 + i, i], rows[n - 1 + i, i + 1] = 1.0, -1.0
    rhs = np.concatenate((c * ds, d * ds))
    lp = linprog(np.ones(n), A_ub=rows, b_ub=rhs, bounds=[(h + 30.0, None) for h in terrain], method="highs")
    assert lp.status == 0
    np.testing.assert_allclose(z, lp.x, rtol=0, atol=1e-6)
    # The envelope is genuinely shaped by the slope limits here, not just the floor.
    assert np.sum(z > terrain + 30.0 + 1.0) > 10


def test_a_single_peak_gives_the_tent_of_the_limits():
    s = np.linspace(0.0, 1000.0, 101)
    floor = np.zeros(101)
    floor[60] = 100.0
    z = lowest_profile(s, floor, max_climb_gradient=0.2, max_descent_gradient=0.1)
    tent = np.where(s <= 600.0, 100.0 - 0.2 * (600.0 - s), 100.0 - 0.1 * (s - 600.0))
    np.testing.assert_allclose(z, np.maximum(tent, 0.0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", METHODS, ids=[m.value for m in METHODS])
def test_flat_terrain_gives_a_level_profile_at_exactly_the_clearance(method):
    u = np.linspace(0.0, 1.5 * np.pi, 400)
    path = np.vstack([800.0 * np.cos(u), 500.0 * np.sin(u) + 0.3 * u**2])
    traj = lift_path(path, FlatTerrain(elevation_m=123.0), speed_m_s=20.0, clearance_m=50.0, ceiling_m=300.0,
                     max_climb_m_s=3.0, max_descent_m_s=2.0, threats=NO_THREATS,
                     options=TrajectoryOptions(smoothing=method))
    assert np.all(traj.xyz_m[2] == 173.0)
    assert traj.min_clearance_m == traj.max_clearance_m == 50.0
    assert traj.max_climb_gradient == traj.max_descent_gradient == 0.0
    assert traj.length_3d_m == pytest.approx(np.hypot(*np.diff(path, axis=1)).sum(), rel=1e-12)


# --------------------------------------------------------------------------- infeasible limits


def _wall(heights_at_x):
    x = np.arange(0.0, 1000.0 + 1.0, 10.0)
    y = np.array([-100.0, 100.0])
    return GridTerrain(x_m=x, y_m=y, heights_m=np.vstack([heights_at_x(x)] * 2))


def _lift_straight(terrain, **kw):
    path = np.array([[0.0, 1000.0], [0.0, 0.0]])
    limits = dict(speed_m_s=20.0, clearance_m=50.0, ceiling_m=200.0, max_climb_m_s=2.0, max_descent_m_s=2.0,
                  threats=NO_THREATS)
    limits.update(kw)
    # 101 stations: one on every grid node, 10 m apart.
    return lift_path(path, terrain, options=TrajectoryOptions(min_samples=101), **limits)


def test_a_ridge_too_steep_to_climb_is_named_with_where_and_how_much():
    # 0 m up to x = 500, a 300 m wall over the next 10 m.  At climb gradient 2/20 = 0.1 the
    # profile must be at 350 - 0.1 (510 - s) at s <= 510: 349 m at s = 500, where the ceiling is 200 m.
    terrain = _wall(lambda x: np.where(x <= 500.0, 0.0, 300.0))
    with pytest.raises(InfeasibleError) as info:
        _lift_straight(terrain)
    assert str(info.value) == (
        "trajectory: altitude: ridge too steep to climb before 510.0 m (climb gradient 0.1):"
        " needs 349.0 m AMSL at 500.0 m along the path, 149.0 m above the ceiling 200.0 m AMSL"
        " (terrain 0.0 m + ceiling 200.0 m)"
    )
    assert isinstance(info.value, ValueError)
    # A climb rate of 700 m/s (gradient 35) follows the same wall (slope 30) at the clearance.
    traj = _lift_straight(terrain, max_climb_m_s=700.0)
    assert np.diff(traj.envelope_m).max() / 10.0 == pytest.approx(30.0)
    assert traj.min_clearance_m >= 50.0 - 1e-9 and traj.max_climb_gradient <= 35.0


def test_terrain_falling_too_fast_to_descend_is_named_with_where_and_how_much():
    terrain = _wall(lambda x: np.where(x <= 490.0, 300.0, 0.0))
    with pytest.raises(InfeasibleError) as info:
        _lift_straight(terrain)
    assert str(info.value) == (
        "trajectory: altitude: terrain too high to descend from after 490.0 m (descent gradient 0.1):"
        " needs 349.0 m AMSL at 500.0 m along the path, 149.0 m above the ceiling 200.0 m AMSL"
        " (terrain 0.0 m + ceiling 200.0 m)"
    )


def test_a_ceiling_below_the_clearance_is_named_with_where_and_how_much():
    s = np.arange(0.0, 100.0, 10.0)
    ceiling = np.full(10, 300.0)
    ceiling[3] = 40.0
    with pytest.raises(InfeasibleError) as info:
        altitude_profile(s, np.full(10, 100.0), clearance_m=50.0, ceiling_m=ceiling,
                         max_climb_gradient=0.1, max_descent_gradient=0.1)
    assert str(info.value) == (
        "trajectory: altitude: ceiling below clearance at 30.0 m along the path:"
        " needs 150.0 m AMSL (clearance 50.0 m over terrain 100.0 m), 10.0 m above the ceiling 140.0 m AMSL"
        " (ceiling 40.0 m)"
    )


@pytest.mark.parametrize("call, message", [
    (lambda: altitude_profile([0.0, 2.0, 1.0], [0.0] * 3, clearance_m=1.0, ceiling_m=2.0,
                              max_climb_gradient=0.1, max_descent_gradient=0.1),
     "trajectory: distance_m: must be non-decreasing, got 2.0 then 1.0 at index 1"),
    (lambda: altitude_profile([0.0, 1.0], [0.0, 0.0], clearance_m=1.0, ceiling_m=2.0,
                              max_climb_gradient=0.0, max_descent_gradient=0.1),
     "trajectory: max_climb_gradient: must be finite and > 0, got 0.0"),
    (lambda: lift_path(np.zeros((3, 4)), FlatTerrain(), speed_m_s=1.0, clearance_m=1.0, ceiling_m=2.0,
                       max_climb_m_s=1.0, max_descent_m_s=1.0, threats=NO_THREATS),
     "trajectory: path_m: expected shape (2, n) with n >= 2, got (3, 4)"),
    (lambda: lift_path(np.zeros((2, 4)), FlatTerrain(), speed_m_s=1.0, clearance_m=1.0, ceiling_m=2.0,
                       max_climb_m_s=1.0, max_descent_m_s=1.0, threats=NO_THREATS),
     "trajectory: path_m: every point coincides with the first"),
    (lambda: lift_path(np.eye(2), FlatTerrain(), speed_m_s=-1.0, clearance_m=1.0, ceiling_m=2.0,
                       max_climb_m_s=1.0, max_descent_m_s=1.0, threats=NO_THREATS),
     "trajectory: speed_m_s: must be finite and > 0, got -1.0"),
    (lambda: TrajectoryOptions(smoothing="cubic"),  # type: ignore[arg-type]  # not a ProfileSmoothing on purpose
     "TrajectoryOptions: smoothing: expected 'spline', 'polynomial' or 'none', got 'cubic'"),
])
def test_misuse_is_a_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=rf"\A{re.escape(message)}\Z") as info:
        call()
    assert not isinstance(info.value, InfeasibleError)


# --------------------------------------------------------------------------- risk


def test_risk_on_a_sloped_plane_matches_an_independent_quadrature():
    # A plane is reproduced exactly by the grid, its slope along the path (0.0537) is within
    # the climb gradient 0.2, so the trajectory is the straight line 50 m above it.
    x = np.linspace(-100.0, 2100.0, 111)
    y = np.linspace(-100.0, 1100.0, 61)
    gx, gy = np.meshgrid(x, y)
    terrain = GridTerrain(x_m=x, y_m=y, heights_m=100.0 + 0.05 * gx + 0.02 * gy)
    field = ThreatField((GaussianThreat(x_m=900.0, y_m=600.0, alpha=0.01, beta=1e-5, gamma=2e-5),))
    a, b = np.array([0.0, 0.0]), np.array([2000.0, 1000.0])
    path = np.vstack([np.linspace(a[0], b[0], 50), np.linspace(a[1], b[1], 50)])
    traj = lift_path(path, terrain, speed_m_s=25.0, clearance_m=50.0, ceiling_m=300.0, max_climb_m_s=5.0,
                     max_descent_m_s=3.0, threats=field)
    length = float(np.hypot(*(b - a)))
    slope = (0.05 * 2000.0 + 0.02 * 1000.0) / length
    np.testing.assert_allclose(traj.xyz_m[2] - traj.terrain_m, 50.0, rtol=0, atol=1e-6)
    integral, _ = quad(lambda u: float(field.value((a + (b - a) * u / length)[:, None])[0]), 0.0, length,
                       epsabs=0, epsrel=1e-12, limit=200)
    expected = math.sqrt(1.0 + slope**2) * integral / 25.0
    assert traj.risk_3d == pytest.approx(expected, rel=1e-9)
    assert traj.length_3d_m == pytest.approx(length * math.sqrt(1.0 + slope**2), rel=1e-12)


def test_on_flat_terrain_the_3d_risk_is_the_plans_risk(seed):
    s, plan = seed
    traj = lift_path(plan.path_m, FlatTerrain(), **_limits(s, plan.speed_m_s))
    assert traj.risk_3d == pytest.approx(line_integral_of_polyline(s.threats, plan.path_m) / plan.speed_m_s, rel=1e-9)
    assert traj.risk_3d == pytest.approx(plan.risk, rel=1e-4)
    # Over the seed's hill the track is longer, so the risk is higher by between min f and
    # max f along the path times the extra length over V.
    hilly = trajectory_from_plan(plan, s)
    f = s.threats.value(hilly.xyz_m[:2])
    extra_s = (hilly.length_3d_m - hilly.length_2d_m) / plan.speed_m_s
    assert extra_s > 0
    assert f.min() * extra_s < hilly.risk_3d - traj.risk_3d < f.max() * extra_s


# --------------------------------------------------------------------------- dynamics


@pytest.mark.parametrize("turn", [1.0, -1.0], ids=["left", "right"])
def test_dynamics_on_a_circular_arc(turn):
    radius, v = 500.0, 20.0
    u = np.linspace(0.0, 0.5 * np.pi, 201)
    path = radius * np.vstack([np.cos(turn * u), np.sin(turn * u)])
    kw = dict(speed_m_s=v, clearance_m=50.0, ceiling_m=300.0, max_climb_m_s=3.0, max_descent_m_s=2.0,
              threats=NO_THREATS)
    traj = lift_path(path, FlatTerrain(), max_bank_deg=4.0, **kw)
    np.testing.assert_allclose(traj.curvature_per_m, turn / radius, rtol=1e-9)
    assert traj.max_turn_rate_deg_s == pytest.approx(math.degrees(v / radius), rel=1e-9)
    assert traj.max_lateral_accel_m_s2 == pytest.approx(v**2 / radius, rel=1e-9)
    bank = math.degrees(math.atan(v**2 / (STANDARD_GRAVITY_M_S2 * radius)))  # 4.66 degrees
    assert traj.max_bank_deg == pytest.approx(bank, rel=1e-9)
    np.testing.assert_allclose(traj.bank_deg, turn * bank, rtol=1e-9)
    assert traj.bank_limit_deg == 4.0 and traj.bank_limit_exceeded
    assert not lift_path(path, FlatTerrain(), max_bank_deg=5.0, **kw).bank_limit_exceeded
    assert not lift_path(path, FlatTerrain(), **kw).bank_limit_exceeded


def test_curvature_is_exact_on_a_sampled_circle_and_zero_on_a_line():
    t = np.sort(np.random.default_rng(3).uniform(0.0, 6.0, 50))
    circle = 3.0 + 250.0 * np.vstack([np.cos(t), np.sin(t)])
    np.testing.assert_allclose(path_curvature(circle), 1 / 250.0, rtol=1e-9)
    line = np.vstack([np.linspace(0.0, 9.0, 10), 2.0 * np.linspace(0.0, 9.0, 10)])
    np.testing.assert_allclose(path_curvature(line), 0.0, atol=1e-15)


def test_the_scenarios_bank_limit_reaches_the_trajectory(seed):
    _, plan = seed
    text = (EXAMPLES / "seed-example.toml").read_text().replace(
        "max_descent_m_s = 3.0", "max_descent_m_s = 3.0\nmax_bank_deg = 30.0")
    s = parse_scenario(text, source="seed.toml", base_dir=EXAMPLES)
    assert s.vehicle.max_bank_deg == 30.0
    traj = trajectory_from_plan(plan, s)
    # At V = 4 m/s the seed's tightest turn (radius about 2.2 m) needs about 37 degrees of bank.
    assert traj.bank_limit_deg == 30.0 and traj.max_bank_deg > 30.0 and traj.bank_limit_exceeded
    assert trajectory_from_plan(plan, load_scenario(EXAMPLES / "seed-example.toml")).bank_limit_deg is None


# --------------------------------------------------------------------------- timing, data, codecs


def test_constant_speed_times_are_arc_length_over_speed():
    xyz = np.array([[0.0, 3.0, 3.0, 3.0], [0.0, 4.0, 4.0, 10.0], [0.0, 0.0, 12.0, 12.0]])
    t, length = constant_speed_times(xyz, 2.0)
    np.testing.assert_allclose(length, [0.0, 5.0, 17.0, 23.0], rtol=1e-15)
    np.testing.assert_allclose(t, [0.0, 2.5, 8.5, 11.5], rtol=1e-15)


def test_trajectory_arrays_are_read_only(seed):
    s, plan = seed
    traj = trajectory_from_plan(plan, s)
    for name in ("t_s", "xyz_m", "terrain_m", "distance_m", "horizontal_distance_m", "envelope_m", "curvature_per_m"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(traj, name)[0] = 1.0
    with pytest.raises(AttributeError):
        traj.speed_m_s = 1.0


def test_csv_is_the_whole_expected_text():
    frame = LocalFrame(origin_lat_deg=36.59, origin_lon_deg=-84.25)
    path = np.array([[0.0, 30.0], [0.0, 40.0]])
    traj = lift_path(path, FlatTerrain(elevation_m=250.0), speed_m_s=10.0, clearance_m=50.0, ceiling_m=300.0,
                     max_climb_m_s=3.0, max_descent_m_s=2.0, threats=NO_THREATS,
                     options=TrajectoryOptions(min_samples=3))
    lat, lon = frame.enu_to_geodetic(np.array([0.0, 15.0, 30.0]), np.array([0.0, 20.0, 40.0]))
    rows = [f"{t:.6f},{x:.6f},{y:.6f},300.000000,{la:.9f},{lo:.9f},250.000000,10.000000"
            for t, x, y, la, lo in zip((0.0, 2.5, 5.0), (0.0, 15.0, 30.0), (0.0, 20.0, 40.0), lat, lon, strict=True)]
    text = trajectory_csv(traj, frame)
    assert text == "t_s,x_m,y_m,z_amsl_m,lat_deg,lon_deg,terrain_m,speed_m_s\n" + "\n".join(rows) + "\n"
    assert rows[0].startswith("0.000000,0.000000,0.000000,300.000000,36.590000000,-84.250000000,")
    # 9 decimals keep the position to about 0.1 mm.
    back = np.loadtxt(text.splitlines()[1:], delimiter=",")
    x, y = frame.geodetic_to_enu(back[:, 4], back[:, 5])
    assert np.max(np.hypot(x - back[:, 1], y - back[:, 2])) < 1e-4


def test_summary_has_the_documented_keys_and_plain_values(dem):
    s, plan = dem
    traj = trajectory_from_plan(plan, s)
    summary = trajectory_summary(traj)
    assert set(summary) == {
        "min_clearance_m", "max_clearance_m", "max_climb_gradient", "max_descent_gradient", "length_3d_m",
        "flight_time_s", "risk_3d", "max_climb_rate_m_s", "max_descent_rate_m_s", "max_turn_rate_deg_s",
        "max_lateral_accel_m_s2", "max_bank_deg", "bank_limit_deg", "bank_limit_exceeded", "profile_method",
        "samples",
    }
    json.dumps(summary, allow_nan=False)
    assert summary["min_clearance_m"] == pytest.approx(60.0, abs=1e-6)
    assert summary["max_climb_gradient"] <= 4.0 / 25.0 * (1 + 1e-9)
    assert summary["flight_time_s"] == traj.flight_time_s and summary["risk_3d"] == traj.risk_3d
    assert summary["bank_limit_deg"] is None and summary["bank_limit_exceeded"] is False
    assert summary["profile_method"] == "spline" and summary["samples"] == traj.t_s.size
    # Over real terrain the 3D track is longer than the planned 2D length.
    assert summary["length_3d_m"] > plan.path_length_m
