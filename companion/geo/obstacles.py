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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.errors import ConfigError
from companion.geo.fences import FenceSet, Zone

_EMPTY2 = np.zeros((0, 2))

ESCAPE_GAIN_M = 0.05  # an escape step that stays inside the margin must gain at least this clearance
ESCAPE_TOL_M = 1e-6  # rounding allowance of the escape rule (clearances are exact to ~1e-12 m)


def _ccw(v: np.ndarray) -> np.ndarray:
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    return v if area2 > 0 else v[::-1].copy()


@dataclass(frozen=True, eq=False)
class _Polygons:
    """Simple polygons as a flat edge list ``a -> b`` (E, 2) with ``owner`` (E,) in 0..P-1,
    edges of one polygon contiguous; ``starts`` (P,) is the first edge of each polygon."""

    a: np.ndarray = field(default_factory=lambda: _EMPTY2)
    b: np.ndarray = field(default_factory=lambda: _EMPTY2)
    owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    bbox: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    rings: tuple[np.ndarray, ...] = ()
    convex: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    is_box: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @classmethod
    def from_rings(cls, rings: list[np.ndarray]) -> "_Polygons":
        if not rings:
            return cls()
        rings = [_ccw(np.asarray(r, dtype=float)) for r in rings]
        a = np.concatenate(rings)
        b = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
        counts = np.array([len(r) for r in rings])
        owner = np.repeat(np.arange(len(rings)), counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        bbox = np.array([[r[:, 0].min(), r[:, 1].min(), r[:, 0].max(), r[:, 1].max()] for r in rings])
        convex = np.array([_is_convex(r) for r in rings])
        is_box = np.array([_is_axis_box(r) for r in rings])
        return cls(a, b, owner, starts, bbox, tuple(rings), convex, is_box)

    @property
    def count(self) -> int:
        return len(self.starts)

    def subset(self, keep: np.ndarray) -> "_Polygons":
        return _Polygons.from_rings([self.rings[i] for i in np.flatnonzero(keep)])

    def reduce_min(self, per_edge: np.ndarray) -> np.ndarray:
        """(N, E) -> (N, P) minimum over each polygon's edges."""
        return np.minimum.reduceat(per_edge, self.starts, axis=1)

    def inside(self, p: np.ndarray) -> np.ndarray:
        """(N, P) bool: point strictly inside (even-odd crossing rule; boundary is outside)."""
        px, py = p[:, 0:1], p[:, 1:2]
        ax, ay, bx, by = self.a[:, 0], self.a[:, 1], self.b[:, 0], self.b[:, 1]
        straddle = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = ax + (py - ay) * (bx - ax) / (by - ay)
        crossing = straddle & (px < xcross)
        odd = np.add.reduceat(crossing.astype(np.int8), self.starts, axis=1) % 2 == 1
        return odd & (self.boundary_distance(p) > 1e-12)

    def boundary_distance(self, p: np.ndarray) -> np.ndarray:
        """(N, P) Euclidean distance from each point to each polygon's boundary."""
        return self.reduce_min(_point_segment_distance(p[:, None, :], self.a[None], self.b[None]))


def _is_convex(ring: np.ndarray) -> bool:
    """A counter-clockwise ring with no right turn."""
    d = np.roll(ring, -1, axis=0) - ring
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross >= -1e-12 * max(float(np.abs(d).max()), 1.0) ** 2))


