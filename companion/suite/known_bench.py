"""`beeline bench known` (issue 14): the offline plan with every fence known against the exact
optimum, on a sample of the suite, old and new method side by side in one run.

Per map (a :func:`~companion.suite.sensed.sample` of the 210 suite maps, every family), three
plans of the same problem (`guided`, sensing known, the suite's config, one seed), each the
whole offline plan as ``beeline plan`` makes it (the leg, then the shortcut):

- ``route``      the current method: the visibility graph's route (planning/visibility_index.py);
- ``cabc steps`` the method before issue 14 (``plan_path(use_route=False)``): cABC steps with
                 the per-step cost-to-go lattice over the dense graph;
- ``optimum``    the exact optimum itself, for reference: the dense graph built, its cost and
                 its path (planning/visibility.py ``GoalGraph``, what the suite's ``optimal_m`` is).

Reported: success, path-length ratio to the optimum (median, p90, max), plan wall time and
process CPU time (median, p90) per method; ``--json`` writes every map's numbers.
"""

from __future__ import annotations

import json
import time

import numpy as np

from companion.suite.generator import SuiteMap

DEFAULT_MAPS = 41
METHODS = ("route", "cabc steps", "optimum")


def plan_once(m: SuiteMap, method: str, seed: int = 0) -> dict:
    """One plan of map ``m`` by ``method``: success, length (m), ratio, wall and CPU ms."""
    from companion.planning.offline import shortcut_result
    from companion.planning.planner import plan_path
    from companion.planning.visibility import GoalGraph
    from companion.suite.runner import suite_config

    obs = m.obstacles()
    cfg = suite_config("guided", "known")
    t0, c0 = time.perf_counter(), time.process_time()
    if method == "optimum":
        g = GoalGraph.build(obs, m.goal, m.bounds)
        length = float(g.cost(m.start[None])[0])
        path = g.path_to_goal(m.start)
        ok = bool(np.isfinite(length))
    else:
        r = plan_path(obs, m.start, m.goal, cfg, np.random.default_rng(seed), m.bounds, use_route=method == "route")
        if r.success:
            r = shortcut_result(r, obs)
        ok, length, path = bool(r.success), float(r.length_m), r.path
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    clear = bool(obs.segments_clear(path[:-1], path[1:]).all()) if len(path) > 1 else True
    return {"map": m.name, "family": m.family, "method": method, "success": ok, "clear": clear,
            "length_m": length if ok else float("nan"), "ratio": length / m.optimal_m if ok else float("nan"),
            "wall_ms": 1e3 * wall, "cpu_ms": 1e3 * cpu, "waypoints": int(len(path))}


def summary(rows: list[dict]) -> dict:
    """Per method: maps, arrived, all segments clear, ratio p50/p90/max, wall and CPU p50/p90 (ms)."""
    out = {}
    for meth in METHODS:
        rs = [r for r in rows if r["method"] == meth]
        if not rs:
            continue
        ratio = np.array([r["ratio"] for r in rs if r["success"]])
        wall = np.array([r["wall_ms"] for r in rs])
        cpu = np.array([r["cpu_ms"] for r in rs])
        q = lambda a, p: float(np.percentile(a, p)) if len(a) else float("nan")  # noqa: E731
        out[meth] = {"maps": len(rs), "arrived": int(sum(r["success"] for r in rs)),
                     "clear": int(sum(r["clear"] for r in rs)),
                     "ratio_p50": q(ratio, 50), "ratio_p90": q(ratio, 90),
                     "ratio_max": float(ratio.max()) if len(ratio) else float("nan"),
                     "wall_p50_ms": q(wall, 50), "wall_p90_ms": q(wall, 90),
                     "cpu_p50_ms": q(cpu, 50), "cpu_p90_ms": q(cpu, 90)}
    return out


def run_known_bench(n_maps: int = DEFAULT_MAPS, seed: int = 0, json_out: str | None = None,
                    methods: tuple[str, ...] = METHODS) -> int:
    """The command: plan the sample by each method (one warm-up plan first), print the table,
    write ``--json``. Exit 0 when every route arrived with every segment clear, 1 otherwise."""
    from rich.console import Console
    from rich.table import Table

    from companion.bench import _machine
    from companion.suite.generator import generate_suite
    from companion.suite.sensed import sample

    maps = sample(generate_suite(0), n_maps)
    for meth in methods:  # warm-up: imports and first-call costs out of the numbers
        plan_once(maps[0], meth, seed)
    rows = [plan_once(m, meth, seed) for m in maps for meth in methods]
    s = summary(rows)
    con = Console(width=160)
    con.print(f"machine: {_machine()}")
    t = Table(title=f"known fences: `guided`, sensing known, {len(maps)} suite maps (100 × 100 m, margin 1 m, "
                    f"region 10 m, N = 40, I = 8, M = 200, seed {seed}); plan = leg + shortcut")
    for c in ("method", "maps", "arrived", "all clear", "ratio p50", "ratio p90", "ratio max",
              "wall p50 ms", "wall p90 ms", "cpu p50 ms", "cpu p90 ms"):
        t.add_column(c, justify="left" if c == "method" else "right")
    for meth, v in s.items():
        t.add_row(meth, str(v["maps"]), str(v["arrived"]), str(v["clear"]), f"{v['ratio_p50']:.4f}", f"{v['ratio_p90']:.4f}",
                  f"{v['ratio_max']:.4f}", f"{v['wall_p50_ms']:.1f}", f"{v['wall_p90_ms']:.1f}",
                  f"{v['cpu_p50_ms']:.1f}", f"{v['cpu_p90_ms']:.1f}")
    con.print(t)
    if json_out is not None:
        from companion.fileio import atomic_write

        doc = {"machine": _machine(), "maps": len(maps), "seed": seed, "summary": s, "rows": rows}
        atomic_write(json_out, json.dumps(doc, indent=1, default=float) + "\n")
        con.print(f"wrote {json_out}")
    r = s.get("route")
    return 0 if r is None or (r["arrived"] == r["maps"] and r["clear"] == r["maps"]) else 1
