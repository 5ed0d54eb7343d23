"""The region-limited agent of the paper (§IV): at each step cABC picks the next position inside
the square sensing region around the agent, seeing only the obstacles that intersect it.

:class:`Planner` takes one step from a given position (the flight loop calls it with the
vehicle's measured position); :func:`plan_path` repeats steps offline until the goal or M steps.
Profiles (SPEC §4): ``paper`` checks candidate points only (eq. 6); ``safe`` also requires the
straight segment from the current position to be clear and never emits a step that is not.
``memory`` and ``guided`` (issue 6) check segments like ``safe`` and replace f1 by a goal term
that remembers (planning/memory.py) or plans over the obstacles known so far
(planning/costtogo.py); adaptive weights (planning/adaptive.py) are open to every profile.
Those keep per-path state inside the :class:`Planner` (known obstacles, visited positions,
progress), so one Planner serves one leg; it stays picklable.

Every segment-checking profile judges a step by :meth:`ObstacleSet.steps_valid`: clear of the
inflated zones, or — from a position inside the margin (a vehicle's tracking error) — a valid
escape that only increases the clearance. ``tracking_budget_m`` keeps the targets that much
inside the free space (candidate end points against margin + budget). See docs/algorithm.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from companion.errors import ScenarioError
from companion.geo.obstacles import ESCAPE_GAIN_M, ObstacleSet
from companion.planning.cabc import cabc_minimise
from companion.planning.config import PlannerConfig
from companion.planning.objective import StepProblem

Bounds = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Step:
    """Outcome of one planning step. ``next_ne`` (2,) is where to go (the current position when
    no feasible candidate was found); ``phi`` is Φ at ``next_ne``. ``cost_to_go_m`` is the
    planner's own distance from the step's start to the goal (the `guided` route length over
    the obstacles known so far), NaN where that is just the straight line — progress checks
    should prefer it: leaving a cup moves away from the goal but closer along the route."""

    next_ne: np.ndarray
    reached_goal: bool
    feasible: bool
    phi: float
    evaluations: int
    visible: int
    time_s: float
    reason: str = ""
    cost_to_go_m: float = float("nan")


@dataclass(frozen=True)
class PlanResult:
    """A whole offline plan: ``path`` (K, 2) from start (to the goal when ``success``)."""

    path: np.ndarray
    success: bool
    steps: int
    length_m: float
    time_s: float
    reason: str
    step_stats: tuple[Step, ...] = field(default=(), repr=False)

    def to_json(self) -> dict:
        return {
            "success": bool(self.success),
            "steps": int(self.steps),
            "length": float(self.length_m),
            "time_s": float(self.time_s),
            "path": [[float(x), float(y)] for x, y in self.path],
        }


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths of a (K, 2) path, metres."""
    if len(path) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


