"""`beeline plan`: load a fence file, pose the problem, plan offline, print and write the result.

Kept apart from the CLI so scripts and tests can call :func:`run_plan` directly."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from companion.errors import ConfigError, ScenarioError
from companion.geo.fences import FenceSet
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import MAX_OBSTACLES, PlannerConfig
from companion.planning.planner import PlanResult, plan_path

MISSION_SUFFIXES = (".plan", ".waypoints", ".txt", ".geojson", ".json")


@dataclass(frozen=True)
class PlanRequest:
    """The options of ``beeline plan`` as given on the command line (strings unparsed)."""

    fences: str
    start: str | None = None
    goal: str | None = None
    weights: str = "1.0,0.2,0.03"
    profile: str = "paper"
    region: float = 10.0
    bees: int = 40
    iters: int = 8
    max_steps: int = 200
    margin: float = 0.0
    distance: str = "ray"
    seed: int = 0
    out: str | None = None
    alt: float = 10.0
    plot: str | None = None
    sensing: str = "region"
    shortcut: bool | None = None  # None: on for every profile but `paper`

    @property
    def shortcut_on(self) -> bool:
        return self.profile != "paper" if self.shortcut is None else bool(self.shortcut)


def parse_weights(text: str) -> tuple[float, float, float]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        w = tuple(float(p) for p in parts)
    except ValueError:
        raise ConfigError(f"--weights: expected three numbers w1,w2,w3, got {text!r}") from None
    if len(w) != 3:
        raise ConfigError(f"--weights: expected three numbers w1,w2,w3, got {text!r}")
    return w  # type: ignore[return-value]


def check_seed(seed: object, option: str = "--seed") -> int:
    """A seed of ``numpy.random.default_rng``: an integer >= 0 (numpy refuses negative ones)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"{option} must be an integer >= 0, got {seed!r}")
    return int(seed)


def check_zone_limit(fences: FenceSet, source: str) -> None:
    """Refuse a fence set with more zones than the planner takes (:data:`MAX_OBSTACLES`)."""
    n = len(fences.zones)
    if n > MAX_OBSTACLES:
        raise ConfigError(f"{source}: {n} zones; the planner takes at most {MAX_OBSTACLES} (merge or crop the zones)")


