"""The compiled planning step (numba, ``cache=True``): one cABC run as a single loop over the
compiled objective and validity of the step.

The run (:func:`run`) draws from the caller's ``numpy.random.Generator`` exactly as
:class:`~.cabc.CABC` does (numba shares the generator's state), phase for phase and in the same
order. The objective (:func:`evaluate`) is the same arithmetic as :meth:`StepProblem.evaluate` over the rectangle-only world of the
paper's maps, operation for operation, so that a compiled step gives the numpy step's result
bit for bit (tests/planning/test_compiled.py holds them equal). Local frame, metres; candidates
(N, 2) ``[north, east]``; rectangles (R, 4) ``[xmin, ymin, xmax, ymax]``; the operating area as
axis-aligned boxes (A, 4), shrunk by the margin (``ObstacleSet.outside_area``'s box branch).

What the numpy step needs and this kernel does not take (polygons, circles, a round or slanted
area, the escape rule) is decided by :mod:`.compiled_step`, which then
runs the numpy step instead. A ``False`` status from :func:`run` means the objective asked for
the numpy step; the caller restores the generator's state and runs numpy.

numba's cache is invalidated by the source file of the cached function only, while these
kernels compile in the geometry of :mod:`.kernel_geometry`: :func:`drop_stale_cache` (run at
import) removes this file's cache index when that file is newer, so an edit there never runs
with a stale copy of it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np

from companion.planning import kernel_geometry as G

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

DIST_NONE, DIST_RAY, DIST_EXACT = 0, 1, 2
SEG_NONE, SEG_CROSSINGS, SEG_BLOCKED = 0, 1, 2
TERM_F1, TERM_GRID, TERM_VISITS = 0, 1, 2
_TINY = 1e-9  # f2's clamp (objective.py)


@_jit
def pairwise_sum(a: np.ndarray, n: int) -> float:
    """numpy's pairwise summation of a[:n] (its unrolled 8-accumulator block for n < 128), so
    that sums over a row match ``np.sum`` exactly."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
        i = 8
        stop = n - (n % 8)
        while i < stop:
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return pairwise_sum(a, n2) + pairwise_sum(a[n2:], n - n2)


