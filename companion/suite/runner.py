"""Run a planner configuration over suite maps and measure it: success, safety (shapely
oracle on every segment), path length against the optimum, plan time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from companion.planning.config import PlannerConfig
from companion.planning.planner import path_length, plan_path
from companion.planning.shortcut import shortcut
from companion.suite.generator import REGION_M, SuiteMap


@dataclass(frozen=True, slots=True)
class MapResult:
    """One plan on one map. ``violations``: path segments that cross an obstacle's interior;
    ``breaches``: segments nearer than the margin to one; ratios are length / optimum (NaN
    when the goal was not reached); ``ratio_short`` after the shortcut pass; ``time_s`` the
    plan's wall time, ``cpu_s`` the process CPU time it took (the figure to trust when other
    work shares the cores)."""

    name: str
    family: str
    kind: str
    success: bool
    violations: int
    breaches: int
    ratio: float
    ratio_short: float
    time_s: float
    cpu_s: float
    steps: int
    waypoints: int


def segment_safety(path: np.ndarray, rects: np.ndarray, margin_m: float) -> tuple[int, int]:
    """(segments crossing an obstacle's interior, segments nearer than ``margin_m`` to one),
    by shapely on the raw rectangles (the oracle, independent of ObstacleSet)."""
    if len(path) < 2 or len(rects) == 0:
        return 0, 0
    lines = shapely.linestrings(np.stack([path[:-1], path[1:]], 1))
    boxes = shapely.box(rects[:, 0], rects[:, 1], rects[:, 2], rects[:, 3])
    cross = shapely.length(shapely.intersection(lines[:, None], boxes[None, :])) > 1e-9
    pt = np.all(path[:-1] == path[1:], axis=1)  # zero-length steps: a point inside counts
    if pt.any():
        cross[pt] = shapely.contains_properly(boxes[None, :], shapely.points(path[:-1][pt])[:, None])
    near = shapely.distance(lines[:, None], boxes[None, :]) < margin_m - 1e-6
    return int(cross.any(axis=1).sum()), int(near.any(axis=1).sum())


def suite_config(profile: str, sensing: str, adaptive: bool = False) -> PlannerConfig:
    """The configuration every profile is measured with: the planner's defaults (N = 40,
    I = 8, M = 200, weights (1, 0.2, 0.03), rays), region 10 m, the suite margin."""
    from companion.suite.generator import MARGIN_M

    return PlannerConfig(profile=profile, sensing=sensing, adaptive=adaptive, margin_m=MARGIN_M, region_m=REGION_M)  # type: ignore[arg-type]


def run_map(m: SuiteMap, cfg: PlannerConfig, seed: int = 0) -> MapResult:
    import time

    obs = m.obstacles()
    c0 = time.process_time()
    r = plan_path(obs, m.start, m.goal, cfg, np.random.default_rng(seed), m.bounds)
    cpu = time.process_time() - c0
    viol, breach = segment_safety(r.path, m.rects, m.margin_m)
    short = shortcut(r.path, obs) if r.success else r.path
    ratio = r.length_m / m.optimal_m if r.success else float("nan")
    ratio_s = path_length(short) / m.optimal_m if r.success else float("nan")
    return MapResult(m.name, m.family, m.kind, bool(r.success), viol, breach, ratio, ratio_s, r.time_s, cpu, r.steps, len(short))


def _task(args) -> MapResult:
    m, cfg, seed = args
    return run_map(m, cfg, seed)


def run_suite(maps: list[SuiteMap], cfg: PlannerConfig, seed: int = 0, workers: int = 1) -> list[MapResult]:
    """Every map once with ``seed``; ``workers`` > 1 uses a process pool (times then share cores)."""
    tasks = [(m, cfg, seed) for m in maps]
    if workers <= 1:
        return [_task(t) for t in tasks]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(_task, tasks, chunksize=4))


def summarise(results: list[MapResult]) -> dict:
    """Success rate, violations, breaches, ratio median/p90 (raw and shortcut), time median/p90."""
    n = len(results)
    ok = [r for r in results if r.success]
    ratios = np.array([r.ratio for r in ok])
    rs = np.array([r.ratio_short for r in ok])
    t = np.array([r.time_s for r in results]) * 1e3
    c = np.array([r.cpu_s for r in results]) * 1e3
    pct = lambda a, q: float(np.percentile(a, q)) if len(a) else float("nan")  # noqa: E731
    return {
        "maps": n,
        "success": len(ok) / n if n else float("nan"),
        "arrived": len(ok),
        "violations": int(sum(r.violations for r in results)),
        "breaches": int(sum(r.breaches for r in results)),
        "ratio_p50": pct(ratios, 50), "ratio_p90": pct(ratios, 90),
        "short_p50": pct(rs, 50), "short_p90": pct(rs, 90),
        "time_p50_ms": pct(t, 50), "time_p90_ms": pct(t, 90),
        "cpu_p50_ms": pct(c, 50), "cpu_p90_ms": pct(c, 90),
    }
