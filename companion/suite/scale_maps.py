"""Seeded large maps for the scale benchmark (issue 14): many axis-aligned rectangles on a square
map, start and goal near opposite corners.

``scale_map(zones, side_m, seed)``: ``zones`` rectangles with sides uniform in
:data:`SIDE_RANGE_M` scaled by the map (``side_m`` / 5 km, at least 0.2), centres uniform over
the map (overlaps allowed), bounds (0, 0, side, side); start and goal are the free points
nearest to (2 %, 2 %) and (98 %, 98 %) of the side along the diagonal, with the margin.
The same arguments give the same map on every machine (``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.geo.obstacles import ObstacleSet

SIDE_RANGE_M = (4.0, 25.0)  # rectangle sides on a 5 km map, metres
MARGIN_M = 2.0  # the flight default


@dataclass(frozen=True, eq=False)
class ScaleMap:
    """``rects`` (R, 4), ``start``/``goal`` (2,), ``bounds`` (xmin, ymin, xmax, ymax), metres."""

    name: str
    rects: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    bounds: tuple[float, float, float, float]
    margin_m: float = MARGIN_M

    def obstacles(self) -> ObstacleSet:
        return ObstacleSet.from_rects(self.rects, margin_m=self.margin_m)


def scale_map(zones: int, side_m: float = 5000.0, seed: int = 0, margin_m: float = MARGIN_M) -> ScaleMap:
    """A map of ``zones`` rectangles on a ``side_m`` square (see the module docstring)."""
    rng = np.random.default_rng(seed)
    k = max(side_m / 5000.0, 0.2)
    lo, hi = SIDE_RANGE_M
    c = rng.uniform(0.0, side_m, (zones, 2))
    s = rng.uniform(lo * k, hi * k, (zones, 2))
    rects = np.clip(np.column_stack([c - s / 2, c + s / 2]), 0.0, side_m)
    rects = rects[(rects[:, 2] - rects[:, 0] > 0.1) & (rects[:, 3] - rects[:, 1] > 0.1)]
    obs = ObstacleSet.from_rects(rects, margin_m=margin_m)
    t = np.linspace(0.02, 0.5, 400)
    diag = np.column_stack([t, t]) * side_m

    def free_near(points: np.ndarray) -> np.ndarray:
        near = obs.visible(np.array([points[:, 0].min(), points[:, 1].min(), points[:, 0].max(), points[:, 1].max()]))
        ok = np.flatnonzero(near.point_violations(points) == 0)
        return points[int(ok[0])].copy()

    start = free_near(diag)
    goal = free_near(side_m - diag)
    return ScaleMap(f"scale-{zones}-{side_m:g}m-s{seed}", rects, start, goal, (0.0, 0.0, float(side_m), float(side_m)), margin_m)
