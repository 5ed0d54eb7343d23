"""The compiled cABC step (planning/step_kernel.py) against the numpy step: the
same generator state gives the same best candidate, Φ, violation count and evaluation count,
bit for bit, and leaves the generator in the same state — for every profile's pieces."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.cabc import cabc_minimise
from companion.planning.compiled_step import kernel_args, minimise
from companion.planning.config import PlannerConfig
from companion.planning.costtogo import CostToGo
from companion.planning.memory import VisitMemory
from companion.planning.objective import StepProblem
from companion.planning.planner import plan_path
from companion.planning.validity import ValidityChecker
from companion.planning.visibility import SegmentTester

ROOT = Path(__file__).resolve().parents[2]


def _both(problem: StepProblem, seed: int, n: int = 12, iters: int = 3):
    box = problem.box
    out = []
    for engine in ("numpy", "compiled"):
        rng = np.random.default_rng(seed)
        res = minimise(problem, box[:2], box[2:], n, iters, rng, 2 * n, engine)
        out.append((res, rng.random()))
    return out


def _same(a, b) -> None:
    (ra, na), (rb, nb) = a, b
    assert np.array_equal(ra.x, rb.x)
    assert ra.phi == rb.phi or (np.isnan(ra.phi) and np.isnan(rb.phi))
    assert (ra.viol, ra.evaluations, ra.feasible_found) == (rb.viol, rb.evaluations, rb.feasible_found)
    assert na == nb  # the generator advanced exactly alike


rect = st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0.2, 12), st.floats(0.2, 12)).map(
    lambda t: (t[0], t[1], t[0] + t[2], t[1] + t[3]))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rects=st.lists(rect, max_size=12),
    margin=st.sampled_from([0.0, 0.0, 1.5]),
    current=st.tuples(st.floats(-15, 15), st.floats(-15, 15)),
    step=st.one_of(st.none(), st.tuples(st.floats(-3, 3), st.floats(-3, 3))),
    weights=st.sampled_from([(1.0, 0.2, 0.03), (1.0, 0.0, 0.0), (0.7, 0.3, 0.0), (0.9, 0.0, 0.1)]),
    distance=st.sampled_from(["ray", "exact"]),
    mode=st.sampled_from(["points", "crossings", "blocked", "visits"]),
    area=st.booleans(),
    budget=st.sampled_from([0.0, 0.0, 0.5, 2.0]),
    seed=st.integers(0, 2**32 - 1),
)
def test_compiled_equals_numpy(rects, margin, current, step, weights, distance, mode, area, budget, seed):
    obs = ObstacleSet.from_rects(np.array(rects).reshape(-1, 4), margin)
    if area:  # an operating area (the map bounds as an axis-aligned inclusion box)
        from companion.geo.polygons import _Polygons

        ring = np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]])
        obs = replace(obs, incl_polys=_Polygons.from_rings([ring]))
    cur = np.array(current)
    prev = None if step is None else cur - np.array(step)
    box = np.array([cur[0] - 5, cur[1] - 5, cur[0] + 5, cur[1] + 5])
    vis = obs.visible(box)
    checker = None
    term = None
    if mode != "points":
        checker = ValidityChecker(vis, True, SegmentTester(vis) if mode != "crossings" else None)
    if mode == "visits":
        term = VisitMemory(np.array([25.0, 25.0]), 10.0)
        for c in np.random.default_rng(seed % 1000).uniform(-15, 15, (4, 2)):
            term.visit(c)
    ends = replace(obs, margin_m=margin + budget).visible(box) if budget else None  # the tracking budget
    problem = StepProblem(cur, prev, np.array([25.0, 25.0]), box, vis, weights, distance, checker=checker,
                          goal_term=term, step_weight=0.9 if mode == "visits" else 0.0, end_obstacles=ends)
    assert kernel_args(problem) is not None
    _same(*_both(problem, seed))


def test_guided_lattice_and_its_gaps():
    """The `guided` goal term on its prepared lattice; where the lattice has no finite value the
    compiled run hands the step back to numpy (which asks the graph) with the same result."""
    obs = ObstacleSet.from_rects([[5, -2, 7, 12], [12, 3, 14, 20]], 1.0)
    goal = np.array([20.0, 5.0])
    term = CostToGo(goal)
    term.update(obs)
    cur = np.array([3.0, 4.0])
    box = np.array([-2.0, -1.0, 8.0, 9.0])
    vis = obs.visible(box)
    term.prepare(box, vis, 10.0)
    problem = StepProblem(cur, None, goal, box, vis, (1.0, 0.2, 0.03), checker=ValidityChecker(vis, True, SegmentTester(vis)),
                          goal_term=term, step_weight=0.9)
    assert kernel_args(problem)[15] == 1  # the lattice term
    _same(*_both(problem, 7))
    grid = term._grid
    holed = grid[3].copy()
    holed[::2, ::2] = np.nan  # gaps everywhere: every feasible candidate needs the graph
    term._grid = (*grid[:3], holed, *grid[4:])
    _same(*_both(problem, 7))


def test_numpy_only_worlds_fall_back():
    """Polygons, circles and the escape rule are numpy's: same results."""
    circles = ObstacleSet(rects=np.array([[0.0, 0.0, 2.0, 2.0]]), circles=np.array([[5.0, 5.0, 1.5]]), margin_m=0.5)
    box = np.array([-3.0, -3.0, 7.0, 7.0])
    problem = StepProblem(np.array([2.0, 4.0]), None, np.array([9.0, 9.0]), box, circles.visible(box), (1.0, 0.2, 0.0))
    assert kernel_args(problem) is None
    _same(*_both(problem, 3))
    rects = ObstacleSet.from_rects([[0.0, 0.0, 2.0, 2.0]], 1.0)
    escape = StepProblem(np.array([2.0, 4.0]), None, np.array([9.0, 9.0]), box, rects, (1.0, 0.2, 0.0),
                         checker=ValidityChecker(rects, True, escape=True))
    assert kernel_args(escape) is None
    _same(*_both(escape, 4))


