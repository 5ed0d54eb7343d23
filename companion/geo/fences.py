"""The in-memory fence set: exclusion and inclusion zones in the local NED frame, plus the
scenario's start, goal, waypoints and map bounds.

Every file format (GeoJSON, QGroundControl .plan, QGC WPL fences and missions, ArduPilot's
legacy fence list, Mission Planner .poly, the local scenario JSON, the vehicle's own fence
download) is read into this one type; the readers and writers live in ``companion.geo.formats``.
Coordinates are local metres, ``[north_m, east_m]``; ``frame`` is the geodetic anchor when
the source was geographic (or gave an origin), so a fence set can be re-projected onto
another origin (the vehicle's EKF origin in flight).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from companion.geo.frames import LocalFrame

Role = Literal["exclusion", "inclusion"]

#: How far (metres) a rectangle's edges may deviate from the axes and still count as an
#: axis-aligned rectangle (its bounding box is then used, which only ever grows it).
AXIS_RECT_TOL_M = 1e-3
Kind = Literal["polygon", "circle"]


@dataclass(frozen=True)
class Zone:
    """One fence zone in the local frame.

    ``polygon``: ``vertices_ne`` (K, 2), K >= 3, open ring (first vertex not repeated),
    counter-clockwise or clockwise. ``circle``: ``vertices_ne`` (1, 2) is the centre and
    ``radius_m`` > 0. ``rotated`` marks a polygon that is a rectangle not aligned with the axes.
    """

    role: Role
    kind: Kind
    vertices_ne: np.ndarray
    radius_m: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices_ne, dtype=float).reshape(-1, 2)
        v.setflags(write=False)
        object.__setattr__(self, "vertices_ne", v)

    @functools.cached_property
    def is_axis_rect(self) -> bool:
        """True for a 4-vertex polygon whose edges are all parallel to the axes within
        ``AXIS_RECT_TOL_M``. Such a zone is treated as its bounding box, which contains it (never
        smaller than the zone): a rectangle drawn in the local frame and re-projected onto the
        vehicle's origin turns by ~1e-7 rad, and should stay on the fast rectangle path.
        (Plain floats, computed once: a 100 000-zone file asks it of every zone.)"""
        if self.kind != "polygon" or len(self.vertices_ne) != 4:
            return False
        v = self.vertices_ne.tolist()
        tol = AXIS_RECT_TOL_M
        for k in range(4):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % 4]
            dx, dy = abs(x1 - x0), abs(y1 - y0)
            if not (math.isfinite(dx) and math.isfinite(dy)) or min(dx, dy) > tol or dx + dy <= 10 * tol:
                return False
        return True

    def bbox(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in metres."""
        if self.kind == "circle":
            c = self.vertices_ne[0]
            r = self.radius_m
            return (float(c[0] - r), float(c[1] - r), float(c[0] + r), float(c[1] + r))
        v = self.vertices_ne
        if len(v) <= 16:  # plain floats: numpy's per-call cost dominates on a few vertices
            xs, ys = v[:, 0].tolist(), v[:, 1].tolist()
            return (min(xs), min(ys), max(xs), max(ys))
        return (float(v[:, 0].min()), float(v[:, 1].min()), float(v[:, 0].max()), float(v[:, 1].max()))

    def to_shapely(self):
        """The zone as a shapely geometry in local (north, east) coordinates (x = north)."""
        import shapely

        if self.kind == "circle":
            return shapely.Point(self.vertices_ne[0]).buffer(self.radius_m, quad_segs=64)
        return shapely.Polygon(self.vertices_ne)

    def reprojected(self, src: LocalFrame, dst: LocalFrame) -> "Zone":
        return replace(self, vertices_ne=src.reproject(self.vertices_ne, dst))

    def problem(self) -> str | None:
        """Why this zone cannot be used as a fence (a one-line reason), or None if it is sound.

        Checks: known role and kind; finite coordinates; circle: one centre and a finite
        radius > 0; polygon: >= 3 distinct vertices, not all on one line (zero area), and a
        simple ring (shapely ``is_valid``: no self-intersection). Rotated rectangles and
        non-convex polygons are fine. Coordinates are metres. Self-intersection reasons end with shapely's location
        ``[north east]`` in metres.
        """
        if self.role not in ("exclusion", "inclusion"):
            return f"unknown role {self.role!r} (expected 'exclusion' or 'inclusion')"
        v = self.vertices_ne
        if not np.all(np.isfinite(v)):
            return "coordinates must be finite numbers (found NaN or inf)"
        if self.kind == "circle":
            if len(v) != 1:
                return f"a circle needs exactly one centre, got {len(v)} points"
            if not math.isfinite(self.radius_m) or self.radius_m <= 0.0:
                return f"circle radius must be a finite number > 0 m, got {self.radius_m!r}"
            return None
        if self.kind != "polygon":
            return f"unknown zone kind {self.kind!r} (expected 'polygon' or 'circle')"
        distinct = len(np.unique(np.round(v, 6), axis=0)) if len(v) else 0
        if distinct < 3:
            return f"polygon has {distinct} distinct vertices; at least 3 are needed"
        import shapely

        scale = max(float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1])), 1e-9)
        centred = v - v.mean(axis=0)
        # RMS distance of the vertices from their best-fit line: under 1 mm is no area at all
        if np.linalg.svd(centred, compute_uv=False)[-1] / math.sqrt(len(v)) <= 1e-3:
            return "degenerate polygon: zero area (all vertices lie on one line, within 1 mm)"
        poly = shapely.Polygon(v)
        if not poly.is_valid:
            return f"self-intersecting polygon ({shapely.is_valid_reason(poly)})"
        if poly.area <= 1e-12 * scale * scale:
            return "degenerate polygon: zero area"
        return None


