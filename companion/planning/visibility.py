"""Visibility graphs over inflated obstacles: nodes, a fast exact segment test, Dijkstra.

The `guided` profile's cost-to-go and the benchmark suite's optimal lengths both rest on this.
Nodes are the vertices of a polygon circumscribing each inflated obstacle, pushed out by a
small ``eps`` so they are strictly free: every convex vertex of a polygon (a rectangle's four
corners) gets two nodes on the circumscribed arc of its rounded (margin) corner — for a
rectangle that is the octagon circumscribing the rounded rectangle — and a circle a
circumscribed 16-gon. An edge between two nodes exists when its straight segment is clear of
every inflated zone (exactly: :func:`segments_clear`), so every graph path is a flyable path;
its length exceeds the true shortest path round the rounded corners by at most a few
centimetres per corner (octagon versus arc).

Shapes: points (N, 2) ``[north_m, east_m]``; rectangles (R, 4) ``[xmin, ymin, xmax, ymax]``.

Scale (issue 14): :class:`GoalGraph` tests every node pair at once — time ~K³ and memory ~K² in
the zone count K, out of memory from ~1 000 rectangles. Over many zones the same graph is
searched lazily instead (planning/visibility_index.py: spatial indexes, A*); the offline plan
with every fence known and the cost-to-go over more than 100 known zones use that.

World changes (issue 11): both structures are immutable, built for one obstacle set. The
planner rebuilds per world version only what a delta touches: the whole-world
:class:`SegmentTester` (array work, O(zones)) and — only when the KNOWN obstacles changed — the
:class:`GoalGraph` (a full rebuild: see planning/costtogo.py); per-region testers are built per
step as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.geo.obstacles import ObstacleSet

EPS_M = 0.01  # how far graph nodes sit outside the inflated shapes, metres
_ALL_PAIRS = 3000  # point–node pairs up to which GoalGraph.cost tests all pairs at once
_TAN8 = math.tan(math.pi / 8)


def rect_mask(obs: ObstacleSet, keep_rects: np.ndarray) -> np.ndarray:
    """(O,) bool for :meth:`ObstacleSet.subset`: the rectangles chosen by ``keep_rects`` (R,),
    every polygon and circle."""
    return np.concatenate([keep_rects, np.ones(obs.count - len(obs.rects), dtype=bool)])


# ---- the fast exact segment test -------------------------------------------------------------
def rect_pair_hits(a: np.ndarray, b: np.ndarray, r: np.ndarray, m: float) -> np.ndarray:
    """(K,) bool: segment a_k–b_k (each (K, 2)) comes nearer than ``m`` to rectangle r_k (K, 4)
    (crosses its interior when m = 0). Conservative only on measure-zero boundary cases.

    Liang–Barsky clip against the rectangle grown by m; a clipped piece that is not wholly in
    one corner square of the grown box is within m; one that is, is within m iff the corner is
    nearer than m to the segment (a disc of radius m round the corner lies inside the box)."""
    ax, ay = a[:, 0], a[:, 1]
    dx, dy = b[:, 0] - ax, b[:, 1] - ay
    dxs = np.where(dx == 0.0, 1e-300, dx)
    dys = np.where(dy == 0.0, 1e-300, dy)
    x0, y0, x1, y1 = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t1 = (x0 - m - ax) / dxs
        t2 = (x1 + m - ax) / dxs
        u1 = (y0 - m - ay) / dys
        u2 = (y1 + m - ay) / dys
    lo = np.maximum(np.maximum(np.minimum(t1, t2), np.minimum(u1, u2)), 0.0)
    hi = np.minimum(np.minimum(np.maximum(t1, t2), np.maximum(u1, u2)), 1.0)
    hit = lo < hi
    if m <= 0.0 or not hit.any():
        return hit
    k = np.flatnonzero(hit)
    lo, hi = lo[k], hi[k]
    axk, ayk, dxk, dyk = ax[k], ay[k], dx[k], dy[k]
    c0x, c1x = axk + lo * dxk, axk + hi * dxk
    c0y, c1y = ayk + lo * dyk, ayk + hi * dyk
    x0k, y0k, x1k, y1k = x0[k], y0[k], x1[k], y1[k]
    left = (c0x < x0k) & (c1x < x0k)
    right = (c0x > x1k) & (c1x > x1k)
    down = (c0y < y0k) & (c1y < y0k)
    up = (c0y > y1k) & (c1y > y1k)
    corner = (left | right) & (down | up)
    cx = np.where(left, x0k, x1k)
    cy = np.where(down, y0k, y1k)
    den = dxk * dxk + dyk * dyk
    t = np.clip(((cx - axk) * dxk + (cy - ayk) * dyk) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    ex, ey = axk + t * dxk - cx, ayk + t * dyk - cy
    near_corner = ex * ex + ey * ey < m * m
    hit[k] = ~corner | near_corner
    return hit


@dataclass(frozen=True, eq=False)
class SegmentTester:
    """Exact "is this straight segment clear of every inflated zone?" for batches, fast on
    rectangles (bounding-box prefilter, then :func:`rect_pair_hits` on the candidate pairs);
    polygons, circles and inclusion zones go through :meth:`ObstacleSet.segments_clear`."""

    obstacles: ObstacleSet
    _grown: np.ndarray = field(init=False, repr=False)  # the rectangles grown by the margin (R, 4)
    _others: ObstacleSet | None = field(init=False, repr=False)  # polygons, circles, inclusion zones

    def __post_init__(self) -> None:
        o = self.obstacles
        m = o.margin_m
        object.__setattr__(self, "_grown", o.rects + np.array([-m, -m, m, m]))
        others = o.subset(rect_mask(o, np.zeros(len(o.rects), dtype=bool)))
        has_others = others.count > 0 or others.has_inclusion
        object.__setattr__(self, "_others", others if has_others else None)

    def clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) bool for segments a_i–b_i; ``a`` or ``b`` may be (2,) (broadcast)."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if a.ndim == 1 and b.ndim == 2:
            a2, b2 = np.broadcast_to(a, b.shape), b
        elif b.ndim == 1 and a.ndim == 2:
            a2, b2 = a, np.broadcast_to(b, a.shape)
        else:
            a2, b2 = np.broadcast_arrays(a.reshape(-1, 2), b.reshape(-1, 2))
        n = len(a2)
        ok = np.ones(n, dtype=bool)
        if n == 0:
            return ok
        g = self._grown
        if len(g):
            ax, bx = a2[:, 0:1], b2[:, 0:1]
            ay, by = a2[:, 1:2], b2[:, 1:2]
            cand = (np.minimum(ax, bx) < g[:, 2]) & (np.maximum(ax, bx) > g[:, 0])
            cand &= (np.minimum(ay, by) < g[:, 3]) & (np.maximum(ay, by) > g[:, 1])
            si, ri = np.nonzero(cand)
            if len(si):
                hit = rect_pair_hits(a2[si], b2[si], self.obstacles.rects[ri], self.obstacles.margin_m)
                ok[si[hit]] = False
        if self._others is not None:
            idx = np.flatnonzero(ok)
            if len(idx):
                ok[idx] = self._others.segments_clear(a2[idx], b2[idx])
        return ok


# ---- nodes -----------------------------------------------------------------------------------
def _arc_nodes(v: np.ndarray, n1: np.ndarray, n2: np.ndarray, d: float) -> np.ndarray:
    """Two nodes circumscribing the arc of radius d round vertex v from normal n1 to n2 (each (2,))."""
    a1 = math.atan2(n1[1], n1[0])
    turn = math.atan2(n1[0] * n2[1] - n1[1] * n2[0], float(n1 @ n2))  # in (0, π) for a convex vertex
    rad = d / math.cos(turn / 4.0)
    angles = (a1 + turn / 4.0, a1 + 3.0 * turn / 4.0)
    return np.array([[v[0] + rad * math.cos(t), v[1] + rad * math.sin(t)] for t in angles])


def ring_nodes(ring: np.ndarray, d: float) -> np.ndarray:
    """Nodes (K, 2) round a simple polygon ``ring`` (V, 2) inflated by ``d``: two per convex vertex."""
    ring = np.asarray(ring, dtype=float)
    area2 = float(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]))
    if area2 < 0:
        ring = ring[::-1]
    out = []
    nv = len(ring)
    for i in range(nv):
        p, v, q = ring[i - 1], ring[i], ring[(i + 1) % nv]
        e1, e2 = v - p, q - v
        l1, l2 = math.hypot(*e1), math.hypot(*e2)
        if l1 == 0 or l2 == 0:
            continue
        if e1[0] * e2[1] - e1[1] * e2[0] <= 0:  # reflex (or straight): shortest paths never bend here
            continue
        n1 = np.array([e1[1], -e1[0]]) / l1  # outward normal of a CCW ring's edge
        n2 = np.array([e2[1], -e2[0]]) / l2
        out.append(_arc_nodes(v, n1, n2, d))
    return np.vstack(out) if out else np.zeros((0, 2))


def obstacle_nodes(obs: ObstacleSet, eps_m: float = EPS_M) -> np.ndarray:
    """All graph nodes (K, 2) of the inflated exclusion zones (margin + eps), before pruning."""
    return _nodes_with_neighbours(obs, eps_m)[0]


def _nodes_with_neighbours(obs: ObstacleSet, eps_m: float = EPS_M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes (K, 2) and, for rectangle nodes, their two neighbours on the rectangle's octagon
    (K, 2) each (NaN for other nodes): a shortest path bends at a node only along a line that
    leaves both neighbours on one side (the bitangent rule), which prunes most node pairs."""
    d = obs.margin_m + eps_m
    parts, prevs, nexts = [], [], []
    r = obs.rects
    if len(r):
        # per corner (cx, cy) with outward signs (sx, sy): (cx + sx·d, cy + sy·d·tan π/8) and swapped,
        # listed counter-clockwise round the octagon
        sx = np.array([-1.0, 1.0, 1.0, -1.0])
        sy = np.array([-1.0, -1.0, 1.0, 1.0])
        cx = np.where(sx < 0, r[:, None, 0], r[:, None, 2])
        cy = np.where(sy < 0, r[:, None, 1], r[:, None, 3])
        n1 = np.stack([cx + sx * d, cy + sy * d * _TAN8], -1)
        n2 = np.stack([cx + sx * d * _TAN8, cy + sy * d], -1)
        octo = np.stack([n1[:, 0], n2[:, 0], n2[:, 1], n1[:, 1], n1[:, 2], n2[:, 2], n2[:, 3], n1[:, 3]], axis=1)  # (R, 8, 2)
        parts.append(octo.reshape(-1, 2))
        prevs.append(np.roll(octo, 1, axis=1).reshape(-1, 2))
        nexts.append(np.roll(octo, -1, axis=1).reshape(-1, 2))
    other = []
    for ring in obs.polys.rings:
        other.append(ring_nodes(ring, d))
    k = 16
    for c in obs.circles:
        rad = (c[2] + d) / math.cos(math.pi / k)
        t = np.arange(k) * (2 * math.pi / k)
        other.append(np.column_stack([c[0] + rad * np.cos(t), c[1] + rad * np.sin(t)]))
    for ring in obs.incl_polys.rings:  # reflex corners of the operating area, offset inwards
        other.append(ring_nodes(np.asarray(ring)[::-1], d))
    if other:
        o = np.vstack(other)
        parts.append(o)
        prevs.append(np.full_like(o, np.nan))
        nexts.append(np.full_like(o, np.nan))
    if not parts:
        z = np.zeros((0, 2))
        return z, z, z
    return np.vstack(parts), np.vstack(prevs), np.vstack(nexts)


