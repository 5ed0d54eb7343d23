"""The fusion: an occupancy grid of ``cell_m`` cells in the local frame, and the few raw
rectangles the planner is given for its occupied cells.

Each cell holds log-odds clamped to ``[0, max_logodds]``: a hit raises it by ``hit_logodds``
(one hit makes a cell occupied — a fresh reading that shows something is never outvoted by old
free space), a beam passing through lowers it by ``free_logodds``. Beams clear the cells they
cross up to ``clear_stop_m`` short of their hit (or of their range when nothing was seen), and
never a cell the same batch of readings hit, and only where they cross the box of the cell's hit
points (a beam grazing a wall's face passes beside them): that is how what is no longer there
ages out. Cells
never in view are kept, whatever their age; an occupied cell that beams keep crossing without
re-hitting it is dropped after ``forget_s``. Every cell keeps the bounding box of its hit points.

Obstacles: the occupied cells, grown by one cell (``dilate``: a face whose hits fall into two
rows, or a face with a one-cell gap, becomes one band), are cut into row runs (cells contiguous
east-west in one north row), runs with the same columns in consecutive rows are merged into
rectangles, and each rectangle is shrunk to the bounding box of the hit points of its occupied
cells (grown by ``pad_m`` and snapped
outward to a ``pad_m`` grid, so range noise rarely changes a shape). They are RAW shapes: the
world inflates them by the flight's margin like the fences. A rectangle's id names its cells,
so an unchanged rectangle keeps its id and its shape, and the world gets no delta for it.

Why rectangles from a grid and not clustered convex hulls: the hull of a U-shaped cup's three
walls covers the cup's inside — where the vehicle may be, having flown in before it saw the back
wall. It would find itself "inside an obstacle" with no valid step out. A union of rectangles
follows the walls and leaves the inside free.

Wide sectors (ArduPilot's 45° DISTANCE_SENSOR sectors, companion/sensing/sensed_world.py) come
as what they are: a *disc sector* that is free up to the reading (the reading is the minimum over
the sector, so nothing is nearer anywhere in it) and an *arc* at the reading's range on which the
nearest hit lies somewhere. A disc marks the cells wholly inside it (``clear_stop_m`` short of the
reading) as seen free, and drops any occupied cell there: nothing can be in it. An arc's hit
points are placed except in cells seen free — the hit cannot be there — so a gap that was once
seen through is never closed by a later sector's arc; when every point of an arc falls in seen
free cells (the hit clips a cell corner the samples missed) the whole arc is kept: the safe side.

Pure numpy; tests/sensing/test_occupancy.py and tests/sensing/test_sectors.py check it against
shapely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.sensing.config import SensorConfig

#: The grid grows by at least this many cells on a side when a hit falls outside it.
GROW_CELLS = 64


@dataclass(frozen=True)
class CellRect:
    """One fused obstacle: inclusive global cell range ``(i0, j0, i1, j1)`` (i north, j east) and
    its raw rectangle ``(xmin, ymin, xmax, ymax)`` in metres."""

    cells: tuple[int, int, int, int]
    rect: tuple[float, float, float, float]

    @property
    def id(self) -> str:
        return "sensor:{}:{}:{}:{}".format(*self.cells)


class OccupancyGrid:
    """A dense grid that grows around its hits (up to ``cfg.max_cells``); see the module docstring."""

    def __init__(self, cfg: SensorConfig) -> None:
        self.cfg = cfg
        self.cell_m = float(cfg.cell_m)
        self._i0 = self._j0 = 0  # global cell index of array element [0, 0]
        self._alloc(0, 0)
        #: grows by one whenever the occupied cells or their hit boxes change
        self.version = 0
        self.dropped_hits = 0
        self._rects: tuple[CellRect, ...] = ()
        self._rects_version = 0

    # ---- storage ---------------------------------------------------------------------------
    def _alloc(self, h: int, w: int) -> None:
        self.logodds = np.zeros((h, w), dtype=np.float32)
        self.hitbox = np.empty((4, h, w), dtype=np.float32)  # xmin, ymin, xmax, ymax of hit points
        self.hitbox[:2], self.hitbox[2:] = np.inf, -np.inf
        self.last_hit_s = np.full((h, w), -np.inf)
        self.cleared = np.zeros((h, w), dtype=bool)  # crossed by a beam since its last hit
        self.seen_free = np.zeros((h, w), dtype=bool)  # wholly inside a wide sector's free disc

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    def _ensure(self, i_lo: int, j_lo: int, i_hi: int, j_hi: int) -> bool:
        """Grow so global cells ``[i_lo, i_hi] x [j_lo, j_hi]`` are inside; False if that would
        pass ``max_cells`` (the grid is left as it is)."""
        h, w = self.shape
        if h and w and i_lo >= self._i0 and j_lo >= self._j0 and i_hi < self._i0 + h and j_hi < self._j0 + w:
            return True
        if h and w:
            ni0, nj0 = min(i_lo - GROW_CELLS, self._i0), min(j_lo - GROW_CELLS, self._j0)
            ni1, nj1 = max(i_hi + GROW_CELLS, self._i0 + h - 1), max(j_hi + GROW_CELLS, self._j0 + w - 1)
        else:
            ni0, nj0, ni1, nj1 = i_lo - GROW_CELLS, j_lo - GROW_CELLS, i_hi + GROW_CELLS, j_hi + GROW_CELLS
        nh, nw = ni1 - ni0 + 1, nj1 - nj0 + 1
        if nh * nw > self.cfg.max_cells:
            return False
        old = (self.logodds, self.hitbox, self.last_hit_s, self.cleared, self.seen_free)
        oi, oj = self._i0 - ni0, self._j0 - nj0
        self._alloc(nh, nw)
        if h and w:
            self.logodds[oi:oi + h, oj:oj + w] = old[0]
            self.hitbox[:, oi:oi + h, oj:oj + w] = old[1]
            self.last_hit_s[oi:oi + h, oj:oj + w] = old[2]
            self.cleared[oi:oi + h, oj:oj + w] = old[3]
            self.seen_free[oi:oi + h, oj:oj + w] = old[4]
        self._i0, self._j0 = ni0, nj0
        return True

    def cells_of(self, points_ne: np.ndarray) -> np.ndarray:
        """(N, 2) global cell indices (i north, j east) of points (N, 2)."""
        return np.floor(np.asarray(points_ne, dtype=float).reshape(-1, 2) / self.cell_m).astype(np.int64)

    def occupied_at(self, points_ne: np.ndarray) -> np.ndarray:
        """(N,) whether the cell of each point is occupied."""
        ij = self.cells_of(points_ne) - (self._i0, self._j0)
        h, w = self.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < h) & (ij[:, 1] >= 0) & (ij[:, 1] < w)
        out = np.zeros(len(ij), dtype=bool)
        out[inside] = self.logodds[ij[inside, 0], ij[inside, 1]] >= self.cfg.occupied_logodds
        return out

    @property
    def occupied_count(self) -> int:
        return int(np.count_nonzero(self.logodds >= self.cfg.occupied_logodds))

    # ---- the update ------------------------------------------------------------------------
    def update(self, origins_ne: np.ndarray, hits_ne: np.ndarray, free_ends_ne: np.ndarray, t_s: float,
               discs: np.ndarray | None = None, arcs: list[np.ndarray] | None = None) -> None:
        """One batch of readings at vehicle time ``t_s``: hit points (H, 2) and the beams that
        clear, from ``origins_ne`` (K, 2) to ``free_ends_ne`` (K, 2) (already shortened by
        ``clear_stop_m``); wide sectors as ``discs`` (D, 5) rows (north, east, centre bearing,
        half width (rad), free radius (m, already shortened)) and ``arcs``, each the hit points
        of one sector's arc (see the module docstring)."""
        cfg = self.cfg
        hits = np.asarray(hits_ne, dtype=float).reshape(-1, 2)
        hits = hits[np.all(np.isfinite(hits), axis=1)]
        discs = np.zeros((0, 5)) if discs is None else np.asarray(discs, dtype=float).reshape(-1, 5)
        arcs = [a for a in (arcs or []) if len(a)]
        arc_pts = np.vstack(arcs) if arcs else np.zeros((0, 2))
        span = np.vstack([hits, arc_pts, discs[:, :2] - discs[:, 4:5], discs[:, :2] + discs[:, 4:5]])
        if len(span):
            lo, hi = self.cells_of(span).min(axis=0), self.cells_of(span).max(axis=0)
            self._ensure(int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
        lo_flat = self.logodds.reshape(-1)
        thr = cfg.occupied_logodds
        changed = False
        certain = len(hits)  # narrow beams' hits: a hit cell is not free, whatever was seen before
        if len(discs):
            seen = self._disc_cells(discs)
            self.seen_free.reshape(-1)[seen] = True
            occ = seen[lo_flat[seen] >= thr]
            lo_flat[seen] = 0.0
            changed |= self._drop(occ)
        if arcs:
            free = self.seen_free.reshape(-1)
            kept = []
            for a in arcs:
                ij = self.cells_of(a)
                inside = self._inside(ij)
                ok = np.ones(len(a), dtype=bool)
                loc = ij[inside] - (self._i0, self._j0)
                ok[inside] = ~free[loc[:, 0] * self.shape[1] + loc[:, 1]]
                kept.append(a[ok] if ok.any() else a)  # all in seen-free cells: keep it all
            hits = np.vstack([hits] + kept)
        hit_ij = self.cells_of(hits)
        if len(hit_ij):
            keep = self._inside(hit_ij)
            self.dropped_hits += int(len(hits) - keep.sum())
            hits, hit_ij = hits[keep], hit_ij[keep]
            certain = min(certain, int(keep[:certain].sum()))
        h, w = self.shape
        hit_flat = np.unique((hit_ij[:, 0] - self._i0) * w + (hit_ij[:, 1] - self._j0)) if len(hit_ij) else np.zeros(0, np.int64)
        if certain:
            self.seen_free.reshape(-1)[(hit_ij[:certain, 0] - self._i0) * w + (hit_ij[:certain, 1] - self._j0)] = False
        free_flat = self._beam_cells(np.asarray(origins_ne, dtype=float).reshape(-1, 2),
                                     np.asarray(free_ends_ne, dtype=float).reshape(-1, 2))
        free_flat = np.setdiff1d(free_flat, hit_flat, assume_unique=True)
        if len(free_flat):
            was = lo_flat[free_flat] >= thr
            lo_flat[free_flat] = np.maximum(lo_flat[free_flat] - cfg.free_logodds, 0.0)
            self.cleared.reshape(-1)[free_flat[was]] = True
            changed |= self._drop(free_flat[was & (lo_flat[free_flat] < thr)])
        if len(hit_flat):
            was = lo_flat[hit_flat] >= thr
            lo_flat[hit_flat] = np.minimum(lo_flat[hit_flat] + cfg.hit_logodds, cfg.max_logodds)
            self.last_hit_s.reshape(-1)[hit_flat] = t_s
            self.cleared.reshape(-1)[hit_flat] = False
            flat = (hit_ij[:, 0] - self._i0) * w + (hit_ij[:, 1] - self._j0)
            box = self.hitbox.reshape(4, -1)
            before = box[:, hit_flat].copy()
            np.minimum.at(box[0], flat, hits[:, 0].astype(np.float32))
            np.minimum.at(box[1], flat, hits[:, 1].astype(np.float32))
            np.maximum.at(box[2], flat, hits[:, 0].astype(np.float32))
            np.maximum.at(box[3], flat, hits[:, 1].astype(np.float32))
            changed |= bool((~was).any()) or not np.array_equal(before, box[:, hit_flat])
        # forget: occupied, crossed by beams since its last hit, and not re-hit for forget_s
        stale = (lo_flat >= thr) & self.cleared.reshape(-1) & (self.last_hit_s.reshape(-1) < t_s - cfg.forget_s)
        if stale.any():
            gone = np.flatnonzero(stale)
            lo_flat[gone] = 0.0
            changed |= self._drop(gone)
        if changed:
            self.version += 1

    def _disc_cells(self, discs: np.ndarray) -> np.ndarray:
        """Flat indices (unique) of the grid cells wholly inside the disc sectors ``discs`` (D, 5),
        or inside the union of two that abut (a scan's neighbouring sectors from one origin: a
        cell on their common edge is in neither alone): the cell's centre within the radius (the
        smaller of the two) less half its diagonal, and its bearing inside the sector by the angle
        that half diagonal subtends. All discs at once, each over the same square window of cells
        around its origin."""
        c = self.cell_m
        hd = c * math.sqrt(0.5)
        h, w = self.shape
        discs = np.unique(discs[discs[:, 4] > hd], axis=0)
        if not len(discs) or not (h and w):
            return np.zeros(0, dtype=np.int64)
        half_cells = int(math.ceil(float(discs[:, 4].max()) / c)) + 1
        k = np.arange(-half_cells, half_cells + 1)
        # the sectors of one scan share their origin: distances and bearings once per origin
        origins, which = np.unique(discs[:, :2], axis=0, return_inverse=True)
        which = which.reshape(-1)
        ci = np.floor(origins[:, 0] / c).astype(np.int64)  # (U,) the origin's cell
        cj = np.floor(origins[:, 1] / c).astype(np.int64)
        gi = ci[:, None] + k[None, :]                      # (U, S) global rows / columns of the window
        gj = cj[:, None] + k[None, :]
        dn = ((gi + 0.5) * c - origins[:, 0:1])[:, :, None]  # (U, S, 1)
        de = ((gj + 0.5) * c - origins[:, 1:2])[:, None, :]  # (U, 1, S)
        dist = np.hypot(dn, de)
        bearing = np.arctan2(de, dn)
        pad = np.arcsin(np.minimum(hd / np.maximum(dist, hd), 1.0))
        far = dist + hd
        near = dist <= hd
        # (origin, centre bearing, half width, radius) of every disc and of every abutting pair's union
        rows = [(int(u), mid, half, rad) for u, mid, half, rad in
                zip(which.tolist(), discs[:, 2].tolist(), discs[:, 3].tolist(), discs[:, 4].tolist())]
        for u in range(len(origins)):
            mine = np.flatnonzero(which == u)
            for p, q in ((p, q) for p in mine.tolist() for q in mine.tolist()):
                dq = _wrap(float(discs[q, 2] - discs[p, 2]))  # q counter-clockwise of p, edge to edge
                if dq > 0 and abs(dq - discs[p, 3] - discs[q, 3]) < 1e-6:
                    lo = float(discs[p, 2] - discs[p, 3])
                    half = float(discs[p, 3] + discs[q, 3])
                    rows.append((u, lo + half, half, float(min(discs[p, 4], discs[q, 4]))))
        found = []
        for u, mid, half, rad in rows:  # each row over the part of the window its radius reaches
            m = min(half_cells, int(math.ceil(rad / c)) + 1)
            win = slice(half_cells - m, half_cells + m + 1)
            off = np.abs((bearing[u, win, win] - mid + math.pi) % (2 * math.pi) - math.pi)
            a, b = np.nonzero((far[u, win, win] <= rad) & (off + pad[u, win, win] <= half) & ~near[u, win, win])
            a, b = a + (half_cells - m), b + (half_cells - m)
            li, lj = gi[u, a] - self._i0, gj[u, b] - self._j0
            inside = (li >= 0) & (li < h) & (lj >= 0) & (lj < w)
            found.append(li[inside] * w + lj[inside])
        return np.unique(np.concatenate(found)) if found else np.zeros(0, dtype=np.int64)

    def _inside(self, ij: np.ndarray) -> np.ndarray:
        h, w = self.shape
        return (ij[:, 0] >= self._i0) & (ij[:, 0] < self._i0 + h) & (ij[:, 1] >= self._j0) & (ij[:, 1] < self._j0 + w)

    def _drop(self, flat: np.ndarray) -> bool:
        """Forget the hit boxes of cells that are no longer occupied; True if there were any."""
        if not len(flat):
            return False
        box = self.hitbox.reshape(4, -1)
        box[:2, flat], box[2:, flat] = np.inf, -np.inf
        self.cleared.reshape(-1)[flat] = False
        return True

    def _beam_cells(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Flat indices (unique) of the cells with hits (log-odds > 0) whose hit points' box the
        segments a→b cross: a beam grazing a wall's face or passing just beside a corner goes by
        the hit points, not through them, and clears nothing; a beam through where an obstacle
        was does. Cells are found by sampling each beam every half cell (a cell only clipped at a corner may
        be missed: not cleared is the safe side), then each (beam,
        cell) pair is tested exactly (slabs) against the cell's hit box grown by ``clear_tol_m``."""
        h, w = self.shape
        if not len(a) or not (h and w):
            return np.zeros(0, dtype=np.int64)
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        n = np.where(length > 0, np.ceil(length / (self.cell_m / 2.0)).astype(np.int64) + 1, 0)
        if not n.sum():
            return np.zeros(0, dtype=np.int64)
        beam = np.repeat(np.arange(len(a)), n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        pts = a[beam] + d[beam] * (k / np.maximum(n[beam] - 1, 1))[:, None]
        ij = self.cells_of(pts)
        inside = self._inside(ij)
        beam, ij = beam[inside], ij[inside] - (self._i0, self._j0)
        flat = ij[:, 0] * w + ij[:, 1]
        live = self.logodds.reshape(-1)[flat] > 0
        if not live.any():
            return np.zeros(0, dtype=np.int64)
        key = np.unique(beam[live] * (h * w) + flat[live])
        bi, cell = key // (h * w), key % (h * w)
        box = self.hitbox.reshape(4, -1)[:, cell].astype(float)
        tol = self.cfg.clear_tol_m  # a box of one hit is a point: no beam passes exactly through it
        box[:2] -= tol
        box[2:] += tol
        o, v = a[bi], d[bi]
        t_lo, t_hi = np.zeros(len(bi)), np.ones(len(bi))
        with np.errstate(divide="ignore", invalid="ignore"):
            for ax in (0, 1):
                t1 = (box[ax] - o[:, ax]) / v[:, ax]
                t2 = (box[ax + 2] - o[:, ax]) / v[:, ax]
                par = v[:, ax] == 0
                inside_slab = (o[:, ax] >= box[ax]) & (o[:, ax] <= box[ax + 2])
                t1 = np.where(par, np.where(inside_slab, -np.inf, np.inf), t1)
                t2 = np.where(par, np.where(inside_slab, np.inf, -np.inf), t2)
                t_lo = np.maximum(t_lo, np.minimum(t1, t2))
                t_hi = np.minimum(t_hi, np.maximum(t1, t2))
        return np.unique(cell[t_lo <= t_hi])

    # ---- the obstacles ---------------------------------------------------------------------
    def rects(self) -> tuple[CellRect, ...]:
        """The fused rectangles (cached per :attr:`version`), in a deterministic order."""
        if self._rects_version != self.version or not self.version:
            self._rects = self._extract()
            self._rects_version = self.version
        return self._rects

    def _extract(self) -> tuple[CellRect, ...]:
        occ = self.logodds >= self.cfg.occupied_logodds
        rows = np.flatnonzero(occ.any(axis=1))
        if not len(rows):
            return ()
        cols = np.flatnonzero(occ.any(axis=0))
        h, w = occ.shape
        # the window of occupied cells and one more on every side (kept inside the grid)
        r0, c0 = max(int(rows[0]) - 1, 0), max(int(cols[0]) - 1, 0)
        core = occ[r0:min(int(rows[-1]) + 2, h), c0:min(int(cols[-1]) + 2, w)]
        sub = _dilate(core) if self.cfg.dilate else core
        padded = np.zeros((sub.shape[0], sub.shape[1] + 2), dtype=np.int8)
        padded[:, 1:-1] = sub
        step = np.diff(padded, axis=1)
        srow, scol = np.nonzero(step == 1)
        _, ecol = np.nonzero(step == -1)  # same row order as the starts: one end per start
        open_: dict[tuple[int, int], list[int]] = {}
        spans: list[tuple[int, int, int, int]] = []  # local (row0, col0, row1, col1), inclusive
        for r, s, e in zip(srow.tolist(), scol.tolist(), (ecol - 1).tolist()):
            cur = open_.get((s, e))
            if cur is not None and cur[1] == r - 1:
                cur[1] = r
            else:
                if cur is not None:
                    spans.append((cur[0], s, cur[1], e))
                open_[(s, e)] = [r, r]
        spans += [(v[0], s, v[1], e) for (s, e), v in open_.items()]
        spans.sort()
        q = self.cfg.pad_m
        out = []
        for a0, b0, a1, b1 in spans:
            gi0, gj0 = r0 + a0, c0 + b0
            box = self.hitbox[:, gi0:r0 + a1 + 1, gj0:c0 + b1 + 1]
            xmin, ymin = float(box[0].min()), float(box[1].min())
            xmax, ymax = float(box[2].max()), float(box[3].max())
            if not all(math.isfinite(v) for v in (xmin, ymin, xmax, ymax)):
                continue
            rect = (math.floor((xmin - q) / q) * q, math.floor((ymin - q) / q) * q,
                    math.ceil((xmax + q) / q) * q, math.ceil((ymax + q) / q) * q)
            cells = (gi0 + self._i0, gj0 + self._j0, r0 + a1 + self._i0, c0 + b1 + self._j0)
            out.append(CellRect(cells, tuple(round(v, 6) for v in rect)))  # type: ignore[arg-type]
        return tuple(out)


def _dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one cell north, south, east and west (same shape)."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def components(rects: tuple[CellRect, ...]) -> int:
    """How many separate obstacles the rectangles make: groups whose cells touch (also diagonally)."""
    if not rects:
        return 0
    c = np.array([r.cells for r in rects])
    touch = ((c[:, None, 0] <= c[None, :, 2] + 1) & (c[None, :, 0] <= c[:, None, 2] + 1)
             & (c[:, None, 1] <= c[None, :, 3] + 1) & (c[None, :, 1] <= c[:, None, 3] + 1))
    label = np.arange(len(c))
    while True:
        new = np.min(np.where(touch, label[None, :], len(c)), axis=1)
        if np.array_equal(new, label):
            return len(np.unique(label))
        label = new


def _wrap(a: float) -> float:
    """An angle (rad) in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