@dataclass(frozen=True)
class FenceSet:
    """All zones of one source plus the scenario's points, in one local frame.

    ``bounds`` (xmin, ymin, xmax, ymax) is the rectangular map area of a research scenario
    (None for geographic files: the inclusion zones, if any, are the operating area).
    ``waypoints_ne`` is (W, 2) in mission order; ``altitudes_m`` optional per waypoint
    (relative to home), same length or empty.
    """

    zones: tuple[Zone, ...] = ()
    frame: LocalFrame | None = None
    bounds: tuple[float, float, float, float] | None = None
    start_ne: np.ndarray | None = None
    goal_ne: np.ndarray | None = None
    waypoints_ne: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    altitudes_m: tuple[float, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("start_ne", "goal_ne"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, np.asarray(v, dtype=float).reshape(2))
        object.__setattr__(self, "waypoints_ne", np.asarray(self.waypoints_ne, dtype=float).reshape(-1, 2))
        object.__setattr__(self, "zones", tuple(self.zones))

    @property
    def exclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.role == "exclusion")

    @property
    def inclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.role == "inclusion")

    def with_frame(self, frame: LocalFrame) -> "FenceSet":
        """Re-project every coordinate onto ``frame`` (needs ``self.frame``; a local-only set gets
        ``frame`` as its anchor unchanged)."""
        if self.frame is None:
            return replace(self, frame=frame)
        src = self.frame
        rp = lambda a: None if a is None else src.reproject(np.asarray(a).reshape(-1, 2), frame).reshape(np.shape(a))
        return replace(
            self,
            zones=tuple(z.reprojected(src, frame) for z in self.zones),
            frame=frame,
            bounds=None if self.bounds is None else _reproject_bounds(self.bounds, src, frame),
            start_ne=rp(self.start_ne),
            goal_ne=rp(self.goal_ne),
            waypoints_ne=src.reproject(self.waypoints_ne, frame) if len(self.waypoints_ne) else self.waypoints_ne,
        )

    def extent(self, pad_m: float = 0.0) -> tuple[float, float, float, float]:
        """Bounding box of zones, bounds, start, goal and waypoints (xmin, ymin, xmax, ymax)."""
        boxes = [z.bbox() for z in self.zones]
        if self.bounds is not None:
            boxes.append(self.bounds)
        pts = [p for p in (self.start_ne, self.goal_ne) if p is not None] + list(self.waypoints_ne)
        for p in pts:
            boxes.append((p[0], p[1], p[0], p[1]))
        if not boxes:
            return (-pad_m, -pad_m, pad_m, pad_m)
        b = np.asarray(boxes, dtype=float)
        return (
            float(b[:, 0].min() - pad_m),
            float(b[:, 1].min() - pad_m),
            float(b[:, 2].max() + pad_m),
            float(b[:, 3].max() + pad_m),
        )


