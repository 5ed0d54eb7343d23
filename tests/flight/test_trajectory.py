"""The timed trajectory (companion/flight/trajectory.py): the profile keeps the vehicle's limits,
stops at the end of the route, turns within the lateral bound, keeps its arcs and commitments out
of the inflated zones (shapely as the oracle), and is never faster than the straight-line bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from companion.flight.trajectory import SHARP_STEP_MPS, Limits, plan, straight_bound_s, time_optimal_s
from companion.geo.obstacles import ObstacleSet

MARGIN = 2.0

routes = st.lists(st.tuples(st.floats(-80, 80), st.floats(-80, 80)), min_size=2, max_size=8).map(
    lambda pts: np.asarray(pts, dtype=float))
limits = st.builds(Limits, st.floats(0.5, 15.0), st.floats(0.5, 5.0), st.floats(0.5, 6.0), st.sampled_from([0.0, 1.0, 3.0]))


def _accels(tr):
    """Longitudinal acceleration between samples, m/s² (from Δ(v²) / 2Δσ)."""
    ds = np.hypot(*np.diff(tr.p_ne, axis=0).T)
    ok = ds > 1e-6
    return np.diff(tr.v_mps ** 2)[ok] / (2.0 * ds[ok])


@settings(max_examples=150, deadline=None)
@given(routes, limits, st.floats(0.0, 15.0))
def test_the_profile_keeps_the_limits_and_stops_at_the_end(route, lim, v0):
    v0 = min(v0, lim.speed_mps)
    tr = plan(route, lim, v_start_mps=v0)
    assert np.all(tr.v_mps <= lim.speed_mps + 1e-9)
    assert tr.v_mps[-1] == 0.0
    assert tr.v_mps[0] == pytest.approx(v0) or len(tr.s_m) == 1
    acc = _accels(tr)
    if len(tr.s_m) > 2:
        # after the first interval (a start faster than the route allows to stop is slowed at once)
        assert np.all(np.abs(acc[1:]) <= lim.accel_mps2 * (1 + 1e-6) + 1e-9)
    assert np.all(np.diff(tr.s_m) >= 0) and np.all(np.diff(tr.t_s) >= 0)


@settings(max_examples=150, deadline=None)
@given(routes, limits)
def test_no_turn_asks_more_than_the_lateral_bound_and_the_time_beats_no_straight_line(route, lim):
    tr = plan(route, lim)
    if len(tr.s_m) < 3:
        return
    # curvature from the tangent's turn over the path length between samples
    ds = np.hypot(*np.diff(tr.p_ne, axis=0).T)
    a, b = tr.u_ne[:-1], tr.u_ne[1:]
    turn = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b)))
    arc = (ds > 1e-6) & (turn > 1e-6)
    v = np.minimum(tr.v_mps[:-1], tr.v_mps[1:])
    lateral_ok = v[arc] ** 2 * turn[arc] / ds[arc] <= lim.lat_accel_mps2 * 1.02 + 1e-6
    # a vertex no arc rounds (without zones: only a route that turns back on itself) is a
    # velocity step at a sample, bounded by SHARP_STEP_MPS instead
    step_ok = 2.0 * tr.v_mps[1:][arc] * np.sin(turn[arc] / 2.0) <= SHARP_STEP_MPS + 1e-6
    step_ok |= 2.0 * tr.v_mps[:-1][arc] * np.sin(turn[arc] / 2.0) <= SHARP_STEP_MPS + 1e-6
    assert np.all(lateral_ok | step_ok)
    # the time is no less than the straight line between the ends at the same speed and acceleration
    chord = float(np.hypot(*(route[-1] - route[0])))
    assert tr.duration_s >= straight_bound_s(chord, lim.speed_mps, lim.accel_mps2) - 1e-6
    assert time_optimal_s(route, lim) <= tr.duration_s + 1e-6


def test_it_slows_before_a_corner_not_after_it():
    route = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 40.0]])
    tr = plan(route, Limits(10.0, 2.5, 2.5))
    corner = tr.speed_at(60.0)
    assert corner == pytest.approx(math.sqrt(2.5 * 20.0))  # sqrt(a_lat · R): blend 20 m (half the 40 m leg), R = 20 m
    assert tr.speed_at(25.0) == pytest.approx(10.0)        # full speed on the way
    # it slows over the 10 m before the arc (from s = 40 m) at the acceleration, and holds the
    # arc's speed through it
    assert corner < tr.speed_at(35.0) < 10.0
    assert tr.speed_at(45.0) == pytest.approx(corner) and tr.speed_at(75.0) == pytest.approx(corner)


def test_arcs_and_commitments_keep_out_of_the_inflated_zones():
    # a wall straight ahead of the first leg: the route turns right before it
    wall = (70.0, -20.0, 80.0, 60.0)
    inside = (61.5, -30.0, 90.0, -2.5)   # the inside of the turn: the arc may not cut into its margin
    obs = ObstacleSet.from_rects(np.array([wall, inside]), margin_m=MARGIN)
    route = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 40.0]])
    lim = Limits(10.0, 2.5, 2.5, commit_s=3.0)
    tr = plan(route, lim, obstacles=obs, commit_slack_m=0.5)
    zones = [box(*wall), box(*inside)]
    line = LineString(tr.p_ne)
    assert min(z.distance(line) for z in zones) >= MARGIN - 1e-6
    # every sample's commitment (its feed-forward·T straight on, then the stop from its planned
    # speed) keeps margin − slack (shapely as the oracle)
    assert tr.ff_mps is not None
    for p, u, v, ff in zip(tr.p_ne, tr.u_ne, tr.v_mps, tr.ff_mps):
        assert 0.0 <= ff <= v + 1e-12
        if v <= 0.3 + 1e-9:
            continue
        ray = LineString([p, p + u * float(lim.commit_m(v, ff))])
        assert min(z.distance(ray) for z in zones) >= MARGIN - 0.5 - 1e-6, (p, v, ff)
    # towards the wall the feed-forward is cut below the planned speed, which keeps more of its
    # speed than a profile slowed until the whole commitment fits
    assert np.any(tr.ff_mps < tr.v_mps - 0.5)
    full = lim.commit_m(tr.v_mps)
    old_rule_fits = np.array([min(z.distance(LineString([p, p + u * float(d)])) for z in zones) >= MARGIN - 0.5
                              for p, u, d in zip(tr.p_ne, tr.u_ne, full)])
    assert not old_rule_fits.all()
    # and it is no faster than the same route without any stop rule
    assert tr.duration_s >= plan(route, Limits(10.0, 2.5, 2.5), obstacles=obs).duration_s - 1e-9


def test_the_trajectory_clock():
    tr = plan(np.array([[0.0, 0.0], [100.0, 0.0]]), Limits(5.0, 2.5, 2.5))
    assert tr.duration_s == pytest.approx(straight_bound_s(100.0, 5.0, 2.5), rel=1e-3)
    s = tr.advance(0.0, 2.0)                     # 2 s at 2.5 m/s² from rest: 5 m
    assert s == pytest.approx(5.0, rel=1e-2)
    p, v = tr.state_at(50.0)
    assert np.allclose(p, [50.0, 0.0]) and np.allclose(v, [5.0, 0.0])
    assert tr.advance(99.0, 60.0) == pytest.approx(100.0)


@pytest.mark.parametrize("bad", [dict(speed_mps=0.0), dict(accel_mps2=float("nan")), dict(lat_accel_mps2=-1.0),
                                 dict(commit_s=-1.0)])
def test_limits_refuse_what_cannot_be_flown(bad):
    with pytest.raises(ValueError):
        Limits(**{**dict(speed_mps=5.0, accel_mps2=2.5, lat_accel_mps2=2.5), **bad})


def test_a_route_of_one_point_is_a_standstill():
    tr = plan(np.array([[3.0, 4.0]]), Limits(5.0, 2.5, 2.5))
    assert tr.duration_s == 0.0 and np.allclose(tr.state_at(0.0)[0], [3.0, 4.0]) and not math.isnan(tr.speed_at(0.0))


def test_an_integer_speed_plans_as_its_float():
    """``Limits(5, ...)`` (a speed given as an int) plans the same profile as 5.0: the caps were
    once an integer array, and a turn's 0.4 m/s cap became 0 — a trajectory that never ended."""
    route = np.array([[0.0, 0.0], [20.0, 0.0], [0.5, 0.3], [10.0, 10.0]])  # a near reversal
    a, b = plan(route, Limits(5, 2, 2)), plan(route, Limits(5.0, 2.0, 2.0))
    assert np.allclose(a.v_mps, b.v_mps) and a.duration_s == pytest.approx(b.duration_s)
    assert a.duration_s < 60.0 and np.all(a.v_mps[1:-1] > 0.0)


