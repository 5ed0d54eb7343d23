"""Fit a fence set into an autopilot's fence storage (ArduCopter: 560 B and 70 items on SITL;
PX4: 64 items) without ever shrinking a zone, and say exactly what the vehicle then holds.

A polygon costs one fence item per vertex, a circle one item; on ArduPilot a polygon also costs
2 + 8·n bytes, a circle 13 B, plus a 4 B header (:mod:`companion.geo.fence_storage`). Steps, each
only while the set is over either budget of ``capacity`` (step 1 always runs, it never loses
anything):

1. **Exact merge**: polygons that touch or overlap (rectangles sharing an edge) become the outer
   outline of their union, collinear vertices dropped — when that needs no more items.
2. **Outward merge**: a polygon group, or two groups at most ``max_gap_m`` apart, is replaced
   by its convex hull, minimum rotated rectangle or bounding box — whichever costs the least new
   area per unit saved (bytes when the vehicle counts bytes, else items). Every candidate must contain the groups (checked with shapely), be a
   simple polygon with >= 3 vertices, and the area it adds (filled holes included) must stay at
   least ``clearance_m`` from the planned route; otherwise the exact outlines are kept.
3. **Leave out**: the groups farthest from the route are dropped until the rest fits.

Inclusion zones (the operating area) are always kept as they are. Coordinates are local metres
``[north_m, east_m]``; the route is (K, 2) in the same frame. Pure geometry: no MAVLink here.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from companion.errors import BeelineError, ConfigError
from companion.geo.fence_storage import FenceCapacity, item_count, storage_bytes, zone_items, zone_storage_b
from companion.geo.fences import FenceSet, Zone

__all__ = ["CONTAIN_TOL_M", "FenceCapacity", "FenceFitError", "FitConfig", "FitReport", "FitResult", "fit_fences",
           "item_count", "storage_bytes", "zone_items"]

#: Containment slack (metres) for float round-off in shapely's hull/union arithmetic; far
#: below the ~1 cm of the lat/lon degE7 rounding every fence item gets on the wire anyway.
CONTAIN_TOL_M = 1e-6


class FenceFitError(BeelineError):
    """The zones cannot fit the vehicle's capacity at all (the inclusion zones alone exceed it)."""


