"""`beeline bench scale` (issue 14): how planning grows with the zone count.

Maps from :func:`~companion.suite.scale_maps.scale_map`: Z rectangles on a square whose side
grows from 100 m at 20 zones to 5 km at 10 000 (side = 100 m × (Z/20)^(log 50 / log 500)),
start and goal near opposite corners, margin 2 m. Per size:

- the offline plan with every fence known (`guided`, sensing known: leg + shortcut + the export
  check ``path_crossings``), wall time, and its peak Python memory (tracemalloc, a second run);
- its length against the straight line and — where the dense graph still fits (≤ 300 zones) —
  against the exact optimum, and above that against plain A* on the same sparse graph
  (``weight`` 1: the graph's optimum; the plan uses weighted A*);
- the dense graph's build (what the `guided` cost-to-go built before), time and peak memory,
  where it fits (≤ 200 zones here; from ~1 000 it runs out of memory);
- flight steps: ``Planner.step`` of `guided` with every fence known from the start along the
  route (p50/p99 ms over :data:`FLIGHT_STEPS` steps after the first, which builds the index).

The fitted exponent is the least-squares slope of log(time) against log(zones).
"""

from __future__ import annotations

import json
import math
import time
import tracemalloc

import numpy as np

ZONES = (20, 50, 100, 200, 1000, 2000, 5000, 10_000)
QUICK_ZONES = (20, 100, 200, 1000, 2000)
DENSE_MAX = 200  # the dense build at 300+ zones takes gigabytes (its segment prefilter is pairs × zones)
OPTIMUM_DENSE_MAX = 200
FLIGHT_STEPS = 40


def side_for(zones: int) -> float:
    """The map side (m): 100 m at 20 zones, 5 km at 10 000, log-linear between."""
    return 100.0 * (zones / 20.0) ** (math.log(50.0) / math.log(500.0))


def _peak(fn) -> tuple[float, object]:
    """(peak traced memory MB, result) of ``fn()``."""
    tracemalloc.start()
    try:
        out = fn()
        return tracemalloc.get_traced_memory()[1] / 1e6, out
    finally:
        tracemalloc.stop()


def measure(zones: int, seed: int = 0, dense: bool = True, flight: bool = True) -> dict:
    """Every number of one map size (see the module docstring)."""
    from companion.geo.fences import FenceSet, rect_zone
    from companion.planning.config import PlannerConfig
    from companion.planning.offline import path_crossings, plan_legs
    from companion.planning.planner import Planner
    from companion.planning.visibility import GoalGraph
    from companion.planning.visibility_index import VisibilityIndex
    from companion.suite.scale_maps import scale_map

    side = side_for(zones)
    m = scale_map(zones, side, seed)
    obs = m.obstacles()
    fs = FenceSet(zones=tuple(rect_zone(*r) for r in m.rects), bounds=m.bounds)
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=m.margin_m)
    stops = np.vstack([m.start, m.goal])

    def plan():
        r = plan_legs(obs, stops, cfg, np.random.default_rng(seed), m.bounds, shortcut=True)
        return r, path_crossings(fs, obs, r.path)

    t0 = time.perf_counter()
    r, crossings = plan()
    plan_s = time.perf_counter() - t0
    plan_mb, _ = _peak(plan)
    straight = float(np.hypot(*(m.goal - m.start)))
    row: dict[str, object] = {"zones": int(len(m.rects)), "side_m": side, "success": bool(r.success), "crossings": len(crossings),
           "plan_ms": 1e3 * plan_s, "plan_peak_mb": plan_mb, "length_m": float(r.length_m),
           "ratio_straight": float(r.length_m) / straight, "waypoints": int(len(r.path))}
    if zones <= OPTIMUM_DENSE_MAX:
        g = GoalGraph.build(obs, m.goal, m.bounds)
        row["ratio_optimum"] = float(r.length_m) / float(g.cost(m.start[None])[0])
        row["optimum_from"] = "dense graph"
    else:
        idx = VisibilityIndex(obs, m.bounds)
        exact, _ = idx.route(m.start, m.goal, weight=1.0)
        row["ratio_optimum"] = float(r.length_m) / exact
        row["optimum_from"] = "sparse graph, plain A*"
    if dense and zones <= DENSE_MAX:
        t0 = time.perf_counter()
        GoalGraph.build(obs, m.goal, m.bounds)
        row["dense_ms"] = 1e3 * (time.perf_counter() - t0)
        row["dense_peak_mb"] = _peak(lambda: GoalGraph.build(obs, m.goal, m.bounds))[0]
    if flight:
        planner = Planner(m.goal, cfg, m.bounds)
        rng = np.random.default_rng(seed)
        cur, prev = m.start.copy(), None
        ts = []
        for _ in range(FLIGHT_STEPS + 1):
            t0 = time.perf_counter()
            s = planner.step(obs, cur, prev, rng)
            ts.append(time.perf_counter() - t0)
            if s.reached_goal or not s.feasible:
                break
            prev, cur = cur, s.next_ne
        rest = np.array(ts[1:]) * 1e3
        row["step_first_ms"] = 1e3 * ts[0]
        row["step_p50_ms"] = float(np.median(rest)) if len(rest) else float("nan")
        row["step_p99_ms"] = float(np.percentile(rest, 99)) if len(rest) else float("nan")
    return row


