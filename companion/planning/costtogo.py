"""The `guided` profile's goal term: the cost-to-go to the goal over the obstacles known so far.

h(x) = shortest collision-free distance from x to the goal on the visibility graph of the
known inflated obstacles (:class:`~companion.planning.visibility.GoalGraph`), unknown space
assumed free. With nothing known it is exactly the paper's f1 = |x − x_G| (eq. 1). The graph is
rebuilt only when a new obstacle becomes known.

Per step, h is tabulated once on a lattice over the sensing region (spacing region/20) from
the nodes that can matter there, and candidates read it by bilinear interpolation; a
candidate whose lattice cell touches an obstacle (a lattice corner with no visible node) is
evaluated exactly instead. h is 1-Lipschitz, so the interpolation error stays far below a
step's length.

World changes (issue 11): the planner calls :meth:`CostToGo.update` only when the KNOWN set
changed (a delta touching obstacles not yet sensed rebuilds nothing). The graph is then rebuilt
whole — nodes, visibility edges and Dijkstra: any added zone can lengthen every route and the
dense Dijkstra is global, so there is no cheaper exact update — and the lattice cache of the
old graph is dropped.

Scale (issue 14): the graph is built lazily, on the first query that needs it. Over more than
:data:`DENSE_MAX_ZONES` known zones the dense graph (time ~K³, memory ~K²) is never built:
h comes from the sparse :class:`~companion.planning.visibility_index.VisibilityIndex` instead —
the route from the vehicle's position to the goal (A*), cached by node with each node's
remaining length, and h(x) = min over the cached nodes visible from x of |x − n| + D(n), the
same formula over the nodes of the routes found so far (a route is searched again from a
position that sees none of them). :meth:`CostToGo.route` gives the whole route (the offline
plan with every fence known).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from companion.geo.obstacles import ESCAPE_TOL_M, ObstacleSet
from companion.planning.goal_term import Bounds, f1_goal_distance
from companion.planning.visibility import GoalGraph, SegmentTester
from companion.planning.visibility_index import RouteCache, VisibilityIndex

_CELLS = 10  # lattice cells per region side
#: Above this many known zones h comes from the sparse route cache, not the dense graph (whose
#: build takes 0.2 s and 45 MB at 100 rectangles, 0.8 s and 350 MB at 200: docs/benchmarks.md).
DENSE_MAX_ZONES = 100
#: The most lattice values cached over the operating area (8 bytes each: 32 MB); a larger area at
#: this lattice step is planned without reuse (a 1e12 m scenario asked for an array too big to exist)
CACHE_MAX_CELLS = 4_000_000
#: The goal term of a point from which no known route reaches the goal is this + f1,
#: metres. It must stay finite (cABC's fitness 1/(1+Φ) and Deb's rules need real numbers) and
#: exceed any real route on a map (a 1000 km route is 1e6 m), so a reachable candidate always
#: wins, and among unreachable ones the nearer to the goal still does (the f1 part).
UNREACHED_PENALTY_M = 1e6
UNREACHED = UNREACHED_PENALTY_M  # the name the planner and older code use


class CostToGo:
    """h over a changing set of known obstacles; ``update`` when the set grows, ``prepare``
    once per step for the region ``box``, then call on candidates (N, 2) -> (N,). A goal term
    (planning/goal_term.py) of the `guided` profile."""

    is_f1 = False
    reports_route = True

    def __init__(self, goal, bounds=None) -> None:
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.bounds = bounds
        self.builds = 0
        self._known: ObstacleSet | None = None
        self._graph: GoalGraph | None = None
        self._index: VisibilityIndex | None = None
        self._routes = RouteCache()
        self._grid: tuple | None = None
        self._local: tuple[GoalGraph | None] | None = None  # sparse mode: the prepared region's graph
        self._cache: dict = {}

    @classmethod
    def for_leg(cls, goal: np.ndarray, region_m: float, bounds: Bounds | None = None) -> "CostToGo":
        return cls(goal, None if bounds is None else tuple(bounds))

    def visit(self, current: np.ndarray) -> None:
        return None  # h depends on the obstacles, not on the places visited

    def update(self, known: ObstacleSet) -> None:
        """The graph is over ``known`` (all obstacles known so far) from now on; built when needed."""
        self._known = known if known.count or known.has_inclusion else None
        self._graph = None
        self._index = None
        self._routes = RouteCache()
        self.builds += 1
        self._grid = None
        self._local = None
        self._cache = {}

    @property
    def trivial(self) -> bool:
        return self._known is None

    @property
    def lattice(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(span (4,), values (nx+1, ny+1)) of the lattice :meth:`__call__` interpolates this
        step, or None when it takes another way (nothing prepared, or no route from the region):
        what the compiled step (planning/compiled_step.py) reads."""
        if self._known is None or self._local is not None or self._grid is None:
            return None
        return self._grid[0], self._grid[3]

    @property
    def sparse(self) -> bool:
        """h comes from the route cache over the sparse index (many known zones)."""
        return self._known is not None and self._known.count > DENSE_MAX_ZONES

    @property
    def graph(self) -> GoalGraph | None:
        """The dense goal graph over the known zones (None: nothing known; built on first use).
        In :attr:`sparse` mode: a graph of the cached route nodes only, with the whole-set tester."""
        if self._known is None:
            return None
        if self.sparse:
            ids, dist = self._routes.arrays()
            idx = self.index
            return GoalGraph(self.goal, np.vstack([self.goal[None], idx.nodes[ids]]),
                             np.concatenate([[0.0], dist]), self._whole_tester())
        if self._graph is None:
            self._graph = GoalGraph.build(self._known, self.goal, self.bounds)
        return self._graph

    def _dense(self) -> GoalGraph:
        """:attr:`graph` where something is known (callers have checked ``_known``)."""
        g = self.graph
        assert g is not None
        return g

    @property
    def index(self) -> VisibilityIndex:
        """The sparse visibility index over the known zones (built on first use)."""
        if self._index is None:
            self._index = VisibilityIndex(self._known if self._known is not None else ObstacleSet(), self.bounds)
        return self._index

    def _whole_tester(self) -> SegmentTester:
        t = self._cache.get("tester")
        if t is None:
            assert self._known is not None
            t = self._cache["tester"] = SegmentTester(self._known)
        return t

    def route(self, start) -> np.ndarray | None:
        """The shortest route (K, 2) from ``start`` (2,) to the goal over the known zones' visibility
        graph (exact up to the index's batch size, within 1 % above: planning/visibility_index.py),
        or None when the graph has none."""
        start = np.asarray(start, dtype=float).reshape(2)
        if self._known is None:
            return np.vstack([start, self.goal])
        length, path = self.index.route(start, self.goal, known=self._routes if self.sparse else None)
        return path if math.isfinite(length) else None

    def _sparse_best(self, p: np.ndarray) -> tuple[float, int]:
        """(h, position in the cache's arrays of the first node, -1: straight to the goal or
        none) at one point (2,) from the cached route nodes: nodes tried in the order of
        |p − n| + D(n), eight at a time, so the first one seen gives the minimum — after the 16
        nearest, whose best seen is taken (along a route that is the next node)."""
        idx = self.index
        if bool(idx.clear(p, self.goal[None])[0]):
            return float(np.hypot(*(p - self.goal))), -1
        ids, dist = self._routes.arrays()
        if not len(ids):
            return math.inf, -1
        nodes = idx.nodes[ids]
        near = np.hypot(*(nodes - p).T)
        lb = near + dist
        # the nearest nodes first (short segments: cheap; along a route the next node is one of
        # them), the best of those seen; only if none is seen, the rest by their lower bound
        first = np.argsort(near, kind="stable")[:16]
        ok = idx.clear(p, nodes[first])
        if ok.any():
            j = int(first[ok][int(np.argmin(lb[first[ok]]))])
            return float(lb[j]), j
        order = np.argsort(lb, kind="stable")
        for k in range(0, len(order), 8):
            chunk = order[k:k + 8]
            ok = idx.clear(p, nodes[chunk])
            if ok.any():
                j = int(chunk[int(np.argmax(ok))])
                return float(lb[j]), j
        return math.inf, -1

    def _sparse_cost(self, x: np.ndarray, search: bool) -> np.ndarray:
        """h at points (N, 2) from the cached route nodes (``search``: a free point that sees
        none of them gets a route of its own first, which the cache then holds)."""
        idx = self.index
        out = np.full(len(x), np.inf)
        for i, p in enumerate(x):
            out[i] = self._sparse_best(p)[0]
            if not math.isfinite(out[i]) and search and bool(idx.free(p[None])[0]):
                length, _ = idx.route(p, self.goal, known=self._routes)
                out[i] = length
        return out

    def exact(self, x: np.ndarray) -> np.ndarray:
        """Exact h at points (N, 2) (``inf`` where no known route exists). A point inside the
        margin sees no node by the plain segment test; its first leg is judged by the escape
        rule instead (never nearer the raw zones than the point: the graph's segment test at
        the point's own clearance), so a vehicle pushed into the margin keeps its cost-to-go."""
        if self._known is None:
            return f1_goal_distance(x, self.goal)
        if self.sparse:
            return self._sparse_cost(np.asarray(x, dtype=float).reshape(-1, 2), search=True)
        graph = self._dense()
        h = graph.cost(x)
        known = graph.tester.obstacles
        bad = np.flatnonzero(~np.isfinite(h))
        if len(bad) and known.margin_m > 0:
            c = known.clearance(x[bad])
            for i, ci in zip(bad, c):
                if ESCAPE_TOL_M < ci < known.margin_m:
                    tester = SegmentTester(replace(known, margin_m=float(ci) - ESCAPE_TOL_M))
                    h[i] = graph.cost(x[i:i + 1], tester=tester)[0]
        return h

    def prepare(self, box: np.ndarray, local: ObstacleSet | None = None, region_m: float | None = None) -> None:
        """Tabulate h on the lattice over ``box`` (xmin, ymin, xmax, ymax); ``local`` (the
        obstacles visible in the box) marks lattice points inside obstacles. With map bounds
        the lattice is aligned to them (spacing region/10) and its values are kept until the
        graph changes, so overlapping regions reuse them."""
        self._grid = None
        self._local = None
        if self._known is None:
            return
        box = np.asarray(box, dtype=float)
        side = float(region_m) if region_m else float(max(box[2] - box[0], box[3] - box[1]))
        step = side / _CELLS
        if self.bounds is not None:
            b = np.asarray(self.bounds, dtype=float)
            i0 = int(math.floor((box[0] - b[0]) / step + 1e-9))
            i1 = int(math.ceil((box[2] - b[0]) / step - 1e-9))
            j0 = int(math.floor((box[1] - b[1]) / step + 1e-9))
            j1 = int(math.ceil((box[3] - b[1]) / step - 1e-9))
            gx = b[0] + step * np.arange(i0, max(i1, i0 + 1) + 1)
            gy = b[1] + step * np.arange(j0, max(j1, j0 + 1) + 1)
        else:
            gx = np.linspace(box[0], box[2], _CELLS + 1)
            gy = np.linspace(box[1], box[3], _CELLS + 1)
        span = np.array([gx[0], gy[0], gx[-1], gy[-1]])
        centre = 0.5 * (span[:2] + span[2:])
        radius = 0.5 * float(math.hypot(span[2] - span[0], span[3] - span[1]))
        if self.sparse:  # the route cache's nodes near here, a tester over the zones near them
            graph = self._sparse_graph(box, span, region_m)
            if graph is None:
                self._local = (None,)
                return
            subset = np.arange(len(graph.nodes))
            tester = graph.tester
        else:
            graph = self._dense()
            subset = graph.relevant(centre, radius)
            used = graph.nodes[subset]
            lo = np.minimum(span[:2], used.min(axis=0)) if len(used) else span[:2]
            hi = np.maximum(span[2:], used.max(axis=0)) if len(used) else span[2:]
            tester = graph.local_tester(lo, hi)
        pts = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
        if self.bounds is not None and not self.sparse:  # sparse: the nodes change per step, no reuse
            cache = self._cache.get(step)
            if cache is None:
                b = np.asarray(self.bounds, dtype=float)
                rows, cols = math.ceil((b[2] - b[0]) / step) + 2, math.ceil((b[3] - b[1]) / step) + 2
                cache = self._cache[step] = (np.full((rows, cols), np.nan) if rows * cols <= CACHE_MAX_CELLS
                                             else np.empty((0, 0)))
            ii = np.arange(len(gx)) + i0
            jj = np.arange(len(gy)) + j0
            if ii[0] < 0 or jj[0] < 0 or ii[-1] >= cache.shape[0] or jj[-1] >= cache.shape[1]:
                cache = None  # a box beyond the bounds, or an area too large to cache: no reuse
                known = np.full(len(pts), np.nan)
            else:
                known = cache[np.ix_(ii, jj)].ravel()
        else:
            cache = None
            known = np.full(len(pts), np.nan)
        todo = np.isnan(known)
        vals = known.copy()
        if todo.any():
            free = np.ones(int(todo.sum()), dtype=bool) if local is None else local.point_violations(pts[todo]) == 0
            v = np.full(int(todo.sum()), np.inf)
            if free.any():
                v[free] = graph.cost(pts[todo][free], subset, tester=tester)
            vals[todo] = v
            if cache is not None:
                sub = cache[np.ix_(ii, jj)].ravel()
                sub[todo] = v
                cache[np.ix_(ii, jj)] = sub.reshape(len(ii), len(jj))
        vals = _extend(vals.reshape(len(gx), len(gy)), float(gx[1] - gx[0]), float(gy[1] - gy[0]))
        self._grid = (span, gx, gy, vals, subset, tester, graph)

    def _sparse_graph(self, box: np.ndarray, span: np.ndarray, region_m: float | None) -> GoalGraph | None:
        """The region's graph from the route cache: a route from the region's centre when no
        cached node is seen from there, then the cached nodes that can matter in the box and a
        tester over only the zones near them and the lattice ``span`` (exact for the segments from
        the lattice and the candidates, which stay inside it). None: no route from here."""
        centre = 0.5 * (box[:2] + box[2:])
        side = float(region_m) if region_m else float(max(box[2] - box[0], box[3] - box[1]))
        if self.bounds is not None:  # the box is clipped to the bounds: its centre may be off the agent
            half = 0.5 * side
            b = np.asarray(self.bounds, dtype=float)
            centre = np.where(box[:2] <= b[:2] + 1e-9, box[2:] - half, centre)
            centre = np.where(box[2:] >= b[2:] - 1e-9, box[:2] + half, centre)
            centre = np.clip(centre, box[:2], box[2:])
        h0, first = self._sparse_best(centre)
        if not math.isfinite(h0):  # no cached node seen from here: a route of its own
            h0 = float(self._sparse_cost(centre[None], search=True)[0])
            h0, first = self._sparse_best(centre) if math.isfinite(h0) else (h0, -1)
        ids, dist = self._routes.arrays()
        if not math.isfinite(h0):
            return None
        idx = self.index
        nodes = idx.nodes[ids]
        lo, hi = np.minimum(box[:2], span[:2]), np.maximum(box[2:], span[2:])
        radius = 0.5 * math.hypot(hi[0] - lo[0], hi[1] - lo[1])
        # the nodes a route from the box can start at: the centre's first node and those near the
        # box (GoalGraph.relevant's rule alone keeps every node of a straight route ahead)
        near = np.hypot(*(nodes - centre).T)
        close = near <= 4.0 * radius
        keep = close & (near + dist <= h0 + 2.0 * radius + 1e-9)
        if first >= 0:
            keep[first] = True
        near_nodes = nodes[keep & close]
        if len(near_nodes):
            lo, hi = np.minimum(lo, near_nodes.min(axis=0)), np.maximum(hi, near_nodes.max(axis=0))
        zones = idx.zones.near(lo, hi)  # exact for segments inside [lo, hi]
        for n in nodes[keep & ~close]:  # and for segments from the box to a far node
            zones |= idx.zones.near_segment(centre, n, radius)
        assert self._known is not None
        return GoalGraph(self.goal, np.vstack([self.goal[None], nodes[keep]]), np.concatenate([[0.0], dist[keep]]),
                         SegmentTester(self._known.subset(zones)))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """h at candidates (N, 2) inside the prepared box; unreachable points get a large finite
        value (so Deb's rules and the fitness stay well defined)."""
        if self._known is None:
            return f1_goal_distance(x, self.goal)
        if self._local is not None:  # sparse, and no route from the region: the large finite value
            return UNREACHED_PENALTY_M + f1_goal_distance(x, self.goal)
        if self.sparse and self._grid is None:
            h = self._sparse_cost(np.asarray(x, dtype=float).reshape(-1, 2), search=False)
            return np.where(np.isfinite(h), h, UNREACHED_PENALTY_M + f1_goal_distance(x, self.goal))
        if self._grid is None:
            h = self._dense().cost(x)
            return np.where(np.isfinite(h), h, UNREACHED_PENALTY_M + f1_goal_distance(x, self.goal))
        box, gx, gy, vals, subset, tester, graph = self._grid
        nx, ny = len(gx) - 1, len(gy) - 1
        fx = np.clip((x[:, 0] - box[0]) * (nx / max(box[2] - box[0], 1e-12)), 0.0, nx)
        fy = np.clip((x[:, 1] - box[1]) * (ny / max(box[3] - box[1], 1e-12)), 0.0, ny)
        i = np.minimum(fx.astype(np.intp), nx - 1)
        j = np.minimum(fy.astype(np.intp), ny - 1)
        tx, ty = fx - i, fy - j
        k = i * (ny + 1) + j
        flat = vals.ravel()
        v00, v10, v01, v11 = flat[k], flat[k + ny + 1], flat[k + 1], flat[k + ny + 2]
        with np.errstate(invalid="ignore"):
            a = v00 + (v10 - v00) * tx
            h = a + (v01 + (v11 - v01) * tx - a) * ty
        bad = ~np.isfinite(h)
        if bad.any():
            h[bad] = graph.cost(x[bad], subset, tester=tester)
            still = ~np.isfinite(h)
            if still.any():
                h[still] = UNREACHED_PENALTY_M + f1_goal_distance(x[still], self.goal)
        return h


def _extend(v: np.ndarray, sx: float, sy: float, sweeps: int = 2) -> np.ndarray:
    """Fill lattice values that are ``inf`` (inside obstacles) from their finite neighbours
    plus the distance (a 1-Lipschitz upper extension), so candidates next to an obstacle
    interpolate a value no lower than the truth."""
    sd = math.hypot(sx, sy)
    for _ in range(sweeps):
        bad = ~np.isfinite(v)
        if not bad.any() or bad.all():
            break
        p = np.pad(v, 1, constant_values=np.inf)
        cand = np.minimum.reduce([
            p[:-2, 1:-1] + sx, p[2:, 1:-1] + sx, p[1:-1, :-2] + sy, p[1:-1, 2:] + sy,
            p[:-2, :-2] + sd, p[2:, 2:] + sd, p[:-2, 2:] + sd, p[2:, :-2] + sd,
        ])
        v = np.where(bad, cand, v)
    return v
