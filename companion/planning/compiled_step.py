"""Which cABC runs the compiled loop takes, and the hand-over between it and numpy.

:func:`minimise` is :func:`~.cabc.cabc_minimise` for one :class:`~.objective.StepProblem`:
the compiled run (planning/step_kernel.py) where the problem fits the kernel — axis-aligned
rectangles, an operating area of axis-aligned boxes, the `paper`/`safe`/`memory`/`guided`
goal terms and validity rules, the flight's tracking budget — and the numpy run otherwise
(polygons, circles, the escape rule, a goal term without a lattice). Both give the same result for the
same generator state; the compiled one in a few hundred microseconds instead of milliseconds.
"""

from __future__ import annotations

import time

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.planning.cabc import CabcResult, cabc_minimise
from companion.planning.costtogo import CostToGo
from companion.planning.memory import VisitMemory
from companion.planning.objective import StepProblem
from companion.planning import step_kernel as K

_NONE2 = np.zeros((0, 2))
_NONE4 = np.zeros((0, 4))
_GRID0 = np.zeros((2, 2))
_TERM_KIND = 15  # where kernel_args puts the goal term's kind


def kernel_area(obs: ObstacleSet) -> np.ndarray | None:
    """The operating area as the kernel takes it — axis-aligned boxes (A, 4), (0, 4) for none —
    or None when ``obs`` is not a kernel world (polygons, circles, a round or slanted area)."""
    P = obs.incl_polys
    if obs.polys.count or len(obs.circles) or len(obs.incl_circles) or (P.count and not bool(P.is_box.all())):
        return None
    return np.ascontiguousarray(P.bbox, dtype=float).reshape(-1, 4) if P.count else _NONE4


def kernel_args(problem: StepProblem) -> tuple | None:
    """The compiled objective's arguments for ``problem`` (after the generator and the box
    arguments of :func:`step_kernel.run`), or None where only the numpy step applies."""
    obs = problem.obstacles
    area = kernel_area(obs)
    if area is None:
        return None
    e = problem.end_obstacles
    if e is not None and (e.polys.count or len(e.circles) or e.incl_polys is not obs.incl_polys or len(e.incl_circles)):
        return None
    P = obs.incl_polys
    checker = problem.checker
    seg = K.SEG_NONE
    if checker is not None:
        if checker.escape:
            return None
        if checker.checks_segments:
            if checker.fast is None:
                seg = K.SEG_CROSSINGS
            elif checker.fast.obstacles is obs:
                seg = K.SEG_BLOCKED
            else:
                return None
    w1, w2, w3 = problem.weights
    box = np.ascontiguousarray(problem.box, dtype=float)
    dist, lim = K.DIST_NONE, False
    if w2 != 0.0 and obs.count > 0:
        dist = K.DIST_RAY if problem.distance == "ray" else K.DIST_EXACT
        lim = obs.has_inclusion or not obs._region_limited(box)
    term = problem.goal_term
    kind, span, vals, centres, half, vw = K.TERM_F1, np.zeros(4), _GRID0, _NONE2, 0.0, 0.0
    if term is not None and not term.is_f1:
        if isinstance(term, CostToGo):
            if term.trivial:  # no known zone: h is f1
                pass
            elif term.lattice is None:  # no lattice this step (not prepared, or no route from here)
                return None
            else:
                span, vals = term.lattice
                kind, span, vals = K.TERM_GRID, np.asarray(span, dtype=float), np.ascontiguousarray(vals, dtype=float)
        elif isinstance(term, VisitMemory):
            kind, centres, half, vw = K.TERM_VISITS, np.ascontiguousarray(term.centres, dtype=float), term.half, term.weight
        else:
            return None
    prev = problem.previous
    # the tracking budget (StepProblem._budget_violations): the end point against the zones
    # inflated by margin + budget, with the area's edges for the clearance to its border
    brects, bneed, breach, edges = _NONE4, 0.0, 0.0, _NONE4
    if e is not None:
        brects, bneed, breach = np.ascontiguousarray(e.rects, dtype=float), float(e.margin_m), float(e.margin_m - obs.margin_m)
        if P.count:
            edges = np.ascontiguousarray(np.hstack([P.a, P.b]), dtype=float)
    return (obs.rects, float(obs.margin_m), area, box, dist, lim, seg,
            np.ascontiguousarray(problem.current, dtype=float), np.zeros(2) if prev is None else np.ascontiguousarray(prev, dtype=float),
            prev is not None, np.ascontiguousarray(problem.goal, dtype=float), float(w1), float(w2), float(w3),
            float(problem.step_weight), kind, span, vals, centres, float(half), float(vw), brects, bneed, breach, edges)


def minimise(problem: StepProblem, lower: np.ndarray, upper: np.ndarray, n: int, iters: int,
             rng: np.random.Generator, limit: int, engine: str = "compiled") -> CabcResult:
    """cABC over ``problem`` in the box [lower, upper]: compiled where it applies (``engine``
    "compiled"), else numpy; the generator advances exactly as the numpy run would."""
    args = kernel_args(problem) if engine == "compiled" else None
    if args is not None:
        # only a lattice term can hand the run back to numpy (a gap): keep the state to replay it
        state = rng.bit_generator.state if args[_TERM_KIND] == K.TERM_GRID else None
        lo = np.ascontiguousarray(lower, dtype=float)
        hi = np.ascontiguousarray(upper, dtype=float)
        ok, bx, bphi, bviol, evals = K.run(rng, lo, hi, int(n), int(iters), int(limit), *args)
        if ok or state is None:
            return CabcResult(bx, float(bphi), int(bviol), int(evals), int(bviol) == 0)
        rng.bit_generator.state = state  # a lattice gap: the numpy step asks the graph
    return cabc_minimise(problem.evaluate, lower, upper, n, iters, rng, limit)


def warm_up() -> float:
    """Compile the step kernel, or load it from numba's cache, with the argument types of a
    real step (so no flight step compiles); seconds taken. A cold compile is ~10 s here
    (docs/benchmarks.md), a cached load well under 1 s."""
    from companion.geo.obstacles import ObstacleSet

    t0 = time.perf_counter()
    obs = ObstacleSet.from_rects([[1.0, 1.0, 2.0, 2.0]], 0.5)
    box = np.array([-5.0, -5.0, 5.0, 5.0])
    problem = StepProblem(np.zeros(2), np.array([-1.0, 0.0]), np.array([9.0, 9.0]), box, obs, (1.0, 0.2, 0.03))
    minimise(problem, box[:2], box[2:], 4, 1, np.random.default_rng(0), 8)
    return time.perf_counter() - t0
