"""The yardstick of ``beeline bench experiments``: the paper's points-only agent written as a
plain Python loop over bees and obstacles (floats and lists, the ``math`` module), with none of
Beeline's vectorisation or compilation.

It plans exactly the runs of :func:`~companion.experiments.runner.run_job` (the `paper`
profile, margin 0, ray distances, rectangles, optional map bounds): it draws the same numbers
from the same ``numpy.random.Generator`` in the same order and does the same floating-point
operations (numpy's pairwise order for the f2 sum), so it returns the same paths —
tests/experiments/test_reference.py holds it to that — and the benchmark's speed-up is measured
on identical work.
"""

from __future__ import annotations

import math

import numpy as np

from companion.errors import ConfigError
from companion.planning.config import PlannerConfig

Rect = tuple[float, float, float, float]


def _pairwise(a: list[float]) -> float:
    """numpy's pairwise summation (unrolled by 8 below 128 terms)."""
    n = len(a)
    if n < 8:
        res = 0.0
        for v in a:
            res += v
        return res
    if n <= 128:
        r = a[:8]
        i = 8
        stop = n - n % 8
        while i < stop:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        for v in a[i:]:
            res += v
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a[:n2]) + _pairwise(a[n2:])


def _phi(px: float, py: float, vis: list[Rect], cur: tuple[float, float], prev: tuple[float, float] | None,
         goal: tuple[float, float], w: tuple[float, float, float]) -> tuple[float, int]:
    """Eqs. 1–6 for one candidate: Φ and the number of rectangles it is strictly inside."""
    viol = 0
    inv = []
    for x0, y0, x1, y1 in vis:
        ex = max(x0 - px, px - x1)
        ey = max(y0 - py, py - y1)
        if max(ex, ey) < 0:
            viol += 1
        if w[1] != 0.0:
            d = ex if ey < 0 else (ey if ex <= 0 else math.inf)
            inv.append(1.0 / max(max(d, 0.0), 1e-9))
    phi = w[0] * math.hypot(px - goal[0], py - goal[1])
    if w[1] != 0.0 and vis:
        phi += w[1] * _pairwise(inv)
    if w[2] != 0.0:
        a = 0.0
        if prev is not None:
            ux, uy = cur[0] - prev[0], cur[1] - prev[1]
            nu = math.hypot(ux, uy)
            if nu != 0.0:
                vx, vy = px - cur[0], py - cur[1]
                c = (vx * (ux / nu) + vy * (uy / nu)) / max(math.hypot(vx, vy), 1e-12)
                a = math.acos(min(max(c, -1.0), 1.0))
        phi += w[2] * a
    return phi, viol


def _fit(phi: float) -> float:
    a = abs(phi)
    return 1.0 / (1.0 + a) if phi >= 0 else 1.0 + a


