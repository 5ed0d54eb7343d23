"""Exact point and segment tests over an inflated obstacle set that look only at the zones near
each query (issue 14): a shapely ``STRtree`` over the zones' grown bounding boxes gives the
candidate (query, zone) pairs, then the same exact kernels as
:class:`~companion.planning.visibility.SegmentTester` (rectangles) and :class:`ObstacleSet`
(polygons, circles, the operating area) decide. A segment is cut into pieces of a few zone sizes
before the tree is asked, so a long segment costs its length, not the zones under its bounding
box. Used by the sparse visibility graph (planning/visibility_index.py), the offline route
check and the shortcut over many zones.

Shapes: points and segment ends (N, 2) ``[north_m, east_m]``.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import rect_pair_hits


class ZoneIndex:
    """Exact point and segment tests over one inflated obstacle set that look only at the zones
    near each query (a shapely ``STRtree`` over the zones' grown bounding boxes): the same
    answers as :class:`~companion.planning.visibility.SegmentTester` and
    :meth:`ObstacleSet.point_violations`, in time that grows with the zones near the query."""

    def __init__(self, obstacles: ObstacleSet) -> None:
        self.obstacles = obstacles
        m = obstacles.margin_m
        self._nr = len(obstacles.rects)
        bb = obstacles.bboxes()
        self.grown = bb + np.array([-m, -m, m, m]) if len(bb) else np.zeros((0, 4))
        self.tree = shapely.STRtree(shapely.box(*self.grown.T)) if len(bb) else None
        self._others_any = obstacles.count > self._nr
        #: segments are tested in pieces this long (4 × the median grown zone's larger side)
        self.piece_m = float(4.0 * np.median(np.maximum(self.grown[:, 2] - self.grown[:, 0],
                                                         self.grown[:, 3] - self.grown[:, 1]))) if len(bb) else 1.0
        self.piece_m = max(self.piece_m, 1e-3)

    def _pairs(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segment, zone) index pairs whose boxes meet: each segment (N) is cut into pieces of
        at most :attr:`piece_m`, so a long segment costs its length, not the zones under its
        bounding box (a 5 km diagonal's box covers half the map)."""
        tree = self.tree
        assert tree is not None
        d = b - a
        k = np.maximum(np.ceil(np.hypot(d[:, 0], d[:, 1]) / self.piece_m), 1).astype(np.intp)
        if int(k.max()) == 1:
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            return tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        seg = np.repeat(np.arange(len(a)), k)
        first = np.repeat(np.cumsum(k) - k, k)
        j = np.arange(len(seg)) - first
        kk = k[seg].astype(float)
        p0 = a[seg] + d[seg] * (j / kk)[:, None]
        p1 = a[seg] + d[seg] * ((j + 1) / kk)[:, None]
        lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
        pi, oi = tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        key = np.unique(seg[pi] * np.int64(self.obstacles.count) + oi)
        return (key // self.obstacles.count).astype(np.intp), (key % self.obstacles.count).astype(np.intp)

    def near(self, lo, hi) -> np.ndarray:
        """(O,) bool: the zones whose grown box meets the box [lo, hi] (each (2,))."""
        keep = np.zeros(self.obstacles.count, dtype=bool)
        if self.tree is not None:
            keep[self.tree.query(shapely.box(lo[0], lo[1], hi[0], hi[1]))] = True
        return keep

    def near_segment(self, a: np.ndarray, b: np.ndarray, pad_m: float) -> np.ndarray:
        """(O,) bool: the zones whose grown box comes within ``pad_m`` (box distance) of the
        segment a–b (each (2,)): every segment from a point within ``pad_m`` of a to b meets
        only these (it stays within ``pad_m`` of a–b)."""
        keep = np.zeros(self.obstacles.count, dtype=bool)
        if self.tree is None:
            return keep
        a = np.asarray(a, dtype=float)
        d = np.asarray(b, dtype=float) - a
        k = max(int(math.ceil(math.hypot(d[0], d[1]) / max(self.piece_m, pad_m))), 1)
        t = np.arange(k + 1) / k
        p = a + t[:, None] * d
        lo = np.minimum(p[:-1], p[1:]) - pad_m
        hi = np.maximum(p[:-1], p[1:]) + pad_m
        keep[self.tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))[1]] = True
        return keep

    def free(self, p: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 2) outside every inflated zone and inside the area."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        ok = np.ones(len(p), dtype=bool)
        o = self.obstacles
        tree = self.tree
        if tree is not None and len(p):
            pi, oi = tree.query(shapely.points(p))
            rect = oi < self._nr
            if rect.any():
                r = o.rects[oi[rect]]
                q = p[pi[rect]]
                dx = np.maximum(np.maximum(r[:, 0] - q[:, 0], q[:, 0] - r[:, 2]), 0.0)
                dy = np.maximum(np.maximum(r[:, 1] - q[:, 1], q[:, 1] - r[:, 3]), 0.0)
                m = o.margin_m
                if m > 0:
                    hit = dx * dx + dy * dy < m * m
                else:
                    hit = (q[:, 0] > r[:, 0]) & (q[:, 0] < r[:, 2]) & (q[:, 1] > r[:, 1]) & (q[:, 1] < r[:, 3])
                ok[pi[rect][hit]] = False
            if (~rect).any():
                idx = np.unique(pi[~rect])
                ok[idx] &= self._subset(np.unique(oi[~rect])).point_violations(p[idx]) == 0
        if o.has_inclusion and len(p):
            ok &= ~o.outside_area(p)
        return ok

    def _subset(self, cols: np.ndarray) -> ObstacleSet:
        keep = np.zeros(self.obstacles.count, dtype=bool)
        keep[cols] = True
        return self.obstacles.subset(keep)

    def clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) bool: segment a_i–b_i is clear of every inflated zone and stays in the area
        (exact, as :class:`~companion.planning.visibility.SegmentTester`); ``a`` may be (2,)."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.broadcast_to(np.asarray(a, dtype=float).reshape(-1, 2), b.shape)
        n = len(b)
        ok = np.ones(n, dtype=bool)
        if n == 0:
            return ok
        o = self.obstacles
        if self.tree is not None:
            si, oi = self._pairs(a, b)
            rect = oi < self._nr
            if rect.any():
                hit = rect_pair_hits(a[si[rect]], b[si[rect]], o.rects[oi[rect]], o.margin_m)
                ok[si[rect][hit]] = False
            if self._others_any and (~rect).any():
                sel = ~rect & ok[si]
                if sel.any():
                    idx = np.unique(si[sel])
                    ok[idx] = self._subset(np.unique(oi[sel])).segments_clear(a[idx], b[idx])
        if o.has_inclusion:
            idx = np.flatnonzero(ok)
            if len(idx):
                ok[idx] = ~o.segments_leave_area(a[idx], b[idx])
        return ok
