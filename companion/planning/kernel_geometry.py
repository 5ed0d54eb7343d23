"""Geometry of one point or one segment against rectangles and a box area, compiled (numba):
the per-candidate pieces of the compiled step (planning/step_kernel.py), each the exact
arithmetic of its numpy counterpart in companion/geo (named in its docstring), so the compiled
step agrees with the numpy step bit for bit. Local frame, metres; rectangles (R, 4)
``[xmin, ymin, xmax, ymax]``; the area as boxes (A, 4) or their edges (4·A, 4)."""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def outside_area(px: float, py: float, area: np.ndarray, m: float) -> bool:
    """``ObstacleSet.outside_area``'s box branch for one point (the area shrunk by ``m``)."""
    for k in range(area.shape[0]):
        if m > 0:
            ok = (px - area[k, 0] >= m) and (area[k, 2] - px >= m) and (py - area[k, 1] >= m) and (area[k, 3] - py >= m)
        else:
            ok = (px > area[k, 0]) and (px < area[k, 2]) and (py > area[k, 1]) and (py < area[k, 3])
        if not ok:
            return True
    return False


@_jit
def point_segment_dist(cx: float, cy: float, ax: float, ay: float, bx: float, by: float) -> float:
    """``obstacle_kernels._point_segment_distance`` for one point and one segment."""
    abx, aby = bx - ax, by - ay
    denom = abx * abx + aby * aby
    t = ((cx - ax) * abx + (cy - ay) * aby) / (denom if denom > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    dx = cx - (ax + t * abx)
    dy = cy - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


@_jit
def rect_sq(px: float, py: float, r: np.ndarray, k: int) -> float:
    """``obstacle_kernels._rect_sqdist`` of one point to rectangle k."""
    dx = max(max(r[k, 0] - px, 0.0), px - r[k, 2])
    dy = max(max(r[k, 1] - py, 0.0), py - r[k, 3])
    return dx * dx + dy * dy


@_jit
def _slab(a: float, d: float, lo: float, hi: float) -> tuple[float, float]:
    """The parameter interval where a + t·d lies in the open slab (lo, hi) along one axis
    (everything or nothing for a segment parallel to it)."""
    if d == 0:
        inside = (a > lo) and (a < hi)
        return (-np.inf, np.inf) if inside else (np.inf, -np.inf)
    t1, t2 = (lo - a) / d, (hi - a) / d
    return min(t1, t2), max(t1, t2)


@_jit
def segment_rect_hit(ax: float, ay: float, bx: float, by: float, r: np.ndarray, k: int, m: float) -> bool:
    """``obstacle_kernels._segment_rect_hits`` for one pair."""
    xmin, ymin, xmax, ymax = r[k, 0], r[k, 1], r[k, 2], r[k, 3]
    lo_x, hi_x = _slab(ax, bx - ax, xmin, xmax)
    lo_y, hi_y = _slab(ay, by - ay, ymin, ymax)
    lo = max(max(lo_x, lo_y), 0.0)
    hi = min(min(hi_x, hi_y), 1.0)
    if lo < hi:
        return True
    if m <= 0:
        return False
    mm = m * m
    if rect_sq(ax, ay, r, k) < mm or rect_sq(bx, by, r, k) < mm:
        return True
    return (point_segment_dist(xmin, ymin, ax, ay, bx, by) < m or point_segment_dist(xmax, ymin, ax, ay, bx, by) < m
            or point_segment_dist(xmax, ymax, ax, ay, bx, by) < m or point_segment_dist(xmin, ymax, ax, ay, bx, by) < m)


@_jit
def rect_pair_hit(ax: float, ay: float, bx: float, by: float, r: np.ndarray, k: int, m: float) -> bool:
    """``visibility.rect_pair_hits`` for one pair (the fast exact test)."""
    dx, dy = bx - ax, by - ay
    dxs = 1e-300 if dx == 0.0 else dx
    dys = 1e-300 if dy == 0.0 else dy
    x0, y0, x1, y1 = r[k, 0], r[k, 1], r[k, 2], r[k, 3]
    t1 = (x0 - m - ax) / dxs
    t2 = (x1 + m - ax) / dxs
    u1 = (y0 - m - ay) / dys
    u2 = (y1 + m - ay) / dys
    lo = max(max(min(t1, t2), min(u1, u2)), 0.0)
    hi = min(min(max(t1, t2), max(u1, u2)), 1.0)
    if not lo < hi:
        return False
    if m <= 0.0:
        return True
    c0x, c1x = ax + lo * dx, ax + hi * dx
    c0y, c1y = ay + lo * dy, ay + hi * dy
    left = (c0x < x0) and (c1x < x0)
    right = (c0x > x1) and (c1x > x1)
    down = (c0y < y0) and (c1y < y0)
    up = (c0y > y1) and (c1y > y1)
    if not ((left or right) and (down or up)):
        return True
    cx = x0 if left else x1
    cy = y0 if down else y1
    den = dx * dx + dy * dy
    t = ((cx - ax) * dx + (cy - ay) * dy) / (den if den > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    ex, ey = ax + t * dx - cx, ay + t * dy - cy
    return ex * ex + ey * ey < m * m


@_jit
def clearance(px: float, py: float, rects: np.ndarray, edges: np.ndarray) -> float:
    """``ObstacleSet.clearance`` of one point: signed distance to the nearest raw rectangle and
    to the border of the area (``edges`` (4·A, 4) ``[ax, ay, bx, by]``, four per box)."""
    c = np.inf
    for q in range(edges.shape[0] // 4):  # area_clearance: +inside, −outside, per polygon
        d = np.inf
        crossings = 0
        for e in range(4 * q, 4 * q + 4):
            ax, ay, bx, by = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
            d = min(d, point_segment_dist(px, py, ax, ay, bx, by))
            if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
                crossings += 1
        c = min(c, d if (crossings % 2 == 1 and d > 1e-12) else -d)
    for k in range(rects.shape[0]):
        ex = max(rects[k, 0] - px, px - rects[k, 2])
        ey = max(rects[k, 1] - py, py - rects[k, 3])
        c = min(c, math.hypot(max(ex, 0.0), max(ey, 0.0)) + min(max(ex, ey), 0.0))
    return c


@_jit
def clear_by(px: float, py: float, rects: np.ndarray, edges: np.ndarray, need: float, reach: float) -> bool:
    """``ObstacleSet.clear_by`` of one point (the tracking-budget test of a target)."""
    c = clearance(px, py, rects, edges)
    if c >= need:
        return True
    if not (c >= need - reach) or not reach > 0:
        return False
    h = 1e-4
    gx = (clearance(px + h, py + 0.0, rects, edges) - clearance(px - h, py - 0.0, rects, edges)) / (2 * h)
    gy = (clearance(px + 0.0, py + h, rects, edges) - clearance(px - 0.0, py - h, rects, edges)) / (2 * h)
    ng = math.hypot(gx, gy)
    if ng < 1e-3:  # a crest between zones: no direction gains clearance
        return True
    return clearance(px + reach * (gx / ng), py + reach * (gy / ng), rects, edges) < need
