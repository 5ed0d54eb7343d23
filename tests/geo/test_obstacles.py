"""ObstacleSet queries against shapely as the oracle, on random shapes and points (hypothesis).

Configurations within 1e-6 m of a boundary are filtered out: there the exact answer depends
on a rounding choice (strict vs closed), not on the algorithm."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.geo.fences import Zone, circle_zone, rect_zone
from companion.geo.obstacles import ObstacleSet

EPS = 1e-6
coord = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
size = st.floats(0.5, 30, allow_nan=False)
margin = st.sampled_from([0.0, 0.5, 2.0])


@st.composite
def rects(draw):
    x, y, w, h = draw(coord), draw(coord), draw(size), draw(size)
    return rect_zone(x, y, x + w, y + h)


@st.composite
def rotated_rects(draw):
    cx, cy, w, h = draw(coord), draw(coord), draw(size), draw(size)
    a = draw(st.floats(0.05, math.pi / 2 - 0.05))
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    c = np.array([cx, cy])
    pts = [c + sx * w / 2 * u + sy * h / 2 * v for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return Zone("exclusion", "polygon", np.array(pts))


@st.composite
def star_polygons(draw):
    """Simple (possibly non-convex) polygons: vertices at sorted angles around a centre."""
    cx, cy = draw(coord), draw(coord)
    k = draw(st.integers(3, 9))
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi, exclude_max=True), min_size=k, max_size=k, unique=True)))
    assume(all(b - a > 0.15 for a, b in zip(angles, angles[1:] + [angles[0] + 2 * math.pi])))
    radii = draw(st.lists(st.floats(2, 25), min_size=k, max_size=k))
    pts = np.array([[cx + r * math.cos(t), cy + r * math.sin(t)] for r, t in zip(radii, angles)])
    poly = shapely.Polygon(pts)
    assume(poly.is_valid and poly.area > 1.0)
    return Zone("exclusion", "polygon", pts)


@st.composite
def circles(draw):
    return circle_zone(draw(coord), draw(coord), draw(st.floats(0.5, 20)))


any_zone = st.one_of(rects(), rotated_rects(), star_polygons(), circles())
points = st.lists(st.tuples(coord, coord), min_size=1, max_size=30).map(lambda p: np.array(p, dtype=float))


def exact_geom(z: Zone):
    """The zone as shapely geometry; circles are handled analytically where precision matters."""
    return z.to_shapely()


def true_distance(z: Zone, p: np.ndarray) -> np.ndarray:
    if z.kind == "circle":
        c = z.vertices_ne[0]
        return np.maximum(np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) - z.radius_m, 0.0)
    return shapely.distance(exact_geom(z), shapely.points(p))


def signed_gap(z: Zone, p: np.ndarray) -> np.ndarray:
    """Distance to the boundary, negative inside (analytic for circles)."""
    if z.kind == "circle":
        c = z.vertices_ne[0]
        return np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) - z.radius_m
    g = exact_geom(z)
    d = shapely.distance(g.exterior, shapely.points(p))
    return np.where(shapely.contains_xy(g, p[:, 0], p[:, 1]), -d, d)


@settings(max_examples=150, deadline=None)
@given(zs=st.lists(any_zone, min_size=1, max_size=5), p=points, m=margin)
def test_point_hits_and_violations_match_shapely(zs, p, m):
    obs = ObstacleSet.from_zones(zs, margin_m=m)
    ordered = _ordered(zs)
    gaps = np.column_stack([signed_gap(z, p) for z in ordered])
    assume(np.all(np.abs(gaps - m) > EPS) and np.all(np.abs(gaps) > EPS))
    expect = gaps < m if m > 0 else gaps < 0
    got = obs.point_hits(p)
    assert got.shape == expect.shape
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(obs.point_violations(p), expect.sum(axis=1))


@settings(max_examples=150, deadline=None)
@given(zs=st.lists(any_zone, min_size=1, max_size=5), p=points)
def test_exact_distances_match_shapely(zs, p):
    obs = ObstacleSet.from_zones(zs)
    expect = np.column_stack([true_distance(z, p) for z in _ordered(zs)])
    np.testing.assert_allclose(obs.distances(p), expect, atol=1e-7)


def _ordered(zs):
    """ObstacleSet order: axis-aligned rectangles, then other polygons, then circles."""
    return [z for z in zs if z.kind == "polygon" and z.is_axis_rect] + [
        z for z in zs if z.kind == "polygon" and not z.is_axis_rect
    ] + [z for z in zs if z.kind == "circle"]


@settings(max_examples=150, deadline=None)
@given(zs=st.lists(any_zone, min_size=1, max_size=4), p=points, half=st.floats(2, 40), m=margin)
def test_ray_distances_match_shapely(zs, p, half, m):
    """Eq. 2's rays: the nearest hit of the four axis rays from each point, inside the region."""
    obs = ObstacleSet.from_zones(zs, margin_m=m)
    centre = p[0]
    box = np.array([centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half])
    p = np.clip(p, box[:2], box[2:])
    ordered = _ordered(zs)
    for z in ordered:  # a ray grazing a vertex or a tangent: hit or miss is a rounding matter
        if z.kind == "circle":
            c = z.vertices_ne[0]
            assume(np.all(np.abs(np.abs(p - c) - z.radius_m) > EPS))
        else:
            v = z.vertices_ne
            assume(np.all(np.abs(p[:, None, 0] - v[None, :, 0]) > EPS) and np.all(np.abs(p[:, None, 1] - v[None, :, 1]) > EPS))
        assume(np.all(np.abs(signed_gap(z, p)) > EPS))
    got = obs.ray_distances(p, box)
    for j, z in enumerate(ordered):
        for i, (x, y) in enumerate(p):
            best = math.inf
            for end in ((box[2], y), (box[0], y), (x, box[3]), (x, box[1])):
                if z.kind == "circle":
                    t = _ray_circle(np.array([x, y]), np.array(end), z.vertices_ne[0], z.radius_m)
                else:
                    t = _ray_poly(np.array([x, y]), np.array(end), exact_geom(z))
                best = min(best, t)
            if math.isinf(best):
                assert math.isinf(got[i, j]), (i, j, x, y, got[i, j])
            else:
                assert got[i, j] == pytest.approx(max(best - m, 0.0), abs=1e-6), (i, j, x, y)