def _cabc(rng: np.random.Generator, lo: list[float], hi: list[float], n: int, iters: int, limit: int, ev):
    """One cABC run (eqs. 7–10, Deb's rules) over bees as lists; (best x, Φ, violations)."""
    def rand(k: int) -> list[float]:
        return rng.random(k).tolist()

    def place(k: int) -> list[list[float]]:
        r = rand(2 * k)
        return [[lo[0] + r[2 * q] * (hi[0] - lo[0]), lo[1] + r[2 * q + 1] * (hi[1] - lo[1])] for q in range(k)]

    def neighbours(who: list[int]) -> list[list[float]]:
        m = len(who)
        u = rand(3 * m)
        out = []
        for q, i in enumerate(who):
            k = int(u[q] * (n - 1))
            k += k >= i
            j = int(u[m + q] * 2)
            f = 2.0 * u[2 * m + q] - 1.0
            v = list(x[i])
            v[j] = min(max(x[i][j] + f * (x[i][j] - x[k][j]), lo[j]), hi[j])
            out.append(v)
        return out

    def better(pa, va, pb, vb) -> bool:
        return va < vb or (va == vb and va == 0 and pa < pb)

    best: list = [None, math.inf, math.inf]  # x, Φ, violations

    def remember() -> None:
        vmin = min(viol)
        if vmin == 0:
            i = min((k for k in range(n) if viol[k] == 0), key=lambda k: (phi[k], k))
        else:
            i = viol.index(vmin)
        if vmin < best[2] or (vmin == 0 and best[2] == 0 and phi[i] < best[1]):
            best[:] = [list(x[i]), phi[i], vmin]

    x = place(n)
    res = [ev(*p) for p in x]
    phi, viol = [r[0] for r in res], [r[1] for r in res]
    trial = [0] * n
    remember()
    for _ in range(iters):
        v = neighbours(list(range(n)))  # employed bees
        for i, (p, c) in enumerate(ev(*q) for q in v):
            trial[i] += 1
            if better(p, c, phi[i], viol[i]):
                x[i], phi[i], viol[i], trial[i] = v[i], p, c, 0
        fits = [_fit(phi[i]) for i in range(n) if viol[i] == 0]  # onlookers (eq. 10)
        sf = _pairwise(fits)
        sv = sum(c for c in viol if c != 0)
        prob = [0.5 + 0.5 * _fit(phi[i]) / (sf if sf > 0 else 1.0) if viol[i] == 0
                else 0.5 * (1.0 - viol[i] / (sv if sv > 0 else 1)) for i in range(n)]
        total = _pairwise(prob)
        picks: list[int] = []
        while len(picks) < n:
            sweeps = max(2, int(2.0 * (n - len(picks)) / total) + 1)
            r = rand(sweeps * n)
            for s in range(sweeps * n):
                if len(picks) < n and r[s] < prob[s % n]:
                    picks.append(s % n)
        v = neighbours(picks)
        got: dict[int, tuple[float, int, int]] = {}
        for q, (p, c) in enumerate(ev(*t) for t in v):
            i = picks[q]
            trial[i] += 1
            g = got.get(i)
            if g is None or c < g[1] or (c == g[1] and p < g[0]):
                got[i] = (p, c, q)
        for i, (p, c, q) in got.items():
            if better(p, c, phi[i], viol[i]):
                x[i], phi[i], viol[i], trial[i] = v[q], p, c, 0
        remember()
        tired = [i for i in range(n) if trial[i] >= limit]  # scouts (eq. 7)
        if tired:
            for i, p in zip(tired, place(len(tired))):
                x[i] = p
                phi[i], viol[i] = ev(*p)
                trial[i] = 0
            remember()
    return best


def reference_step(vis: list[Rect], box: list[float], cur: tuple[float, float], prev: tuple[float, float] | None,
                   goal: tuple[float, float], config: PlannerConfig, rng: np.random.Generator):
    """One region's cABC run over the rectangles ``vis`` in view: (best x, Φ, violations)."""
    w = config.weights

    def ev(px: float, py: float) -> tuple[float, int]:
        return _phi(px, py, vis, cur, prev, goal, w)

    return _cabc(rng, box[:2], box[2:], config.bees, config.iters, config.scout_limit, ev)


def reference_path(rects: list[Rect], bounds: Rect | None, start, goal, config: PlannerConfig,
                   rng: np.random.Generator) -> tuple[list[tuple[float, float]], bool, int]:
    """One run of the points-only agent: (path, success, steps)."""
    if config.profile != "paper" or config.margin_m != 0 or config.distance != "ray" or config.adaptive:
        raise ConfigError("the reference planner runs the paper's agent only: profile paper, margin 0, ray distances")
    h = 0.5 * config.region_m
    g = (float(goal[0]), float(goal[1]))
    path = [(float(start[0]), float(start[1]))]
    prev = None
    for step in range(1, config.max_steps + 1):
        cur = path[-1]
        box = [cur[0] - h, cur[1] - h, cur[0] + h, cur[1] + h]
        if bounds is not None:
            box = [max(box[0], bounds[0]), max(box[1], bounds[1]), min(box[2], bounds[2]), min(box[3], bounds[3])]
        vis = [r for r in rects if max(max(r[0] - box[2], box[0] - r[2]), 0.0) ** 2 + max(max(r[1] - box[3], box[1] - r[3]), 0.0) ** 2 <= 0.0]
        if box[0] <= g[0] <= box[2] and box[1] <= g[1] <= box[3] and not any(
                r[0] < g[0] < r[2] and r[1] < g[1] < r[3] for r in vis):
            if g != cur:
                path.append(g)
            return path, True, step

        bx, _, bv = reference_step(vis, box, cur, prev, g, config, rng)
        if bv == 0 and tuple(bx) != cur:
            prev = cur
            path.append((bx[0], bx[1]))
    return path, False, config.max_steps
