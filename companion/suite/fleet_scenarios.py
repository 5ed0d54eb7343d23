"""Random fleet scenarios on the benchmark suite's maps (issue 13): the 210-map suite of
:mod:`companion.suite.generator` (its default seed, the one ``beeline bench`` flies) with 3..8
vehicles each, as scenario dicts ready to write to a file (companion/fleet/scenario.py's format).

Every start and goal lies inside the bounds by at least :data:`BOUNDS_CLEAR_M`, at least
:data:`OBSTACLE_CLEAR_M` outside every obstacle (the flight margin is 2 m), starts pairwise and
goals pairwise at least :data:`POINT_GAP_M` apart, each goal at least :data:`MIN_TRIP_M` from its
start and reachable with the flight margin (visibility graph). Maps are taken in a seeded order;
a map where the draws fail :data:`MAX_DRAWS` times is skipped. Scenario k depends only on the
seed and its map (``SeedSequence([seed, map index])``): the same seed gives the same list, and
a smaller ``count`` gives its prefix.
"""

from __future__ import annotations

import numpy as np

from companion import defaults
from companion.geo.obstacles import ObstacleSet
from companion.suite.generator import SuiteMap, generate_suite

BOUNDS_CLEAR_M = 3.0
OBSTACLE_CLEAR_M = 4.0
POINT_GAP_M = 15.0
MIN_TRIP_M = 30.0
FLIGHT_MARGIN_M = 2.0
MIN_VEHICLES, MAX_VEHICLES = 3, 8
#: Draws of one point before the map is given up.
MAX_DRAWS = 300
#: Where the maps (which have no origin) are placed: map #1's origin.
ORIGIN = (47.3977, 8.5456, 488.0)


def _draw_point(rng: np.random.Generator, m: SuiteMap, raw: ObstacleSet, taken: list[np.ndarray],
                ok=lambda p: True) -> np.ndarray | None:
    x0, y0, x1, y1 = m.bounds
    c = BOUNDS_CLEAR_M
    for _ in range(MAX_DRAWS):
        p = np.round(rng.uniform((x0 + c, y0 + c), (x1 - c, y1 - c)), 2)
        if raw.count and float(raw.distances(p).min()) < OBSTACLE_CLEAR_M:
            continue
        if any(float(np.hypot(*(p - q))) < POINT_GAP_M for q in taken):
            continue
        if ok(p):
            return p
    return None


def fleet_on_map(m: SuiteMap, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """3..8 (start, goal) pairs on the map meeting the module's rules, or None."""
    from companion.planning.visibility import GoalGraph

    raw = ObstacleSet.from_rects(m.rects, margin_m=0.0)
    flight = ObstacleSet.from_rects(m.rects, margin_m=FLIGHT_MARGIN_M)
    n = int(rng.integers(MIN_VEHICLES, MAX_VEHICLES + 1))
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    for _ in range(n):
        s = _draw_point(rng, m, raw, starts)
        if s is None:
            return None

        def reachable_from(g: np.ndarray, s: np.ndarray = s) -> bool:
            if float(np.hypot(*(g - s))) < MIN_TRIP_M:
                return False
            return bool(np.isfinite(GoalGraph.build(flight, g, m.bounds).cost(s[None])[0]))

        g = _draw_point(rng, m, raw, goals, reachable_from)
        if g is None:
            return None
        starts.append(s)
        goals.append(g)
    return list(zip(starts, goals))


def fleet_scenario(m: SuiteMap, pairs: list[tuple[np.ndarray, np.ndarray]], name: str) -> dict:
    """The scenario dict of ``pairs`` on map ``m`` (vehicle 1's start and goal also at the top)."""
    vehicles = [{"start": s.tolist(), "goal": g.tolist()} for s, g in pairs]
    return {"name": name, "description": f"{len(pairs)} vehicles on suite map {m.name}", "suite_map": m.name,
            "frame": "local_ned", "origin": list(ORIGIN), "bounds": [float(b) for b in m.bounds],
            "start": vehicles[0]["start"], "goal": vehicles[0]["goal"],
            "obstacles": np.asarray(m.rects, dtype=float).round(4).tolist(),
            "separation_m": defaults.SEPARATION_M, "vehicles": vehicles}


def random_fleet_scenarios(count: int = 50, seed: int = 0) -> list[dict]:
    """``count`` fleet scenarios (fewer only if the suite runs out of usable maps); see the module."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an integer >= 0, got {count!r}")
    maps = generate_suite()
    order = np.random.default_rng(np.random.SeedSequence([seed, 13])).permutation(len(maps))
    out: list[dict] = []
    for i in order:
        if len(out) >= count:
            break
        m = maps[int(i)]
        pairs = fleet_on_map(m, np.random.default_rng(np.random.SeedSequence([seed, int(i)])))
        if pairs is not None:
            out.append(fleet_scenario(m, pairs, f"fleet-{len(out):03d}-{m.name}"))
    return out
