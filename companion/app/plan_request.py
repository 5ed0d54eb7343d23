"""``beeline plan``'s request: the options as given (strings unparsed, defaults from
companion/defaults.py) and the problem they pose — the fence set, the stops and the planner
config — validated before anything is planned or written."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from companion import defaults

if TYPE_CHECKING:
    import numpy as np

    from companion.geo.fences import FenceSet
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.config import PlannerConfig

#: What ``--out`` writes.
MISSION_SUFFIXES = (".plan", ".waypoints", ".txt", ".geojson", ".json")


@dataclass(frozen=True)
class PlanRequest:
    """The options of ``beeline plan`` as given on the command line (strings unparsed).
    ``alt`` None: the input mission's own altitudes (relative to home), else
    :data:`~companion.defaults.MISSION_ALT_M`; a number: every waypoint at that altitude."""

    fences: str
    start: str | None = None
    goal: str | None = None
    weights: str = defaults.WEIGHTS_TEXT
    profile: str = defaults.PROFILE
    region: float = defaults.REGION_M
    bees: int = defaults.BEES
    iters: int = defaults.ITERS
    max_steps: int = defaults.MAX_STEPS
    margin: float = defaults.PLAN_MARGIN_M
    distance: str = defaults.DISTANCE
    seed: int = defaults.SEED
    out: str | None = None
    alt: float | None = None  # None: the input mission's own altitudes, else MISSION_ALT_M
    plot: str | None = None
    sensing: str = defaults.PLAN_SENSING
    shortcut: bool | None = None  # None: on for every profile but `paper`

    @property
    def shortcut_on(self) -> bool:
        return self.profile != "paper" if self.shortcut is None else bool(self.shortcut)

    def planner_config(self) -> PlannerConfig:
        """The offline planner with these options (:func:`~companion.app.configs.offline_planner_config`)."""
        from companion.app.configs import offline_planner_config

        return offline_planner_config(bees=self.bees, iters=self.iters, max_steps=self.max_steps, region_m=self.region,
                                      weights=self.weights, distance=self.distance, margin_m=self.margin,
                                      profile=self.profile, sensing=self.sensing)


def prepare_stops(req: PlanRequest) -> tuple[FenceSet, ObstacleSet, np.ndarray, list[float | None], PlannerConfig]:
    """The fence set, the obstacles, the stops (K, 2) — start, intermediate waypoints, goal —
    each stop's altitude (metres above home) from the input mission (None for a stop the mission
    does not place: a --start/--goal, a scenario's start/goal, home) and the config. A mission
    file without start/goal is flown from its first waypoint (or its home, the origin) through
    its waypoints in order.

    Validates everything before any planning or writing (SPEC §8: nothing half-written, no
    directory created): options first, then the file, then the problem."""
    import numpy as np

    from companion.errors import ConfigError, FenceFileError, ScenarioError
    from companion.fileio import check_output_path
    from companion.geo.formats import load_fences, load_mission
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.offline import check_seed, check_zone_limit, parse_point

    if req.out is not None and not req.out.lower().endswith(MISSION_SUFFIXES):
        raise ConfigError(f"--out {req.out}: use a .plan, .waypoints or .geojson file")
    if req.plot is not None and not req.plot.lower().endswith(".png"):
        raise ConfigError(f"--plot {req.plot}: use a .png file")
    if req.alt is not None:  # the altitude written into the mission: the same range a flight takes
        from companion.flight.fly_input import ALT_RANGE_M, check_range

        check_range(req.alt, "--alt", *ALT_RANGE_M, unit="m")
    check_seed(req.seed)
    for option, path in (("--out", req.out), ("--plot", req.plot), ("--out", fence_sibling(req.out))):
        if path is not None:
            check_output_path(path, option)
    cfg = req.planner_config()
    try:
        fs = load_fences(req.fences)
    except FenceFileError as first:  # a mission-only file (a QGC WPL mission) is planned too
        try:
            fs = load_mission(req.fences)
        except FenceFileError:
            raise first from None
    check_zone_limit(fs, req.fences)
    start = parse_point(req.start, "start", fs) if req.start else fs.start_ne
    goal = parse_point(req.goal, "goal", fs) if req.goal else fs.goal_ne
    via = np.zeros((0, 2))
    wps = fs.waypoints_ne
    walts: list[float | None] = list(fs.altitudes_m) if len(fs.altitudes_m) == len(wps) else [None] * len(wps)
    start_alt = goal_alt = None
    via_alts: list[float | None] = []
    if len(wps) and (start is None or goal is None):
        if start is None:
            if req.goal is not None or len(wps) > 1:
                start, start_alt, wps, walts = wps[0], walts[0], wps[1:], walts[1:]
            else:
                start = np.zeros(2)
        if goal is None and len(wps):
            goal, goal_alt, wps, walts = wps[-1], walts[-1], wps[:-1], walts[:-1]
        via, via_alts = wps, walts
    if start is None:
        raise ScenarioError(f"{req.fences}: no start in the file; give --start")
    if goal is None:
        raise ScenarioError(f"{req.fences}: no goal in the file; give --goal")
    stops = np.vstack([np.asarray(start, float)[None], np.asarray(via, float).reshape(-1, 2), np.asarray(goal, float)[None]])
    if req.out is not None and fs.frame is None and not req.out.lower().endswith(".json"):
        raise ConfigError(f"--out {req.out}: {req.fences} is a local scenario without an 'origin', so it cannot be placed on the map")
    from companion.geo.nearby import crop_to_route

    fs, stops = crop_to_route(fs, stops)  # a national no-fly file: only the zones near the route
    obstacles = ObstacleSet.from_fences(fs, margin_m=cfg.margin_m)
    return fs, obstacles, stops, [start_alt, *via_alts, goal_alt], cfg


def fence_sibling(out: str | None) -> str | None:
    """Where ``--out FILE.waypoints`` puts its fences: QGC WPL missions cannot hold fence items
    (ground stations upload them as a separate fence file), so they go to ``FILE.fence.waypoints``."""
    if out is None or not out.lower().endswith((".waypoints", ".txt")):
        return None
    stem, dot, ext = out.rpartition(".")
    return f"{stem}.fence.{ext}"