@dataclass(frozen=True, slots=True)
class FitConfig:
    """``clearance_m``: area added by an outward merge stays at least this far from the route.
    ``max_gap_m``: only groups at most this far apart are merged into one outline."""

    clearance_m: float = 3.0
    max_gap_m: float = 15.0

    def __post_init__(self) -> None:
        for name in ("clearance_m", "max_gap_m"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"FitConfig.{name} must be a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class FitReport:
    """What was uploaded out of what was asked. Zone names are the original zones' names;
    ``bytes_*`` are ArduPilot's fence storage cost (:func:`storage_bytes`), counted always."""

    capacity: FenceCapacity
    items_before: int
    items_after: int
    bytes_before: int
    bytes_after: int
    total_zones: int                      # M: original zones, exclusion + inclusion
    merged: tuple[str, ...] = ()          # originals uploaded inside a zone shared with others
    simplified: tuple[str, ...] = ()      # originals uploaded alone but as an outward outline
    left_out: tuple[str, ...] = ()        # originals the vehicle does not hold, farthest first
    left_out_distance_m: tuple[float, ...] = ()  # their distance from the route

    @property
    def uploaded_zones(self) -> int:
        """N: original zones the vehicle holds (exactly or inside a larger zone)."""
        return self.total_zones - len(self.left_out)

    @property
    def complete(self) -> bool:
        return not self.left_out

    def summary(self) -> str:
        """One line: "N of M zones uploaded (I of C items[, B B of X's S B fence storage]), merged K,
        left out L: a (d m from the route), …"."""
        s = (f"{self.uploaded_zones} of {self.total_zones} zones uploaded "
             f"({self.capacity.describe(self.items_after, self.bytes_after)}), merged {len(self.merged)}")
        if self.simplified:
            s += f", simplified {len(self.simplified)}"
        s += f", left out {len(self.left_out)}"
        if self.left_out:
            s += ": " + ", ".join(f"{n} ({d:.0f} m from the route)" for n, d in zip(self.left_out, self.left_out_distance_m))
        return s


@dataclass(frozen=True)
class FitResult:
    """``fences``: what to upload (within ``capacity``). ``planner_fences``: the uploaded
    zones plus the left-out originals — plan around these to stay out of every zone and out of
    the vehicle's (larger) fence alike."""

    fences: FenceSet
    planner_fences: FenceSet
    report: FitReport


@dataclass
class _Group:
    """Exclusion zones uploaded as one zone. ``shape`` is None for a circle (never merged)."""

    zone: Zone
    members: list[int]
    shape: BaseGeometry | None
    outward: bool = False
    gid: int = 0
    dist_m: float = field(default=math.inf)

    @property
    def items(self) -> int:
        return zone_items(self.zone)


def _clean_ring(coords: np.ndarray) -> np.ndarray:
    """An open ring (K, 2) without repeated and collinear vertices (within 1e-9 m)."""
    v = np.asarray(coords, dtype=float).reshape(-1, 2)
    if len(v) > 1 and np.allclose(v[0], v[-1]):
        v = v[:-1]
    changed = True
    while changed and len(v) > 3:
        changed = False
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        a, b = v - prev, nxt - prev
        cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        base = np.hypot(b[:, 0], b[:, 1])
        flat = cross <= 1e-9 * np.maximum(base, 1e-12)
        if flat.any():
            v = v[~np.eye(len(v), dtype=bool)[int(np.argmax(flat))]]  # drop one at a time: stays a ring
            changed = True
    return v


def _polygon_zone(ring: np.ndarray, name: str) -> Zone | None:
    """A sound exclusion polygon from an open ring, or None (self-intersecting, < 3 vertices)."""
    z = Zone("exclusion", "polygon", ring, name=name)
    return z if len(ring) >= 3 and z.problem() is None else None


def _inside(inner: tuple[float, ...], outer: tuple[float, ...]) -> bool:
    """Bounding box ``inner`` within ``outer`` (both (xmin, ymin, xmax, ymax)), with the slack."""
    t = CONTAIN_TOL_M
    return inner[0] >= outer[0] - t and inner[1] >= outer[1] - t and inner[2] <= outer[2] + t and inner[3] <= outer[3] + t


def _covers(outer: BaseGeometry, inner: BaseGeometry) -> bool:
    return bool(outer.buffer(CONTAIN_TOL_M, join_style="mitre").covers(inner))


class _Fitter:
    def __init__(self, fences: FenceSet, capacity: FenceCapacity, route_ne: np.ndarray, cfg: FitConfig) -> None:
        self.fences = fences
        self.capacity = capacity
        self.cfg = cfg
        r = np.asarray(route_ne, dtype=float).reshape(-1, 2)
        if len(r) == 0 or not np.all(np.isfinite(r)):
            raise ConfigError("fit_fences: the route must be (K, 2) finite points, K >= 1")
        self.route = shapely.Point(r[0]) if len(r) == 1 else shapely.LineString(r)
        self.names = [z.name or f"zone {i}" for i, z in enumerate(fences.zones)]
        self.originals = fences.zones
        self.groups: list[_Group] = []
        self._gids = itertools.count()  # shared with copies: a gid names one group in every attempt
        self._cache: dict[frozenset[int], tuple[float, _Group, list[int]] | None] = {}
        for i, z in enumerate(fences.zones):
            if z.role != "exclusion":
                continue
            shape = None
            zone = z
            if z.kind == "polygon" and z.problem() is None:
                ring = _clean_ring(z.vertices_ne)
                cleaned = _polygon_zone(ring, z.name)
                if cleaned is not None and _covers(cleaned.to_shapely(), z.to_shapely()):
                    zone = cleaned
                shape = zone.to_shapely()
            self._add(_Group(zone, [i], shape))

    # -------------------------------------------------------------------- bookkeeping
    def _add(self, g: _Group) -> None:
        g.gid = next(self._gids)
        shape = g.shape if g.shape is not None else g.zone.to_shapely()
        g.dist_m = float(shape.distance(self.route))
        self.groups.append(g)

    def fits(self) -> bool:
        """The inclusion zones and the groups fit both budgets of the capacity."""
        zones = [z for z in self.originals if z.role == "inclusion"] + [g.zone for g in self.groups]
        return self.capacity.fits_zones(zones)

    def cost(self, z: Zone) -> int:
        """What merging saves is counted in: bytes on a vehicle that counts bytes, else items."""
        return zone_items(z) if self.capacity.storage_b is None else zone_storage_b(z)

    def _name(self, members: list[int]) -> str:
        return " + ".join(self.names[i] for i in sorted(members))

    def _acceptable(self, cand: BaseGeometry, union: BaseGeometry) -> bool:
        """``cand`` contains ``union`` and what it adds stays ``clearance_m`` from the route."""
        if not _covers(cand, union):
            return False
        added = cand.difference(union.buffer(CONTAIN_TOL_M, join_style="mitre"))
        return added.is_empty or added.area <= 1e-9 or float(added.distance(self.route)) >= self.cfg.clearance_m

    def _replace(self, old: list[_Group], new: _Group) -> None:
        ids = {g.gid for g in old}
        self.groups = [g for g in self.groups if g.gid not in ids]
        self._add(new)

    # -------------------------------------------------------------------- step 1: exact merge
    def merge_touching(self) -> None:
        polys = [g for g in self.groups if g.shape is not None]
        if len(polys) < 2:
            return
        tree = shapely.STRtree([g.shape for g in polys])
        parent = list(range(len(polys)))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        a, b = tree.query([g.shape for g in polys], predicate="intersects")
        for i, j in zip(a.tolist(), b.tolist()):
            if i != j:
                parent[find(i)] = find(j)
        comps: dict[int, list[_Group]] = {}
        for i, g in enumerate(polys):
            comps.setdefault(find(i), []).append(g)
        for comp in comps.values():
            if len(comp) < 2:
                continue
            union = shapely.unary_union([g.shape for g in comp])
            if union.geom_type != "Polygon":
                continue  # touching only at corners: nothing to gain
            members = sorted(m for g in comp for m in g.members)
            zone = _polygon_zone(_clean_ring(np.asarray(union.exterior.coords)), self._name(members))
            if zone is None or zone_items(zone) > sum(g.items for g in comp):
                continue
            shape = zone.to_shapely()
            # a filled hole is added area: allowed only away from the route
            if self._acceptable(shape, union):
                self._replace(comp, _Group(zone, members, shape, outward=bool(union.interiors)))

    # -------------------------------------------------------------------- step 2: outward merge
    def _candidate(self, gs: list[_Group]) -> tuple[float, _Group, list[int]] | None:
        """The best outward outline of ``gs``: (new area per item saved, group, absorbed gids)."""
        union = shapely.unary_union([g.shape for g in gs])
        members = sorted(m for g in gs for m in g.members)
        own_cost = sum(self.cost(g.zone) for g in gs)
        ids = {g.gid for g in gs}
        best = None
        for cand in (union.convex_hull, shapely.oriented_envelope(union), union.envelope):
            if cand.geom_type != "Polygon":
                continue
            zone = _polygon_zone(_clean_ring(np.asarray(cand.exterior.coords)), "")
            if zone is None:
                continue
            shape = zone.to_shapely()
            absorbed = [g for g in self.groups if g.gid not in ids and g.shape is not None and _inside(g.shape.bounds, shape.bounds)
                        and _covers(shape, g.shape)]
            saving = own_cost + sum(self.cost(g.zone) for g in absorbed) - self.cost(zone)
            if saving <= 0:
                continue
            full = shapely.unary_union([union] + [g.shape for g in absorbed]) if absorbed else union
            if not self._acceptable(shape, full):
                continue
            score = (shape.area - full.area) / saving
            if best is None or score < best[0] - 1e-12:
                all_members = sorted(members + [m for g in absorbed for m in g.members])
                group = _Group(replace(zone, name=self._name(all_members)), all_members, shape, outward=True)
                best = (score, group, [g.gid for g in absorbed])
        return best

    def merge_outward(self) -> None:
        """Greedy: apply the cheapest outline (new area per unit saved) until the set fits."""
        avail: dict[frozenset[int], tuple[tuple[float, _Group, list[int]], list[_Group]]] = {}

        def consider(gs: list[_Group]) -> None:
            key = frozenset(g.gid for g in gs)
            if key not in self._cache:
                far = False
                if len(gs) == 2:
                    a, b = gs[0].shape, gs[1].shape
                    assert a is not None and b is not None  # polygon groups only: circles are never merged
                    far = a.distance(b) > self.cfg.max_gap_m
                self._cache[key] = None if far else self._candidate(gs)
            cand = self._cache[key]
            if cand is not None:
                avail[key] = (cand, gs)

        polys = [g for g in self.groups if g.shape is not None]
        for i, g in enumerate(polys):
            consider([g])
            for h in polys[i + 1:]:
                consider([g, h])
        while not self.fits() and avail:
            key = min(avail, key=lambda k: avail[k][0][0])
            (_score, group, absorbed), gs = avail[key]
            live = {g.gid for g in self.groups}
            if not set(absorbed) <= live:  # cached in another attempt, where other groups existed
                del avail[key]
                cand = self._cache[key] = self._candidate(gs)
                if cand is not None:
                    avail[key] = (cand, gs)
                continue
            gone = list(gs) + [g for g in self.groups if g.gid in set(absorbed)]
            gone_ids = {g.gid for g in gone}
            self._replace(gone, _Group(group.zone, group.members, group.shape, outward=True))
            new = self.groups[-1]
            avail = {k: v for k, v in avail.items() if not (k & gone_ids)}
            consider([new])
            for h in self.groups[:-1]:
                if h.shape is not None:
                    consider([new, h])

    # -------------------------------------------------------------------- step 3: leave out
    def without(self, gids: set[int]) -> "_Fitter":
        """A copy holding every group but ``gids``. It shares the candidate cache: a cached
        candidate is still sound there (it contains its own groups), it may only miss groups it
        could also have absorbed; one whose absorbed groups are gone is recomputed."""
        other = copy.copy(self)
        other.groups = [g for g in self.groups if g.gid not in gids]
        return other


def fit_fences(fences: FenceSet, capacity: FenceCapacity, route_ne: np.ndarray,
               config: FitConfig | None = None) -> FitResult:
    """Fit ``fences`` into ``capacity`` (fence items, and bytes of fence storage when it counts
    them) around the planned route ``route_ne`` (K, 2), local metres. Never shrinks a zone; see
    the module docstring for the steps. Raises :class:`FenceFitError` when the inclusion zones
    alone do not fit."""
    cfg = config or FitConfig()
    if not isinstance(capacity, FenceCapacity):
        raise ConfigError(f"fit_fences: capacity must be a FenceCapacity, got {capacity!r}")
    incl = [z for z in fences.zones if z.role == "inclusion"]
    if not capacity.fits_zones(incl):
        raise FenceFitError(f"the inclusion zones alone need {capacity.describe(item_count(incl), storage_bytes(incl))}")
    base = _Fitter(fences, capacity, route_ne, cfg)
    before = item_count(fences.zones)
    base.merge_touching()
    # leave out the farthest groups one by one, re-merging the rest each time: what stays is
    # always the zones nearest the route
    farthest_first = sorted(base.groups, key=lambda g: (g.dist_m, min(g.members)), reverse=True)

    def attempt(k: int) -> _Fitter:
        f = base.without({g.gid for g in farthest_first[:k]})
        if not f.fits():
            f.merge_outward()
        return f

    # the fewest left out that fits (not bisection: leaving a zone out can leave its neighbours
    # without a merge partner, so fewer zones may need more items)
    lo = 0
    while not attempt(lo).fits():
        lo += 1
    f = attempt(lo)
    dropped = farthest_first[:lo]
    groups = sorted(f.groups, key=lambda g: min(g.members))
    zones = tuple(incl) + tuple(g.zone for g in groups)
    merged = tuple(f.names[m] for g in groups if len(g.members) > 1 for m in sorted(g.members))
    simplified = tuple(f.names[g.members[0]] for g in groups if len(g.members) == 1 and g.outward)
    left: list[tuple[str, float]] = []
    for g in dropped:
        left.extend((f.names[m], float(f.originals[m].to_shapely().distance(f.route))) for m in sorted(g.members))
    report = FitReport(capacity=capacity, items_before=before, items_after=item_count(zones),
                       bytes_before=storage_bytes(fences.zones), bytes_after=storage_bytes(zones),
                       total_zones=len(fences.zones), merged=merged, simplified=simplified,
                       left_out=tuple(n for n, _ in left), left_out_distance_m=tuple(d for _, d in left))
    left_zones = tuple(f.originals[m] for g in dropped for m in sorted(g.members))
    return FitResult(fences=replace(fences, zones=zones), planner_fences=replace(fences, zones=zones + left_zones),
                     report=report)