def _ray_poly(a, b, g) -> float:
    seg = shapely.LineString([a, b])
    if g.contains(shapely.Point(a)):
        return 0.0
    inter = seg.intersection(g)
    if inter.is_empty:
        return math.inf
    return float(shapely.Point(a).distance(inter))


def _ray_circle(a, b, c, r) -> float:
    if np.hypot(*(a - c)) < r:
        return 0.0
    d = b - a
    L = float(np.hypot(*d))
    if L == 0:
        return math.inf
    u = d / L
    f = a - c
    bq = float(f @ u)
    disc = bq * bq - (float(f @ f) - r * r)
    if disc < 0:
        return math.inf
    t = -bq - math.sqrt(disc)
    return t if 0 <= t <= L + 1e-12 else math.inf


@settings(max_examples=150, deadline=None)
@given(zs=st.lists(any_zone, min_size=1, max_size=4), a=points, b=points, m=margin)
def test_segment_hits_match_shapely(zs, a, b, m):
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    obs = ObstacleSet.from_zones(zs, margin_m=m)
    got = obs.segment_hits(a, b)
    for j, z in enumerate(_ordered(zs)):
        for i in range(n):
            seg = shapely.LineString([a[i], b[i]]) if not np.array_equal(a[i], b[i]) else shapely.Point(a[i])
            if z.kind == "circle":
                c = z.vertices_ne[0]
                gap = float(shapely.Point(c).distance(seg)) - z.radius_m
                assume(abs(gap) > EPS and abs(gap - m) > EPS)
                expect = gap < m
            else:
                g = exact_geom(z)
                d = float(g.distance(seg))
                if m > 0:
                    assume(abs(d - m) > EPS)
                    expect = d < m
                else:
                    # interior crossing; skip configurations that only graze the boundary
                    inner, outer = g.buffer(-EPS), g.buffer(EPS)
                    deep = bool(inner.intersects(seg))
                    assume(deep or not outer.intersects(seg))
                    expect = deep
            assert bool(got[i, j]) == expect, (i, j, a[i], b[i], z.kind)