class Planner:
    """One agent on one map: ``obstacles`` (inflated by their margin), ``goal_ne`` (2,),
    optional map ``bounds`` (xmin, ymin, xmax, ymax) that every region is clipped to."""

    def __init__(self, obstacles: ObstacleSet, goal_ne, config: PlannerConfig, bounds: Bounds | None = None) -> None:
        self.obstacles = obstacles
        self.goal = np.asarray(goal_ne, dtype=float).reshape(2)
        self.config = config
        self.bounds = None if bounds is None else np.asarray(bounds, dtype=float)
        budget = config.tracking_budget_m
        self._budgeted = replace(obstacles, margin_m=obstacles.margin_m + budget) if budget > 0 else None
        self._ext = _Extended(self) if config.extended else None

    def cost_to_go(self, point_ne) -> float:
        """The planner's own measure of how far ``point_ne`` (2,) is from the goal, metres:
        for `guided` the shortest route over the obstacles known so far, else |x − x_G|.
        A progress check (a flight loop's "stuck" rule) should use this: leaving a cup moves
        away from the goal in a straight line but closer along the route."""
        p = np.asarray(point_ne, dtype=float).reshape(1, 2)
        if self._ext is not None and self._ext.cost is not None:
            h = float(self._ext.cost.exact(p)[0])
            if np.isfinite(h):
                return h
        return float(np.hypot(*(p[0] - self.goal)))

    def region(self, current: np.ndarray) -> np.ndarray:
        """R_k: the square of side ``region_m`` centred on ``current``, clipped to the bounds."""
        h = 0.5 * self.config.region_m
        box = np.array([current[0] - h, current[1] - h, current[0] + h, current[1] + h])
        if self.bounds is not None:
            box[:2] = np.maximum(box[:2], self.bounds[:2])
            box[2:] = np.minimum(box[2:], self.bounds[2:])
        return box

    def _clear(self, obs: ObstacleSet, current: np.ndarray, pts: np.ndarray, escape: bool = False) -> np.ndarray:
        if self.config.checks_segments:
            if escape:
                return obs.steps_valid(current, pts)
            return obs.segment_violations(current, pts) == 0
        return obs.point_violations(pts) == 0

    def escaping(self, obs: ObstacleSet, current: np.ndarray) -> bool:
        """The step from ``current`` (2,) needs the escape rule: segments are checked and the
        position is inside the margin (outside every raw zone). One point: cheap."""
        return self.config.checks_segments and obs.margin_m > 0 and bool(obs.in_margin(current[None])[0])

    def end_obstacles(self, box: np.ndarray) -> ObstacleSet | None:
        """The zones inflated by margin + tracking budget seen from region ``box`` (None: no budget)."""
        return None if self._budgeted is None else self._budgeted.visible(box)

    def search(self, problem: StepProblem, box: np.ndarray, rng: np.random.Generator):
        """cABC over the region, relaxing only when nothing feasible is found: first the tracking
        budget (a safety net: :meth:`ObstacleSet.clear_by` already waives it where the free
        space is too narrow), then — escaping from the margin — the demand that the end leave
        the margin (an end that only gains ``ESCAPE_GAIN_M`` of clearance). A plain step from
        outside the margin with no budget is one run, exactly as before. Returns the result and
        the reason to report ("" if none)."""
        cfg = self.config
        first = replace(problem, escape_gain_m=math.inf) if problem.escape else problem
        passes = [(first, "")]
        if first.end_obstacles is not None:
            passes.append((replace(first, end_obstacles=None), "tracking budget relaxed"))
        if first.escape:
            last, why = passes[-1]
            passes.append((replace(last, escape_gain_m=ESCAPE_GAIN_M), why))
        for prob, note in passes:
            res = cabc_minimise(prob.evaluate, box[:2], box[2:], cfg.bees, cfg.iters, rng, cfg.scout_limit)
            if res.feasible_found:
                break
        if res.feasible_found and prob.escape:
            what = "escape from the margin" if math.isinf(prob.escape_gain_m) else "escape from the margin (still inside it)"
            note = f"{note}; {what}" if note else what
        return res, note

    def step(self, current_ne, previous_ne=None, rng: np.random.Generator | None = None) -> Step:
        """One region-limited cABC step from ``current_ne`` (2,); ``previous_ne`` feeds f3."""
        if rng is None:
            raise ValueError("pass a numpy.random.Generator: the planner has no hidden randomness")
        if self._ext is not None:
            return self._ext.step(current_ne, previous_ne, rng)
        t0 = time.perf_counter()
        cfg = self.config
        current = np.asarray(current_ne, dtype=float).reshape(2)
        previous = None if previous_ne is None else np.asarray(previous_ne, dtype=float).reshape(2)
        box = self.region(current)
        obs = self.obstacles.visible(box)
        escape = self.escaping(obs, current)
        goal_in = bool(box[0] <= self.goal[0] <= box[2] and box[1] <= self.goal[1] <= box[3])
        if goal_in and self._clear(obs, current, self.goal[None], escape)[0]:
            return Step(self.goal.copy(), True, True, 0.0, 0, obs.count, time.perf_counter() - t0, "goal in region")
        problem = StepProblem(current, previous, self.goal, box, obs, cfg.weights, cfg.distance, cfg.checks_segments,
                              end_obstacles=self.end_obstacles(box), escape=escape)
        res, note = self.search(problem, box, rng)
        dt = time.perf_counter() - t0
        if not res.feasible_found:
            return Step(current.copy(), False, False, float("nan"), res.evaluations, obs.count, dt, "no feasible candidate in the region")
        return Step(res.x, False, True, res.phi, res.evaluations, obs.count, dt, note)


