"""Issue 6 profiles (memory, guided), sensing modes and adaptive weights, through the public
planner interface: segment safety against shapely, arrival where the paper's agent is trapped,
unreachable goals in bounded time, determinism, picklable per-path state, shortcut pass."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.errors import ConfigError
from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.costtogo import CostToGo
from companion.planning.planner import Planner, plan_path
from companion.planning.shortcut import shortcut
from companion.planning.visibility import SegmentTester, shortest_length

ROOT = Path(__file__).resolve().parents[2]
BOUNDS = (0.0, 0.0, 100.0, 100.0)
SEGMENT_PROFILES = ("safe", "memory", "guided")


def oracle_bad_segments(path: np.ndarray, rects: np.ndarray, margin: float) -> int:
    """Segments that come nearer than the margin to a rectangle (shapely), or cross it (m = 0)."""
    bad = 0
    boxes = [shapely.box(*r) for r in rects]
    for a, b in zip(path[:-1], path[1:]):
        line = shapely.LineString([a, b]) if not np.array_equal(a, b) else shapely.Point(a)
        for g in boxes:
            if margin > 0:
                bad += line.distance(g) < margin - 1e-7
            else:
                bad += shapely.intersection(line, g).length > 1e-9 or g.contains_properly(line)
    return bad


@st.composite
def random_maps(draw):
    n = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    lo = rng.uniform(5, 85, (n, 2))
    return np.hstack([lo, lo + rng.uniform(2, 15, (n, 2))])


def _free_point(obs: ObstacleSet, rng):
    while True:
        p = rng.uniform(1, 99, 2)
        if obs.point_violations(p[None])[0] == 0:
            return p


def test_config_validates_new_fields():
    assert PlannerConfig().sensing == "region" and PlannerConfig().adaptive is False
    with pytest.raises(ConfigError, match="sensing"):
        PlannerConfig(sensing="all")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="adaptive"):
        PlannerConfig(adaptive=1)  # type: ignore[arg-type]
    for p in ("memory", "guided"):
        assert PlannerConfig(profile=p).checks_segments


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rects=random_maps(), seed=st.integers(0, 1000), margin=st.sampled_from([0.0, 1.0]),
       profile=st.sampled_from(SEGMENT_PROFILES), sensing=st.sampled_from(["region", "known"]), adaptive=st.booleans())
def test_every_segment_is_clear_on_random_maps(rects, seed, margin, profile, sensing, adaptive):
    rng = np.random.default_rng(seed)
    obs = ObstacleSet.from_rects(rects, margin_m=margin)
    start, goal = _free_point(obs, rng), _free_point(obs, rng)
    cfg = PlannerConfig(max_steps=30, margin_m=margin, profile=profile, sensing=sensing, adaptive=adaptive)
    res = plan_path(obs, start, goal, cfg, rng, BOUNDS, check_reachable=False)
    assert oracle_bad_segments(res.path, rects, margin) == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), margin=st.sampled_from([0.0, 0.5, 2.0]))
def test_fast_segment_test_matches_obstacle_set(seed, margin):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 90, (8, 2))
    obs = ObstacleSet.from_rects(np.hstack([lo, lo + rng.uniform(1, 12, (8, 2))]), margin)
    a = rng.uniform(0, 100, (200, 2))
    b = a + rng.normal(0, 8, (200, 2))
    assert np.array_equal(SegmentTester(obs).clear(a, b), obs.segments_clear(a, b))


def _map2(margin=2.0):
    fs = load_fences(ROOT / "geofences" / "map2.json")
    return fs, ObstacleSet.from_fences(fs, margin_m=margin)


@pytest.mark.parametrize("profile,sensing", [("guided", "known"), ("guided", "region"), ("memory", "region")])
def test_memory_and_guided_leave_the_cup_that_traps_paper_and_safe(profile, sensing):
    fs, obs = _map2()
    r = plan_path(obs, fs.start_ne, fs.goal_ne, PlannerConfig(profile=profile, sensing=sensing, margin_m=2.0),
                  np.random.default_rng(0), fs.bounds)
    assert r.success and np.array_equal(r.path[-1], fs.goal_ne)
    assert oracle_bad_segments(r.path, obs.rects, 2.0) == 0


@pytest.mark.parametrize("profile", ["paper", "safe"])
def test_paper_and_safe_stay_in_the_cup(profile):
    fs, obs = _map2(0.0)
    r = plan_path(obs, fs.start_ne, fs.goal_ne, PlannerConfig(profile=profile, max_steps=120), np.random.default_rng(0), fs.bounds)
    assert not r.success


def _enclosed():
    walls = np.array([[60, 40, 80, 42], [60, 58, 80, 60], [60, 40, 62, 60], [78, 40, 80, 60.0]])
    return ObstacleSet.from_rects(walls, margin_m=0.5), np.array([10.0, 50.0]), np.array([70.0, 50.0])


@pytest.mark.parametrize("profile", ["paper", "safe", "memory", "guided"])
@pytest.mark.parametrize("sensing", ["region", "known"])
def test_unreachable_goal_is_reported_at_once(profile, sensing):
    obs, s, g = _enclosed()
    r = plan_path(obs, s, g, PlannerConfig(profile=profile, sensing=sensing, margin_m=0.5), np.random.default_rng(0), BOUNDS)
    assert not r.success and r.steps == 0 and "unreachable" in r.reason


def test_guided_step_never_loops_on_an_enclosed_goal():
    """Without the upfront check the guided agent still ends within M steps, never inside a wall."""
    obs, s, g = _enclosed()
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=0.5, max_steps=30)
    r = plan_path(obs, s, g, cfg, np.random.default_rng(0), BOUNDS, check_reachable=False)
    assert not r.success and r.steps == 30
    assert oracle_bad_segments(r.path, obs.rects, 0.5) == 0


@pytest.mark.parametrize("profile", ["paper", "safe", "memory", "guided"])
@pytest.mark.parametrize("adaptive", [False, True])
def test_same_seed_same_path(profile, adaptive):
    fs = load_fences(ROOT / "geofences" / "map1.json")
    obs = ObstacleSet.from_fences(fs, margin_m=1.0)
    cfg = PlannerConfig(profile=profile, adaptive=adaptive, margin_m=1.0, max_steps=25)
    a = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(7), fs.bounds)
    b = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(7), fs.bounds)
    assert np.array_equal(a.path, b.path)


@pytest.mark.parametrize("profile", ["memory", "guided"])
def test_planner_state_survives_pickling(profile):
    fs, obs = _map2()
    p = Planner(fs.goal_ne, PlannerConfig(profile=profile, margin_m=2.0), fs.bounds)
    rng = np.random.default_rng(3)
    cur, prev = fs.start_ne.copy(), None
    for _ in range(6):
        s = p.step(obs, cur, prev, rng)
        prev, cur = cur, s.next_ne
    clone = pickle.loads(pickle.dumps(p))
    state = rng.bit_generator.state
    a = p.step(obs, cur, prev, rng).next_ne
    rng.bit_generator.state = state
    b = clone.step(obs, cur, prev, rng).next_ne
    assert np.array_equal(a, b)


def test_cost_to_go_with_nothing_known_is_f1_and_with_everything_the_optimum():
    fs, obs = _map2()
    c = CostToGo(fs.goal_ne, fs.bounds)
    x = np.random.default_rng(0).uniform(0, 100, (20, 2))
    assert np.array_equal(c(x), np.hypot(x[:, 0] - fs.goal_ne[0], x[:, 1] - fs.goal_ne[1]))
    c.update(obs)
    assert c.exact(fs.start_ne[None])[0] == pytest.approx(shortest_length(obs, fs.start_ne, fs.goal_ne, fs.bounds))
    assert c.exact(fs.start_ne[None])[0] > 78.0  # round a side wall, not through the cup


def test_shortcut_keeps_segments_clear_and_drops_turns():
    fs, obs = _map2()
    r = plan_path(obs, fs.start_ne, fs.goal_ne, PlannerConfig(profile="guided", margin_m=2.0), np.random.default_rng(1), fs.bounds)
    s = shortcut(r.path, obs)
    assert len(s) < len(r.path) and np.array_equal(s[0], r.path[0]) and np.array_equal(s[-1], r.path[-1])
    assert obs.segments_clear(s[:-1], s[1:]).all()
    assert oracle_bad_segments(s, obs.rects, 2.0) == 0


def test_plan_command_shortcut_default_and_sensing(tmp_path):
    """`beeline plan`: shortcut on by default except for `paper`; --sensing and the new profiles."""
    from typer.testing import CliRunner

    from companion.cli import app
    from companion.geo.formats import load_mission

    m2 = str(ROOT / "geofences" / "map2.json")
    counts = {}
    for sensing in ("region", "known"):
        for extra in ([], ["--no-shortcut"]):
            out = tmp_path / f"m{sensing}{len(extra)}.plan"
            r = CliRunner().invoke(app, ["plan", m2, "--profile", "guided", "--sensing", sensing, "--margin", "2", "--out", str(out), *extra])
            assert r.exit_code == 0, r.output
            counts[sensing, bool(extra)] = len(load_mission(out).waypoints_ne)
    assert counts["region", False] <= 6 < counts["region", True]  # cABC steps, then the shortcut
    # every fence known: the visibility graph's route (issue 14), already taut; the shortcut keeps it
    assert counts["known", False] <= counts["known", True] <= 6
    r = CliRunner().invoke(app, ["plan", str(ROOT / "geofences" / "map1.json"), "--format", "json", "--max-steps", "5"])
    assert r.exit_code in (0, 1)
    import json

    assert json.loads(r.output)["steps"] == len(json.loads(r.output)["path"]) - 1  # paper: no shortcut
    bad = CliRunner().invoke(app, ["plan", m2, "--sensing", "everything"])
    assert bad.exit_code == 2 and "sensing" in bad.output


def test_cost_to_go_for_progress_checks():
    fs, obs = _map2()
    g = Planner(fs.goal_ne, PlannerConfig(profile="guided", sensing="known", margin_m=2.0), fs.bounds)
    p = Planner(fs.goal_ne, PlannerConfig(profile="safe", margin_m=2.0), fs.bounds)
    floor = np.array([50.0, 50.0])  # inside the cup: near in a straight line, far along the route
    assert p.cost_to_go(floor, obs) == pytest.approx(30.0)
    assert g.cost_to_go(floor, obs) > 60.0
    assert g.cost_to_go(fs.goal_ne) == pytest.approx(0.0)


@pytest.mark.parametrize("profile", ["paper", "safe"])
def test_sensing_does_not_change_paper_and_safe(profile):
    """Their constraints and f2 only ever use the obstacles in the region: same path either way."""
    fs = load_fences(ROOT / "geofences" / "map1.json")
    obs = ObstacleSet.from_fences(fs)
    a, b = (plan_path(obs, fs.start_ne, fs.goal_ne, PlannerConfig(profile=profile, sensing=s, max_steps=40),
                      np.random.default_rng(1), fs.bounds) for s in ("region", "known"))
    assert np.array_equal(a.path, b.path)


def test_a_vast_operating_area_is_planned_without_caching_all_of_it():
    """The cost-to-go lattice cache spans the operating area; over 1 000 km × 1 000 km at the
    lattice step it would be ~10^13 values (numpy: "array is too big", issue 28). Past
    CACHE_MAX_CELLS the area is planned without reuse, and the path is the one the map's own
    bounds give."""
    from companion.planning import costtogo

    fs, obs = _map2()
    cfg = PlannerConfig(profile="guided", margin_m=2.0)
    small = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(1), fs.bounds)
    vast = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(1), (-1e6, -1e6, 1e6, 1e6))
    assert small.success and vast.success
    assert obs.segments_clear(vast.path[:-1], vast.path[1:]).all()
    assert vast.length_m == pytest.approx(small.length_m, rel=0.15)
    c = CostToGo(fs.goal_ne, (-1e6, -1e6, 1e6, 1e6))
    c.update(obs)
    x = fs.start_ne[None] + np.array([[1.0, 1.0]])
    c.prepare(np.array([x[0, 0] - 5, x[0, 1] - 5, x[0, 0] + 5, x[0, 1] + 5]), obs, 10.0)
    assert all(v.size <= costtogo.CACHE_MAX_CELLS for v in c._cache.values())