@_jit
def evaluate(x, n, rects, m, area, box, dist_mode, ray_lim, seg_mode, current, prev, has_prev,
             goal, w1, w2, w3, step_weight, term_kind, grid_span, grid_vals, centres, half, visit_w,
             brects, bneed, breach, edges, phi_out, viol_out) -> bool:
    """Φ and the constraint count of candidates x[:n] into phi_out/viol_out (eqs. 1–6, as
    ``StepProblem.evaluate``); False when the goal term's lattice has no finite value at a
    feasible candidate (the numpy step then takes over: it asks the visibility graph)."""
    R = rects.shape[0]
    has_area = area.shape[0] > 0
    d = np.empty(R)
    inv = np.empty(R)
    cx0, cy0 = current[0], current[1]
    ux = uy = nu = 0.0
    if w3 != 0.0 and has_prev:
        ux, uy = cx0 - prev[0], cy0 - prev[1]
        nu = math.hypot(ux, uy)
    mm = m * m
    for i in range(n):
        px, py = x[i, 0], x[i, 1]
        viol = 0
        for k in range(R):
            ex = max(rects[k, 0] - px, px - rects[k, 2])
            ey = max(rects[k, 1] - py, py - rects[k, 3])
            if m > 0:
                exp, eyp = max(ex, 0.0), max(ey, 0.0)
                sq = exp * exp + eyp * eyp
                if sq < mm:
                    viol += 1
                if dist_mode == DIST_EXACT:
                    d[k] = max(math.sqrt(sq) - m, 0.0)
            else:
                if max(ex, ey) < 0:
                    viol += 1
                if dist_mode == DIST_EXACT:
                    exp, eyp = max(ex, 0.0), max(ey, 0.0)
                    d[k] = max(math.sqrt(exp * exp + eyp * eyp) - m, 0.0)
            if dist_mode == DIST_RAY:
                if ray_lim:  # RayQueries.ray_distances: each ray limited to the region
                    in_y = (py >= rects[k, 1]) and (py <= rects[k, 3])
                    in_x = (px >= rects[k, 0]) and (px <= rects[k, 2])
                    if in_x and in_y:
                        h = 0.0
                    else:
                        h = np.inf
                        if in_y and rects[k, 0] >= px and rects[k, 0] - px <= box[2] - px:
                            h = min(h, rects[k, 0] - px)
                        if in_y and rects[k, 2] <= px and px - rects[k, 2] <= px - box[0]:
                            h = min(h, px - rects[k, 2])
                        if in_x and rects[k, 1] >= py and rects[k, 1] - py <= box[3] - py:
                            h = min(h, rects[k, 1] - py)
                        if in_x and rects[k, 3] <= py and py - rects[k, 3] <= py - box[1]:
                            h = min(h, py - rects[k, 3])
                    d[k] = max(h - m, 0.0) if m > 0 else h
                elif m > 0:
                    h = ex if ey <= 0 else (ey if ex <= 0 else np.inf)
                    d[k] = max(h - m, 0.0)
                else:
                    h = ex if ey < 0 else (ey if ex <= 0 else np.inf)
                    d[k] = max(h, 0.0)
        if has_area and G.outside_area(px, py, area, m):
            viol += 1
        if seg_mode == SEG_CROSSINGS:  # ObstacleSet.segment_violations replaces the count
            viol = 0
            for k in range(R):
                if G.segment_rect_hit(cx0, cy0, px, py, rects, k, m):
                    viol += 1
            if has_area and (G.outside_area(cx0, cy0, area, m) or G.outside_area(px, py, area, m)):
                viol += 1
        elif seg_mode == SEG_BLOCKED:  # SegmentTester.clear: the end's count + 1 if blocked
            blocked = False
            lox, hix = min(cx0, px), max(cx0, px)
            loy, hiy = min(cy0, py), max(cy0, py)
            for k in range(R):
                if (lox < rects[k, 2] + m and hix > rects[k, 0] - m and loy < rects[k, 3] + m and hiy > rects[k, 1] - m
                        and G.rect_pair_hit(cx0, cy0, px, py, rects, k, m)):
                    blocked = True
                    break
            if not blocked and has_area and (G.outside_area(cx0, cy0, area, m) or G.outside_area(px, py, area, m)):
                blocked = True
            if blocked:
                viol += 1
        if breach > 0 and not G.clear_by(px, py, brects, edges, bneed, breach):  # the tracking budget
            viol += 1
        g = math.hypot(px - goal[0], py - goal[1])
        if term_kind != TERM_F1 and viol == 0:
            if term_kind == TERM_GRID:
                g = _grid_value(px, py, grid_span, grid_vals)
                if not math.isfinite(g):
                    return False
            else:
                c = 0
                for q in range(centres.shape[0]):
                    if abs(px - centres[q, 0]) <= half and abs(py - centres[q, 1]) <= half:
                        c += 1
                if centres.shape[0]:
                    g = g + visit_w * float(c)
        if step_weight:
            g += step_weight * math.hypot(px - cx0, py - cy0)
        phi = w1 * g
        if dist_mode != DIST_NONE:
            for k in range(R):
                inv[k] = 1.0 / max(d[k], _TINY)
            phi += w2 * pairwise_sum(inv, R)
        if w3 != 0.0:
            if not has_prev or nu == 0.0:
                a = 0.0
            else:
                vx, vy = px - cx0, py - cy0
                nv = math.hypot(vx, vy)
                c3 = (vx * (ux / nu) + vy * (uy / nu)) / max(nv, 1e-12)
                a = math.acos(min(max(c3, -1.0), 1.0))
            phi += w3 * a
        phi_out[i] = phi
        viol_out[i] = viol
    return True


@_jit
def _grid_value(px: float, py: float, span: np.ndarray, vals: np.ndarray) -> float:
    """``CostToGo.__call__``'s bilinear lookup on the prepared lattice (may be inf/NaN)."""
    nx, ny = vals.shape[0] - 1, vals.shape[1] - 1
    fx = min(max((px - span[0]) * (nx / max(span[2] - span[0], 1e-12)), 0.0), float(nx))
    fy = min(max((py - span[1]) * (ny / max(span[3] - span[1], 1e-12)), 0.0), float(ny))
    i = min(int(fx), nx - 1)
    j = min(int(fy), ny - 1)
    tx, ty = fx - i, fy - j
    v00, v10, v01, v11 = vals[i, j], vals[i + 1, j], vals[i, j + 1], vals[i + 1, j + 1]
    a = v00 + (v10 - v00) * tx
    return a + (v01 + (v11 - v01) * tx - a) * ty


