"""`beeline bench`: measure the planner (never asserted in tests; figures go to docs/benchmarks.md).

Sections: ``step`` — one planning step (μs p50/p99) by population N and visible rectangles,
I = 8; ``path`` — one whole path on each paper map (ms p50); ``experiments`` — evaluations/s
and experiment rows per executor (from companion.experiments, when present); ``all``.
``soak`` and ``fuzz`` (never part of ``all``: minutes to hours) are :func:`run_soak_bench` and
:func:`run_fuzz_bench` (companion.stress).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from companion.planning.config import Profile

ROOT = Path(__file__).resolve().parents[1]


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def visible_rects(count: int, box: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``count`` small rectangles (R, 4) inside the region ``box``, all of them visible."""
    span = box[2:] - box[:2]
    lo = box[:2] + rng.random((count, 2)) * span * 0.9
    size = rng.uniform(0.02, 0.08, (count, 2)) * span
    return np.hstack([lo, np.minimum(lo + size, box[2:])])


def bench_step(bees: int, rects: int, iters: int = 8, reps: int = 300, seed: int = 0, profile: str = "paper",
               engine: str = "compiled", sensing: str = "region", margin_m: float = 0.0,
               budget_m: float = 0.0) -> tuple[float, float]:
    """p50, p99 in μs of :meth:`Planner.step` with ``rects`` visible rectangles."""
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.config import PlannerConfig
    from companion.planning.planner import Planner

    rng = np.random.default_rng(seed)
    cfg = PlannerConfig(bees=bees, iters=iters, region_m=10.0, weights=(1.0, 0.2, 0.03), profile=profile,
                        engine=engine, sensing=sensing, margin_m=margin_m, tracking_budget_m=budget_m)  # type: ignore[arg-type]
    cur = np.array([50.0, 50.0])
    box = np.array([45.0, 45.0, 55.0, 55.0])
    obs = ObstacleSet.from_rects(visible_rects(rects, box, rng), margin_m)
    assert obs.visible(box).count == rects
    planner = Planner(np.array([95.0, 90.0]), cfg, (0.0, 0.0, 100.0, 100.0))
    prev = np.array([46.0, 47.0])
    for _ in range(20):
        planner.step(obs, cur, prev, rng)
    t = np.empty(reps)
    for k in range(reps):
        t0 = time.perf_counter()
        planner.step(obs, cur, prev, rng)
        t[k] = time.perf_counter() - t0
    return float(np.percentile(t, 50) * 1e6), float(np.percentile(t, 99) * 1e6)


def bench_flight_steps(map_name: str, engine: str, seeds: int = 5) -> tuple[float, float]:
    """p50, p99 in μs of the steps of a flight's planner (`guided`, every fence known, 2 m margin,
    0.5 m tracking budget: companion/app/configs.py) planning a paper map offline, step by step."""
    from companion.geo.formats import load_fences
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.config import PlannerConfig
    from companion.planning.planner import plan_path

    fs = load_fences(ROOT / "geofences" / map_name)
    obs = ObstacleSet.from_fences(fs, margin_m=2.0)
    cfg = PlannerConfig(profile="guided", sensing="known", margin_m=2.0, tracking_budget_m=0.5, engine=engine)  # type: ignore[arg-type]
    # use_route=False: step by step as a flight does (the offline plan is the graph's route)
    t = [s.time_s for k in range(seeds)
         for s in plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(k), fs.bounds, use_route=False).step_stats]
    return float(np.percentile(t, 50) * 1e6), float(np.percentile(t, 99) * 1e6)