def test_the_bound_to_an_acceptance_radius_is_the_straight_run_without_the_last_stop():
    """A flight arrives within its acceptance radius, still moving: its bound runs to that point
    at whatever speed — 99 m from rest at 5 m/s, 2.5 m/s²: 2 s to speed (5 m), 94 m at 5 m/s."""
    route = np.array([[0.0, 0.0], [100.0, 0.0]])
    assert time_optimal_s(route, Limits(5.0, 2.5, 2.5), arrive_within_m=1.0) == pytest.approx(2.0 + 94.0 / 5.0, rel=1e-3)
    assert time_optimal_s(route, Limits(5.0, 2.5, 2.5)) == pytest.approx(straight_bound_s(100.0, 5.0, 2.5), rel=1e-3)
    assert time_optimal_s(route, Limits(5.0, 2.5, 2.5), arrive_within_m=150.0) == 0.0


def test_the_stop_at_the_goal_allows_for_the_autopilots_stop_lag():
    """With ``lag_at_end`` every sample can still stop by the end counting the stop lag
    (v·L + v²/2a ≤ distance to go): a vehicle that starts braking L late rests at the goal.
    Without a lag, or without the flag, the profile is the plain one."""
    route = np.array([[0.0, 0.0], [80.0, 0.0]])
    lag = Limits(10.0, 2.5, 2.5, 3.0, stop_lag_s=1.0)
    plain = plan(route, lag)
    tr = plan(route, lag, lag_at_end=True)
    togo = tr.end_s - tr.s_m
    assert np.all(lag.stop_m(tr.v_mps) <= togo + 1e-6)
    assert np.any(lag.stop_m(plain.v_mps) > togo + 0.5)  # the plain stop would end past the goal for a late start
    assert tr.v_mps[-1] == 0.0 and tr.duration_s > plain.duration_s
    no_lag = Limits(10.0, 2.5, 2.5, 3.0)
    assert np.array_equal(plan(route, no_lag, lag_at_end=True).v_mps, plan(route, no_lag).v_mps)
