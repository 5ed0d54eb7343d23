"""`beeline plan`: load a fence file, pose the problem, plan offline, print and write the result.

Kept apart from the CLI so scripts and tests can call :func:`run_plan` directly."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from companion.errors import ConfigError, FenceFileError, ScenarioError
from companion.geo.fences import FenceSet
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import MAX_OBSTACLES, PlannerConfig
from companion.planning.planner import PlanResult, plan_path

MISSION_SUFFIXES = (".plan", ".waypoints", ".txt", ".geojson", ".json")

#: Mission altitude (metres above home) of ``--out`` when neither ``--alt`` nor the input
#: mission gives one.
DEFAULT_ALT_M = 10.0


@dataclass(frozen=True)
class PlanRequest:
    """The options of ``beeline plan`` as given on the command line (strings unparsed).
    ``alt`` None: the input mission's own altitudes (relative to home), else
    :data:`DEFAULT_ALT_M`; a number: every waypoint at that altitude."""

    fences: str
    start: str | None = None
    goal: str | None = None
    weights: str = "1.0,0.2,0.03"
    profile: str = "guided"
    region: float = 10.0
    bees: int = 40
    iters: int = 8
    max_steps: int = 200
    margin: float = 0.0
    distance: str = "ray"
    seed: int = 0
    out: str | None = None
    alt: float | None = None  # None: the input mission's own altitudes, else DEFAULT_ALT_M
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


def prepare(req: PlanRequest) -> tuple[FenceSet, ObstacleSet, np.ndarray, PlannerConfig]:
    """Returns the fence set, the obstacles, the stops (K, 2) — start, intermediate waypoints,
    goal — and the config. A mission file without start/goal is flown from its first waypoint
    (or its home, the origin) through its waypoints in order.

    Validates everything before any planning or writing (SPEC §8: nothing half-written, no
    directory created): options first, then the file, then the problem."""
    fs, obstacles, stops, _alts, cfg = prepare_stops(req)
    return fs, obstacles, stops, cfg


def prepare_stops(req: PlanRequest) -> tuple[FenceSet, ObstacleSet, np.ndarray, list[float | None], PlannerConfig]:
    """:func:`prepare` plus each stop's altitude (metres above home) from the input mission
    (None for a stop the mission does not place: a --start/--goal, a scenario's start/goal, home)."""
    from companion.fileio import check_output_path
    from companion.geo.formats import load_fences, load_mission

    if req.out is not None and not req.out.lower().endswith(MISSION_SUFFIXES):
        raise ConfigError(f"--out {req.out}: use a .plan, .waypoints or .geojson file")
    if req.plot is not None and not req.plot.lower().endswith(".png"):
        raise ConfigError(f"--plot {req.plot}: use a .png file")
    if req.alt is not None and not (isinstance(req.alt, (int, float)) and math.isfinite(req.alt)):
        raise ConfigError(f"--alt must be finite, got {req.alt!r}")
    check_seed(req.seed)
    for option, path in (("--out", req.out), ("--plot", req.plot), ("--out", fence_sibling(req.out))):
        if path is not None:
            check_output_path(path, option)
    cfg = PlannerConfig(
        bees=req.bees, iters=req.iters, max_steps=req.max_steps, region_m=req.region, weights=parse_weights(req.weights),
        distance=req.distance, margin_m=req.margin, profile=req.profile, sensing=req.sensing,  # type: ignore[arg-type]
    )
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


def path_altitudes(path: np.ndarray, stops: np.ndarray, stop_alts: list[float | None], default_m: float) -> list[float]:
    """One altitude (metres above home) per point of ``path`` (K, 2), which runs through
    ``stops`` in order: each stop keeps its own altitude (``default_m`` where it has none); a
    point between two stops flies at the higher of the two, so a climb is done before the leg
    and a descent at its end."""
    alts = [default_m if a is None else float(a) for a in stop_alts]
    out: list[float] = []
    k = 0  # the stop the path is flying from
    for p in np.asarray(path, dtype=float).reshape(-1, 2):
        if k + 1 < len(stops) and np.allclose(p, stops[k + 1], atol=1e-9, rtol=0):
            k += 1
            out.append(alts[k])
        elif np.allclose(p, stops[k], atol=1e-9, rtol=0):
            out.append(alts[k])
        else:
            out.append(max(alts[k], alts[min(k + 1, len(alts) - 1)]))
    return out


@dataclass(frozen=True)
class Crossing:
    """A path segment that breaks a fence: leg ``leg`` (1-based) from ``a`` to ``b`` crosses
    ``zone`` (a description naming its index and name, or the operating area)."""

    leg: int
    a: np.ndarray
    b: np.ndarray
    zone: str

    def describe(self, fences: str = "") -> str:
        src = f"{fences}: " if fences else ""
        return (f"{src}leg {self.leg} ({self.a[0]:.2f}, {self.a[1]:.2f}) -> ({self.b[0]:.2f}, {self.b[1]:.2f}) "
                f"crosses {self.zone}")


def _zone_label(fs: FenceSet, i: int, margin_m: float) -> str:
    z = fs.zones[i]
    name = f" {z.name!r}" if z.name else ""
    grown = f" (inflated by the {margin_m:g} m margin)" if margin_m > 0 else ""
    return f"zone {i}{name}{grown}"


def exclusion_columns(fs: FenceSet) -> list[int]:
    """Zone index (in ``fs.zones``) of each obstacle column of ``ObstacleSet.from_fences(fs)``
    (its order: axis-aligned rectangles, other polygons, circles)."""
    rects = [i for i, z in enumerate(fs.zones) if z.role == "exclusion" and z.kind != "circle" and z.is_axis_rect]
    polys = [i for i, z in enumerate(fs.zones) if z.role == "exclusion" and z.kind != "circle" and not z.is_axis_rect]
    circles = [i for i, z in enumerate(fs.zones) if z.role == "exclusion" and z.kind == "circle"]
    return rects + polys + circles


def path_crossings(fs: FenceSet, obstacles: ObstacleSet, path: np.ndarray) -> list[Crossing]:
    """Every segment of ``path`` (K, 2) that crosses an inflated exclusion zone of ``obstacles``
    (built from ``fs``) or leaves the operating area (the inclusion zones, else ``fs.bounds``):
    the check every exported path passes, whatever profile planned it."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return []
    a, b = p[:-1], p[1:]
    clear = obstacles.segments_clear(a, b)
    bounds = fs.bounds
    if bounds is not None and not obstacles.has_inclusion:
        x0, y0, x1, y1 = bounds  # a box is convex: a segment between two points inside stays inside
        inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        clear = clear & inside[:-1] & inside[1:]
    if clear.all():
        return []
    cols = exclusion_columns(fs)
    incl = [i for i, z in enumerate(fs.zones) if z.role == "inclusion"]
    out = []
    for k in np.flatnonzero(~clear):
        hits = np.flatnonzero(obstacles.segment_hits(a[k], b[k][None])[0]) if obstacles.count else []
        if len(hits):
            j = int(hits[0])
            label = _zone_label(fs, cols[j], obstacles.margin_m) if j < len(cols) else f"obstacle {j}"
        elif incl:
            label = "the operating area (inclusion zone " + ", ".join(str(i) for i in incl) + ")"
        else:
            label = f"the operating area (map bounds {[float(v) for v in bounds]})" if bounds is not None else "the operating area"
        out.append(Crossing(int(k) + 1, a[k].copy(), b[k].copy(), label))
    return out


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

    Returns 0 when the goal was reached by a path clear of every inflated zone and inside the
    operating area, 1 otherwise; raises BeelineError on bad input. Whatever the profile, a path
    with a crossing segment is never written to ``--out`` (one line on stderr names the leg and
    the zone; with ``--out`` nothing at all is written); a ``--plot`` without ``--out`` marks
    the crossing segments in red."""
    stdout = stdout or sys.stdout
    fs, obstacles, stops, stop_alts, cfg = prepare_stops(req)
    from companion.planning.planner import check_scenario

    try:
        for a, b in zip(stops[:-1], stops[1:]):
            check_scenario(obstacles, a, b, fs.bounds)
    except ScenarioError as exc:
        raise ScenarioError(f"{req.fences}: {exc}") from None
    result = plan_legs(obstacles, stops, cfg, np.random.default_rng(req.seed), fs.bounds, shortcut=req.shortcut_on)
    crossings = path_crossings(fs, obstacles, result.path)
    refused = bool(crossings) and req.out is not None
    wrote: list[str] = []
    if req.out is not None and result.success and not crossings:  # a path that does not arrive is no mission
        from companion.geo.formats import save_fences, save_mission

        alts = path_altitudes(result.path, stops, stop_alts, DEFAULT_ALT_M) if req.alt is None else None
        alt = alts[1:] if alts is not None else float(req.alt)  # type: ignore[arg-type]
        from companion.geo.formats.convert import with_operating_area

        export = with_operating_area(fs)
        sibling = fence_sibling(req.out)
        save_mission(req.out, result.path[1:], fs.frame, alt, fences=None if sibling else export)
        wrote.append(req.out)
        if sibling and export.zones:
            save_fences(export, sibling)
            wrote.append(sibling)
    if req.plot is not None and not refused:
        from companion.plotting import plot_scenario

        plot_scenario(fs, req.plot, margin_m=cfg.margin_m, path=result.path, region_m=cfg.region_m,
                      title=_title(req, cfg, result), crossings=[(c.a, c.b) for c in crossings])
        wrote.append(req.plot)
    if fmt == "json":
        stdout.write(json.dumps(result.to_json()) + "\n")
    else:
        stdout.write(_text(req, cfg, result, wrote))
    if crossings:
        more = f" (and {len(crossings) - 1} more segment(s))" if len(crossings) > 1 else ""
        verb = "not written" if req.out is not None else "unsafe"
        print(f"error: {req.out or 'path'} {verb}: {crossings[0].describe(req.fences)}{more}", file=sys.stderr)
        return 1
    if req.out is not None and req.out not in wrote:
        print(f"note: {req.out} not written: the plan did not reach the goal", file=sys.stderr)
    return 0 if result.success else 1


def _title(req: PlanRequest, cfg: PlannerConfig, r: PlanResult) -> str:
    w = ", ".join(f"{x:g}" for x in cfg.weights)
    state = f"reached in {r.steps} steps, {r.length_m:.1f} m" if r.success else r.reason
    return f"{req.fences}  ω = ({w}), {cfg.profile}: {state}"


def _text(req: PlanRequest, cfg: PlannerConfig, r: PlanResult, wrote: list[str]) -> str:
    lines = [
        f"{'reached the goal' if r.success else 'did not reach the goal'}: {r.reason}",
        f"steps {r.steps}, path {r.length_m:.2f} m, {len(r.path)} points, planning {r.time_s * 1000:.1f} ms",
        f"planner: profile {cfg.profile}, sensing {cfg.sensing}, N={cfg.bees}, I={cfg.iters}, M={cfg.max_steps}, "
        f"region {cfg.region_m:g} m, weights {cfg.weights}, margin {cfg.margin_m:g} m, seed {req.seed}, "
        f"shortcut {'on' if req.shortcut_on else 'off'}",
    ]
    lines.extend(f"wrote {w}" for w in wrote)
    return "\n".join(lines) + "\n"