def _is_axis_box(ring: np.ndarray) -> bool:
    """An exactly axis-aligned rectangle (an inclusion zone is never replaced by a larger box)."""
    if len(ring) != 4:
        return False
    d = np.roll(ring, -1, axis=0) - ring
    return bool(np.all(np.min(np.abs(d), axis=1) == 0.0))


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``a``–``b`` (broadcasting, last axis = 2)."""
    ab = b - a
    denom = np.sum(ab * ab, axis=-1)
    t = np.sum((p - a) * ab, axis=-1) / np.where(denom > 0, denom, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = p - (a + t[..., None] * ab)
    return np.sqrt(np.sum(d * d, axis=-1))


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _segments_properly_intersect(p, q, a, b) -> np.ndarray:
    """Segments p–q and a–b cross at a single interior point of both (broadcasting)."""
    r = q - p
    s = b - a
    d1 = _cross(s[..., 0], s[..., 1], p[..., 0] - a[..., 0], p[..., 1] - a[..., 1])
    d2 = _cross(s[..., 0], s[..., 1], q[..., 0] - a[..., 0], q[..., 1] - a[..., 1])
    d3 = _cross(r[..., 0], r[..., 1], a[..., 0] - p[..., 0], a[..., 1] - p[..., 1])
    d4 = _cross(r[..., 0], r[..., 1], b[..., 0] - p[..., 0], b[..., 1] - p[..., 1])
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def _segment_segment_distance(p, q, a, b) -> np.ndarray:
    """Minimum distance between segments p–q and a–b (0 when they intersect), broadcasting."""
    d = np.minimum(
        np.minimum(_point_segment_distance(p, a, b), _point_segment_distance(q, a, b)),
        np.minimum(_point_segment_distance(a, p, q), _point_segment_distance(b, p, q)),
    )
    return np.where(_segments_properly_intersect(p, q, a, b), 0.0, d)


@dataclass(frozen=True, eq=False)
class ObstacleSet:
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
        rects, rings, circles, incl_rings, incl_circles = [], [], [], [], []
        for z in zones:
            if z.kind == "circle":
                row = [z.vertices_ne[0, 0], z.vertices_ne[0, 1], z.radius_m]
                (circles if z.role == "exclusion" else incl_circles).append(row)
            elif z.role == "exclusion" and z.is_axis_rect:
                rects.append(z.bbox())
            else:
                (rings if z.role == "exclusion" else incl_rings).append(z.vertices_ne)
        return cls(
            rects=np.asarray(rects, dtype=float).reshape(-1, 4),
            polys=_Polygons.from_rings(rings),
            circles=np.asarray(circles, dtype=float).reshape(-1, 3),
            margin_m=float(margin_m),
            incl_polys=_Polygons.from_rings(incl_rings),
            incl_circles=np.asarray(incl_circles, dtype=float).reshape(-1, 3),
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

    def visible(self, box: tuple[float, float, float, float] | np.ndarray) -> "ObstacleSet":
        """The obstacles whose inflated shape intersects the square region ``box``
        ``(xmin, ymin, xmax, ymax)``; inclusion zones are kept whole (the area matters everywhere)."""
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
        overlap = (dx == 0.0) & (dy == 0.0)
        return ObstacleSet(
            rects=r[keep_r],
            polys=self.polys if keep_p.all() else self.polys.subset(keep_p),
            circles=c[keep_c],
            margin_m=m,
            incl_polys=self.incl_polys,
            incl_circles=self.incl_circles,
            _visible_box=box if bool(np.all(overlap[keep_r])) else None,
        )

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

    def ray_distances(self, p: np.ndarray, box) -> np.ndarray:
        """(N, O) shortest hit of the four axis-parallel rays from each point to each obstacle
        (the paper's "ray concept", eq. 2), each ray limited to the square region ``box``;
        ``inf`` where no ray hits inside the region, 0 for a point inside the obstacle.
        Distances are to the raw shape minus the margin (clamped at 0)."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        box = np.asarray(box, dtype=float)
        x, y = p[:, 0:1], p[:, 1:2]
        lim = (box[2] - x, x - box[0], box[3] - y, y - box[1])  # +x, -x, +y, -y ray lengths
        parts = []
        if len(self.rects):
            r = self.rects
            xmin, ymin, xmax, ymax = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
            in_y = (y >= ymin) & (y <= ymax)
            in_x = (x >= xmin) & (x <= xmax)
            inf = np.inf
            hx_pos = np.where(in_y & (xmin >= x), xmin - x, inf)
            hx_neg = np.where(in_y & (xmax <= x), x - xmax, inf)
            hy_pos = np.where(in_x & (ymin >= y), ymin - y, inf)
            hy_neg = np.where(in_x & (ymax <= y), y - ymax, inf)
            d = _limit_rays((hx_pos, hx_neg, hy_pos, hy_neg), lim)
            inside = in_x & in_y
            parts.append(np.where(inside, 0.0, d))
        if self.polys.count:
            parts.append(self._poly_rays(p, lim))
        if len(self.circles):
            parts.append(self._circle_rays(p, lim))
        if not parts:
            return np.zeros((len(p), 0))
        d = np.concatenate(parts, axis=1)
        if self.margin_m > 0:
            d = np.maximum(d - self.margin_m, 0.0)
        return d

    def _poly_rays(self, p, lim):
        x, y = p[:, 0:1], p[:, 1:2]
        P = self.polys
        ax, ay, bx, by = P.a[:, 0], P.a[:, 1], P.b[:, 0], P.b[:, 1]
        inf = np.inf
        with np.errstate(divide="ignore", invalid="ignore"):
            # rays along x cross edges that straddle the point's y (closed on both ends).
            sy = (np.minimum(ay, by) <= y) & (np.maximum(ay, by) >= y)
            flat_y = ay == by
            xc = np.where(flat_y, np.where(np.abs(ax - x) < np.abs(bx - x), ax, bx), ax + (y - ay) * (bx - ax) / (by - ay))
            # a flat edge on the ray: nearest endpoint ahead is the hit.
            xc_pos = np.where(flat_y, np.where(np.minimum(ax, bx) >= x, np.minimum(ax, bx), np.where(np.maximum(ax, bx) >= x, x, np.nan)), xc)
            xc_neg = np.where(flat_y, np.where(np.maximum(ax, bx) <= x, np.maximum(ax, bx), np.where(np.minimum(ax, bx) <= x, x, np.nan)), xc)
            hx_pos = np.where(sy & (xc_pos >= x), xc_pos - x, inf)
            hx_neg = np.where(sy & (xc_neg <= x), x - xc_neg, inf)
            sx = (np.minimum(ax, bx) <= x) & (np.maximum(ax, bx) >= x)
            flat_x = ax == bx
            yc = np.where(flat_x, ay, ay + (x - ax) * (by - ay) / (bx - ax))
            yc_pos = np.where(flat_x, np.where(np.minimum(ay, by) >= y, np.minimum(ay, by), np.where(np.maximum(ay, by) >= y, y, np.nan)), yc)
            yc_neg = np.where(flat_x, np.where(np.maximum(ay, by) <= y, np.maximum(ay, by), np.where(np.minimum(ay, by) <= y, y, np.nan)), yc)
            hy_pos = np.where(sx & (yc_pos >= y), yc_pos - y, inf)
            hy_neg = np.where(sx & (yc_neg <= y), y - yc_neg, inf)
        hits = tuple(P.reduce_min(np.where(np.isnan(h), inf, h)) for h in (hx_pos, hx_neg, hy_pos, hy_neg))
        d = _limit_rays(hits, lim)
        return np.where(P.inside(p), 0.0, d)

    def _circle_rays(self, p, lim):
        x, y = p[:, 0:1], p[:, 1:2]
        c = self.circles
        cx, cy, r = c[:, 0], c[:, 1], c[:, 2]
        inf = np.inf
        with np.errstate(invalid="ignore"):
            hy = np.sqrt(r * r - (y - cy) ** 2)  # half chord along x at the point's y
            hx = np.sqrt(r * r - (x - cx) ** 2)
        okx = np.isfinite(hy)
        oky = np.isfinite(hx)
        hx_pos = np.where(okx & (cx - hy >= x), cx - hy - x, inf)
        hx_neg = np.where(okx & (cx + hy <= x), x - cx - hy, inf)
        hy_pos = np.where(oky & (cy - hx >= y), cy - hx - y, inf)
        hy_neg = np.where(oky & (cy + hx <= y), y - cy - hx, inf)
        d = _limit_rays((hx_pos, hx_neg, hy_pos, hy_neg), lim)
        return np.where(_circle_signed(p, c) < 0, 0.0, d)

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

    # ---- signed clearance and the escape rule ----------------------------------------------
    def signed_distances(self, p: np.ndarray) -> np.ndarray:
        """(N, O) signed distance from each point to each RAW exclusion zone: the Euclidean
        distance outside, minus the depth (distance to the boundary) inside; exact for every shape."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        parts = []
        if len(self.rects):
            x, y = p[:, 0:1], p[:, 1:2]
            ex = np.maximum(self._x0 - x, x - self._x1)
            ey = np.maximum(self._y0 - y, y - self._y1)
            outside = np.hypot(np.maximum(ex, 0.0), np.maximum(ey, 0.0))
            parts.append(outside + np.minimum(np.maximum(ex, ey), 0.0))
        if self.polys.count:
            d = self.polys.boundary_distance(p)
            parts.append(np.where(self.polys.inside(p), -d, d))
        if len(self.circles):
            parts.append(_circle_signed(p, self.circles))
        if not parts:
            return np.zeros((len(p), 0))
        return np.concatenate(parts, axis=1)

    def area_clearance(self, p: np.ndarray) -> np.ndarray:
        """(N,) signed distance to the border of the raw operating area (the intersection of the
        inclusion zones): positive inside, negative outside; ``inf`` without inclusion zones."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        out = np.full(len(p), np.inf)
        P = self.incl_polys
        if P.count:
            d = P.boundary_distance(p)
            out = np.minimum(out, np.where(P.inside(p), d, -d).min(axis=1))
        if len(self.incl_circles):
            out = np.minimum(out, (-_circle_signed(p, self.incl_circles)).min(axis=1))
        return out

    def clearance(self, p: np.ndarray) -> np.ndarray:
        """(N,) signed clearance of each point: the smaller of its signed distance to the nearest
        raw exclusion zone and to the area's border (the area counts as its complement, an
        obstacle too). A point is outside the inflated zones iff clearance >= ``margin_m``
        (strictly > 0 with no margin), inside a raw zone or outside the area iff it is < 0;
        ``inf`` when there is nothing at all."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        c = self.area_clearance(p)
        if self.count:
            c = np.minimum(c, self.signed_distances(p).min(axis=1))
        return c

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) the smallest clearance along each segment a_i–b_i: its distance to the nearest raw
        exclusion zone and to the area's border, 0 when it touches or enters a zone or leaves the
        area (never negative); ``inf`` when there is nothing. ``a`` may be (2,)."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.broadcast_to(np.asarray(a, dtype=float).reshape(-1, 2), b.shape)
        out = np.full(len(b), np.inf)
        if len(self.rects):
            r = self.rects
            d = np.minimum(_rect_sqdist(a, r), _rect_sqdist(b, r))
            p, q = a[:, None, :], b[:, None, :]
            for cx, cy in ((0, 1), (2, 1), (2, 3), (0, 3)):
                corner = np.stack([r[:, cx], r[:, cy]], -1)[None]
                cd = _point_segment_distance(corner, p, q)
                d = np.minimum(d, cd * cd)
            d = np.where(_segment_rect_hits(a, b, r, 0.0), 0.0, np.sqrt(d))
            out = np.minimum(out, d.min(axis=1))
        P = self.polys
        if P.count:
            d = P.reduce_min(_segment_segment_distance(a[:, None], b[:, None], P.a[None], P.b[None]))
            d = np.where(P.inside(a) | P.inside(b), 0.0, d)
            out = np.minimum(out, d.min(axis=1))
        if len(self.circles):
            c = self.circles
            d = _point_segment_distance(c[None, :, :2], a[:, None], b[:, None]) - c[None, :, 2]
            out = np.minimum(out, np.maximum(d, 0.0).min(axis=1))
        P = self.incl_polys
        if P.count:  # both ends inside and no boundary touched: the whole segment is inside
            d = P.reduce_min(_segment_segment_distance(a[:, None], b[:, None], P.a[None], P.b[None]))
            d = np.where(P.inside(a) & P.inside(b), d, 0.0)
            out = np.minimum(out, d.min(axis=1))
        if len(self.incl_circles):  # a disc is convex: the farthest point from the centre is an end
            c = self.incl_circles
            far = np.maximum(np.hypot(a[:, 0:1] - c[:, 0], a[:, 1:2] - c[:, 1]), np.hypot(b[:, 0:1] - c[:, 0], b[:, 1:2] - c[:, 1]))
            out = np.minimum(out, np.maximum(c[:, 2] - far, 0.0).min(axis=1))
        return out

    def in_margin(self, p: np.ndarray) -> np.ndarray:
        """(N,) bool: inside the inflated margin but outside every raw zone (and inside the raw
        area) — where the escape rule applies. Always False with no margin."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        if self.margin_m <= 0:
            return np.zeros(len(p), dtype=bool)
        c = self.clearance(p)
        return (c > ESCAPE_TOL_M) & (c < self.margin_m)

    def clear_by(self, p: np.ndarray, clearance_m: float, reach_m: float) -> np.ndarray:
        """(N,) bool: the point's clearance is at least ``clearance_m`` — or that much cannot be
        had near it: moving ``reach_m`` up the clearance gradient still falls short (a passage
        narrower than 2·clearance_m, or a ridge between zones). Points below
        ``clearance_m − reach_m`` are False. The planner's tracking-budget test for targets
        (clearance_m = margin + budget, reach_m = budget): targets keep the budget wherever
        the free space allows it, yet a passage merely wider than twice the margin stays open."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        c = self.clearance(p)
        ok = c >= clearance_m
        band = np.flatnonzero(~ok & (c >= clearance_m - reach_m))
        if len(band) and reach_m > 0:
            q = p[band]
            h = 1e-4
            probe = np.concatenate([q + [h, 0.0], q - [h, 0.0], q + [0.0, h], q - [0.0, h]])
            cp = self.clearance(probe).reshape(4, -1)
            g = np.column_stack([cp[0] - cp[1], cp[2] - cp[3]]) / (2 * h)
            ng = np.hypot(g[:, 0], g[:, 1])
            ridge = ng < 1e-3  # a crest between zones: no direction gains clearance
            u = g / np.where(ridge, 1.0, ng)[:, None]
            short = self.clearance(q + reach_m * u) < clearance_m
            ok[band] = ridge | short
        return ok

    def escape_steps(self, a: np.ndarray, b: np.ndarray, gain_m: float = ESCAPE_GAIN_M) -> np.ndarray:
        """(N,) bool: the step a_i → b_i is a valid escape from the margin. With c the signed
        clearance (:meth:`clearance`): c(a) lies in (0, margin) — inside the margin, outside every
        raw zone — and the segment's clearance never drops below c(a) (it never goes deeper, so it
        never touches a raw zone nor leaves the area), and c(b) >= min(margin, c(a) + gain_m):
        the end is outside the inflated zones or at least ``gain_m`` farther out. Backing out
        along the outward normal by gain_m or more always qualifies where one zone is nearest.
        Only the rows whose start is inside the margin are examined (the rest are False)."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        out = np.zeros(len(b), dtype=bool)
        m = self.margin_m
        if m <= 0 or not len(b):
            return out
        ca = np.broadcast_to(self.clearance(a), len(b)) if len(a) == 1 else self.clearance(a)
        rows = np.flatnonzero((ca > ESCAPE_TOL_M) & (ca < m))
        if not len(rows):
            return out
        ar = a[0] if len(a) == 1 else a[rows]
        c0 = ca[rows]
        br = b[rows]
        ok = self.clearance(br) >= np.minimum(m, c0 + gain_m)
        if ok.any():
            k = np.flatnonzero(ok)
            ok[k] = self.segment_clearance(ar if len(a) == 1 else ar[k], br[k]) >= c0[k] - ESCAPE_TOL_M
        out[rows] = ok
        return out

    def steps_valid(self, a: np.ndarray, b: np.ndarray, gain_m: float = ESCAPE_GAIN_M) -> np.ndarray:
        """(N,) bool: the step a_i → b_i may be flown — its segment is clear of the inflated
        zones (:meth:`segments_clear`, which also puts b outside them) or it is a valid escape
        from the margin (:meth:`escape_steps`). ``a`` may be (2,) for a common start. The one
        rule shared by the planner's segment check and the flight loop's last re-check."""
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        ok = self.segments_clear(a if len(a) > 1 else a[0], b)
        if self.margin_m > 0 and not ok.all():
            k = np.flatnonzero(~ok)
            ok[k] = self.escape_steps(a if len(a) == 1 else a[k], b[k], gain_m)
        return ok


