"""The fleet's shapes against shapely: capsules and ways contain the true buffers, the route
ahead is cut at its length, give-way targets leave every shape and are clear steps."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from companion.fleet.board import FleetBoard, Sample
from companion.fleet.config import FleetConfig
from companion.fleet.separation import capsule, containing, give_way_target, member_obstacles, polyline, route_ahead
from companion.geo.obstacles import ObstacleSet

coord = st.floats(-100, 100, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(ax=coord, ay=coord, bx=coord, by=coord, r=st.floats(0.5, 20))
@example(ax=0.0, ay=0.0, bx=0.0, by=0.03125, r=1.0)  # found by hypothesis: a sub-5 cm segment is a grown circle
def test_capsule_contains_the_true_buffer(ax, ay, bx, by, r):
    shape, geom = capsule(np.array([ax, ay]), np.array([bx, by]), r)
    true = LineString([(ax, ay), (bx, by)]).buffer(r, quad_segs=64) if (ax, ay) != (bx, by) else Point(ax, ay).buffer(r, quad_segs=64)
    assert geom.buffer(1e-6).covers(true.buffer(-1e-3 * r))
    # and not much more: within 3 % of the radius, plus the segment's own length when it is
    # under 5 cm (then the capsule is a circle grown by that length)
    d = float(np.hypot(bx - ax, by - ay))
    assert geom.difference(true.buffer(0.03 * r + (d if d < 0.05 else 0.0) + 1e-6)).area < 1e-6
    assert shape.kind in ("circle", "polygon")


def test_polyline_is_one_simple_polygon_even_for_a_loop():
    shape, geom = polyline(np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0.5]]), 3.0)
    assert geom.is_valid and not geom.interiors
    assert geom.covers(Point(5, 5))  # the loop is closed
    assert shape.kind == "polygon"


@settings(max_examples=60, deadline=None)
@given(pts=st.lists(st.tuples(coord, coord), min_size=2, max_size=6), length=st.floats(0.1, 300))
def test_route_ahead_is_cut_at_its_length(pts, length):
    line = np.array(pts, dtype=float)
    out = route_ahead(line[0], None, line[1:], length)
    total = float(np.sum(np.hypot(*np.diff(line, axis=0).T)))
    got = float(np.sum(np.hypot(*np.diff(out, axis=0).T)))
    assert got <= min(length, total) + 1e-6
    assert abs(got - min(length, total)) < 1e-6
    assert LineString(line).buffer(1e-6).covers(LineString(out)) or got == 0


def _board(*members):
    b = FleetBoard()
    out = []
    for sysid, prio, pos, vel in members:
        m = b.join(sysid, f"v{sysid}", prio)
        m.sample = (lambda p=np.array(pos, float), v=np.array(vel, float): Sample(p, v, 0.0, True))
        out.append(m)
    return b, out


def test_capsule_grows_with_the_stopping_distance_and_ways_only_for_those_outranked():
    cfg = FleetConfig(separation_m=5.0, accel_mps2=2.5, route_ahead_m=30.0)
    b, (hi, lo) = _board((1, 0, (0, 0), (5, 0)), (2, 0, (50, 0), (0, 0)))
    hi.target, hi.route = np.array([5.0, 0.0]), np.array([[60.0, 0.0]])
    lo.target, lo.route = np.array([45.0, 0.0]), np.array([[0.0, 0.0]])
    seen_by_lo = member_obstacles(lo, b.others(2), cfg)
    seen_by_hi = member_obstacles(hi, b.others(1), cfg)
    assert sorted(m.kind for m in seen_by_lo) == ["capsule", "way"]
    assert [m.kind for m in seen_by_hi] == ["capsule"]
    cap = next(m for m in seen_by_lo if m.kind == "capsule")
    # radius = separation + v^2 / 2a = 5 + 25 / 5 = 10 m around the segment (0,0)-(5,0)
    assert cap.geom.covers(Point(-9.9, 0)) and not cap.geom.covers(Point(-10.5, 0))
    way = next(m for m in seen_by_lo if m.kind == "way")
    # the way runs 30 m ahead from the position: to (30, 0), grown by 10 m
    assert way.geom.covers(Point(39.5, 0)) and not way.geom.covers(Point(41.0, 0))
    assert containing(seen_by_lo, np.array([20.0, 3.0])) == [way]


def test_the_higher_priority_goes_first_whatever_the_sysid():
    cfg = FleetConfig()
    b, (a, c) = _board((1, 0, (0, 0), (0, 0)), (2, 5, (50, 0), (0, 0)))
    for m in (a, c):
        m.target, m.route = m.read().pos.copy(), np.array([[25.0, 0.0]])
    assert [m.kind for m in member_obstacles(c, b.others(2), cfg)] == ["capsule"]
    assert sorted(m.kind for m in member_obstacles(a, b.others(1), cfg)) == ["capsule", "way"]


@settings(max_examples=40, deadline=None)
@given(px=st.floats(-8, 8), py=st.floats(-8, 8))
def test_give_way_target_leaves_every_shape_by_the_clearance(px, py):
    _, geom = capsule(np.array([0.0, -10.0]), np.array([0.0, 10.0]), 6.0)
    _, shape_geom = capsule(np.array([0.0, -10.0]), np.array([0.0, 10.0]), 6.0)
    from companion.fleet.separation import Moving
    from companion.world import Shape

    inside = [Moving("fleet:9:way", Shape.circle(0, 0, 1), shape_geom, "way")]
    p = np.array([px, py])
    if not geom.covers(Point(p)):
        return
    t = give_way_target(p, inside, ObstacleSet(), clearance_m=3.0)
    assert t is not None
    assert geom.distance(Point(t)) >= 3.0 - 1e-6
    # the nearest way out: never farther than straight across the capsule and the clearance
    assert np.hypot(*(t - p)) <= 2 * 6.0 + 3.0 + 1.0


def test_give_way_refuses_a_step_through_a_zone():
    from companion.fleet.separation import Moving
    from companion.world import Shape

    _, geom = capsule(np.array([0.0, -50.0]), np.array([0.0, 50.0]), 5.0)
    walls = ObstacleSet(rects=np.array([[-60.0, 2.0, 60.0, 60.0], [-60.0, -60.0, 60.0, -2.0]]))
    inside = [Moving("fleet:1:way", Shape.circle(0, 0, 1), geom, "way")]
    # boxed in by walls on both sides (a corridor): no clear way out sideways, none along it within reach
    t = give_way_target(np.array([0.0, 0.0]), inside, walls, clearance_m=3.0)
    assert t is None or not geom.buffer(3.0 - 1e-6).covers(Point(t))


def test_a_give_way_target_stays_inside_the_operating_area():
    """The area is the vehicle's inclusion fence: stepping out of another's way never leaves it."""
    from companion.fleet.separation import Moving
    from companion.world import Shape

    # a way along the west edge of a 100 m square; the vehicle inside it, 1 m from the edge
    _, geom = capsule(np.array([0.0, 1.0]), np.array([100.0, 1.0]), 6.0)
    inside = [Moving("fleet:1:way", Shape.circle(0, 0, 1), geom, "way")]
    p = np.array([50.0, 1.0])
    free = give_way_target(p, inside, ObstacleSet(), clearance_m=3.0)
    assert free is not None and free[1] < 0  # without the area the nearest way out is west of it
    t = give_way_target(p, inside, ObstacleSet(), clearance_m=3.0, bounds=np.array([0, 0, 100, 100]), bounds_margin_m=2.0)
    assert t is not None and 2.0 <= t[1] <= 98.0 and 2.0 <= t[0] <= 98.0
    assert geom.distance(Point(t)) >= 3.0 - 1e-6


def test_a_fleet_member_plans_in_the_area_inset_by_the_margin():
    """Pushed to the edges by the others, a vehicle keeps the margin from the area's edge too
    (the mock vehicle holds the scenario's bounds as an inclusion fence)."""
    from companion.flight.plan_loop import _inset

    assert _inset((0.0, 0.0, 100.0, 60.0), 2.0) == (2.0, 2.0, 98.0, 58.0)
    x0, y0, x1, y1 = _inset((0.0, 0.0, 4.0, 4.0), 2.0)  # a tiny area is never inverted
    assert x0 < x1 and y0 < y1


@settings(max_examples=60, deadline=None)
@given(pts=st.lists(st.tuples(coord, coord), min_size=1, max_size=7), r=st.floats(0.5, 20))
def test_a_hull_capsule_contains_every_point_grown_by_the_radius(pts, r):
    """A member with pending targets is the hull of its position and all of them, grown: shapely's
    own buffer of that hull is the oracle."""
    from shapely.geometry import MultiPoint

    from companion.fleet.separation import hull_capsule

    p = np.array(pts, dtype=float)
    shape, geom, core = hull_capsule(p, r)
    true = MultiPoint(p).convex_hull.buffer(r, quad_segs=64)
    assert geom.buffer(1e-6).covers(true.buffer(-1e-3 * r))
    assert core.buffer(1e-6).covers(MultiPoint(p).convex_hull) or len({tuple(x) for x in p}) <= 2
    assert shape.kind in ("circle", "polygon")


def test_the_others_see_every_target_a_member_may_still_be_flying_to():
    cfg = FleetConfig(separation_m=5.0)
    b, (a, c) = _board((1, 0, (0, 0), (0, 0)), (2, 0, (100, 0), (0, 0)))
    a.target = np.array([0.0, 5.0])
    a.pending = lambda: np.array([[30.0, 0.0], [0.0, 5.0]])  # an old target, still on its way
    cap = next(m for m in member_obstacles(c, b.others(2), cfg) if m.kind == "capsule")
    assert cap.geom.covers(Point(33.0, 0.0)) and cap.geom.covers(Point(15.0, 2.0))
    assert not cap.geom.covers(Point(40.0, 0.0))


def test_giving_way_never_steps_across_the_other_vehicle():
    """Inside another's capsule, just beside it: the way out is away from it, never through it
    (the nearest exit on the far side would lead the vehicle past the other at arm's length)."""
    from companion.fleet.separation import Moving, hull_capsule

    other = np.array([[0.0, 0.0], [0.0, 0.1]])
    shape, geom, core = hull_capsule(other, 8.0)
    inside = [Moving("fleet:2:capsule", shape, geom, "capsule", core)]
    p = np.array([0.0, -2.0])  # 2 m south of the other
    # a wall just south of the vehicle: the only near exits are east, west or north, across it
    walls = ObstacleSet(rects=np.array([[-30.0, -30.0, 30.0, -4.0]]))
    t = give_way_target(p, inside, walls, clearance_m=3.0)
    assert t is not None
    seg = LineString([p, t])
    assert seg.distance(core) >= core.distance(Point(p)) - 1e-6
    assert t[1] < 0.5  # east or west along the wall, not over the top of the other


@settings(max_examples=60, deadline=None)
@given(dx=st.floats(-1.5, 1.5), dy=st.floats(-1.5, 1.5), v1=st.floats(0, 5), v2=st.floats(0, 5))
@example(dx=0.0, dy=0.546875, v1=0.0, v2=1.5)  # found by hypothesis: the fresh polygon's vertices, not its circle
def test_cached_shapes_are_reused_only_while_they_contain_the_fresh_ones(dx, dy, v1, v2):
    """A member's shapes are built grown by the slack and reused while the other moved less than
    that: whenever one is reused, it covers what would be built now (shapely decides)."""
    cfg = FleetConfig(separation_m=5.0)
    pos = [np.array([0.0, 0.0]), np.array([dx, dy])]
    vel = [np.array([v1, 0.0]), np.array([v2, 0.0])]
    k = [0]
    b, (hi, lo) = _board((1, 0, (0, 0), (0, 0)), (2, 0, (50, 0), (0, 0)))
    hi.sample = lambda: Sample(pos[k[0]], vel[k[0]], 0.0, True)
    hi.target, hi.route = np.array([5.0, 0.0]), np.array([[40.0, 0.0]])
    cache: dict = {}
    first = member_obstacles(lo, b.others(2), cfg, cache, slack_m=1.0)
    k[0] = 1
    again = member_obstacles(lo, b.others(2), cfg, cache, slack_m=1.0)
    fresh = member_obstacles(lo, b.others(2), cfg)
    reused = all(a is c for a, c in zip(first, again))
    for got, want in zip(again, fresh):
        assert got.geom.buffer(1e-6).covers(want.geom), (reused, got.kind)
    if np.hypot(dx, dy) > 1.0 and v2 >= v1:  # moved beyond the slack, its radius not shrunk: rebuilt
        assert not reused