def free_nodes(obs: ObstacleSet, bounds=None, eps_m: float = EPS_M) -> np.ndarray:
    """:func:`obstacle_nodes` that are free (outside every inflated zone, inside the area and
    the bounds)."""
    return _free_nodes(obs, bounds, eps_m)[0]


def _free_nodes(obs: ObstacleSet, bounds=None, eps_m: float = EPS_M):
    nodes, prev, nxt = _nodes_with_neighbours(obs, eps_m)
    if not len(nodes):
        return nodes, prev, nxt
    keep = obs.point_violations(nodes) == 0
    if bounds is not None:
        b = np.asarray(bounds, dtype=float)
        keep &= (nodes[:, 0] >= b[0]) & (nodes[:, 0] <= b[2]) & (nodes[:, 1] >= b[1]) & (nodes[:, 1] <= b[3])
    return nodes[keep], prev[keep], nxt[keep]


def _tangent(u: np.ndarray, v: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(M,) bool: the line u→v leaves u's neighbours p and q on one side (or has none)."""
    w = v - u
    s1 = w[:, 0] * (p[:, 1] - u[:, 1]) - w[:, 1] * (p[:, 0] - u[:, 0])
    s2 = w[:, 0] * (q[:, 1] - u[:, 1]) - w[:, 1] * (q[:, 0] - u[:, 0])
    return ~(s1 * s2 < -1e-12)  # NaN neighbours compare False: no pruning


# ---- the graph -------------------------------------------------------------------------------
def dijkstra_dense(w: np.ndarray, source: int) -> np.ndarray:
    """Shortest distances (V,) from ``source`` over a dense symmetric weight matrix (V, V)
    with ``inf`` for no edge (numpy, O(V²))."""
    v = len(w)
    dist = np.full(v, np.inf)
    dist[source] = 0.0
    done = np.zeros(v, dtype=bool)
    for _ in range(v):
        cand = np.where(done, np.inf, dist)
        u = int(np.argmin(cand))
        if not np.isfinite(cand[u]):
            break
        done[u] = True
        np.minimum(dist, dist[u] + w[u], out=dist)
    return dist


def visibility_edges(nodes: np.ndarray, tester: SegmentTester, prev: np.ndarray | None = None,
                     nxt: np.ndarray | None = None) -> np.ndarray:
    """Dense (V, V) edge lengths between mutually visible nodes (``inf`` elsewhere); with the
    nodes' octagon neighbours ``prev``/``nxt`` (V, 2, NaN for none) only bitangent pairs."""
    v = len(nodes)
    w = np.full((v, v), np.inf)
    np.fill_diagonal(w, 0.0)
    if v < 2:
        return w
    i, j = np.triu_indices(v, 1)
    if prev is not None and nxt is not None:
        keep = _tangent(nodes[i], nodes[j], prev[i], nxt[i]) & _tangent(nodes[j], nodes[i], prev[j], nxt[j])
        i, j = i[keep], j[keep]
    ok = tester.clear(nodes[i], nodes[j])
    i, j = i[ok], j[ok]
    d = np.hypot(*(nodes[i] - nodes[j]).T)
    w[i, j] = d
    w[j, i] = d
    return w


@dataclass(frozen=True, eq=False)
class GoalGraph:
    """Cost-to-go to ``goal`` (2,) over ``obstacles``: node positions (V, 2) with node 0 the
    goal, and ``dist`` (V,) their shortest collision-free distance to the goal."""

    goal: np.ndarray
    nodes: np.ndarray
    dist: np.ndarray
    tester: SegmentTester

    @classmethod
    def build(cls, obstacles: ObstacleSet, goal, bounds=None, eps_m: float = EPS_M) -> "GoalGraph":
        goal = np.asarray(goal, dtype=float).reshape(2)
        tester = SegmentTester(obstacles)
        fn, fp, fq = _free_nodes(obstacles, bounds, eps_m)
        nan = np.full((1, 2), np.nan)
        nodes = np.vstack([goal[None], fn])
        w = visibility_edges(nodes, tester, np.vstack([nan, fp]), np.vstack([nan, fq]))
        dist = dijkstra_dense(w, 0)
        keep = np.isfinite(dist)
        return cls(goal, nodes[keep], dist[keep], tester)

    def local_tester(self, lo: np.ndarray, hi: np.ndarray) -> SegmentTester:
        """A tester over only the obstacles whose grown box meets the box [lo, hi] (each (2,)):
        exact for segments that stay inside it."""
        o = self.tester.obstacles
        g = self.tester._grown
        keep = (g[:, 0] < hi[0]) & (g[:, 2] > lo[0]) & (g[:, 1] < hi[1]) & (g[:, 3] > lo[1])
        if keep.all():
            return self.tester
        return SegmentTester(o.subset(rect_mask(o, keep)))

    def cost(self, x: np.ndarray, nodes_subset: np.ndarray | None = None, max_rounds: int = 6,
             tester: SegmentTester | None = None) -> np.ndarray:
        """(N,) shortest collision-free distance from each point (N, 2) to the goal:
        min over nodes visible from x of |x − node| + dist(node); ``inf`` when none is visible.

        Exact: nodes are tried per point in the order of that lower bound, so the first visible
        one is the minimum; after ``max_rounds`` rounds the rest are tested all at once.
        ``tester`` may be a :meth:`local_tester` covering x and the subset's nodes."""
        x = np.asarray(x, dtype=float).reshape(-1, 2)
        tester = self.tester if tester is None else tester
        idx = np.arange(len(self.nodes)) if nodes_subset is None else nodes_subset
        nodes, dist = self.nodes[idx], self.dist[idx]
        n = len(x)
        out = np.full(n, np.inf)
        if n == 0 or len(nodes) == 0:
            return out
        lb = np.hypot(x[:, None, 0] - nodes[None, :, 0], x[:, None, 1] - nodes[None, :, 1]) + dist[None]
        if n * len(nodes) <= _ALL_PAIRS:  # small: every pair in one batch beats a few rounds
            pi, nj = np.divmod(np.arange(n * len(nodes)), len(nodes))
            ok = tester.clear(x[pi], nodes[nj]).reshape(n, len(nodes))
            return np.min(np.where(ok, lb, np.inf), axis=1)
        pending = np.arange(n)
        for _ in range(max_rounds):
            if not len(pending):
                return out
            j = np.argmin(lb[pending], axis=1)
            best = lb[pending, j]
            live = np.isfinite(best)
            pending, j, best = pending[live], j[live], best[live]
            if not len(pending):
                return out
            ok = tester.clear(x[pending], nodes[j])
            out[pending[ok]] = best[ok]
            lb[pending[~ok], j[~ok]] = np.inf
            pending = pending[~ok]
        if len(pending):
            pi, nj = np.nonzero(np.isfinite(lb[pending]))
            if len(pi):
                ok = tester.clear(x[pending[pi]], nodes[nj])
                vals = np.where(ok, lb[pending[pi], nj], np.inf)
                res = np.full(len(pending), np.inf)
                np.minimum.at(res, pi, vals)
                out[pending] = res
        return out

    def relevant(self, centre: np.ndarray, radius_m: float) -> np.ndarray:
        """Indices of the nodes that can be the first node of a shortest path from some point
        within ``radius_m`` of ``centre`` (2,): |centre − n| + dist(n) ≤ h(centre) + 2·radius."""
        h0 = float(self.cost(centre[None], max_rounds=2)[0])
        lb = np.hypot(*(self.nodes - centre).T) + self.dist
        if not math.isfinite(h0):
            return np.arange(len(self.nodes))
        return np.flatnonzero(lb <= h0 + 2.0 * radius_m + 1e-9)

    def path_to_goal(self, start) -> np.ndarray:
        """The shortest path (K, 2) from ``start`` (2,) to the goal through the graph."""
        start = np.asarray(start, dtype=float).reshape(2)
        pts = np.vstack([start[None], self.nodes])
        ok = self.tester.clear(start, self.nodes)
        path = [start]
        cur_val = np.where(ok, np.hypot(*(self.nodes - start).T) + self.dist, np.inf)
        if not np.isfinite(cur_val).any():
            return np.asarray(path)
        k = int(np.argmin(cur_val))
        while True:
            path.append(self.nodes[k])
            if k == 0:
                break
            others = np.arange(len(self.nodes)) != k
            seg = np.hypot(*(self.nodes - self.nodes[k]).T)
            tight = np.flatnonzero(others & (np.abs(seg + self.dist - self.dist[k]) < 1e-6))
            tight = tight[np.argsort(self.dist[tight])]
            nxt = None
            for t in tight:
                if self.tester.clear(self.nodes[k], self.nodes[t][None])[0]:
                    nxt = int(t)
                    break
            if nxt is None:
                break
            k = nxt
        del pts
        return np.asarray(path)


def shortest_length(obstacles: ObstacleSet, start, goal, bounds=None) -> float:
    """Length of the shortest collision-free path from ``start`` to ``goal`` over the
    visibility graph (``inf`` if there is none)."""
    g = GoalGraph.build(obstacles, goal, bounds)
    return float(g.cost(np.asarray(start, dtype=float)[None])[0])