@pytest.mark.parametrize("profile,margin,sensing,budget", [
    ("paper", 0.0, "region", 0.0), ("safe", 2.0, "region", 0.0), ("memory", 2.0, "region", 0.0),
    ("guided", 2.0, "known", 0.0), ("guided", 2.0, "known", 0.5),  # the last: a flight's planner
])
@pytest.mark.parametrize("map_file", ["map1.json", "map2.geojson"])
def test_whole_paths_are_the_same(profile, margin, sensing, budget, map_file):
    """plan_path with either engine: the same path, bit for bit (map2.geojson: an operating area
    re-projected from WGS84, on the exact box path by its inscribed box)."""
    fs = load_fences(ROOT / "geofences" / map_file)
    obs = ObstacleSet.from_fences(fs, margin_m=margin)
    paths = []
    for engine in ("numpy", "compiled"):
        cfg = PlannerConfig(profile=profile, margin_m=margin, sensing=sensing, engine=engine, max_steps=60,
                            tracking_budget_m=budget)
        r = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(11), fs.bounds)
        stats = [(s.next_ne.tolist(), s.reached_goal, s.feasible, s.phi, s.evaluations, s.visible, s.reason) for s in r.step_stats]
        paths.append((r.path, r.success, r.steps, r.reason, stats))
    assert np.array_equal(paths[0][0], paths[1][0])
    assert paths[0][1:4] == paths[1][1:4]
    for a, b in zip(paths[0][4], paths[1][4]):  # step by step (Φ is NaN where nothing was feasible)
        assert a[:3] == b[:3] and a[4:] == b[4:] and (a[3] == b[3] or (np.isnan(a[3]) and np.isnan(b[3])))


def test_paper_runs_take_the_compiled_whole_path():
    """The `paper` profile's offline runs are one compiled call (planning/compiled_path.py): its
    steps carry no per-step wall time, the step-by-step planner's do."""
    fs = load_fences(ROOT / "geofences" / "map1.json")
    obs = ObstacleSet.from_fences(fs)
    times = {}
    for engine in ("numpy", "compiled"):
        r = plan_path(obs, fs.start_ne, fs.goal_ne, PlannerConfig(engine=engine, max_steps=5), np.random.default_rng(0), fs.bounds)
        times[engine] = [s.time_s for s in r.step_stats]
    assert all(np.isnan(times["compiled"])) and not any(np.isnan(times["numpy"]))


def test_unknown_engine_is_refused():
    from companion.errors import ConfigError

    with pytest.raises(ConfigError, match="engine"):
        PlannerConfig(engine="fortran")  # type: ignore[arg-type]


def test_reference_cabc_still_reachable():
    """engine="numpy" is the reference: minimise then is exactly cabc_minimise."""
    obs = ObstacleSet.from_rects([[1.0, 1.0, 3.0, 3.0]])
    box = np.array([-5.0, -5.0, 5.0, 5.0])
    problem = StepProblem(np.zeros(2), None, np.array([8.0, 8.0]), box, obs, (1.0, 0.2, 0.03))
    a = minimise(problem, box[:2], box[2:], 10, 2, np.random.default_rng(1), 20, "numpy")
    b = cabc_minimise(problem.evaluate, box[:2], box[2:], 10, 2, np.random.default_rng(1), 20)
    assert np.array_equal(a.x, b.x) and a.phi == b.phi


def test_an_edit_of_the_geometry_drops_the_kernels_cache_index(tmp_path):
    """numba checks a cached kernel against its own file only; step_kernel's index goes when
    kernel_geometry.py is newer (the kernels compile its code in)."""
    import os

    from companion.planning import step_kernel as K

    dep = tmp_path / "kernel_geometry.py"
    dep.write_text("# geometry\n")
    old, new, other = tmp_path / "step_kernel.run-1.py311.nbi", tmp_path / "step_kernel.evaluate-2.py311.nbi", tmp_path / "other.f-1.py311.nbi"
    for f in (old, new, other):
        f.write_text("index")
    os.utime(old, (1_000, 1_000))
    os.utime(other, (1_000, 1_000))
    os.utime(new, (dep.stat().st_mtime + 10, dep.stat().st_mtime + 10))
    assert K.drop_stale_cache(tmp_path, dep) == 1
    assert not old.exists() and new.exists() and other.exists()
    assert K.drop_stale_cache(None, dep) == 0
    assert K._cache_dir_known()  # the guard found numba's cache directory of this module