@_jit
def _fitness_sum(phi, viol, n):
    """Σ fitness over the feasible bees (eq. 9), summed as numpy sums a compressed array."""
    buf = np.empty(n)
    k = 0
    for i in range(n):
        if viol[i] == 0:
            a = abs(phi[i])
            buf[k] = 1.0 / (1.0 + a) if phi[i] >= 0 else 1.0 + a
            k += 1
    return pairwise_sum(buf, k)


@_jit
def run(rng, lower, upper, n, iters, limit,
        rects, m, area, box, dist_mode, ray_lim, seg_mode, current, prev, has_prev,
        goal, w1, w2, w3, step_weight, term_kind, grid_span, grid_vals, centres, half, visit_w,
        brects, bneed, breach, edges):
    """One cABC run (eqs. 7–10, Deb's rules). Returns (ok, best_x (2,), best_phi, best_viol,
    evaluations).

    Written as one loop over the phases (0 initial population, 1 employed, 2 onlooker,
    3 scout) with a single call of the objective, which keeps the compile time down."""
    dim = 2
    best_x = np.zeros(dim)
    best_phi = np.inf
    best_viol = np.iinfo(np.intp).max
    x = np.empty((n, dim))
    phi = np.empty(n)
    viol = np.empty(n, dtype=np.intp)
    trial = np.zeros(n, dtype=np.intp)
    v = np.empty((n, dim))
    phi_v = np.empty(n)
    viol_v = np.empty(n, dtype=np.intp)
    picks = np.empty(n, dtype=np.intp)
    p = np.empty(n)
    bphi = np.empty(n)
    bviol = np.empty(n, dtype=np.intp)
    bidx = np.empty(n, dtype=np.intp)
    count = np.empty(n, dtype=np.intp)
    evals = 0
    phase = 0
    it = 0
    while True:
        # ---- the candidates of this phase, into v[:cnt]
        cnt = n
        if phase == 0 or phase == 3:  # eq. 7: the initial population, or the tired bees' new places
            if phase == 3:
                cnt = 0
                for i in range(n):
                    if trial[i] >= limit:
                        picks[cnt] = i
                        cnt += 1
            if cnt:
                r = rng.random((cnt, dim))
                for q in range(cnt):
                    for j in range(dim):
                        v[q, j] = lower[j] + r[q, j] * (upper[j] - lower[j])
        else:  # eq. 8 for every bee (employed) or for the bees the sweep picked (onlookers)
            if phase == 2:
                sf = _fitness_sum(phi, viol, n)
                sv = 0
                for i in range(n):
                    if viol[i] != 0:
                        sv += viol[i]
                dsf = sf if sf > 0 else 1.0
                dsv = float(sv) if sv > 0 else 1.0
                for i in range(n):  # eq. 10
                    if viol[i] == 0:
                        a = abs(phi[i])
                        fit = 1.0 / (1.0 + a) if phi[i] >= 0 else 1.0 + a
                        p[i] = 0.5 + 0.5 * fit / dsf
                    else:
                        p[i] = 0.5 * (1.0 - viol[i] / dsv)
                total = pairwise_sum(p, n)
                got = 0
                while got < n:
                    sweeps = max(2, int(2.0 * (n - got) / total) + 1)
                    rr = rng.random((sweeps, n))
                    for s in range(sweeps):
                        for i in range(n):
                            if got < n and rr[s, i] < p[i]:
                                picks[got] = i
                                got += 1
            else:
                for i in range(n):
                    picks[i] = i
            u = rng.random((3, n))
            for q in range(n):
                i = picks[q]
                k = int(u[0, q] * (n - 1))
                if k >= i:
                    k += 1
                j = int(u[1, q] * dim)
                f = 2.0 * u[2, q] - 1.0
                xij = x[i, j]
                v[q, 0], v[q, 1] = x[i, 0], x[i, 1]
                v[q, j] = min(max(xij + f * (xij - x[k, j]), lower[j]), upper[j])
        if cnt:
            if not evaluate(v, cnt, rects, m, area, box, dist_mode, ray_lim, seg_mode, current, prev, has_prev, goal,
                            w1, w2, w3, step_weight, term_kind, grid_span, grid_vals, centres, half, visit_w,
                            brects, bneed, breach, edges, phi_v, viol_v):
                return False, best_x, 0.0, 0, 0
            evals += cnt
        # ---- selection
        if phase == 0 or phase == 3:
            for q in range(cnt):
                i = q if phase == 0 else picks[q]
                x[i, 0], x[i, 1] = v[q, 0], v[q, 1]
                phi[i] = phi_v[q]
                viol[i] = viol_v[q]
                trial[i] = 0
        elif phase == 1:  # Deb's greedy selection
            for i in range(n):
                trial[i] += 1
                if viol_v[i] < viol[i] or (viol_v[i] == viol[i] and viol_v[i] == 0 and phi_v[i] < phi[i]):
                    x[i, 0], x[i, 1] = v[i, 0], v[i, 1]
                    phi[i] = phi_v[i]
                    viol[i] = viol_v[i]
                    trial[i] = 0
        else:  # per bee: its best neighbour (fewest violations, then least Φ) against the bee
            for i in range(n):
                bidx[i] = -1
                count[i] = 0
            for q in range(n):
                i = picks[q]
                count[i] += 1
                if bidx[i] < 0 or viol_v[q] < bviol[i] or (viol_v[q] == bviol[i] and phi_v[q] < bphi[i]):
                    bidx[i] = q
                    bviol[i] = viol_v[q]
                    bphi[i] = phi_v[q]
            for i in range(n):
                trial[i] += count[i]
                q = bidx[i]
                if q >= 0 and (viol_v[q] < viol[i] or (viol_v[q] == viol[i] and viol_v[q] == 0 and phi_v[q] < phi[i])):
                    x[i, 0], x[i, 1] = v[q, 0], v[q, 1]
                    phi[i] = phi_v[q]
                    viol[i] = viol_v[q]
                    trial[i] = 0
        # ---- the best so far: after the initial population, the onlookers and any scouts
        if phase == 0 or phase == 2 or (phase == 3 and cnt):
            vmin = viol[0]
            for i in range(1, n):
                if viol[i] < vmin:
                    vmin = viol[i]
            bi = 0
            if vmin == 0:
                bv = np.inf
                for i in range(n):
                    if viol[i] == 0 and phi[i] < bv:
                        bv = phi[i]
                        bi = i
            else:
                for i in range(n):
                    if viol[i] == vmin:
                        bi = i
                        break
            if vmin < best_viol or (vmin == 0 and best_viol == 0 and phi[bi] < best_phi):
                best_x[0], best_x[1] = x[bi, 0], x[bi, 1]
                best_phi = phi[bi]
                best_viol = vmin
        if phase == 0 or phase == 3:
            it += 1
            if it > iters:
                break
            phase = 1
        else:
            phase += 1
    return True, best_x, best_phi, best_viol, evals