def bench_flights(quick: bool = False, rate_hz: float = 20.0) -> list[tuple[str, ...]]:
    """`beeline demo --rate 20` on the paper maps for both dialects, with the compiled and the
    numpy planner: the setpoint stream's jitter, the planning times, and the legs' time (vehicle
    s, takeoff done → goal), mean speed and least clearance to the raw zones, from the summary."""
    import asyncio
    import tempfile
    from dataclasses import replace

    from companion.app.configs import flight_planner_config, mission_config
    from companion.app.demo import run_demo

    rows: list[tuple[str, ...]] = []
    maps = ("map1.json",) if quick else ("map1.json", "map2.json")
    dialects = ("ardupilot",) if quick else ("ardupilot", "px4")
    with tempfile.TemporaryDirectory() as tmp:
        for m in maps:
            for d in dialects:
                for engine in ("compiled", "numpy"):
                    cfg = mission_config(rate_hz=rate_hz, time_scale=10.0, planner=replace(flight_planner_config(), engine=engine))
                    res = asyncio.run(run_demo(ROOT / "geofences" / m, d, 10.0, out=Path(tmp) / "t.png", mission_cfg=cfg))
                    sm = res.flight.summary()
                    rows.append((m, d, engine, str(res.exit_code), f"{sm.get('setpoint_rate_vehicle_hz', sm['setpoint_rate_hz'])}",
                                 f"{sm['setpoint_interval_p50_ms']}", f"{sm['setpoint_interval_p99_ms']}",
                                 f"{sm['max_setpoint_gap_ms']}", f"{sm['plan_p50_ms']}", f"{sm['plan_p99_ms']}",
                                 f"{sm['takeoff_to_arrival_s']}", f"{sm['mean_speed_mps']}", f"{sm['min_clearance_m']}",
                                 str(res.breaches)))
    return rows


def bench_reference_step(bees: int, rects: int, iters: int = 8, reps: int = 50, seed: int = 0) -> tuple[float, float]:
    """p50, p99 in μs of the plain-Python reference step (companion/experiments/reference.py)
    on the same region as :func:`bench_step`'s `paper` step."""
    from companion.experiments.reference import reference_step
    from companion.planning.config import PlannerConfig

    rng = np.random.default_rng(seed)
    cfg = PlannerConfig(bees=bees, iters=iters, region_m=10.0, weights=(1.0, 0.2, 0.03))
    box = np.array([45.0, 45.0, 55.0, 55.0])
    vis = [tuple(float(v) for v in r) for r in visible_rects(rects, box, rng)]
    t = np.empty(reps)
    for k in range(reps):
        t0 = time.perf_counter()
        reference_step(vis, box.tolist(), (50.0, 50.0), (46.0, 47.0), (95.0, 90.0), cfg, rng)  # type: ignore[arg-type]
        t[k] = time.perf_counter() - t0
    return float(np.percentile(t, 50) * 1e6), float(np.percentile(t, 99) * 1e6)


def compile_cost() -> dict:
    """Seconds to compile the step kernel cold (a fresh, empty numba cache in a subprocess) and
    to load it from the cache (a second subprocess), for the flight's warm-up and for an
    offline `paper` path."""
    import subprocess
    import sys
    import tempfile

    code = ("import time, numpy as np; t=time.perf_counter();"
            "from companion.planning.compiled_step import warm_up; w=warm_up();"
            "from companion.geo.obstacles import ObstacleSet; from companion.planning.config import PlannerConfig;"
            "from companion.planning.planner import plan_path; t1=time.perf_counter();"
            "plan_path(ObstacleSet.from_rects([[1,1,2,2]]), (0,0), (9,9), PlannerConfig(max_steps=3), np.random.default_rng(0));"
            "print(w, time.perf_counter()-t1)")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for what in ("cold", "cached"):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=True)
            step_s, path_s = (float(v) for v in r.stdout.split())
            out[what] = {"flight_step_s": step_s, "paper_path_s": path_s}
    return out


def bench_path(map_name: str, weights: tuple[float, float, float] = (1.0, 0.2, 0.03), profile: Profile = "paper",
               runs: int = 20) -> dict:
    """Whole offline paths on a paper map: time p50 (ms) over ``runs`` seeds, success count."""
    from companion.geo.formats import load_fences
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.config import PlannerConfig
    from companion.planning.planner import plan_path

    fs = load_fences(ROOT / "geofences" / map_name)
    obs = ObstacleSet.from_fences(fs)
    cfg = PlannerConfig(weights=weights, profile=profile)
    times, ok, succ_times = [], 0, []
    for s in range(runs):
        r = plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(s), fs.bounds)
        times.append(r.time_s)
        if r.success:
            ok += 1
            succ_times.append(r.time_s)
    return {
        "p50_ms": float(np.median(times) * 1e3),
        "p50_success_ms": float(np.median(succ_times) * 1e3) if succ_times else float("nan"),
        "success": ok,
        "runs": runs,
    }


