"""Vectorised obstacle queries in the local frame: the planner's constraint and sensing model.

An :class:`ObstacleSet` holds the exclusion zones of a fence set as three flat arrays —
axis-aligned rectangles (the paper's obstacles: exact and fastest), general simple polygons
(rotated rectangles, convex or non-convex polygons, as a flat edge list) and circles — plus the
inclusion zones (the operating area). A safety margin ``margin_m`` inflates every zone
exactly (Minkowski sum with a disc): a point violates an inflated zone when it is inside the
zone or closer than ``margin_m`` to it; inclusion zones shrink by the margin in the same way.

Every query takes a batch of points shaped (N, 2) ``[north_m, east_m]`` and returns per-point
or per-point-per-obstacle arrays, so one call covers the whole bee population. Obstacles are
indexed rectangles first, then polygons, then circles.

Validity of a step (:meth:`ObstacleSet.steps_valid`, the one rule the planner and the flight
loop share): a segment clear of the inflated zones, or — when its start lies inside the margin
but outside every raw zone (a vehicle's tracking error put it there) — an *escape*: the segment
never comes nearer the raw zones than its start does, and its end is outside the inflated zones
or at least ``ESCAPE_GAIN_M`` farther out (signed clearance, :meth:`ObstacleSet.clearance`).

This module is the facade (construction, subsets, point and segment tests); the kernels live in
``obstacle_kernels`` (distances, rectangle slabs) and ``polygons`` (the edge list), the ray
distances in ``obstacle_rays`` and the signed clearance with the escape rule in
``obstacle_clearance`` (both mixins of :class:`ObstacleSet`). Old import paths keep working.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.errors import ConfigError
from companion.geo.fences import FenceSet, Zone
from companion.geo.obstacle_clearance import ESCAPE_GAIN_M, ESCAPE_TOL_M, ClearanceQueries
from companion.geo.obstacle_kernels import (
    _circle_signed,
    _point_segment_distance,
    _rect_sqdist,
    _segment_rect_hits,
    _segment_segment_distance,
    _segments_properly_intersect,
    _within,
)
from companion.geo.obstacle_rays import RayQueries
from companion.geo.polygons import _Polygons

__all__ = ["ESCAPE_GAIN_M", "ESCAPE_TOL_M", "ObstacleSet", "_Polygons", "_point_segment_distance"]


def _inscribed_box(ring: np.ndarray) -> np.ndarray:
    """The axis-aligned box inside a 4-vertex ring whose edges are axis-parallel within
    ``AXIS_RECT_TOL_M`` (the inner two of its x and of its y coordinates): an operating area
    drawn as a box and re-projected, turned by ~1e-7 rad, keeps the exact box tests, and the
    area only shrinks (by under a millimetre)."""
    xs, ys = np.sort(ring[:, 0]), np.sort(ring[:, 1])
    x0, x1, y0, y1 = xs[1], xs[2], ys[1], ys[2]
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


@dataclass(frozen=True, eq=False)
class ObstacleSet(RayQueries, ClearanceQueries):
    """Exclusion zones (inflated by ``margin_m``) and inclusion zones (shrunk by it), local frame.

    ``rects`` (R, 4) ``[xmin, ymin, xmax, ymax]``; polygons as edges; ``circles`` (C, 3)
    ``[north, east, radius]``. Build with :meth:`from_fences` or :meth:`from_rects`.
    """

    rects: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    polys: _Polygons = field(default_factory=_Polygons)
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    margin_m: float = 0.0
    incl_polys: _Polygons = field(default_factory=_Polygons)
    incl_circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    _visible_box: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.margin_m) or self.margin_m < 0:
            raise ConfigError(f"margin must be a finite number >= 0 m, got {self.margin_m!r}")
        r = np.ascontiguousarray(self.rects, dtype=float).reshape(-1, 4)
        object.__setattr__(self, "rects", r)
        for i, name in enumerate(("_x0", "_y0", "_x1", "_y1")):
            object.__setattr__(self, name, np.ascontiguousarray(r[:, i]))

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_rects(cls, rects, margin_m: float = 0.0) -> "ObstacleSet":
        """Axis-aligned rectangles (R, 4) ``[xmin, ymin, xmax, ymax]`` in metres."""
        r = np.asarray(rects, dtype=float).reshape(-1, 4)
        return cls(rects=r, margin_m=float(margin_m))

    @classmethod
    def from_zones(cls, zones: tuple[Zone, ...] | list[Zone], margin_m: float = 0.0) -> "ObstacleSet":
        rects: list[tuple[float, float, float, float]] = []
        rings: list[np.ndarray] = []
        incl_rings: list[np.ndarray] = []
        circles: list[list[float]] = []
        incl_circles: list[list[float]] = []
        for z in zones:
            if z.kind == "circle":
                row = [z.vertices_ne[0, 0], z.vertices_ne[0, 1], z.radius_m]
                (circles if z.role == "exclusion" else incl_circles).append(row)
            elif z.role == "exclusion" and z.is_axis_rect:
                rects.append(z.bbox())
            elif z.is_axis_rect:  # an area re-projected onto another origin: its inscribed box
                incl_rings.append(_inscribed_box(z.vertices_ne))
            else:
                (rings if z.role == "exclusion" else incl_rings).append(z.vertices_ne)
        return cls(
            rects=np.array(rects, dtype=float).reshape(-1, 4),
            polys=_Polygons.from_rings(rings),
            circles=np.array(circles, dtype=float).reshape(-1, 3),
            margin_m=float(margin_m),
            incl_polys=_Polygons.from_rings(incl_rings),
            incl_circles=np.array(incl_circles, dtype=float).reshape(-1, 3),
        )

    @classmethod
    def from_fences(cls, fences: FenceSet, margin_m: float = 0.0) -> "ObstacleSet":
        return cls.from_zones(fences.zones, margin_m)

    # ---- sizes and subsets --------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of exclusion obstacles."""
        return len(self.rects) + self.polys.count + len(self.circles)

    @property
    def has_inclusion(self) -> bool:
        return self.incl_polys.count > 0 or len(self.incl_circles) > 0

    def bboxes(self) -> np.ndarray:
        """(O, 4) bounding boxes of the raw exclusion obstacles."""
        c = self.circles
        cb = np.column_stack([c[:, 0] - c[:, 2], c[:, 1] - c[:, 2], c[:, 0] + c[:, 2], c[:, 1] + c[:, 2]])
        return np.concatenate([self.rects, self.polys.bbox.reshape(-1, 4), cb.reshape(-1, 4)])

    def visible_mask(self, box: tuple[float, float, float, float] | np.ndarray) -> np.ndarray:
        """(O,) bool over the exclusion zones (rectangles, polygons, circles): those whose
        inflated shape intersects the region ``box`` ``(xmin, ymin, xmax, ymax)`` (exact for
        rectangles and circles, by bounding box for polygons)."""
        box = np.asarray(box, dtype=float)
        m = self.margin_m
        r = self.rects
        # rectangle vs box: exact separation distance between two boxes.
        dx = np.maximum(np.maximum(r[:, 0] - box[2], box[0] - r[:, 2]), 0.0)
        dy = np.maximum(np.maximum(r[:, 1] - box[3], box[1] - r[:, 3]), 0.0)
        keep_r = _within(dx * dx + dy * dy, m)
        c = self.circles
        cx = np.clip(c[:, 0], box[0], box[2])
        cy = np.clip(c[:, 1], box[1], box[3])
        dc = np.hypot(c[:, 0] - cx, c[:, 1] - cy) - c[:, 2]
        keep_c = (dc < m) if m > 0 else (dc <= 0.0)
        keep_p = np.zeros(self.polys.count, dtype=bool)
        if self.polys.count:
            pb = self.polys.bbox
            bdx = np.maximum(np.maximum(pb[:, 0] - box[2], box[0] - pb[:, 2]), 0.0)
            bdy = np.maximum(np.maximum(pb[:, 1] - box[3], box[1] - pb[:, 3]), 0.0)
            keep_p = _within(bdx * bdx + bdy * bdy, m)
        return np.concatenate([keep_r, keep_p, keep_c])

    def subset(self, keep: np.ndarray, visible_box: np.ndarray | None = None) -> "ObstacleSet":
        """The exclusion zones selected by ``keep`` (O,) bool (same order), with every inclusion
        zone and the same margin. ``visible_box``: a region every kept rectangle overlaps (lets
        :meth:`point_query` skip its region test)."""
        keep = np.asarray(keep, dtype=bool)
        nr, npoly = len(self.rects), self.polys.count
        kr, kp, kc = keep[:nr], keep[nr:nr + npoly], keep[nr + npoly:]
        return ObstacleSet(
            rects=self.rects[kr],
            polys=self.polys if kp.all() else self.polys.subset(kp),
            circles=self.circles[kc],
            margin_m=self.margin_m,
            incl_polys=self.incl_polys,
            incl_circles=self.incl_circles,
            _visible_box=visible_box,
        )

    def visible(self, box: tuple[float, float, float, float] | np.ndarray) -> "ObstacleSet":
        """The obstacles whose inflated shape intersects the square region ``box``
        ``(xmin, ymin, xmax, ymax)`` (:meth:`visible_mask`); inclusion zones are kept whole (the
        area matters everywhere)."""
        box = np.asarray(box, dtype=float)
        if not self.polys.count and not len(self.circles):  # rectangles only: one pass (every step)
            sx = np.maximum(self._x0 - box[2], box[0] - self._x1)
            sy = np.maximum(self._y0 - box[3], box[1] - self._y1)
            dx, dy = np.maximum(sx, 0.0), np.maximum(sy, 0.0)
            keep = _within(dx * dx + dy * dy, self.margin_m)
            whole = bool(np.all((sx[keep] <= 0.0) & (sy[keep] <= 0.0)))
            return ObstacleSet(rects=self.rects[keep], polys=self.polys, circles=self.circles, margin_m=self.margin_m,
                               incl_polys=self.incl_polys, incl_circles=self.incl_circles,
                               _visible_box=box if whole else None)
        keep = self.visible_mask(box)
        r = self.rects[keep[:len(self.rects)]]
        overlap = (np.maximum(r[:, 0] - box[2], box[0] - r[:, 2]) <= 0.0) & (np.maximum(r[:, 1] - box[3], box[1] - r[:, 3]) <= 0.0)
        return self.subset(keep, box if bool(np.all(overlap)) else None)

    # ---- points --------------------------------------------------------------------------
    def distances(self, p: np.ndarray) -> np.ndarray:
        """(N, O) Euclidean distance from each point to each raw obstacle (0 inside)."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        parts = []
        if len(self.rects):
            parts.append(np.sqrt(_rect_sqdist(p, self.rects)))
        if self.polys.count:
            d = self.polys.boundary_distance(p)
            parts.append(np.where(self.polys.inside(p), 0.0, d))
        if len(self.circles):
            parts.append(np.maximum(_circle_signed(p, self.circles), 0.0))
        if not parts:
            return np.zeros((len(p), 0))
        return np.concatenate(parts, axis=1)

    def point_hits(self, p: np.ndarray) -> np.ndarray:
        """(N, O) bool: the point lies in the inflated obstacle (inside, or nearer than the margin)."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        m = self.margin_m
        parts = []
        if len(self.rects):
            r = self.rects
            if m > 0:
                parts.append(_rect_sqdist(p, r) < m * m)
            else:
                x, y = p[:, 0:1], p[:, 1:2]
                parts.append((x > r[:, 0]) & (x < r[:, 2]) & (y > r[:, 1]) & (y < r[:, 3]))
        if self.polys.count:
            inside = self.polys.inside(p)
            parts.append(inside | (self.polys.boundary_distance(p) < m) if m > 0 else inside)
        if len(self.circles):
            parts.append(_circle_signed(p, self.circles) < m)
        if not parts:
            return np.zeros((len(p), 0), dtype=bool)
        return np.concatenate(parts, axis=1)

    def outside_area(self, p: np.ndarray) -> np.ndarray:
        """(N,) bool: the point is not inside every inclusion zone shrunk by the margin."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        out = np.zeros(len(p), dtype=bool)
        m = self.margin_m
        P = self.incl_polys
        if P.count:
            boxes = P.is_box
            if boxes.any():  # an axis-aligned operating area (map bounds): the shrunk box, exactly
                bb = P.bbox[boxes]
                x, y = p[:, 0:1], p[:, 1:2]
                if m > 0:
                    ok = (x - bb[:, 0] >= m) & (bb[:, 2] - x >= m) & (y - bb[:, 1] >= m) & (bb[:, 3] - y >= m)
                else:
                    ok = (x > bb[:, 0]) & (x < bb[:, 2]) & (y > bb[:, 1]) & (y < bb[:, 3])
                out |= ~ok.all(axis=1)
            if not boxes.all():
                inside = P.inside(p)
                if m > 0:
                    inside &= P.boundary_distance(p) >= m
                out |= ~inside[:, ~boxes].all(axis=1)
        if len(self.incl_circles):
            out |= ~(_circle_signed(p, self.incl_circles) <= -m).all(axis=1)
        return out

    def point_violations(self, p: np.ndarray) -> np.ndarray:
        """(N,) int: how many constraints each point breaks (eq. 6): inflated obstacles it is in,
        plus one if it is outside the operating area."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        v = self.point_hits(p).sum(axis=1)
        if self.has_inclusion:
            v = v + self.outside_area(p)
        return v.astype(np.intp)

    def point_query(self, p: np.ndarray, box, distance: str | None = "ray") -> tuple[np.ndarray | None, np.ndarray]:
        """Both things the objective needs in one pass: per-obstacle distances (N, O) for f2 —
        ``"ray"`` (:meth:`ray_distances`), ``"exact"`` (Euclidean, minus the margin) or None —
        and the violation count (N,) of :meth:`point_violations`.

        Rectangle-only sets (the paper's maps) take a fused kernel: with ex/ey the signed
        axis separations, a ray along x hits iff ey <= 0, at max(ex, 0), and a visible
        rectangle's hit always lies inside the region, so the region limit holds by itself."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        if self.polys.count or len(self.circles) or self.has_inclusion or len(self.rects) == 0:
            d = None
            if distance == "ray":
                d = self.ray_distances(p, box)
            elif distance == "exact":
                d = np.maximum(self.distances(p) - self.margin_m, 0.0)
            return d, self.point_violations(p)
        # ex, ey: signed separations (N, R) from each rectangle's x and y slabs; a point is
        # strictly inside when both are negative.
        x, y = p[:, 0:1], p[:, 1:2]
        ex = np.maximum(self._x0 - x, x - self._x1)
        ey = np.maximum(self._y0 - y, y - self._y1)
        m = self.margin_m
        if m > 0 or distance != "ray" or not self._region_limited(box):
            if m > 0:
                exp = np.maximum(ex, 0.0)
                eyp = np.maximum(ey, 0.0)
                sq = exp * exp + eyp * eyp
                viol = np.count_nonzero(sq < m * m, axis=1)
            else:
                viol = np.count_nonzero(np.maximum(ex, ey) < 0, axis=1)
            if distance is None:
                return None, viol
            if distance == "exact":
                if m == 0:
                    exp, eyp = np.maximum(ex, 0.0), np.maximum(ey, 0.0)
                    sq = exp * exp + eyp * eyp
                return np.maximum(np.sqrt(sq) - m, 0.0), viol
            if not self._region_limited(box):  # hits might fall outside the region
                return self.ray_distances(p, box), viol
            return np.maximum(np.where(ey <= 0, ex, np.where(ex <= 0, ey, np.inf)) - m, 0.0), viol
        # the paper's case (no margin, rays): in the y slab the x-rays hit at ex, else in the
        # x slab the y-rays hit at ey, else nothing is hit; d < 0 exactly when strictly inside.
        d = np.where(ey < 0, ex, np.where(ex <= 0, ey, np.inf))
        viol = np.count_nonzero(d < 0, axis=1)
        return np.maximum(d, 0.0, out=d), viol

    def _region_limited(self, box) -> bool:
        """Every rectangle overlaps ``box``: then each axis-ray hit lies inside the region."""
        vb = self._visible_box
        if vb is not None and (vb is box or np.array_equal(vb, box)):
            return True
        r = self.rects
        box = np.asarray(box, dtype=float)
        return bool(np.all((r[:, 0] <= box[2]) & (r[:, 2] >= box[0]) & (r[:, 1] <= box[3]) & (r[:, 3] >= box[1])))

    # ---- segments --------------------------------------------------------------------------
    def segment_hits(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N, O) bool: segment a_i–b_i crosses the inflated obstacle (its interior when the
        margin is 0, or passes nearer than the margin). ``a`` may be (2,) for a common start."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.broadcast_to(np.asarray(a, dtype=float).reshape(-1, 2), b.shape)
        m = self.margin_m
        parts = []
        if len(self.rects):
            parts.append(_segment_rect_hits(a, b, self.rects, m))
        if self.polys.count:
            P = self.polys
            if m > 0:
                d = P.reduce_min(_segment_segment_distance(a[:, None], b[:, None], P.a[None], P.b[None]))
                hit = d < m
            else:
                proper = _segments_properly_intersect(a[:, None], b[:, None], P.a[None], P.b[None])
                hit = np.add.reduceat(proper.astype(np.int8), P.starts, axis=1) > 0
            hit |= P.inside(a) | P.inside(b) | P.inside(0.5 * (a + b))
            parts.append(hit)
        if len(self.circles):
            c = self.circles
            d = _point_segment_distance(c[None, :, :2], a[:, None], b[:, None]) - c[None, :, 2]
            parts.append(d < m)
        if not parts:
            return np.zeros((len(b), 0), dtype=bool)
        return np.concatenate(parts, axis=1)

    def segments_leave_area(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) bool: the segment leaves some inclusion zone (or comes nearer than the margin to
        its boundary)."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.broadcast_to(np.asarray(a, dtype=float).reshape(-1, 2), b.shape)
        out = self.outside_area(a) | self.outside_area(b)
        m = self.margin_m
        P = self.incl_polys
        # a convex zone shrunk by the margin is convex: a segment between two points inside it
        # stays inside, so only non-convex inclusion zones need the edge tests below.
        if P.count and not P.convex.all():
            P = P.subset(~P.convex)
            if m > 0:
                d = P.reduce_min(_segment_segment_distance(a[:, None], b[:, None], P.a[None], P.b[None]))
                out |= (d < m).any(axis=1)
            else:
                proper = _segments_properly_intersect(a[:, None], b[:, None], P.a[None], P.b[None])
                out |= proper.any(axis=1)
                out |= self.outside_area(0.5 * (a + b))
        # a segment between two points inside a disc stays inside it: endpoints suffice.
        return out

    def segment_violations(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) int: inflated obstacles each segment crosses, plus one if it leaves the area."""
        v = self.segment_hits(a, b).sum(axis=1)
        if self.has_inclusion:
            v = v + self.segments_leave_area(a, b)
        return v.astype(np.intp)

    def segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) bool: the straight segment a_i–b_i is free of every inflated zone and stays in the area."""
        return self.segment_violations(a, b) == 0

