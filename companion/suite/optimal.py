"""Exact optimal path lengths for suite maps (visibility graph over the inflated obstacles,
planning/visibility.py) and an independent check on a fine grid (shapely free space)."""

from __future__ import annotations

import heapq
import math

import numpy as np
import shapely

from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import GoalGraph


def optimal_path(obstacles: ObstacleSet, start, goal, bounds=None) -> tuple[float, np.ndarray]:
    """(length, path (K, 2)) of the shortest collision-free path; (inf, start only) if none."""
    g = GoalGraph.build(obstacles, goal, bounds)
    length = float(g.cost(np.asarray(start, dtype=float)[None])[0])
    return length, g.path_to_goal(start)


def grid_length(rects: np.ndarray, margin_m: float, start, goal, bounds, cell_m: float = 0.5) -> float:
    """Shortest 16-connected path length on a ``cell_m`` grid whose edges stay clear of the
    rectangles grown by ``margin_m`` (shapely, exact round corners). An independent upper
    bound of the optimum within about 2 % (16-connected) plus the grid's detour."""
    free = shapely.box(*bounds)
    blocked = shapely.unary_union([shapely.box(*r).buffer(margin_m, quad_segs=16) for r in rects]) if len(rects) else None
    nx = int(round((bounds[2] - bounds[0]) / cell_m)) + 1
    ny = int(round((bounds[3] - bounds[1]) / cell_m)) + 1
    xs = bounds[0] + cell_m * np.arange(nx)
    ys = bounds[1] + cell_m * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = shapely.points(gx.ravel(), gy.ravel())
    ok = shapely.contains_xy(free, gx.ravel(), gy.ravel()) if True else None
    if blocked is not None:
        shapely.prepare(blocked)
        ok &= ~shapely.intersects(blocked, pts)
    ok = ok.reshape(nx, ny)
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
             (2, 1), (1, 2), (-2, 1), (-1, 2), (2, -1), (1, -2), (-2, -1), (-1, -2)]

    def idx(p):
        return int(round((p[0] - bounds[0]) / cell_m)), int(round((p[1] - bounds[1]) / cell_m))

    s, t = idx(start), idx(goal)
    # moves of length > 1 cell: their segments must be clear too
    edge_ok: dict[tuple[int, int], np.ndarray] = {}
    for dx, dy in moves:
        if abs(dx) + abs(dy) == 1:
            continue
        i0, i1 = max(0, -dx), nx - max(0, dx)
        j0, j1 = max(0, -dy), ny - max(0, dy)
        a = np.stack([gx[i0:i1, j0:j1].ravel(), gy[i0:i1, j0:j1].ravel()], -1)
        b = a + cell_m * np.array([dx, dy])
        lines = shapely.linestrings(np.stack([a, b], 1))
        e = np.zeros((nx, ny), dtype=bool)
        good = ~shapely.intersects(blocked, lines) if blocked is not None else np.ones(len(a), bool)
        e[i0:i1, j0:j1] = good.reshape(i1 - i0, j1 - j0)
        edge_ok[(dx, dy)] = e
    dist = np.full((nx, ny), np.inf)
    dist[s] = 0.0
    heap = [(0.0, s)]
    while heap:
        d, (i, j) = heapq.heappop(heap)
        if (i, j) == t:
            break
        if d > dist[i, j]:
            continue
        for dx, dy in moves:
            a, b = i + dx, j + dy
            if not (0 <= a < nx and 0 <= b < ny) or not ok[a, b]:
                continue
            if (dx, dy) in edge_ok and not edge_ok[(dx, dy)][i, j]:
                continue
            nd = d + cell_m * math.hypot(dx, dy)
            if nd < dist[a, b]:
                dist[a, b] = nd
                heapq.heappush(heap, (nd, (a, b)))
    # start/goal snapped to the grid: add the snapping offsets
    snap = math.hypot(*(np.asarray(start) - (xs[s[0]], ys[s[1]]))) + math.hypot(*(np.asarray(goal) - (xs[t[0]], ys[t[1]])))
    return float(dist[t] + snap)