def run_bench(what: str = "all", quick: bool = False, profile: str | None = None, sensing: str | None = None) -> int:
    """Print the chosen sections; ``profile``/``sensing`` narrow the suite section."""
    from rich.console import Console
    from rich.table import Table

    if what not in ("all", "step", "path", "experiments", "suite", "flight"):
        import sys

        print(f"error: unknown bench section {what!r} (all, step, path, experiments, suite, flight, known, scale, "
              "sensed, soak, fuzz, fleet, fleet-scale, cruise)", file=sys.stderr)
        return 2
    con = Console()
    if not con.is_terminal:  # piped into a file: do not squeeze the tables into 80 columns
        con = Console(width=160)
    con.print(f"machine: {_machine()}")
    reps = 100 if quick else 400
    if what in ("all", "step"):
        from companion.planning.compiled_step import warm_up

        warm_up()  # the kernel's cache load (~0.5 s) is the first use's, measured below, not a step's
        t = Table(title="one planning step per profile, N = 40, I = 8, 20 rectangles in view, region 10 m (μs): "
                        "the compiled step beside the numpy step (the previous version) in the same run")
        for c in ("profile", "compiled p50", "p99", "numpy p50", "p99", "numpy / compiled"):
            t.add_column(c, justify="right")
        cases = [("paper", "paper", {}), ("safe", "safe", {}), ("memory", "memory", {}),
                 ("guided (known)", "guided", {"sensing": "known"})]
        for label, prof, kw in cases:
            c50, c99 = bench_step(40, 20, reps=reps, profile=prof, **kw)  # type: ignore[arg-type]
            n50, n99 = bench_step(40, 20, reps=reps // 2, profile=prof, engine="numpy", **kw)  # type: ignore[arg-type]
            t.add_row(label, f"{c50:.0f}", f"{c99:.0f}", f"{n50:.0f}", f"{n99:.0f}", f"{n50 / c50:.1f}×")
        r50, r99 = bench_reference_step(40, 20, reps=20 if quick else 60)
        c50, _ = bench_step(40, 20, reps=reps)
        t.add_row("paper, plain-Python reference loop", "", "", f"{r50:.0f}", f"{r99:.0f}", f"{r50 / c50:.1f}× (vs compiled)")
        for m in ("map1.json", "map2.json"):
            c50, c99 = bench_flight_steps(m, "compiled", 2 if quick else 5)
            n50, n99 = bench_flight_steps(m, "numpy", 2 if quick else 5)
            t.add_row(f"flight planner on {m} (guided, known, 2 m margin, 0.5 m budget)", f"{c50:.0f}", f"{c99:.0f}",
                      f"{n50:.0f}", f"{n99:.0f}", f"{n50 / c50:.1f}×")
        con.print(t)
        t = Table(title="one compiled `paper` step by N and rectangles in view, I = 8 (μs)")
        t.add_column("N")
        for r in (5, 20, 50):
            t.add_column(f"{r} rects p50", justify="right")
            t.add_column(f"{r} rects p99", justify="right")
        for n in (20, 40, 80):
            row = [str(n)]
            for r in (5, 20, 50):
                p50, p99 = bench_step(n, r, reps=reps)
                row += [f"{p50:.0f}", f"{p99:.0f}"]
            t.add_row(*row)
        con.print(t)
        cc = compile_cost()
        t = Table(title="first use of the compiled step (subprocesses; numba cache empty, then filled)")
        for c in ("", "flight warm-up (s)", "first offline `paper` path (s)"):
            t.add_column(c, justify="right")
        for k in ("cold", "cached"):
            t.add_row(k, f"{cc[k]['flight_step_s']:.2f}", f"{cc[k]['paper_path_s']:.2f}")
        con.print(t)
    if what == "flight":
        t = Table(title="loopback flights at --rate 20 (speedup 10: 200 setpoints/s of wall time), the compiled "
                        "planner beside the numpy one; intervals and gaps are wall ms")
        for c in ("map", "dialect", "planner", "exit", "vehicle rate Hz", "interval p50", "p99", "max gap",
                  "plan p50 ms", "p99", "legs s", "mean m/s", "min clear m", "breaches"):
            t.add_column(c, justify="right")
        for frow in bench_flights(quick):
            t.add_row(*frow)
        con.print(t)
    if what in ("all", "path"):
        t = Table(title="one whole path, N = 40, I = 8, M = 200 (20 seeds)")
        for c in ("map", "weights", "profile", "p50 ms (all)", "p50 ms (arrivals)", "arrived"):
            t.add_column(c)
        for m in ("map1.json", "map2.json"):
            for prof in ("paper", "safe"):
                res = bench_path(m, profile=prof, runs=5 if quick else 20)  # type: ignore[arg-type]
                t.add_row(m, "1.0,0.2,0.03", prof, f"{res['p50_ms']:.1f}", f"{res['p50_success_ms']:.1f}",
                          f"{res['success']}/{res['runs']}")
        con.print(t)
    if what in ("all", "experiments"):
        try:
            from companion.experiments.commands import bench_experiments
        except ImportError:
            con.print("experiments: not available in this build")
        else:
            t = Table(title="experiments")
            t.add_column("measure")
            t.add_column("value", justify="right")
            for k, v in bench_experiments(quick=quick):
                t.add_row(k, v)
            con.print(t)
    if what in ("all", "suite"):
        try:
            from companion.suite.bench import bench_suite_rows
        except ImportError:
            if what == "suite":
                con.print("suite: not available in this build")
        else:
            for table in bench_suite_rows(quick=quick, profile=profile, sensing=sensing):
                con.print(table)
    return 0


# ------------------------------------------------------------------------------------ soak, fuzz
def _console():
    from rich.console import Console

    con = Console()
    return con if con.is_terminal else Console(width=160)


def _write_json(path: str | None, obj: dict) -> None:
    if path is not None:
        import json

        Path(path).write_text(json.dumps(obj, indent=1) + "\n", encoding="utf-8")


def check_json_path(path: str | None) -> None:
    """``--json FILE``: its directory must exist (checked before anything flies)."""
    from companion.errors import BeelineError

    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise BeelineError(f"--json {path}: is a directory")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise BeelineError(f"--json {path}: directory {p.parent} does not exist")


def run_soak_bench(flights: int, seed: int, jobs: int = 1, json_path: str | None = None, speedup: float = 10.0,
                   timeout_s: float = 180.0, small_maps: bool = False, progress: bool = True) -> int:
    """``beeline bench soak``: fly, print the table and every failure's cause, write the JSON.
    Exit 0 when no flight crashed, hung or exited 0 with a breach, else 1 (a report, not a test)."""
    import sys

    from rich.table import Table

    from companion.stress.scenarios import DrawConfig
    from companion.stress.soak import SoakConfig, run_soak

    cfg = SoakConfig(flights=flights, seed=seed, jobs=jobs, speedup=speedup, timeout_s=timeout_s,
                     draw=DrawConfig(small_maps=small_maps))
    check_json_path(json_path)
    con = _console()
    con.print(f"machine: {_machine()}")

    def on_flight(rec, done: int, total: int) -> None:
        if progress:
            print(f"[{done}/{total}] flight {rec.index}: {rec.exit_name} {rec.outcome}, breaches {rec.breaches}, "
                  f"{rec.wall_s:.1f} s — {rec.reason[:100]}", file=sys.stderr, flush=True)

    t0 = time.monotonic()
    rep = run_soak(cfg, on_flight)
    wall = time.monotonic() - t0
    s = rep.summary()
    con.print(f"soak: {flights} flights, seed {seed}, speedup {speedup:g}, {jobs} job(s), {wall:.0f} s wall")
    t = Table()
    t.add_column("measure")
    t.add_column("value", justify="right")
    for k in ("flights", "arrivals", "arrivals_without_glitch", "arrivals_with_glitch", "flights_with_breach",
              "breaches", "breaches_not_reported", "breach_flights_without_glitch", "crashes", "hangs"):
        t.add_row(k.replace("_", " "), str(s[k]))
    con.print(t)
    causes = rep.causes()
    if causes:
        c = Table(title="causes of the flights that did not succeed")
        c.add_column("flights", justify="right")
        c.add_column("exit code: reason")
        for key, n in causes:
            c.add_row(str(n), key)
        con.print(c)
        f = Table(title="each failure")
        for col in ("flight", "draw", "exit", "breaches", "reason"):
            f.add_column(col)
        from companion.stress.scenarios import FlightDraw

        for r in rep.records:
            if r.outcome != "ok":
                f.add_row(str(r.index), FlightDraw.from_json(r.draw).describe(), f"{r.exit_code} {r.exit_name}",
                          str(r.breaches), r.reason[:120])
        con.print(f)
    _write_json(json_path, {**rep.to_json(), "wall_s": round(wall, 1), "machine": _machine()})
    if json_path:
        con.print(f"wrote {json_path}")
    bad = s["crashes"] + s["hangs"] + s["breaches_not_reported"]
    return 0 if bad == 0 else 1


def run_fuzz_bench(packets: int, seed: int, target: str = "both", json_path: str | None = None, rate: float = 2000.0,
                   ports: int = 32, speedup: float = 10.0, max_time_s: float = 900.0, dialect: str = "ardupilot") -> int:
    """``beeline bench fuzz``: print one row per target run and the totals, write the JSON.
    Exit 0 when nothing crashed or hung, no target changed and no legitimate client was locked out."""
    import sys

    from rich.table import Table

    from companion.stress.fuzz import FuzzConfig, run_fuzz

    cfg = FuzzConfig(packets=packets, seed=seed, target=target, rate_pps=rate, ports=ports, speedup=speedup,
                     max_time_s=max_time_s, dialect=dialect)
    check_json_path(json_path)
    con = _console()
    con.print(f"machine: {_machine()}")

    def on_target(r) -> None:
        print(f"{r.target}: {r.packets} packets, exit {r.exit_code}, crashed {r.crashed}, hung {r.hung}, "
              f"{r.wall_s:.1f} s {r.reason[:100]}", file=sys.stderr, flush=True)

    rep = run_fuzz(cfg, on_target)
    con.print(f"fuzz: {packets} packets per side, seed {seed}, at most {rate:g} packets/s from {ports} ports")
    t = Table()
    for col in ("target", "packets", "crash", "hang", "RSS before kB", "RSS after kB", "answers after",
                "locked out", "to fuzzer", "target changed", "arrived", "breaches", "exit", "reason"):
        t.add_column(col)
    for r in rep.targets:
        t.add_row(r.target, str(r.packets), str(r.crashed), str(r.hung), str(r.rss_before_kb), str(r.rss_after_kb),
                  str(r.legit_answers_after) if r.target.startswith("sim") else "-", str(r.legit_locked_out),
                  str(r.replies_to_fuzzer), str(r.target_changed) + (f" {r.foreign_targets}" if r.foreign_targets else ""),
                  "-" if r.arrived is None else str(r.arrived), "-" if r.breaches is None else str(r.breaches),
                  str(r.exit_code), r.reason[:80])
    con.print(t)
    s = rep.summary()
    for side, v in s.items():
        con.print(f"{side}: " + ", ".join(f"{k.replace('_', ' ')} {x}" for k, x in v.items() if x is not None))
    _write_json(json_path, {**rep.to_json(), "machine": _machine()})
    if json_path:
        con.print(f"wrote {json_path}")
    bad = sum(v["crashes"] + v["hangs"] + v["legit_locked_out"] + v["target_changed"] for v in s.values())
    return 0 if bad == 0 else 1
