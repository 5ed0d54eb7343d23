"""The region-limited agent of the paper (§IV): at each step cABC picks the next position inside
the square sensing region around the agent, seeing only the obstacles that intersect it.

:class:`Planner` takes one step in a world from a given position (the flight loop calls it with
the vehicle's measured position); :func:`plan_path` repeats steps offline until the goal or M
steps. The step is built from OMPL-like pieces named by the profile (planning/profiles/, one
file each, SPEC §4): a validity checker (planning/validity.py: points only for ``paper``, the
straight segment too for every other profile), an objective (planning/objective.py) whose goal
term is an object (planning/goal_term.py: f1, ``memory``'s VisitMemory, ``guided``'s CostToGo)
and adaptive weights (planning/adaptive.py), open to every profile. Per-leg state (known
obstacles, goal term, progress) lives inside the :class:`Planner`, so one Planner serves one
leg; it stays picklable. The world (companion/world/) is followed by version: knowledge is kept
by obstacle key across changes.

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
from companion.planning.adaptive import adapt, stalled_steps
from companion.planning.compiled_path import plan_paper_path
from companion.planning.compiled_step import minimise
from companion.planning.config import PlannerConfig
from companion.planning.costtogo import UNREACHED
from companion.planning.goal_term import GoalTerm
from companion.planning.memory import KnownObstacles
from companion.planning.objective import StepProblem
from companion.planning.profiles.profile import Profile
from companion.planning.validity import ValidityChecker
from companion.planning.visibility import SegmentTester
from companion.world import World

Bounds = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Step:
    """Outcome of one planning step. ``next_ne`` (2,) is where to go (the current position when
    no feasible candidate was found); ``phi`` is Φ at ``next_ne``. ``cost_to_go_m`` is the
    planner's own distance from the step's start to the goal (the `guided` route length over
    the obstacles known so far), NaN where that is just the straight line — progress checks
    should prefer it: leaving a cup moves away from the goal but closer along the route.
    ``time_s`` is NaN for a step taken inside a compiled whole path (its PlanResult has the
    total)."""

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
    """One agent on one leg: ``goal_ne`` (2,), optional map ``bounds`` (xmin, ymin, xmax, ymax)
    that every region is clipped to. The world (a :class:`~companion.world.World`, or an
    :class:`ObstacleSet` taken as a static world) is passed to every :meth:`step`; the planner
    follows its changes by version (see :meth:`sync`)."""

    def __init__(self, goal_ne, config: PlannerConfig, bounds: Bounds | None = None) -> None:
        self.goal = np.asarray(goal_ne, dtype=float).reshape(2)
        self.config = config
        self.bounds = None if bounds is None else np.asarray(bounds, dtype=float)
        self.profile: Profile = config.profile_spec
        self.goal_term: GoalTerm = self.profile.goal_term(self.goal, config.region_m, bounds)
        # the `memory`/`guided`/adaptive code always tested segments with the fast tester (its
        # violation counts differ): kept so the planned paths stay bit for bit the same
        self.fast_segments = self.profile.checks_segments and (self.profile.fast_segments or config.adaptive)
        self.known = KnownObstacles(config.sensing) if self.profile.uses_sensing else None
        self.history: list[float] = []  # the goal term at the agent, per step (adaptive weights)
        self.obstacles = ObstacleSet()
        self._world: World | None = None
        self._seen: tuple[str, int] | None = None
        self._budgeted: ObstacleSet | None = None
        self._tester: SegmentTester | None = None

    # ---- the world ---------------------------------------------------------------------------
    def sync(self, world: World | ObstacleSet) -> None:
        """Follow ``world`` to its current version (a no-op when already there). Incremental:
        knowledge is kept by obstacle key, so the goal term is updated only when the KNOWN set
        changed (its content digests); the whole-world segment tester and the budget set are
        rebuilt (O(zones), array work)."""
        if isinstance(world, ObstacleSet):
            if self._world is None or self._world.fences is not world or self._world.version:
                self._world = World(world)
            w = self._world
        else:
            w = self._world = world
        key = (w.uid, w.version)
        if key == self._seen:
            return
        self._seen = key
        obs = self.obstacles = w.obstacles
        budget = self.config.tracking_budget_m
        self._budgeted = replace(obs, margin_m=obs.margin_m + budget) if budget > 0 else None
        self._tester = SegmentTester(obs) if self.fast_segments else None
        if self.known is not None and self.known.rebase(obs, w.keys, w.digests, w.area_digest):
            self.goal_term.update(self.known.set)
            self.history.clear()  # h changed: progress is measured afresh

    def cost_to_go(self, point_ne, world: World | ObstacleSet | None = None) -> float:
        """The planner's own measure of how far ``point_ne`` (2,) is from the goal, metres:
        for `guided` the shortest route over the obstacles known so far, else |x − x_G|.
        A progress check (a flight loop's "stuck" rule) should use this: leaving a cup moves
        away from the goal in a straight line but closer along the route. ``world``: sync first."""
        if world is not None:
            self.sync(world)
        p = np.asarray(point_ne, dtype=float).reshape(1, 2)
        if self.goal_term.reports_route:
            h = float(self.goal_term.exact(p)[0])
            if np.isfinite(h):
                return h
        return float(np.hypot(*(p[0] - self.goal)))

    def exact_route(self, world: World | ObstacleSet, start_ne) -> np.ndarray | None:
        """The whole route (K, 2) from ``start_ne`` to the goal when every fence is known and the
        goal term can give it (`guided`, sensing "known": the visibility graph's shortest path,
        planning/visibility_index.py), else None — also None when the graph has no route (the
        caller then steps with cABC as before)."""
        route = getattr(self.goal_term, "route", None)
        if self.known is None or self.config.sensing != "known" or route is None:
            return None
        self.sync(world)
        return route(np.asarray(start_ne, dtype=float).reshape(2))

    # ---- one step ----------------------------------------------------------------------------
    def region(self, current: np.ndarray) -> np.ndarray:
        """R_k: the square of side ``region_m`` centred on ``current``, clipped to the bounds."""
        h = 0.5 * self.config.region_m
        box = np.array([current[0] - h, current[1] - h, current[0] + h, current[1] + h])
        if self.bounds is not None:
            box[:2] = np.maximum(box[:2], self.bounds[:2])
            box[2:] = np.minimum(box[2:], self.bounds[2:])
        return box

    def escaping(self, obs: ObstacleSet, current: np.ndarray) -> bool:
        """The step from ``current`` (2,) needs the escape rule: segments are checked and the
        position is inside the margin (outside every raw zone). One point: cheap."""
        return self.profile.checks_segments and obs.margin_m > 0 and bool(obs.in_margin(current[None])[0])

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
            res = minimise(prob, box[:2], box[2:], cfg.bees, cfg.iters, rng, cfg.scout_limit, cfg.engine)
            if res.feasible_found:
                break
        if res.feasible_found and prob.escape:
            what = "escape from the margin" if math.isinf(prob.escape_gain_m) else "escape from the margin (still inside it)"
            note = f"{note}; {what}" if note else what
        return res, note

    def step(self, world: World | ObstacleSet, current_ne, previous_ne=None, rng: np.random.Generator | None = None) -> Step:
        """One region-limited cABC step in ``world`` from ``current_ne`` (2,); ``previous_ne``
        feeds f3; ``rng`` is the only randomness."""
        if rng is None:
            raise ValueError("pass a numpy.random.Generator: the planner has no hidden randomness")
        t0 = time.perf_counter()
        self.sync(world)
        cfg, prof, term = self.config, self.profile, self.goal_term
        current = np.asarray(current_ne, dtype=float).reshape(2)
        previous = None if previous_ne is None else np.asarray(previous_ne, dtype=float).reshape(2)
        box = self.region(current)
        obs = self.obstacles.visible(box)
        escape = self.escaping(obs, current)
        if self.known is not None and self.known.sense(box):
            term.update(self.known.set)
            self.history.clear()  # h changed: progress is measured afresh
        goal_in = bool(box[0] <= self.goal[0] <= box[2] and box[1] <= self.goal[1] <= box[3])
        if goal_in and ValidityChecker(obs, prof.checks_segments, self._tester, escape).steps_valid(current, self.goal[None])[0]:
            return Step(self.goal.copy(), True, True, 0.0, 0, obs.count, time.perf_counter() - t0, "goal in region")
        term.prepare(box, obs, cfg.region_m)
        here = float(term(current[None])[0])
        if escape and term.reports_route and not here < UNREACHED:  # no route seen from the margin
            here = float(term.exact(current[None])[0])
        self.history.append(here)
        h_here = here if term.reports_route else float("nan")
        weights = cfg.weights
        if cfg.adaptive:
            clearance = float(np.min(obs.distances(current[None]))) - obs.margin_m if obs.count else float("inf")
            weights = adapt(cfg.weights, clearance, stalled_steps(self.history, cfg.region_m), cfg.region_m)
            if weights[0] == 0.0 and weights[1] == 0.0 and weights[2] == 0.0:
                weights = cfg.weights
        fast = SegmentTester(obs) if self.fast_segments else None
        problem = StepProblem(current, previous, self.goal, box, obs, weights, cfg.distance,
                              checker=ValidityChecker(obs, prof.checks_segments, fast, escape), goal_term=term,
                              step_weight=prof.step_weight, end_obstacles=self.end_obstacles(box))
        res, note = self.search(problem, box, rng)
        dt = time.perf_counter() - t0
        if not res.feasible_found:
            return Step(current.copy(), False, False, float("nan"), res.evaluations, obs.count, dt,
                        "no feasible candidate in the region", h_here)
        term.visit(current)
        return Step(res.x, False, True, res.phi, res.evaluations, obs.count, dt, note, h_here)


def _dedupe(path: np.ndarray) -> np.ndarray:
    """``path`` (K, 2) without consecutive repeated points."""
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(path[1:] != path[:-1], axis=1)
    return path[keep]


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
    obstacles: ObstacleSet | World,
    start_ne,
    goal_ne,
    config: PlannerConfig,
    rng: np.random.Generator,
    bounds: Bounds | None = None,
    check_reachable: bool = True,
    use_route: bool = True,
) -> PlanResult:
    """Plan a whole path offline by repeating :meth:`Planner.step` from the start.

    Ends with success when the goal is stepped onto, or with failure after M steps. With
    ``check_reachable`` a goal that no path can reach (start and goal in different connected
    parts of the free space) is reported at once instead of being looped on. ``obstacles`` may
    be a :class:`~companion.world.World` (an ObstacleSet is planned as a static world).

    With every fence known and a goal term that can give it (`guided`, sensing "known"), the
    plan is the visibility graph's route (:meth:`Planner.exact_route`), checked exactly, with
    no cABC step; ``use_route=False`` steps with cABC anyway (the method before issue 14, kept for
    the benchmark's before/after). Where the graph has no route the steps run as before."""
    from companion.planning.reachability import reachable

    world = World.of(obstacles)
    obstacles = world.obstacles
    start = np.asarray(start_ne, dtype=float).reshape(2)
    goal = np.asarray(goal_ne, dtype=float).reshape(2)
    check_scenario(obstacles, start, goal, bounds)
    t0 = time.perf_counter()
    planner = Planner(goal, config, bounds)
    route = planner.exact_route(world, start) if use_route else None
    if route is not None:  # every fence known: the visibility graph's route (issue 14), checked exactly
        from companion.planning.zone_index import ZoneIndex

        route = _dedupe(route)
        if len(route) < 2:
            return PlanResult(route, True, 0, 0.0, time.perf_counter() - t0, "goal reached")
        if bool(ZoneIndex(obstacles).clear(route[:-1], route[1:]).all()):
            return PlanResult(route, True, len(route) - 1, path_length(route), time.perf_counter() - t0,
                              "goal reached (the route over the known zones)")
    if check_reachable and not reachable(obstacles, start, goal, bounds):
        return PlanResult(start[None].copy(), False, 0, 0.0, time.perf_counter() - t0, "goal unreachable: no free path connects start and goal")
    fast = plan_paper_path(obstacles, start, goal, config, rng, bounds)
    if fast is not None:  # the same path from one compiled call (planning/compiled_path.py)
        path_a, success, steps, nxt, reached, feasible, phi, evals, visible, _ = fast
        stats_c = tuple(
            Step(nxt[i].copy(), bool(reached[i]), bool(feasible[i]), float(phi[i]), int(evals[i]), int(visible[i]),
                 float("nan"), "goal in region" if reached[i] else ("" if feasible[i] else "no feasible candidate in the region"))
            for i in range(int(steps)))
        why = "goal reached" if success else f"no arrival after {config.max_steps} steps (M)"
        return PlanResult(path_a, bool(success), int(steps), path_length(path_a), time.perf_counter() - t0, why, stats_c)
    path = [start]
    previous = None
    stats: list[Step] = []
    reason = f"no arrival after {config.max_steps} steps (M)"
    success = False
    for _ in range(config.max_steps):
        s = planner.step(world, path[-1], previous, rng)
        stats.append(s)
        if s.feasible and not np.array_equal(s.next_ne, path[-1]):
            previous = path[-1]
            path.append(s.next_ne)
        if s.reached_goal:
            success, reason = True, "goal reached"
            break
    p = np.asarray(path)
    return PlanResult(p, success, len(stats), path_length(p), time.perf_counter() - t0, reason, tuple(stats))
