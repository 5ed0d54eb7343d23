"""Experiment benchmarks for ``beeline bench``: candidate evaluations per second, and one whole
experiment row (runs/s) on one process, the local process pool and a 2-worker Dask LocalCluster.

Benchmarks report; tests never assert timings (SPEC §7).
"""

from __future__ import annotations

import os
import time

import numpy as np

from companion.experiments.executors import ExecutorError, make_executor
from companion.experiments.runner import Scenario, paper_config, run_rows
from companion.experiments.tables import MAPS, TABLES
from companion.planning.objective import StepProblem
from companion.planning.planner import Planner, plan_path

#: The row timed across executors: Table 4's best paper row (ω = 1.0, 0.2, 0.03; I = 8; map #1).
BENCH_TABLE, BENCH_ROW = "table4", 7


def _evaluations_per_s(sc: Scenario, weights, seconds: float) -> float:
    """Φ and constraint counts alone (eqs. 1–6), batches of N = 40 candidates in one region."""
    cfg = paper_config(weights, 8)
    planner = Planner(sc.goal_ne, cfg, sc.bounds)
    current = np.array([38.0, 30.0])  # beside the concave corner of map #1: 4 obstacles visible
    box = planner.region(current)
    problem = StepProblem(current, current - [1.0, 1.0], sc.goal_ne, box, sc.obstacles.visible(box), cfg.weights, "ray")
    x = box[:2] + np.random.default_rng(0).random((cfg.bees, 2)) * (box[2:] - box[:2])
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        problem.evaluate(x)
        n += len(x)
    return n / (time.perf_counter() - t0)


def _planner_evaluations_per_s(sc: Scenario, weights, runs: int) -> float:
    """Candidate evaluations per second inside whole planner runs (cABC overhead included)."""
    cfg = paper_config(weights, 8)
    evals, t = 0, 0.0
    for k in range(runs):
        res = plan_path(sc.obstacles, sc.start_ne, sc.goal_ne, cfg, np.random.default_rng(k), bounds=sc.bounds,
                        check_reachable=False)
        evals += sum(s.evaluations for s in res.step_stats)
        t += res.time_s
    return evals / t


def _table_vs_reference(quick: bool) -> list[tuple[str, str]]:
    """Every run of Table 4 (or of its first two rows, ``quick``) three ways in this process, one
    after the other: compiled (what `beeline experiment` runs), the numpy step (the previous
    version) and the plain-Python reference loop (companion/experiments/reference.py: the same
    runs, the same paths) — runs/s and the ratios."""
    from dataclasses import replace

    from companion.experiments.executors import InlineExecutor
    from companion.experiments.reference import reference_path
    from companion.experiments.runner import make_jobs

    exp = TABLES["table4"]
    sc = Scenario.load(MAPS[exp.map_name])
    rows = exp.rows[:2] if quick else exp.rows
    runs = 4 if quick else exp.runs
    configs = [paper_config(r.weights, r.iters) for r in rows]
    n = len(configs) * runs
    rate = {}
    for engine in ("compiled", "numpy"):
        t0 = time.perf_counter()
        run_rows(sc, [replace(c, engine=engine) for c in configs], runs, InlineExecutor(), seed=0)
        rate[engine] = n / (time.perf_counter() - t0)
    rects = [tuple(float(v) for v in r) for r in sc.obstacles.rects]
    t0 = time.perf_counter()
    for job in make_jobs(configs, runs, 0):
        rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=job.key))
        reference_path(rects, sc.bounds, sc.start_ne, sc.goal_ne, job.config, rng)  # type: ignore[arg-type]
    rate["reference"] = n / (time.perf_counter() - t0)
    what = f"table4{' (2 rows)' if quick else ''}, {n} runs, 1 process"
    return [
        (f"{what}: compiled (beeline experiment)", f"{rate['compiled']:.1f} runs/s"),
        (f"{what}: numpy step (previous version)", f"{rate['numpy']:.1f} runs/s — compiled is {rate['compiled'] / rate['numpy']:.1f}×"),
        (f"{what}: plain-Python reference loop", f"{rate['reference']:.1f} runs/s — compiled is {rate['compiled'] / rate['reference']:.1f}×"),
    ]


def bench_experiments(quick: bool = False) -> list[tuple[str, str]]:
    """(what, measurement) rows: evaluations/s, then one experiment row on each executor."""
    exp = TABLES[BENCH_TABLE]
    row = exp.rows[BENCH_ROW]
    sc = Scenario.load(MAPS[exp.map_name])
    label = f"{BENCH_TABLE} ω={','.join(f'{w:g}' for w in row.weights)}"
    out = [
        ("candidate evaluations/s, Φ + constraints (N=40, map1)", f"{_evaluations_per_s(sc, row.weights, 0.3 if quick else 1.0):,.0f}"),
        ("candidate evaluations/s, whole planner runs (one core)", f"{_planner_evaluations_per_s(sc, row.weights, 3 if quick else 10):,.0f}"),
    ]
    out += _table_vs_reference(quick)
    runs = 6 if quick else exp.runs
    cfg = paper_config(row.weights, row.iters)
    cores = os.cpu_count() or 1
    for kind, workers in (("inline", None), ("process", None), ("dask", 2)):
        try:
            t0 = time.perf_counter()
            with make_executor(kind, workers) as ex:
                if kind != "inline":  # start and warm the workers (imports): the row measures running
                    run_rows(sc, [cfg], ex.workers, ex, seed=1)
                t1 = time.perf_counter()
                startup = t1 - t0
                run_rows(sc, [cfg], runs, ex, seed=0)
                dt = time.perf_counter() - t1
                name = {"inline": "1 process", "process": f"process pool ({ex.workers} of {cores} cores)",
                        "dask": f"Dask LocalCluster ({ex.workers} workers)"}[kind]
            out.append((f"experiment row ({label}), {runs} runs: {name}",
                        f"{runs / dt:.1f} runs/s ({dt:.2f} s; startup {startup:.1f} s)"))
        except ExecutorError as e:
            out.append((f"experiment row, {kind}", f"skipped: {e}"))
    return out


if __name__ == "__main__":  # pragma: no cover - manual use: python -m companion.experiments.bench
    for what, value in bench_experiments():
        print(f"{what:80s} {value}")
