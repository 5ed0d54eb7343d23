"""A whole offline path of the points-only agent in one compiled call.

:func:`plan_paper_path` is what :func:`~.planner.plan_path` computes for a profile of the
`paper` kind — candidate points only (eq. 6), goal term f1, no sensing memory, no adaptive
weights, no tracking budget — on a rectangle world (planning/step_kernel.py ``paper_path``),
bit for bit, with the steps looped in compiled code rather than through :class:`Planner`.
The paper's experiments (Tables 1–7, the inverse problem) are thousands of such runs; this is
what makes them fast (docs/benchmarks.md "Experiments"). Anything else: None, and the caller
takes the step-by-step planner.
"""

from __future__ import annotations

import time

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.planning import step_kernel as K
from companion.planning.compiled_step import kernel_area
from companion.planning.config import PlannerConfig
from companion.planning.goal_term import StraightLine

def applies(obstacles: ObstacleSet, config: PlannerConfig) -> bool:
    """The compiled whole path gives ``plan_path``'s result for this world and configuration."""
    prof = config.profile_spec
    if config.engine != "compiled" or prof.checks_segments or prof.uses_sensing or prof.step_weight:
        return False
    if prof.goal_term != StraightLine.for_leg or config.adaptive or config.tracking_budget_m > 0:
        return False
    return kernel_area(obstacles) is not None


def plan_paper_path(obstacles: ObstacleSet, start: np.ndarray, goal: np.ndarray, config: PlannerConfig,
                    rng: np.random.Generator, bounds) -> tuple | None:
    """(path (K, 2), success, steps, per step (next position, reached, feasible, Φ,
    evaluations, visible), seconds), or None when :func:`applies` is False."""
    area = kernel_area(obstacles) if applies(obstacles, config) else None
    if area is None:
        return None
    b = np.zeros(4) if bounds is None else np.ascontiguousarray(bounds, dtype=float)
    dist = K.DIST_RAY if config.distance == "ray" else K.DIST_EXACT
    w1, w2, w3 = config.weights
    t0 = time.perf_counter()
    out = K.paper_path(rng, np.ascontiguousarray(obstacles.rects, dtype=float), float(obstacles.margin_m), area,
                       np.ascontiguousarray(start, dtype=float), np.ascontiguousarray(goal, dtype=float),
                       bounds is not None, b, float(config.region_m), int(config.bees), int(config.iters),
                       int(config.scout_limit), int(config.max_steps), dist, float(w1), float(w2), float(w3))
    return (*out, time.perf_counter() - t0)