STEP_WEIGHT = 0.9  # `guided`: Φ's goal term is h(x) + 0.9·|x − x_k| (see docs/algorithm.md)


class _Extended:
    """Per-path state and the step of the `memory` / `guided` profiles and adaptive weights."""

    def __init__(self, planner: Planner) -> None:
        from companion.planning.costtogo import CostToGo
        from companion.planning.memory import KnownObstacles, VisitMemory
        from companion.planning.visibility import SegmentTester

        cfg = planner.config
        self.planner = planner
        self.known = KnownObstacles(planner.obstacles, cfg.sensing)
        self.cost = CostToGo(planner.goal, None if planner.bounds is None else tuple(planner.bounds)) if cfg.profile == "guided" else None
        if self.cost is not None and cfg.sensing == "known":
            self.cost.update(self.known.set)
        self.memory = VisitMemory(planner.goal, cfg.region_m) if cfg.profile == "memory" else None
        self.tester = SegmentTester(planner.obstacles)
        self._tester_cls = SegmentTester
        self.history: list[float] = []

    def goal_term(self, x: np.ndarray) -> np.ndarray:
        if self.cost is not None:
            return self.cost(x)
        if self.memory is not None:
            return self.memory(x)
        return np.hypot(x[:, 0] - self.planner.goal[0], x[:, 1] - self.planner.goal[1])

    def step(self, current_ne, previous_ne, rng: np.random.Generator) -> Step:
        from companion.planning.adaptive import adapt, stalled_steps
        from companion.planning.costtogo import UNREACHED

        p = self.planner
        t0 = time.perf_counter()
        cfg = p.config
        current = np.asarray(current_ne, dtype=float).reshape(2)
        previous = None if previous_ne is None else np.asarray(previous_ne, dtype=float).reshape(2)
        box = p.region(current)
        obs = p.obstacles.visible(box)
        escape = p.escaping(obs, current)
        if self.known.sense(box) and self.cost is not None:
            self.cost.update(self.known.set)
            self.history.clear()  # h changed: progress is measured afresh
        goal_in = bool(box[0] <= p.goal[0] <= box[2] and box[1] <= p.goal[1] <= box[3])
        if goal_in:
            if not cfg.checks_segments:
                ok = obs.point_violations(p.goal[None])[0] == 0
            elif escape:
                ok = obs.steps_valid(current, p.goal[None])[0]
            else:
                ok = self.tester.clear(current, p.goal[None])[0]
            if ok:
                return Step(p.goal.copy(), True, True, 0.0, 0, obs.count, time.perf_counter() - t0, "goal in region")
        if self.cost is not None:
            self.cost.prepare(box, obs, cfg.region_m)
        here = float(self.goal_term(current[None])[0])
        if escape and self.cost is not None and not here < UNREACHED:  # no route seen from the margin
            here = float(self.cost.exact(current[None])[0])
        self.history.append(here)
        h_here = here if self.cost is not None else float("nan")
        weights = cfg.weights
        if cfg.adaptive:
            clearance = float(np.min(obs.distances(current[None]))) - obs.margin_m if obs.count else float("inf")
            weights = adapt(cfg.weights, clearance, stalled_steps(self.history, cfg.region_m), cfg.region_m)
            if weights[0] == 0.0 and weights[1] == 0.0 and weights[2] == 0.0:
                weights = cfg.weights
        extended = cfg.profile in ("memory", "guided")
        problem = StepProblem(
            current, previous, p.goal, box, obs, weights, cfg.distance, cfg.checks_segments,
            goal_term=self.goal_term if extended else None,
            segment_clear=self._tester_cls(obs).clear if cfg.checks_segments else None,
            step_weight=STEP_WEIGHT if cfg.profile == "guided" else 0.0,
            end_obstacles=p.end_obstacles(box), escape=escape,
        )
        res, note = p.search(problem, box, rng)
        dt = time.perf_counter() - t0
        if not res.feasible_found:
            return Step(current.copy(), False, False, float("nan"), res.evaluations, obs.count, dt,
                        "no feasible candidate in the region", h_here)
        if self.memory is not None:
            self.memory.visit(current)
        return Step(res.x, False, True, res.phi, res.evaluations, obs.count, time.perf_counter() - t0, note, h_here)