@_jit
def paper_path(rng, rects, m, area, start, goal, has_bounds, bounds, region_m, n, iters, limit, max_steps,
               dist_mode, w1, w2, w3):
    """A whole path of the points-only agent (the `paper` profile, goal term f1; ``plan_path``
    with ``Planner.step``), as one compiled loop over the steps. Returns (path (K, 2), success,
    steps, and per step: next position (2,), reached, feasible, Φ, evaluations, visible
    obstacles)."""
    R = rects.shape[0]
    path = np.empty((max_steps + 1, 2))
    path[0, 0], path[0, 1] = start[0], start[1]
    npath = 1
    st_reached = np.zeros(max_steps, dtype=np.bool_)
    st_feasible = np.zeros(max_steps, dtype=np.bool_)
    st_phi = np.full(max_steps, np.nan)
    st_evals = np.zeros(max_steps, dtype=np.intp)
    st_visible = np.zeros(max_steps, dtype=np.intp)
    st_next = np.empty((max_steps, 2))
    vis = np.empty((R, 4))
    cur = np.empty(2)
    prev = np.zeros(2)
    has_prev = False
    box = np.empty(4)
    lower = np.empty(2)
    upper = np.empty(2)
    span0 = np.zeros(4)
    vals0 = np.zeros((2, 2))
    centres0 = np.zeros((0, 2))
    edges0 = np.zeros((0, 4))
    h = 0.5 * region_m
    mm = m * m
    success = False
    steps = 0
    for s in range(max_steps):
        steps += 1
        cur[0], cur[1] = path[npath - 1, 0], path[npath - 1, 1]
        box[0], box[1], box[2], box[3] = cur[0] - h, cur[1] - h, cur[0] + h, cur[1] + h
        if has_bounds:  # Planner.region
            box[0], box[1] = max(box[0], bounds[0]), max(box[1], bounds[1])
            box[2], box[3] = min(box[2], bounds[2]), min(box[3], bounds[3])
        nv = 0
        overlap = True
        for k in range(R):  # ObstacleSet.visible
            sx = max(rects[k, 0] - box[2], box[0] - rects[k, 2])
            sy = max(rects[k, 1] - box[3], box[1] - rects[k, 3])
            dx, dy = max(sx, 0.0), max(sy, 0.0)
            sq = dx * dx + dy * dy
            if (sq < mm) if m > 0 else (sq <= 0.0):
                for j in range(4):
                    vis[nv, j] = rects[k, j]
                nv += 1
                overlap = overlap and sx <= 0.0 and sy <= 0.0
        st_visible[s] = nv
        if box[0] <= goal[0] <= box[2] and box[1] <= goal[1] <= box[3]:
            bad = area.shape[0] > 0 and G.outside_area(goal[0], goal[1], area, m)
            for k in range(nv):  # ObstacleSet.point_hits at the goal
                if m > 0:
                    if G.rect_sq(goal[0], goal[1], vis, k) < mm:
                        bad = True
                elif vis[k, 0] < goal[0] < vis[k, 2] and vis[k, 1] < goal[1] < vis[k, 3]:
                    bad = True
            if not bad:
                st_next[s, 0], st_next[s, 1] = goal[0], goal[1]
                st_reached[s] = True
                st_feasible[s] = True
                st_phi[s] = 0.0
                if not (goal[0] == cur[0] and goal[1] == cur[1]):
                    path[npath, 0], path[npath, 1] = goal[0], goal[1]
                    npath += 1
                success = True
                break
        lower[0], lower[1] = box[0], box[1]
        upper[0], upper[1] = box[2], box[3]
        dist = dist_mode if (w2 != 0.0 and nv > 0) else DIST_NONE
        lim = area.shape[0] > 0 or not overlap
        ok, bx, bphi, bviol, evals = run(rng, lower, upper, n, iters, limit, vis[:nv], m, area, box, dist, lim, SEG_NONE,
                                         cur, prev, has_prev, goal, w1, w2, w3, 0.0, TERM_F1, span0, vals0, centres0, 0.0, 0.0,
                                         vis[:0], 0.0, 0.0, edges0)
        st_evals[s] = evals
        st_next[s, 0], st_next[s, 1] = cur[0], cur[1]
        if bviol == 0:
            st_next[s, 0], st_next[s, 1] = bx[0], bx[1]
            st_feasible[s] = True
            st_phi[s] = bphi
            if not (bx[0] == cur[0] and bx[1] == cur[1]):
                prev[0], prev[1] = cur[0], cur[1]
                has_prev = True
                path[npath, 0], path[npath, 1] = bx[0], bx[1]
                npath += 1
    return (path[:npath].copy(), success, steps, st_next[:steps].copy(), st_reached[:steps].copy(),
            st_feasible[:steps].copy(), st_phi[:steps].copy(), st_evals[:steps].copy(), st_visible[:steps].copy())


def drop_stale_cache(cache_dir: str | Path | None, dependency: str | Path, stem: str = "step_kernel") -> int:
    """Remove the numba cache index files of this module (``STEM.*.nbi`` in ``cache_dir``) that
    are older than ``dependency`` (a source file the cached kernels compile in); how many went.
    The next call then compiles afresh and writes a new index."""
    if not cache_dir:
        return 0
    newest = Path(dependency).stat().st_mtime
    gone = 0
    for f in Path(cache_dir).glob(f"{stem}.*.nbi"):
        try:
            if f.stat().st_mtime < newest:
                f.unlink()
                gone += 1
        except OSError:
            pass  # another process got there first, or a read-only cache: numba copes
    return gone


def _cache_dir_known() -> bool:
    return bool(getattr(getattr(run, "_cache", None), "_cache_path", None))


drop_stale_cache(getattr(getattr(run, "_cache", None), "_cache_path", None), G.__file__)

