"""The carrot rules of continuous flight (companion/flight/cruise.py), against shapely as the oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from companion.flight.cruise import CruiseConfig, lead_for, pick_lead
from companion.geo.obstacles import ObstacleSet

MARGIN = 2.0
BUDGET = 0.5


def test_lead_is_the_larger_of_the_gain_distance_and_the_stopping_distance():
    assert lead_for(5.0, 2.5, 1.0) == pytest.approx(10.0)   # v²/a
    assert lead_for(1.0, 2.5, 1.0) == pytest.approx(1.0)    # v/k
    assert lead_for(3.0, 2.5, 0.5) == pytest.approx(6.0)


@pytest.mark.parametrize("bad", [dict(speed_mps=0.1), dict(speed_mps=float("nan")), dict(speed_mps=31.0),
                                 dict(accel_mps2=0.0), dict(position_gain=-1.0), dict(tracking_lag_s=-0.1)])
def test_config_refuses_what_cannot_be_flown(bad):
    with pytest.raises(ValueError):
        CruiseConfig(**bad)


rect = st.tuples(st.floats(0, 40), st.floats(0, 40), st.floats(1, 15), st.floats(1, 15))


@settings(max_examples=120, deadline=None)
@given(rects=st.lists(rect, min_size=1, max_size=6), p=st.tuples(st.floats(0, 50), st.floats(0, 50)),
       v=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
       carrots=st.lists(st.tuples(st.floats(0, 50), st.floats(0, 50)), min_size=1, max_size=8))
def test_a_chosen_carrot_is_never_behind_an_inflated_zone(rects, p, v, carrots):
    """Whatever the geometry, the segment from the position to the chosen carrot keeps the margin
    from every zone (when the position itself is outside the margin: shapely's distance)."""
    rs = np.array([(x, y, x + w, y + h) for x, y, w, h in rects])
    obs = ObstacleSet.from_rects(rs, margin_m=MARGIN)
    P, C = np.array(p, float), np.array(carrots, float)
    zones = [box(*r) for r in rs]
    start_outside = all(z.distance(LineString([P, P]).centroid) >= MARGIN for z in zones)
    k = pick_lead(P, np.array(v, float), C, obs, BUDGET, 0.5)
    if k is None:
        return
    if start_outside:
        seg = LineString([P, C[k]]) if not np.array_equal(P, C[k]) else LineString([P, P + 1e-9])
        assert min(z.distance(seg) for z in zones) >= MARGIN - 1e-6
    else:  # inside a margin: only an escape (the planner's own rule) may be taken
        assert obs.steps_valid(P, C[k][None])[0]


def test_open_space_takes_the_longest_lead():
    obs = ObstacleSet.from_rects(np.array([[100.0, 100.0, 110.0, 110.0]]), margin_m=MARGIN)
    carrots = np.array([[11.0, 0.0], [6.0, 0.0], [2.0, 0.0]])
    assert pick_lead(np.zeros(2), np.array([5.0, 0.0]), carrots, obs, BUDGET, 0.5) == 0


def test_fast_towards_a_zone_it_brakes_but_turning_away_from_one_it_does_not():
    # a zone to the north (x up) of the route; the route turns east along its margin
    obs = ObstacleSet.from_rects(np.array([[4.6, -20.0, 20.0, 20.0]]), margin_m=MARGIN)
    carrots = np.array([[2.5, 8.0], [2.5, 4.0], [2.5, 1.0]])  # along the margin's edge (clearance 2.1 m)
    p = np.array([0.0, 0.0])
    # flying north at 5 m/s: it would overshoot into the margin before it turns, so the shortest lead
    assert pick_lead(p, np.array([5.0, 0.0]), carrots, obs, BUDGET, 0.5) == 2
    # flying south-east, away from the zone: the turn keeps its room, so the longest lead
    assert pick_lead(p, np.array([-1.0, 3.0]), carrots, obs, BUDGET, 0.5) == 0


def test_no_carrot_when_every_way_is_blocked():
    obs = ObstacleSet.from_rects(np.array([[5.0, -10.0, 8.0, 10.0]]), margin_m=MARGIN)
    carrots = np.array([[12.0, 0.0], [10.0, 1.0]])
    assert pick_lead(np.zeros(2), np.array([1.0, 0.0]), carrots, obs, BUDGET, 0.5) is None


def test_straight_on_past_a_corner_on_its_outer_side():
    # a zone to the north-east of a route that runs north along its west margin, then turns east
    # around its top corner: the carrot kept short of the corner, and one lead straight on past it
    from companion.flight.cruise import straight_on

    obs = ObstacleSet.from_rects(np.array([[0.0, 4.6, 10.0, 20.0]]), margin_m=MARGIN)  # x north, y east
    p = np.array([5.0, 2.5])
    corner = np.array([12.5, 2.5])  # the route's vertex beyond the zone's north edge, on its margin
    ahead = straight_on(p, np.array([5.0, 0.0]), corner - np.array([1.0, 0.0]), 11.0, obs, BUDGET, 0.5)
    assert ahead is not None and ahead[0] == pytest.approx(16.0) and ahead[1] == pytest.approx(2.5)
    seg = LineString([p, ahead])
    assert box(0.0, 4.6, 10.0, 20.0).distance(seg) >= MARGIN - 1e-9
    # straight on into a zone: refused
    wall = ObstacleSet.from_rects(np.array([[14.0, -5.0, 20.0, 10.0]]), margin_m=MARGIN)
    assert straight_on(p, np.array([5.0, 0.0]), corner - np.array([1.0, 0.0]), 11.0, wall, BUDGET, 0.5) is None
