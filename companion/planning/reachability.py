"""Is the goal reachable at all? Free space = area − inflated zones; start and goal must lie in
the same connected piece (shapely). Used to report an enclosed goal at once (SPEC §8)."""

from __future__ import annotations

import numpy as np
import shapely

from companion.geo.obstacles import ObstacleSet


def free_space(obstacles: ObstacleSet, bounds=None, pad_m: float = 50.0):
    """The free region as a shapely (Multi)Polygon in local (north, east) coordinates.

    Exclusion zones are buffered by the margin (a buffer's arcs are polygonised, so a gap
    narrower than ~0.1 % of the margin may be misjudged; planning itself uses exact tests)."""
    m = obstacles.margin_m
    shapes = [shapely.box(*r) for r in obstacles.rects]
    shapes += [shapely.Polygon(ring) for ring in obstacles.polys.rings]
    shapes += [shapely.Point(c[0], c[1]).buffer(c[2], quad_segs=32) for c in obstacles.circles]
    blocked = shapely.unary_union([s.buffer(m, quad_segs=16) if m > 0 else s for s in shapes]) if shapes else None
    if bounds is not None:
        area = shapely.box(*bounds)
    else:
        bb = obstacles.bboxes()
        lo = bb[:, :2].min(axis=0) - pad_m if len(bb) else np.array([-pad_m, -pad_m])
        hi = bb[:, 2:].max(axis=0) + pad_m if len(bb) else np.array([pad_m, pad_m])
        area = shapely.box(lo[0], lo[1], hi[0], hi[1])
    for ring in obstacles.incl_polys.rings:
        z = shapely.Polygon(ring)
        area = area.intersection(z.buffer(-m) if m > 0 else z)
    for c in obstacles.incl_circles:
        area = area.intersection(shapely.Point(c[0], c[1]).buffer(max(c[2] - m, 0.0), quad_segs=32))
    return area if blocked is None else area.difference(blocked)


def reachable(obstacles: ObstacleSet, start, goal, bounds=None) -> bool:
    """True when start and goal (2,) lie in one connected component of the free space.

    Without bounds the area is the obstacles' extent padded generously, so going around the
    outside is allowed (as it is for a vehicle with no inclusion fence)."""
    if obstacles.count == 0 and not obstacles.has_inclusion:
        return True
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    free = free_space(obstacles, bounds) if bounds is not None else _padded(obstacles, start, goal)
    ps, pg = shapely.Point(start), shapely.Point(goal)
    for part in getattr(free, "geoms", [free]):
        if part.intersects(ps):
            return bool(part.intersects(pg))
    return True  # start on a buffer's polygonised edge: let the planner decide


def _padded(obstacles: ObstacleSet, start, goal):
    bb = obstacles.bboxes()
    pts = np.vstack([bb[:, :2], bb[:, 2:], start[None], goal[None]]) if len(bb) else np.vstack([start, goal])
    lo = pts.min(axis=0) - 20.0 - obstacles.margin_m
    hi = pts.max(axis=0) + 20.0 + obstacles.margin_m
    return free_space(obstacles, (lo[0], lo[1], hi[0], hi[1]))