def test_margin_inflates_exactly_like_a_disc_sum():
    """Near a rectangle corner the inflated shape is round, not square (never approximated inward)."""
    obs = ObstacleSet.from_rects([[0, 0, 10, 10]], margin_m=2.0)
    p = np.array([[11.5, 11.5], [11.3, 11.3], [12.5, 5.0], [11.9, 5.0]])  # corner diag 2.12 / 1.84; side 2.5 / 1.9
    np.testing.assert_array_equal(obs.point_hits(p)[:, 0], [False, True, False, True])


def test_visible_keeps_only_obstacles_touching_the_region():
    zs = [rect_zone(0, 0, 2, 2), rect_zone(20, 20, 22, 22), circle_zone(5, 5, 1), circle_zone(40, 40, 1)]
    obs = ObstacleSet.from_zones(zs)
    v = obs.visible((-1, -1, 7, 7))
    assert v.count == 2
    assert obs.visible((-1, -1, 7, 7)).rects.tolist() == [[0, 0, 2, 2]]


def test_point_query_fast_path_agrees_with_general_queries():
    rng = np.random.default_rng(3)
    lo = rng.uniform(0, 40, (12, 2))
    r = np.hstack([lo, lo + rng.uniform(1, 8, (12, 2))])
    for m in (0.0, 1.5):
        obs = ObstacleSet.from_rects(r, margin_m=m)
        box = np.array([10.0, 10.0, 30.0, 30.0])
        vis = obs.visible(box)
        p = rng.uniform(10, 30, (200, 2))
        d, viol = vis.point_query(p, box, "ray")
        np.testing.assert_array_equal(viol, vis.point_violations(p))
        np.testing.assert_allclose(d, vis.ray_distances(p, box))
        d2, _ = vis.point_query(p, box, "exact")
        np.testing.assert_allclose(d2, np.maximum(vis.distances(p) - m, 0))


def test_inclusion_zone_area():
    incl = Zone("inclusion", "polygon", np.array([[0, 0], [100, 0], [100, 100], [0, 100]]))
    obs = ObstacleSet.from_zones([incl], margin_m=5.0)
    p = np.array([[50, 50], [2, 50], [50, 101], [6, 6]])
    np.testing.assert_array_equal(obs.point_violations(p), [0, 1, 1, 0])
    a = np.array([[50.0, 50.0]])
    np.testing.assert_array_equal(obs.segments_clear(np.repeat(a, 2, 0), np.array([[90, 90], [50, 99]])), [True, False])


@settings(max_examples=80, deadline=None)
@given(poly=star_polygons(), a=points, b=points, m=st.sampled_from([0.5, 2.0]))
def test_segments_leave_inclusion_zone_match_shapely(poly, a, b, m):
    """Leaving an inclusion zone (convex or not) shrunk by the margin, against shapely."""
    zone = Zone("inclusion", "polygon", poly.vertices_ne)
    obs = ObstacleSet.from_zones([zone], margin_m=m)
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    g = exact_geom(zone)
    got = obs.segments_leave_area(a, b)
    for i in range(n):
        seg = shapely.LineString([a[i], b[i]]) if not np.array_equal(a[i], b[i]) else shapely.Point(a[i])
        d = float(g.exterior.distance(seg))  # exact: the segment stays in the shrunk zone iff it is
        if abs(d - m) <= EPS or d <= EPS:  # inside the zone and >= m from its border
            continue  # grazing the border: a rounding matter, not the algorithm's
        expect = not (g.contains(seg) and d >= m)
        assert bool(got[i]) == expect, (i, a[i], b[i])
