"""A sparse, lazily built visibility graph with spatial indexes: shortest routes over many zones.

The dense :class:`~companion.planning.visibility.GoalGraph` tests every node pair at once (time
~K³, memory ~K² in the zone count K: it runs out of memory from ~1 000 rectangles). This is the
same graph — the same nodes (:func:`~companion.planning.visibility.obstacle_nodes`: two per
convex corner on the circumscribed margin arc, ``eps`` outside), the same exact segment test
(:func:`~companion.planning.visibility.rect_pair_hits` for rectangles, ObstacleSet for the rest),
the same bitangent rule — searched by A* from a start point, where a node's edges are found
only when the search reaches it:

- up to :data:`BATCH_NODES` nodes every edge is found in one vectorised batch and a dense
  Dijkstra stops at the goal (exactly the dense graph's optimum, a few milliseconds);
- above, A* where a node's candidates are its :data:`K_NEAR` nearest nodes (a scipy
  ``cKDTree``, imported only then) and the goal when it is as near;
- bitangent pruning at both ends, then the segment test against only the zones whose grown
  bounding box meets the segment's (a shapely ``STRtree`` over the zones' grown boxes).

Memory is O(zones + expanded nodes × K_NEAR); time per route is the expansions (a few
hundred to a few thousand on a 10 000-rectangle map) times one vectorised expansion. With
more than K_NEAR nodes an edge longer than a node's K_NEAR-th neighbour is not tried: across
a field of zones such an edge is blocked anyway, and the offline plan's shortcut pass straightens
what remains. Routes found are cached by node (their exact remaining length and successor), so
a later query from near a known route stops where it joins it (:meth:`VisibilityIndex.route`).

Shapes: points (N, 2) ``[north_m, east_m]``; a route (K, 2) from start to goal.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import EPS_M, _nodes_with_neighbours, _tangent
from companion.planning.zone_index import ZoneIndex

__all__ = ["BATCH_NODES", "K_NEAR", "LARGE_WEIGHT", "RouteCache", "SparseGoalRoutes", "VisibilityIndex", "ZoneIndex",
           "goal_routes"]

#: nearest nodes tried as the neighbours of an expanded node (all of them up to this many nodes)
K_NEAR = 400
#: up to this many nodes every edge is found at once (one vectorised batch, scipy's Dijkstra):
#: exactly the dense graph, without a Python loop per node
BATCH_NODES = 600
_PAIR_CHUNK = 200_000  # candidate pairs per batch of the segment test (bounds its memory)
#: weighted A* on graphs above BATCH_NODES: a route at most 1 % longer than the graph's optimum
#: (measured 0.3 % on a 10 000-rectangle map) for ~15× fewer expansions than plain A*
LARGE_WEIGHT = 1.01


class VisibilityIndex:
    """Nodes, spatial indexes and the lazily expanded edges over one inflated obstacle set.

    ``bounds`` (xmin, ymin, xmax, ymax) or None keeps nodes inside the map. Counters:
    ``expanded`` nodes whose edges were computed, ``edges_tested`` candidate edges that reached
    the exact segment test, ``edges`` edges found (all far below V² on a large map)."""

    def __init__(self, obstacles: ObstacleSet, bounds=None, eps_m: float = EPS_M, k_near: int = K_NEAR) -> None:
        self.obstacles = obstacles
        self.bounds = None if bounds is None else tuple(float(v) for v in bounds)
        self.k_near = int(k_near)
        self.zones = ZoneIndex(obstacles)
        nodes, prev, nxt = _nodes_with_neighbours(obstacles, eps_m)
        keep = self.free(nodes) if len(nodes) else np.zeros(0, dtype=bool)
        self.nodes, self._prev, self._next = nodes[keep], prev[keep], nxt[keep]
        self._kd = None
        if len(self.nodes) > self.k_near:  # a k-nearest query is needed (scipy imported only then)
            from scipy.spatial import cKDTree

            self._kd = cKDTree(self.nodes)
        self._adj: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._batch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.expanded = 0
        self.edges_tested = 0
        self.edges = 0

    def clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """:meth:`ZoneIndex.clear` (the bounds are not checked: nodes are inside them)."""
        return self.zones.clear(a, b)

    def free(self, p: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 2) outside every inflated zone and inside the area and bounds."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        ok = self.zones.free(p)
        if self.bounds is not None:
            b = self.bounds
            ok &= (p[:, 0] >= b[0]) & (p[:, 0] <= b[2]) & (p[:, 1] >= b[1]) & (p[:, 1] <= b[3])
        return ok

    # ---- the lazy graph ----------------------------------------------------------------------
    def neighbours(self, u: int) -> tuple[np.ndarray, np.ndarray]:
        """Node ``u``'s visible bitangent neighbours (indices (E,), lengths (E,)), computed once."""
        got = self._adj.get(u)
        if got is not None:
            return got
        p = self.nodes[u]
        cand = self._near(p, exclude=u)
        if len(cand):
            pu = np.broadcast_to(p, (len(cand), 2))
            keep = _tangent(pu, self.nodes[cand], np.broadcast_to(self._prev[u], (len(cand), 2)),
                            np.broadcast_to(self._next[u], (len(cand), 2)))
            keep &= _tangent(self.nodes[cand], pu, self._prev[cand], self._next[cand])
            cand = cand[keep]
        if len(cand):
            self.edges_tested += len(cand)
            cand = cand[self.clear(p, self.nodes[cand])]
        d = np.hypot(*(self.nodes[cand] - p).T) if len(cand) else np.zeros(0)
        self._adj[u] = (cand, d)
        self.expanded += 1
        self.edges += len(cand)
        return cand, d

    def _near(self, p: np.ndarray, exclude: int = -1) -> np.ndarray:
        v = len(self.nodes)
        if v == 0:
            return np.zeros(0, dtype=np.intp)
        if v <= self.k_near:
            idx = np.arange(v)
        else:
            assert self._kd is not None  # built when there are more nodes than k_near
            _, idx = self._kd.query(p, k=self.k_near)
            idx = np.asarray(idx, dtype=np.intp)
        return idx[idx != exclude]

    def _reach(self, p: np.ndarray) -> float:
        """How far the candidate neighbours of a point at ``p`` reach: every node's distance
        when all nodes are candidates (inf), else its K_NEAR-th nearest node's."""
        if len(self.nodes) <= self.k_near:
            return math.inf
        assert self._kd is not None
        d, _ = self._kd.query(p, k=[self.k_near])
        return float(d[0])

    def _point_edges(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A free point's visible nodes among its K_NEAR nearest (no bitangent rule at a point)."""
        cand = self._near(p)
        if len(cand):
            self.edges_tested += len(cand)
            cand = cand[self.clear(p, self.nodes[cand])]
        return cand, (np.hypot(*(self.nodes[cand] - p).T) if len(cand) else np.zeros(0))

    def route(self, start, goal, known: "RouteCache | None" = None, weight: float | None = None,
              max_expansions: int | None = None) -> tuple[float, np.ndarray | None]:
        """(length, path (K, 2) start … goal) of the shortest route over the graph, or
        (inf, None). ``known``: cached nodes with their exact remaining length (a route joined
        there ends with the cached tail; the cache learns the new route's nodes). ``weight`` > 1
        is weighted A* (length ≤ weight × the graph optimum, fewer expansions); None: exact up to
        BATCH_NODES nodes, :data:`LARGE_WEIGHT` above."""
        start = np.asarray(start, dtype=float).reshape(2)
        goal = np.asarray(goal, dtype=float).reshape(2)
        if np.array_equal(start, goal):
            return 0.0, np.vstack([start, goal])
        if len(self.nodes) <= BATCH_NODES and known is None:
            return self._route_batch(start, goal)
        v = len(self.nodes)
        if weight is None:
            weight = 1.0 if v <= BATCH_NODES else LARGE_WEIGHT
        S, G = v, v + 1  # start and goal ids
        pos = lambda i: start if i == S else (goal if i == G else self.nodes[i])  # noqa: E731
        hgoal = lambda q: math.hypot(q[0] - goal[0], q[1] - goal[1])  # noqa: E731
        g_best: dict[int, float] = {S: 0.0}
        parent: dict[int, int] = {}
        joined: dict[int, int] = {}  # G reached through this cached node
        heap = [(weight * hgoal(start), 0.0, S)]
        closed: set[int] = set()
        expansions = 0
        while heap:
            f, g, u = heapq.heappop(heap)
            if u in closed or g > g_best.get(u, math.inf):
                continue
            if u == G:
                return g, self._build_path(parent, joined, S, G, start, goal, known, g)
            closed.add(u)
            expansions += 1
            if max_expansions is not None and expansions > max_expansions:
                break
            pu = pos(u)
            if known is not None and u < v and u in known.dist:
                ng = g + known.dist[u]
                if ng < g_best.get(G, math.inf):
                    g_best[G], parent[G], joined[G] = ng, u, u
                    heapq.heappush(heap, (ng, ng, G))
            # the direct segment to the goal, when the goal is as near as the candidate nodes
            dg = hgoal(pu)
            if (g + dg < g_best.get(G, math.inf) and dg <= self._reach(pu)
                    and bool(self.clear(pu, goal[None])[0])):
                g_best[G] = g + dg
                parent[G] = u
                joined.pop(G, None)
                heapq.heappush(heap, (g + dg, g + dg, G))
            nb, d = self._point_edges(pu) if u == S else self.neighbours(u)
            for j, dj in zip(nb.tolist(), d.tolist()):
                if j in closed:
                    continue
                ng = g + dj
                if ng < g_best.get(j, math.inf):
                    g_best[j] = ng
                    parent[j] = u
                    q = self.nodes[j]
                    heapq.heappush(heap, (ng + weight * hgoal(q), ng, j))
        return math.inf, None

    # ---- small graphs: every edge at once ---------------------------------------------------
    def all_edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every bitangent node–node edge (i (E,), j (E,), length (E,), i < j), computed once."""
        if self._batch is None:
            v = len(self.nodes)
            i, j = np.triu_indices(v, 1)
            keep = _tangent(self.nodes[i], self.nodes[j], self._prev[i], self._next[i])
            keep &= _tangent(self.nodes[j], self.nodes[i], self._prev[j], self._next[j])
            i, j = i[keep], j[keep]
            ok = np.zeros(len(i), dtype=bool)
            for k in range(0, len(i), _PAIR_CHUNK):
                ok[k:k + _PAIR_CHUNK] = self._tester().clear(self.nodes[i[k:k + _PAIR_CHUNK]], self.nodes[j[k:k + _PAIR_CHUNK]])
            self.edges_tested += len(i)
            i, j = i[ok], j[ok]
            self._batch = (i, j, np.hypot(*(self.nodes[i] - self.nodes[j]).T))
            self.edges = len(i)
            self.expanded = v
        return self._batch

    def _tester(self):
        t = getattr(self, "_seg_tester", None)
        if t is None:
            from companion.planning.visibility import SegmentTester

            t = self._seg_tester = SegmentTester(self.obstacles)
        return t

    def _route_batch(self, start: np.ndarray, goal: np.ndarray) -> tuple[float, np.ndarray | None]:
        v = len(self.nodes)
        i, j, d = self.all_edges()
        tester = self._tester()
        pts = np.vstack([self.nodes, start[None], goal[None]])
        S, G = v, v + 1
        ends = np.arange(v + 1)  # every node and the start, to the goal
        okg = tester.clear(pts[ends], np.broadcast_to(goal, (v + 1, 2)))
        oks = tester.clear(np.broadcast_to(start, (v, 2)), self.nodes)
        w = np.full((v + 2, v + 2), np.inf)
        w[i, j] = w[j, i] = d
        si = np.flatnonzero(oks)
        w[S, si] = w[si, S] = np.hypot(*(self.nodes[si] - start).T)
        gi = ends[okg]
        w[gi, G] = w[G, gi] = np.hypot(*(pts[gi] - goal).T)
        dist, pred = _dijkstra_to(w, S, G)
        if not np.isfinite(dist):
            return math.inf, None
        chain = [G]
        while chain[-1] != S:
            chain.append(int(pred[chain[-1]]))
        return float(dist), pts[chain[::-1]]

    def _build_path(self, parent, joined, S, G, start, goal, known, total):
        chain = [G]
        while chain[-1] != S:
            chain.append(parent[chain[-1]])
        chain.reverse()  # S, n1, ..., nk, G
        mids = chain[1:-1]
        tail: list[int] = []
        if G in joined and known is not None:
            k = joined[G]
            tail = known.tail(k)[1:]  # the cached route after the joining node (nodes only)
        ids = mids + tail
        pts = [start] + [self.nodes[i] for i in ids] + [goal]
        path = np.vstack(pts)
        if known is not None and ids:
            seg = np.hypot(*np.diff(path, axis=0).T)
            rem = np.cumsum(seg[::-1])[::-1]  # remaining length from each path point
            for n, (i, r) in enumerate(zip(ids, rem[1:len(ids) + 1])):
                nxt = ids[n + 1] if n + 1 < len(ids) else -1
                if r < known.dist.get(i, math.inf):
                    known.dist[i], known.next[i] = float(r), nxt
        return path


def _dijkstra_to(w: np.ndarray, source: int, target: int) -> tuple[float, np.ndarray]:
    """Dijkstra over a dense symmetric weight matrix (V, V) (``inf``: no edge) from ``source``,
    stopped when ``target`` is settled: (its distance, predecessors (V,))."""
    v = len(w)
    dist = np.full(v, np.inf)
    dist[source] = 0.0
    pred = np.full(v, -1, dtype=np.intp)
    done = np.zeros(v, dtype=bool)
    for _ in range(v):
        cand = np.where(done, np.inf, dist)
        u = int(np.argmin(cand))
        if not np.isfinite(cand[u]) or u == target:
            break
        done[u] = True
        alt = dist[u] + w[u]
        better = alt < dist
        dist[better] = alt[better]
        pred[better] = u
    return float(dist[target]), pred


class RouteCache:
    """Nodes on routes found so far: ``dist[i]`` the route length from node i to the goal,
    ``next[i]`` its successor node (-1: the goal)."""

    def __init__(self) -> None:
        self.dist: dict[int, float] = {}
        self.next: dict[int, int] = {}

    def tail(self, i: int) -> list[int]:
        out = [i]
        seen = {i}
        while self.next.get(out[-1], -1) >= 0:
            j = self.next[out[-1]]
            if j in seen:
                break
            out.append(j)
            seen.add(j)
        return out

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(node ids (C,), remaining lengths (C,))."""
        ids = np.fromiter(self.dist.keys(), dtype=np.intp, count=len(self.dist))
        return ids, np.fromiter(self.dist.values(), dtype=float, count=len(self.dist))


#: Up to this many zones :func:`goal_routes` builds the dense GoalGraph (as before issue 14).
DENSE_ROUTES_MAX_ZONES = 100


class SparseGoalRoutes:
    """Routes to one goal over a :class:`VisibilityIndex`, with the dense GoalGraph's
    ``path_to_goal`` interface; routes found are cached (:class:`RouteCache`), so later queries
    from near them stop where they join."""

    def __init__(self, obstacles: ObstacleSet, goal, bounds=None) -> None:
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.index = VisibilityIndex(obstacles, bounds)
        self.cache = RouteCache()

    def path_to_goal(self, start) -> np.ndarray:
        """The route (K, 2) from ``start`` (2,) to the goal; just ``start`` (1, 2) when none."""
        start = np.asarray(start, dtype=float).reshape(2)
        length, path = self.index.route(start, self.goal, known=self.cache)
        return path if path is not None and math.isfinite(length) else start[None].copy()


def goal_routes(obstacles: ObstacleSet, goal, bounds=None):
    """Something with ``path_to_goal(start) -> (K, 2)`` for routes to ``goal`` around the inflated
    ``obstacles``: the dense :class:`~companion.planning.visibility.GoalGraph` up to
    :data:`DENSE_ROUTES_MAX_ZONES` zones (unchanged), :class:`SparseGoalRoutes` above (the dense
    graph's memory grows as zones²: out of memory from ~1 000)."""
    if obstacles.count <= DENSE_ROUTES_MAX_ZONES:
        from companion.planning.visibility import GoalGraph

        return GoalGraph.build(obstacles, goal, bounds)
    return SparseGoalRoutes(obstacles, goal, bounds)