def parse_point(text: str, what: str, fences: FenceSet) -> np.ndarray:
    """``X,Y`` metres for a local scenario, ``LAT,LON`` for a geographic file; ``ne:``/``ll:`` force."""
    raw = text.strip()
    mode = None
    if raw[:3].lower() in ("ne:", "ll:"):
        mode, raw = raw[:2].lower(), raw[3:]
    parts = [p.strip() for p in raw.split(",")]
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise ConfigError(f"--{what}: expected two numbers X,Y or LAT,LON, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"--{what}: numbers must be finite, got {text!r}")
    geographic = fences.frame is not None and fences.bounds is None
    if mode == "ll" or (mode is None and geographic):
        if fences.frame is None:
            raise ConfigError(f"--{what}: {text!r} is LAT,LON but {fences.source or 'the file'} has no geographic origin")
        if not (-90 <= a <= 90 and -180 <= b <= 180):
            raise ConfigError(f"--{what}: {text!r} is not a valid LAT,LON")
        return fences.frame.to_local(np.array([a]), np.array([b]))[0]
    return np.array([a, b])


def prepare(req: PlanRequest) -> tuple[FenceSet, ObstacleSet, np.ndarray, np.ndarray, PlannerConfig]:
    """Returns the fence set, the obstacles, the stops (K, 2) — start, intermediate waypoints,
    goal — and the config. A mission file without start/goal is flown from its first waypoint
    (or its home, the origin) through its waypoints in order."""
    """Validate everything before any planning or writing (SPEC §8: nothing half-written, no
    directory created): options first, then the file, then the problem."""
    from companion.fileio import check_output_path
    from companion.geo.formats import load_fences

    if req.out is not None and not req.out.lower().endswith(MISSION_SUFFIXES):
        raise ConfigError(f"--out {req.out}: use a .plan, .waypoints or .geojson file")
    if req.plot is not None and not req.plot.lower().endswith(".png"):
        raise ConfigError(f"--plot {req.plot}: use a .png file")
    if not (isinstance(req.alt, (int, float)) and math.isfinite(req.alt)):
        raise ConfigError(f"--alt must be finite, got {req.alt!r}")
    check_seed(req.seed)
    for option, path in (("--out", req.out), ("--plot", req.plot)):
        if path is not None:
            check_output_path(path, option)
    cfg = PlannerConfig(
        bees=req.bees, iters=req.iters, max_steps=req.max_steps, region_m=req.region, weights=parse_weights(req.weights),
        distance=req.distance, margin_m=req.margin, profile=req.profile, sensing=req.sensing,  # type: ignore[arg-type]
    )
    fs = load_fences(req.fences)
    check_zone_limit(fs, req.fences)
    start = parse_point(req.start, "start", fs) if req.start else fs.start_ne
    goal = parse_point(req.goal, "goal", fs) if req.goal else fs.goal_ne
    via = np.zeros((0, 2))
    wps = fs.waypoints_ne
    if len(wps) and (start is None or goal is None):
        if start is None:
            start, wps = (wps[0], wps[1:]) if req.goal is not None or len(wps) > 1 else (np.zeros(2), wps)
        if goal is None and len(wps):
            goal, wps = wps[-1], wps[:-1]
        via = wps
    if start is None:
        raise ScenarioError(f"{req.fences}: no start in the file; give --start")
    if goal is None:
        raise ScenarioError(f"{req.fences}: no goal in the file; give --goal")
    stops = np.vstack([np.asarray(start, float)[None], np.asarray(via, float).reshape(-1, 2), np.asarray(goal, float)[None]])
    if req.out is not None and fs.frame is None and not req.out.lower().endswith(".json"):
        raise ConfigError(f"--out {req.out}: {req.fences} is a local scenario without an 'origin', so it cannot be placed on the map")
    obstacles = ObstacleSet.from_fences(fs, margin_m=cfg.margin_m)
    return fs, obstacles, stops, cfg


def shortcut_result(r: PlanResult, obstacles: ObstacleSet) -> PlanResult:
    """``r`` with its path shortcut (planning/shortcut.py): same ends, every segment clear."""
    from dataclasses import replace

    from companion.planning.planner import path_length
    from companion.planning.shortcut import shortcut

    p = shortcut(r.path, obstacles)
    return replace(r, path=p, length_m=path_length(p))


def plan_legs(obstacles: ObstacleSet, stops: np.ndarray, cfg: PlannerConfig, rng: np.random.Generator, bounds=None,
              shortcut: bool = False) -> PlanResult:
    """Plan stop to stop (K, 2) with one generator; stops at the first leg that fails. With
    ``shortcut`` each arrived leg is shortcut (the stops themselves are always kept)."""
    results = []
    for a, b in zip(stops[:-1], stops[1:]):
        r = plan_path(obstacles, a, b, cfg, rng, bounds)
        if shortcut and r.success:
            r = shortcut_result(r, obstacles)
        results.append(r)
        if not r.success:
            break
    if len(results) == 1:
        return results[0]
    path = np.vstack([results[0].path] + [r.path[1:] for r in results[1:]])
    last = results[-1]
    reason = last.reason if not last.success else f"all {len(results)} legs reached"
    if not last.success:
        reason = f"leg {len(results)} of {len(stops) - 1}: {last.reason}"
    return PlanResult(path, last.success and len(results) == len(stops) - 1, sum(r.steps for r in results),
                      float(sum(r.length_m for r in results)), float(sum(r.time_s for r in results)), reason,
                      tuple(s for r in results for s in r.step_stats))


def run_plan(req: PlanRequest, fmt: str = "text", stdout=None) -> int:
    """Plan, print (``text`` or one ``json`` object) and write ``--out`` / ``--plot``.
    Returns 0 when the goal was reached, 1 otherwise; raises BeelineError on bad input."""
    stdout = stdout or sys.stdout
    fs, obstacles, stops, cfg = prepare(req)
    from companion.planning.planner import check_scenario

    try:
        for a, b in zip(stops[:-1], stops[1:]):
            check_scenario(obstacles, a, b, fs.bounds)
    except ScenarioError as exc:
        raise ScenarioError(f"{req.fences}: {exc}") from None
    result = plan_legs(obstacles, stops, cfg, np.random.default_rng(req.seed), fs.bounds, shortcut=req.shortcut_on)
    wrote_out = False
    if req.out is not None and result.success:  # a path that does not arrive is no mission
        from companion.geo.formats import save_mission

        save_mission(req.out, result.path[1:], fs.frame, req.alt, fences=fs)
        wrote_out = True
    if req.plot is not None:
        from companion.plotting import plot_scenario

        plot_scenario(fs, req.plot, margin_m=cfg.margin_m, path=result.path, region_m=cfg.region_m,
                      title=_title(req, cfg, result))
    if fmt == "json":
        stdout.write(json.dumps(result.to_json()) + "\n")
    else:
        stdout.write(_text(req, cfg, result, wrote_out))
    if req.out is not None and not wrote_out:
        print(f"note: {req.out} not written: the plan did not reach the goal", file=sys.stderr)
    return 0 if result.success else 1


def _title(req: PlanRequest, cfg: PlannerConfig, r: PlanResult) -> str:
    w = ", ".join(f"{x:g}" for x in cfg.weights)
    state = f"reached in {r.steps} steps, {r.length_m:.1f} m" if r.success else r.reason
    return f"{req.fences}  ω = ({w}), {cfg.profile}: {state}"


def _text(req: PlanRequest, cfg: PlannerConfig, r: PlanResult, wrote_out: bool) -> str:
    lines = [
        f"{'reached the goal' if r.success else 'did not reach the goal'}: {r.reason}",
        f"steps {r.steps}, path {r.length_m:.2f} m, {len(r.path)} points, planning {r.time_s * 1000:.1f} ms",
        f"planner: profile {cfg.profile}, sensing {cfg.sensing}, N={cfg.bees}, I={cfg.iters}, M={cfg.max_steps}, "
        f"region {cfg.region_m:g} m, weights {cfg.weights}, margin {cfg.margin_m:g} m, seed {req.seed}, "
        f"shortcut {'on' if req.shortcut_on else 'off'}",
    ]
    if wrote_out:
        lines.append(f"wrote {req.out}")
    if req.plot:
        lines.append(f"wrote {req.plot}")
    return "\n".join(lines) + "\n"