def _within(sqdist: np.ndarray, m: float) -> np.ndarray:
    """Separation (squared) below the margin; with no margin, overlap or touching."""
    return sqdist < m * m if m > 0 else sqdist <= 0.0


def _rect_sqdist(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    x, y = p[:, 0:1], p[:, 1:2]
    dx = np.maximum(np.maximum(r[:, 0] - x, 0.0), x - r[:, 2])
    dy = np.maximum(np.maximum(r[:, 1] - y, 0.0), y - r[:, 3])
    return dx * dx + dy * dy


def _circle_signed(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.hypot(p[:, 0:1] - c[:, 0], p[:, 1:2] - c[:, 1]) - c[:, 2]


def _limit_rays(hits, lim):
    out = None
    for h, L in zip(hits, lim):
        h = np.where(h <= L, h, np.inf)
        out = h if out is None else np.minimum(out, h)
    return out


def _segment_rect_hits(a: np.ndarray, b: np.ndarray, r: np.ndarray, m: float) -> np.ndarray:
    """(N, R) segment vs rectangle: interior crossing (m = 0) or distance < m, exactly."""
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay
    xmin, ymin, xmax, ymax = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tx1, tx2 = (xmin - ax) / dx, (xmax - ax) / dx
        ty1, ty2 = (ymin - ay) / dy, (ymax - ay) / dy
    zx, zy = dx == 0, dy == 0
    inx = (ax > xmin) & (ax < xmax)
    iny = (ay > ymin) & (ay < ymax)
    lo_x = np.where(zx, np.where(inx, -np.inf, np.inf), np.minimum(tx1, tx2))
    hi_x = np.where(zx, np.where(inx, np.inf, -np.inf), np.maximum(tx1, tx2))
    lo_y = np.where(zy, np.where(iny, -np.inf, np.inf), np.minimum(ty1, ty2))
    hi_y = np.where(zy, np.where(iny, np.inf, -np.inf), np.maximum(ty1, ty2))
    lo = np.maximum(np.maximum(lo_x, lo_y), 0.0)
    hi = np.minimum(np.minimum(hi_x, hi_y), 1.0)
    crosses = lo < hi
    if m <= 0:
        return crosses
    p = a[:, None, :]
    q = b[:, None, :]
    near = (_rect_sqdist(a, r) < m * m) | (_rect_sqdist(b, r) < m * m)
    corners = (
        np.stack([xmin, ymin], -1),
        np.stack([xmax, ymin], -1),
        np.stack([xmax, ymax], -1),
        np.stack([xmin, ymax], -1),
    )
    for c in corners:
        near |= _point_segment_distance(c[None, :, :], p, q) < m
    return crosses | near