def fitted_exponent(zones, values) -> float:
    """Least-squares slope of log(values) against log(zones) (NaN with fewer than 2 points)."""
    z = np.asarray(zones, dtype=float)
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v) & (v > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(z[ok]), np.log(v[ok]), 1)[0])


def run_scale_bench(zones: tuple[int, ...] = ZONES, seed: int = 0, json_out: str | None = None) -> int:
    """The command: measure every size, print the table, write ``--json``. Exit 0 when every
    plan arrived with no crossing, 1 otherwise."""
    from rich.console import Console
    from rich.table import Table

    from companion.bench import _machine

    import scipy.spatial  # noqa: F401  # warm-up: imports (the k-d tree's too) out of the numbers

    measure(20, seed, dense=False, flight=False)
    rows = [measure(z, seed) for z in zones]
    con = Console(width=170)
    con.print(f"machine: {_machine()}")
    t = Table(title=f"scale: `guided`, sensing known, Z rectangles on a square map (100 m at 20 → 5 km at 10 000), "
                    f"margin 2 m, seed {seed}; plan = leg + shortcut + export check")
    cols = ("zones", "side m", "arrived", "crossings", "plan ms", "plan peak MB", "ratio to optimum", "ratio to line",
            "dense graph ms", "dense peak MB", "step first ms", "step p50 ms", "step p99 ms")
    for c in cols:
        t.add_column(c, justify="right")
    f = lambda row, k, fmt="{:.1f}": fmt.format(row[k]) if k in row else "—"  # noqa: E731
    for row in rows:
        t.add_row(str(row["zones"]), f"{row['side_m']:.0f}", "yes" if row["success"] else "NO", str(row["crossings"]),
                  f(row, "plan_ms"), f(row, "plan_peak_mb"), f(row, "ratio_optimum", "{:.4f}"),
                  f(row, "ratio_straight", "{:.4f}"), f(row, "dense_ms"), f(row, "dense_peak_mb"),
                  f(row, "step_first_ms"), f(row, "step_p50_ms"), f(row, "step_p99_ms"))
    con.print(t)
    zs = [r["zones"] for r in rows]
    exps = {"plan_ms": fitted_exponent(zs, [r["plan_ms"] for r in rows]),
            "plan_peak_mb": fitted_exponent(zs, [r["plan_peak_mb"] for r in rows]),
            "dense_ms": fitted_exponent([r["zones"] for r in rows if "dense_ms" in r], [r["dense_ms"] for r in rows if "dense_ms" in r]),
            "dense_peak_mb": fitted_exponent([r["zones"] for r in rows if "dense_ms" in r],
                                             [r["dense_peak_mb"] for r in rows if "dense_ms" in r]),
            "step_p50_ms": fitted_exponent(zs, [r.get("step_p50_ms", float("nan")) for r in rows])}
    con.print("fitted exponents (time or memory ∝ zones^k): " + ", ".join(f"{k} {v:.2f}" for k, v in exps.items()))
    if json_out is not None:
        from companion.fileio import atomic_write

        doc = {"machine": _machine(), "seed": seed, "rows": rows, "exponents": exps}
        atomic_write(json_out, json.dumps(doc, indent=1, default=float) + "\n")
        con.print(f"wrote {json_out}")
    return 0 if all(r["success"] and r["crossings"] == 0 for r in rows) else 1
