"""The validity checker's signed clearance (distance to the nearest INFLATED zone, negative
inside) and segment clearance against shapely as the oracle, on worlds with dynamic obstacles."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.geo.obstacles import ObstacleSet
from companion.planning.validity import ValidityChecker
from companion.world import Obstacle, Shape, World

TOL = 2e-3  # shapely's polygonised discs and buffers (64 segments per quarter)


@st.composite
def worlds(draw):
    margin = draw(st.sampled_from([0.0, 0.5, 2.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    n = draw(st.integers(1, 4))
    w = World(ObstacleSet(margin_m=margin))
    for i in range(n):
        x, y = rng.uniform(10, 80, 2)
        kind = draw(st.sampled_from(["rect", "circle", "polygon"]))
        if kind == "rect":
            s = Shape.rect(x, y, x + rng.uniform(1, 10), y + rng.uniform(1, 10))
        elif kind == "circle":
            s = Shape.circle(x, y, rng.uniform(0.5, 6))
        else:
            s = Shape.polygon([[x, y], [x + rng.uniform(2, 9), y + rng.uniform(-2, 2)], [x + rng.uniform(-2, 2), y + rng.uniform(2, 9)]])
        w.upsert(Obstacle(f"o{i}", s, source="sensor"))
    return w, rng


def _oracle(w: World):
    raw = shapely.unary_union([o.shape.to_shapely() for o in w.dynamic])
    inflated = raw.buffer(w.margin_m, quad_segs=64) if w.margin_m > 0 else raw
    return raw, inflated


@settings(max_examples=40, deadline=None)
@given(case=worlds())
def test_signed_clearance_matches_shapely_outside_the_raw_zones(case):
    w, rng = case
    check = ValidityChecker(w.obstacles)
    raw, inflated = _oracle(w)
    p = rng.uniform(0, 100, (200, 2))
    c = check.clearance(p)
    for pi, ci in zip(p, c):
        pt = shapely.Point(pi)
        if raw.contains(pt):
            assert ci <= -w.margin_m + TOL  # inside a raw zone: at least the margin deep
            continue
        # outside the raw zones: distance to the raw zones less the margin — outside the inflated
        # zones that is the distance to them, inside a margin the (negative) depth into it
        want = pt.distance(raw) - w.margin_m
        assert abs(ci - want) < TOL, (pi, ci, want)
        if not inflated.contains(pt):
            # the exact check is the one above; this oracle's buffer is a polygon, and where shapely
            # joins the arcs of neighbouring vertices it was seen 0.27 % of the margin off the true
            # buffer (hypothesis found 5.5 mm at a 2 m margin): 1 % of the margin is its tolerance
            assert abs(ci - pt.distance(inflated)) < TOL + 0.01 * w.margin_m
        if abs(ci) > TOL:
            assert check.points_valid(pi[None])[0] == (ci > 0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), margin=st.sampled_from([0.0, 1.0]))
def test_signed_clearance_inside_a_convex_zone_is_the_depth_in_the_inflated_zone(seed, margin):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(20, 60, 2)
    shape = Shape.rect(x, y, x + rng.uniform(2, 20), y + rng.uniform(2, 20)) if seed % 2 else Shape.circle(x, y, rng.uniform(1, 10))
    w = World(ObstacleSet(margin_m=margin))
    w.upsert(Obstacle("z", shape))
    inflated = shape.to_shapely().buffer(margin, quad_segs=64) if margin else shape.to_shapely()
    p = rng.uniform(10, 90, (200, 2))
    c = ValidityChecker(w.obstacles).clearance(p)
    for pi, ci in zip(p, c):
        pt = shapely.Point(pi)
        want = -inflated.boundary.distance(pt) if inflated.contains(pt) else pt.distance(inflated)
        assert abs(ci - want) < TOL


@settings(max_examples=30, deadline=None)
@given(case=worlds())
def test_segment_clearance_matches_shapely(case):
    w, rng = case
    check = ValidityChecker(w.obstacles)
    raw, _ = _oracle(w)
    a = rng.uniform(0, 100, (60, 2))
    b = a + rng.normal(0, 15, (60, 2))
    c = check.segment_clearance(a, b)
    for ai, bi, ci in zip(a, b, c):
        want = max(shapely.LineString([ai, bi]).distance(raw), 0.0) - w.margin_m
        assert abs(ci - want) < TOL
    steps_ok = check.steps_valid(np.array([50.0, 50.0]), b) if not check.obstacles.point_hits(np.array([[50.0, 50.0]])).any() else None
    if steps_ok is not None:
        seg = check.segment_clearance(np.array([50.0, 50.0]), b)
        assert not np.any(steps_ok & (seg < -1e-9))  # a valid step never comes nearer than the margin
