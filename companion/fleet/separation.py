"""The other vehicles of a fleet as obstacles of one member's world (pure functions).

Safety (every pair, both ways): another member is a *capsule* — the convex hull of its measured
position, its current target and every target it was sent that its vehicle has not yet reported
applying (companion/flight/target_ledger.py: a slow link or a loaded host delays setpoints by
seconds, and the vehicle then still flies to an old one), grown by ``separation_m`` plus its
stopping distance. Every target a member streams — a hold too, while its own targets are pending —
is admitted only if its own hull with it stays clear of the others' capsules
(:func:`admits`), the moment it is streamed (one event loop: the check and the publication are
one step), so any two members' hulls are kept apart, and each vehicle flies inside its own.

Right of way (liveness): a member of lower rank (companion/fleet/board.py) also keeps clear the
*way* of every higher one: the start of its route ahead (target, then the shortest route over
the fences to its goal) — as far as it flies in ``way_time_s``, 10..30 m — grown the same way. Two vehicles meeting head-on in
a corridor therefore never both wait: the lower one stands aside (or backs out) until the higher
one's way no longer covers it. A member caught inside a way or a capsule gets a *give-way* target
just outside it instead of a planned step (:func:`give_way_target`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import LineString, MultiPoint, Point, Polygon
from shapely.geometry.base import BaseGeometry

from companion.fleet.board import ENDED, Member
from companion.fleet.config import FleetConfig
from companion.geo.obstacles import ObstacleSet
from companion.world import Shape

#: Quarter-circle segments of a buffered shape. Where shapely joins the arcs of a polygon's
#: vertices its chords may lag a full step, so the polygon can fall inside the true round buffer by
#: r·(1 − cos(π / (2·8))) = 1.9 % of r (1.1 % seen against a 256-segment buffer): the radius is
#: grown by that, and the shape always contains the true one.
_QUAD_SEGS = 8
_INSCRIBED = float(np.cos(np.pi / (2 * _QUAD_SEGS)))


@dataclass(frozen=True, eq=False)
class Moving:
    """A moving obstacle for one member: its world id, the raw shape (the member's frame) and
    the shapely geometry of it (for containment and give-way)."""

    id: str
    shape: Shape
    geom: Polygon
    kind: str  # "capsule", "way" or "traffic"
    #: what the shape grows: the other vehicle's hull of position and targets (a capsule), its
    #: route ahead (a way); a vehicle giving way never steps closer to a capsule's core
    core: BaseGeometry | None = None


def capsule(a: np.ndarray, b: np.ndarray, radius_m: float) -> tuple[Shape, Polygon]:
    """The segment ``a``–``b`` (2,) grown by ``radius_m``: a circle when the two are within 5 cm
    (grown by their distance), else a polygon that contains the true capsule. The shapely
    geometry (containment, give-way) contains the shape too."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = float(np.hypot(*(b - a)))
    if d < 0.05:
        r = radius_m + d
        return Shape.circle(float(a[0]), float(a[1]), r), Point(a).buffer(r / float(np.cos(np.pi / 64)), quad_segs=16)
    return polyline(np.vstack([a, b]), radius_m)


def hull_capsule(points: np.ndarray, radius_m: float) -> tuple[Shape, Polygon, BaseGeometry]:
    """The convex hull of ``points`` (K, 2; the first is the vehicle's position) grown by
    ``radius_m`` (:func:`capsule` for one or two distinct points), and the hull itself."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    far = np.hypot(*(pts - pts[0]).T)
    if len(pts) <= 2 or np.count_nonzero(far >= 0.05) <= 1:
        b = pts[int(np.argmax(far))]
        shape, geom = capsule(pts[0], b, radius_m)
        core = Point(pts[0]) if np.array_equal(b, pts[0]) else LineString([pts[0], b])
        return shape, geom, core
    core = MultiPoint(pts).convex_hull
    geom = core.buffer(radius_m / _INSCRIBED, quad_segs=_QUAD_SEGS)
    ring = np.asarray(geom.exterior.coords)[:-1]
    return Shape.polygon(ring), geom, core


def own_hull(points: np.ndarray) -> BaseGeometry:
    """The region a vehicle flying from the first of ``points`` (K, 2) through the others may cover."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return MultiPoint(pts).convex_hull if len(pts) > 1 else Point(pts[0])


def admits(hull: BaseGeometry, moving: list[Moving]) -> list[Moving]:
    """The obstacles of ``moving`` that the vehicle's own ``hull`` (:func:`own_hull`) would touch
    (empty: the target is admitted)."""
    return [m for m in moving if m.geom.intersects(hull)]


def polyline(points: np.ndarray, radius_m: float) -> tuple[Shape, Polygon]:
    """A polyline (K, 2) grown by ``radius_m`` as one simple polygon containing the true buffer."""
    geom = LineString(np.asarray(points, dtype=float)).buffer(radius_m / _INSCRIBED, quad_segs=_QUAD_SEGS)
    if not isinstance(geom, Polygon):  # a self-touching route: its hull still contains it
        geom = geom.convex_hull
    geom = Polygon(geom.exterior)  # no holes: a route that loops closes the loop
    ring = np.asarray(geom.exterior.coords)[:-1]
    return Shape.polygon(ring), geom


def route_ahead(pos: np.ndarray, target: np.ndarray | None, path: np.ndarray | None, length_m: float) -> np.ndarray:
    """The first ``length_m`` of the polyline position → target → ``path`` (K, 2) (all fleet frame)."""
    pts = [np.asarray(pos, dtype=float)]
    if target is not None:
        pts.append(np.asarray(target, dtype=float))
    if path is not None and len(path):
        pts.extend(np.asarray(path, dtype=float).reshape(-1, 2))
    line = np.vstack(pts)
    out = [line[0]]
    left = float(length_m)
    for p, q in zip(line[:-1], line[1:]):
        seg = float(np.hypot(*(q - p)))
        if seg <= 1e-9:
            continue
        if seg >= left:
            out.append(p + (q - p) * (left / seg))
            break
        out.append(q)
        left -= seg
    return np.vstack(out) if len(out) > 1 else np.vstack([line[0], line[0]])


@dataclass(slots=True)
class _Built:
    """The shapes built for one other member, and what they stay valid for."""

    pos: np.ndarray
    radius_m: float
    way_m: float
    target: np.ndarray | None
    pending: np.ndarray
    route: np.ndarray | None
    way: bool
    moving: list[Moving]


def member_obstacles(me: Member, others: list[Member], cfg: FleetConfig,
                     cache: dict[int, _Built] | None = None, slack_m: float = 0.0) -> list[Moving]:
    """The capsules of every other member and the ways of those that outrank ``me``, in ``me``'s
    planning frame. A member that ended its flight on the ground is none (the others fly over
    it at their altitude: separation is a 3-D distance); a lost one stays where it was last seen,
    with the target it was last given.

    With a ``cache`` (one per observer), shapes are built grown by ``slack_m`` and reused while
    the other has moved less than its radius allows (the grown shape still contains the one it
    would get now) and its targets are the same: the world, and every check on it, then changes
    only when another vehicle really moved or re-aimed, not with every telemetry message."""
    out: list[Moving] = []
    for o in others:
        s = o.read()
        if s is None or o.status == ENDED:
            continue  # an ENDED one landed at the end of its flight: the others pass over it at their altitude
        shift = -me.offset
        pos = s.pos + shift
        speed = float(np.hypot(*s.vel))
        radius = cfg.separation_m + cfg.stopping_m(speed)
        target = None if o.target is None else o.target + shift
        pending = o.pending() + shift
        route = None if o.route is None else o.route + shift
        way = o.rank < me.rank and route is not None and s.airborne
        way_m = cfg.way_m(speed)
        old = None if cache is None else cache.get(o.sysid)
        # reused while the polygon it would build now (inside the round buffer of radius
        # _outer(radius) around the moved core) is inside the round buffer the old one contains
        if (old is not None and old.way == way and _outer(radius) + float(np.hypot(*(pos - old.pos))) <= old.radius_m
                and way_m <= old.way_m and _same(old.target, target) and _same(old.pending, pending)
                and (not way or _same(old.route, route))):
            out.extend(old.moving)
            continue
        r_built = radius + slack_m
        pts = [pos[None]]
        if target is not None:
            pts.append(target[None])
        if len(pending):
            pts.append(pending)
        shape, geom, core = hull_capsule(np.vstack(pts), r_built)
        built = [Moving(f"fleet:{o.sysid}:capsule", shape, geom, "capsule", core)]
        way_built = min(cfg.route_ahead_m, way_m + 2.0 * slack_m) if slack_m > 0 else way_m
        if way:
            assert route is not None
            ahead = route_ahead(pos, target, route, way_built)
            shape, geom = polyline(ahead, r_built)
            built.append(Moving(f"fleet:{o.sysid}:way", shape, geom, "way", LineString(ahead)))
        if cache is not None:
            cache[o.sysid] = _Built(pos, r_built, way_built, target, pending, route, way, built)
        out.extend(built)
    return out


def _outer(radius_m: float) -> float:
    """The radius of the round buffer that holds a shape built with ``radius_m``: its polygon's
    vertices lie on the circle of radius r / _INSCRIBED (a near-point capsule is a circle grown by
    up to 5 cm more)."""
    return (radius_m + 0.05) / _INSCRIBED


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def containing(moving: list[Moving], point: np.ndarray) -> list[Moving]:
    """The obstacles whose raw shape holds ``point`` (2,)."""
    p = Point(np.asarray(point, dtype=float))
    return [m for m in moving if m.geom.covers(p)]


def give_way_target(point: np.ndarray, inside: list[Moving], obstacles: ObstacleSet, clearance_m: float,
                    samples: int = 96, bounds: np.ndarray | None = None, bounds_margin_m: float = 0.0) -> np.ndarray | None:
    """The nearest point just outside every shape of ``inside`` (by ``clearance_m``: the margin
    and a metre) that a straight, clear step of ``obstacles``' rule reaches from ``point``
    (2,), inside ``bounds`` [xmin, ymin, xmax, ymax] by ``bounds_margin_m`` (the operating area is
    the vehicle's inclusion fence), by a step that never comes closer to a capsule's core (the other
    vehicle) than ``point`` is; None when there is none (hold)."""
    if not inside:
        return None
    union = shapely.union_all([m.geom for m in inside]).buffer(clearance_m, quad_segs=8)
    rings = [union.exterior] if isinstance(union, Polygon) else [g.exterior for g in union.geoms]
    cand = []
    for ring in rings:
        cand.append(np.asarray([ring.interpolate(t, normalized=True).coords[0] for t in np.linspace(0, 1, samples,
                                                                                                  endpoint=False)]))
        near = shapely.ops.nearest_points(ring, Point(point))[0]
        cand.append(np.asarray(near.coords))
    pts = np.vstack(cand)
    if bounds is not None:
        b, m = np.asarray(bounds, dtype=float), bounds_margin_m
        pts = pts[(pts[:, 0] >= b[0] + m) & (pts[:, 0] <= b[2] - m) & (pts[:, 1] >= b[1] + m) & (pts[:, 1] <= b[3] - m)]
        if not len(pts):
            return None
    here = np.asarray(point, dtype=float).reshape(2)
    for held in inside:
        if held.kind != "capsule" or held.core is None or not len(pts):
            continue
        # never step closer to the other vehicle (or where it may be flying) than it is now:
        # a give-way target across the hull would lead the vehicle through it
        d0 = float(held.core.distance(Point(here)))
        segs = shapely.linestrings(np.stack([np.broadcast_to(here, pts.shape), pts], axis=1))
        pts = pts[shapely.distance(segs, held.core) >= d0 - 1e-6]
    if not len(pts):
        return None
    pts = pts[np.argsort(np.hypot(*(pts - point).T), kind="stable")]
    ok = obstacles.steps_valid(np.asarray(point, dtype=float), pts)
    hit = np.flatnonzero(ok)
    return None if not len(hit) else pts[hit[0]].copy()
