"""The sparse visibility graph (planning/visibility_index.py) and the known-fence offline plan
(issue 14): the plan is the exact optimum on small maps (the dense graph and shapely are the
oracles), never crosses an inflated zone, and a map of thousands of zones plans without a
dense graph. No timings are asserted."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.geo.fences import FenceSet, circle_zone, rect_zone
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.offline import path_crossings, plan_legs
from companion.planning.planner import Planner, plan_path
from companion.planning.visibility import shortest_length
from companion.planning.visibility_index import VisibilityIndex, ZoneIndex
from companion.suite.scale_maps import scale_map

BOUNDS = (0.0, 0.0, 100.0, 100.0)


def _random_map(seed: int, n: int, margin: float):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 92, (n, 2))
    rects = np.hstack([lo, lo + rng.uniform(1.5, 14, (n, 2))])
    obs = ObstacleSet.from_rects(rects, margin_m=margin)
    pts = rng.uniform(1, 99, (400, 2))
    free = pts[obs.point_violations(pts) == 0]
    return rects, obs, free[0], free[-1]


def _oracle_breaches(path: np.ndarray, rects: np.ndarray, margin: float) -> int:
    """Segments nearer than the margin to a raw rectangle (or crossing one), by shapely."""
    if len(path) < 2 or not len(rects):
        return 0
    lines = shapely.linestrings(np.stack([path[:-1], path[1:]], 1))
    boxes = shapely.box(*rects.T)
    d = shapely.distance(lines[:, None], boxes[None, :])
    return int((d < margin - 1e-6).any(axis=1).sum()) if margin > 0 else int(
        (shapely.length(shapely.intersection(lines[:, None], boxes[None, :])) > 1e-9).any(axis=1).sum())


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("margin", [0.0, 1.0, 2.0])
def test_known_fence_plan_is_the_exact_optimum_and_keeps_the_margin(seed, margin):
    rects, obs, start, goal = _random_map(seed, 14, margin)
    best = shortest_length(obs, start, goal, BOUNDS)  # the dense graph: the exact optimum
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=margin)
    r = plan_path(obs, start, goal, cfg, np.random.default_rng(seed), BOUNDS)
    if not np.isfinite(best):
        return  # no route on the graph: the plan falls back to cABC steps (tested elsewhere)
    assert r.success and np.array_equal(r.path[0], start) and np.array_equal(r.path[-1], goal)
    assert r.length_m <= best * 1.005 + 1e-9
    assert r.length_m >= best * (1 - 1e-4)  # the same graph: equal up to rounding of the segment tests
    assert _oracle_breaches(r.path, rects, margin) == 0
    assert obs.segments_clear(r.path[:-1], r.path[1:]).all()
    # the whole offline plan (legs + shortcut) stays the optimum and passes the export check
    fs = FenceSet(zones=tuple(rect_zone(*q) for q in rects), bounds=BOUNDS)
    legs = plan_legs(obs, np.vstack([start, goal]), cfg, np.random.default_rng(seed), BOUNDS, shortcut=True)
    assert legs.success and legs.length_m <= best * 1.005 + 1e-9
    assert path_crossings(fs, obs, legs.path) == []


def test_other_profiles_do_not_take_the_route():
    rects, obs, start, goal = _random_map(3, 10, 1.0)
    for profile, sensing in (("guided", "region"), ("safe", "known"), ("memory", "known")):
        p = Planner(goal, PlannerConfig(profile=profile, sensing=sensing, margin_m=1.0), BOUNDS)
        assert p.exact_route(obs, start) is None


def test_an_enclosed_goal_still_falls_back_and_is_reported():
    walls = np.array([[60, 40, 80, 42], [60, 58, 80, 60], [60, 40, 62, 60], [78, 40, 80, 60.0]])
    obs = ObstacleSet.from_rects(walls, margin_m=0.5)
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=0.5)
    r = plan_path(obs, np.array([10.0, 50.0]), np.array([70.0, 50.0]), cfg, np.random.default_rng(0), BOUNDS)
    assert not r.success and "unreachable" in r.reason


def test_a_2000_zone_map_plans_without_a_dense_graph():
    m = scale_map(2000, 1500.0, seed=4)
    obs = m.obstacles()
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=m.margin_m)
    planner = Planner(m.goal, cfg, m.bounds)
    route = planner.exact_route(obs, m.start)
    assert route is not None and np.array_equal(route[0], m.start) and np.array_equal(route[-1], m.goal)
    term = planner.goal_term
    idx = term.index  # type: ignore[attr-defined]
    v = len(idx.nodes)
    assert v > 10_000  # eight nodes per rectangle, minus the covered ones
    assert idx.edges_tested < v * v / 1000  # lazy: nowhere near the dense graph's V² / 2 pairs
    assert idx.expanded < v / 10
    assert term._graph is None  # type: ignore[attr-defined]  # the dense graph was never built
    assert ZoneIndex(obs).clear(route[:-1], route[1:]).all()
    near = obs.visible(np.r_[route.min(axis=0), route.max(axis=0)])  # exact check, all zones near the path
    assert near.segments_clear(route[:-1], route[1:]).all()
    assert _oracle_breaches(route, near.rects, m.margin_m) == 0
    straight = float(np.hypot(*(m.goal - m.start)))
    length = float(np.sum(np.hypot(*np.diff(route, axis=0).T)))
    assert straight <= length < 1.2 * straight


def test_flight_steps_over_many_zones_use_the_route_cache_and_stay_clear():
    m = scale_map(2000, 1500.0, seed=5)
    obs = m.obstacles()
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=m.margin_m)
    planner = Planner(m.goal, cfg, m.bounds)
    rng = np.random.default_rng(0)
    cur, prev = m.start.copy(), None
    path = [cur]
    h = []
    for _ in range(25):
        s = planner.step(obs, cur, prev, rng)
        assert s.feasible
        h.append(s.cost_to_go_m)
        prev, cur = cur, s.next_ne
        path.append(cur)
    p = np.asarray(path)
    assert planner.goal_term.sparse and planner.goal_term._graph is None  # type: ignore[attr-defined]
    near = obs.visible(np.r_[p.min(axis=0) - 20, p.max(axis=0) + 20])
    assert near.segments_clear(p[:-1], p[1:]).all()
    assert np.isfinite(h).all() and h[-1] < h[0] - 50.0  # progress along the route


@st.composite
def _mixed_sets(draw):
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    zones = []
    for _ in range(draw(st.integers(1, 12))):
        x, y = rng.uniform(5, 85, 2)
        w, h = rng.uniform(1, 12, 2)
        zones.append(rect_zone(x, y, x + w, y + h))
    for _ in range(draw(st.integers(0, 3))):
        c = rng.uniform(10, 90, 2)
        zones.append(circle_zone(c[0], c[1], float(rng.uniform(1, 6))))
    from companion.geo.fences import Zone

    for _ in range(draw(st.integers(0, 2))):
        c = rng.uniform(10, 90, 2)
        t = np.sort(rng.uniform(0, 2 * np.pi, 5))
        r = rng.uniform(2, 8, 5)
        zones.append(Zone("exclusion", "polygon", c + np.column_stack([r * np.cos(t), r * np.sin(t)])))
    if draw(st.booleans()):
        zones.append(Zone("inclusion", "polygon", np.array([[0, 0], [100, 0], [100, 100], [50, 60], [0, 100.0]])))
    return ObstacleSet.from_zones(zones, margin_m=draw(st.sampled_from([0.0, 0.5, 2.0]))), rng


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=_mixed_sets())
def test_zone_index_matches_the_obstacle_set(case):
    obs, rng = case
    a = rng.uniform(-5, 105, (300, 2))
    b = a + rng.normal(0, 25, (300, 2))
    idx = ZoneIndex(obs)
    assert np.array_equal(idx.clear(a, b), obs.segments_clear(a, b))
    assert np.array_equal(idx.free(a), obs.point_violations(a) == 0)


def test_route_from_a_known_route_joins_it():
    rects, obs, start, goal = _random_map(7, 12, 1.0)
    idx = VisibilityIndex(obs, BOUNDS, k_near=40)  # fewer candidates than nodes: the lazy A* path
    from companion.planning.visibility_index import RouteCache

    cache = RouteCache()
    length, path = idx.route(start, goal, known=cache)
    assert np.isfinite(length) and len(cache.dist)
    again, path2 = idx.route(start, goal, known=cache)
    assert again == pytest.approx(length) and np.allclose(path2[-1], goal)
    assert ZoneIndex(obs).clear(path2[:-1], path2[1:]).all()


def test_goal_routes_is_dense_for_few_zones_and_sparse_for_many():
    from companion.planning.visibility import GoalGraph
    from companion.planning.visibility_index import SparseGoalRoutes, goal_routes

    rects, obs, start, goal = _random_map(2, 12, 1.0)
    dense = goal_routes(obs, goal, BOUNDS)
    assert isinstance(dense, GoalGraph)
    m = scale_map(1500, 1200.0, seed=2)
    many = m.obstacles()
    sparse = goal_routes(many, m.goal, m.bounds)
    assert isinstance(sparse, SparseGoalRoutes)
    path = sparse.path_to_goal(m.start)
    assert np.array_equal(path[0], m.start) and np.array_equal(path[-1], m.goal)
    assert ZoneIndex(many).clear(path[:-1], path[1:]).all()
    mid = path[len(path) // 2] + 0.0
    again = sparse.path_to_goal(mid)  # from a point of the route: joins the cached route
    assert np.array_equal(again[-1], m.goal) and ZoneIndex(many).clear(again[:-1], again[1:]).all()