def check_scenario(obstacles: ObstacleSet, start, goal, bounds: Bounds | None = None) -> None:
    """Raise :class:`ScenarioError` for a start or goal inside an (inflated) zone, outside the
    operating area or the bounds, or non-finite."""
    for name, p in (("start", start), ("goal", goal)):
        p = np.asarray(p, dtype=float).reshape(2)
        if not np.all(np.isfinite(p)):
            raise ScenarioError(f"{name} {p.tolist()} is not a finite position")
        if bounds is not None and not (bounds[0] <= p[0] <= bounds[2] and bounds[1] <= p[1] <= bounds[3]):
            raise ScenarioError(f"{name} ({p[0]:.2f}, {p[1]:.2f}) is outside the map bounds {list(bounds)}")
        hits = obstacles.point_hits(p[None])[0]
        if hits.any():
            j = int(np.flatnonzero(hits)[0])
            raise ScenarioError(
                f"{name} ({p[0]:.2f}, {p[1]:.2f}) is inside obstacle {j}"
                + (f" (inflated by the {obstacles.margin_m:g} m margin)" if obstacles.margin_m > 0 else "")
            )
        if obstacles.has_inclusion and obstacles.outside_area(p[None])[0]:
            raise ScenarioError(f"{name} ({p[0]:.2f}, {p[1]:.2f}) is outside the operating area (inclusion zone)")


def plan_path(
    obstacles: ObstacleSet,
    start_ne,
    goal_ne,
    config: PlannerConfig,
    rng: np.random.Generator,
    bounds: Bounds | None = None,
    check_reachable: bool = True,
) -> PlanResult:
    """Plan a whole path offline by repeating :meth:`Planner.step` from the start.

    Ends with success when the goal is stepped onto, or with failure after M steps. With
    ``check_reachable`` a goal that no path can reach (start and goal in different connected
    parts of the free space) is reported at once instead of being looped on."""
    from companion.planning.reachability import reachable

    start = np.asarray(start_ne, dtype=float).reshape(2)
    goal = np.asarray(goal_ne, dtype=float).reshape(2)
    check_scenario(obstacles, start, goal, bounds)
    t0 = time.perf_counter()
    if check_reachable and not reachable(obstacles, start, goal, bounds):
        return PlanResult(start[None].copy(), False, 0, 0.0, time.perf_counter() - t0, "goal unreachable: no free path connects start and goal")
    planner = Planner(obstacles, goal, config, bounds)
    path = [start]
    previous = None
    stats: list[Step] = []
    reason = f"no arrival after {config.max_steps} steps (M)"
    success = False
    for _ in range(config.max_steps):
        s = planner.step(path[-1], previous, rng)
        stats.append(s)
        if s.feasible and not np.array_equal(s.next_ne, path[-1]):
            previous = path[-1]
            path.append(s.next_ne)
        if s.reached_goal:
            success, reason = True, "goal reached"
            break
    p = np.asarray(path)
    return PlanResult(p, success, len(stats), path_length(p), time.perf_counter() - t0, reason, tuple(stats))