def sound_rings(rings: np.ndarray) -> np.ndarray:
    """(Z,) bool over open rings (Z, V, 2) of one vertex count V >= 3: True where
    :meth:`Zone.problem` of the polygon is surely None — finite coordinates, no two vertices
    within 1 mm of each other (so :func:`open_ring` keeps every one, and there are V distinct
    ones), not all on one line (RMS off the best-fit line > 1 mm), and a valid (simple) ring of
    non-zero area (shapely, vectorised). False means "ask :meth:`Zone.problem`", not "bad"."""
    import shapely

    r = np.asarray(rings, dtype=float)
    z, v = r.shape[0], r.shape[1]
    ok = np.all(np.isfinite(r), axis=(1, 2))
    if v < 3 or not ok.any():
        return np.zeros(z, dtype=bool) if v < 3 else ok
    r = np.where(ok[:, None, None], r, 0.0)
    gap = np.max(np.abs(r[:, :, None, :] - r[:, None, :, :]), axis=3)  # (Z, V, V) Chebyshev distances
    gap[:, np.arange(v), np.arange(v)] = np.inf
    ok &= gap.min(axis=(1, 2)) > 1e-3
    centred = r - r.mean(axis=1, keepdims=True)
    ok &= np.linalg.svd(centred, compute_uv=False)[:, -1] / math.sqrt(v) > 1e-3
    polys = shapely.polygons(r)
    ok &= shapely.is_valid(polys)
    scale = np.maximum(np.ptp(r[:, :, 0], axis=1), np.ptp(r[:, :, 1], axis=1))
    ok &= shapely.area(polys) > 1e-12 * np.maximum(scale, 1e-9) ** 2
    return ok


def _reproject_bounds(b, src: LocalFrame, dst: LocalFrame):
    corners = np.array([[b[0], b[1]], [b[0], b[3]], [b[2], b[1]], [b[2], b[3]]])
    c = src.reproject(corners, dst)
    return (float(c[:, 0].min()), float(c[:, 1].min()), float(c[:, 0].max()), float(c[:, 1].max()))


def rect_zone(xmin: float, ymin: float, xmax: float, ymax: float, role: Role = "exclusion", name: str = "") -> Zone:
    """An axis-aligned rectangle (metres, local frame) as a polygon zone."""
    return Zone(role, "polygon", np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]), name=name)


def circle_zone(north_m: float, east_m: float, radius_m: float, role: Role = "exclusion", name: str = "") -> Zone:
    return Zone(role, "circle", np.array([[north_m, east_m]]), radius_m=radius_m, name=name)


def isfinite_all(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def open_ring(vertices_ne: np.ndarray, tol_m: float = 1e-3) -> np.ndarray:
    """A polygon ring (K, 2) without consecutive repeats and without a closing vertex that
    repeats the first (both within ``tol_m`` metres): the open ring ``Zone`` expects."""
    v = np.asarray(vertices_ne, dtype=float).reshape(-1, 2)
    if len(v) == 0:
        return v
    keep = [0]
    for i in range(1, len(v)):
        if np.max(np.abs(v[i] - v[keep[-1]])) > tol_m:
            keep.append(i)
    v = v[keep]
    while len(v) > 1 and np.max(np.abs(v[-1] - v[0])) <= tol_m:
        v = v[:-1]
    return v
