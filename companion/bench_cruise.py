"""`beeline bench cruise`: continuous flight (issue 16) beside the step-by-step flight before it,
in the same run, on the mock vehicle with its realistic tracking (sim/physics/tracking.py): the paper maps
and one generated map of each suite family, both dialects, ``--rate 20``, speedup 10.

Each row is one flight's summary: the legs' time (vehicle s, takeoff done → goal), the mean
ground speed over them and its share of the vehicle's speed limit (5 m/s: WPNAV_SPEED 500 cm/s,
MPC_XY_VEL_MAX 5), the track's least clearance to the raw zones, and the breaches the vehicle
counted (its truth).
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIMIT_MPS = 5.0
SUITE_FAMILIES = ("sparse", "dense", "corridors", "traps", "mazes")
PAPER_SEEDS = 3


def suite_sample(directory: Path, seed: int = 0) -> list[Path]:
    """One generated map per suite family (seeded), written as scenario JSON files."""
    from companion.suite.generator import generate_suite

    out = []
    for family in SUITE_FAMILIES:
        (sm,) = generate_suite(seed, {family: 1})
        obj = {"name": sm.name, "frame": "local_ned", "origin": [47.3977, 8.5456, 488.0], "bounds": list(sm.bounds),
               "start": sm.start.tolist(), "goal": sm.goal.tolist(), "obstacles": sm.rects.tolist()}
        p = directory / f"suite-{family}.json"
        p.write_text(json.dumps(obj), encoding="utf-8")
        out.append(p)
    return out


def bench_cruise(quick: bool = False, rate_hz: float = 20.0, speedup: float = 10.0) -> list[dict]:
    """One row per (map, dialect, seed, pace): continuous flight and step by step, side by side
    (the planner's and the mock vehicle's seed; the paper maps with :data:`PAPER_SEEDS` seeds)."""
    import tempfile

    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        maps = [ROOT / "geofences" / "map1.json", ROOT / "geofences" / "map2.json"]
        if not quick:
            maps += suite_sample(Path(tmp))
        dialects = ("ardupilot",) if quick else ("ardupilot", "px4")
        for m in maps:
            seeds = range(1 if quick or m.parent.name != "geofences" else PAPER_SEEDS)
            for d in dialects:
                for seed in seeds:
                    for continuous in (True, False):
                        rows.append(_fly(m, d, seed, continuous, rate_hz, speedup))
    return rows


def _fly(m: Path, d: str, seed: int, continuous: bool, rate_hz: float, speedup: float) -> dict:
    import asyncio
    from dataclasses import replace

    from companion.app.configs import mission_config
    from companion.app.demo import run_demo
    from companion.flight.cruise import CruiseConfig

    cfg = replace(mission_config(rate_hz=rate_hz, time_scale=speedup, seed=seed), cruise=CruiseConfig(continuous=continuous))
    res = asyncio.run(run_demo(m, d, speedup, mission_cfg=cfg, vehicle_overrides={"seed": seed}))
    sm = res.flight.summary()
    return {"map": m.stem, "dialect": d, "seed": seed, "pace": "continuous" if continuous else "step by step",
            "exit": res.exit_code, "legs_s": sm["takeoff_to_arrival_s"], "mean_mps": sm["mean_speed_mps"],
            "share": sm["mean_speed_mps"] / LIMIT_MPS, "min_clear_m": sm["min_clearance_m"], "breaches": res.breaches,
            "path_m": sm["path_length_m"], "cycles": sm["planning_cycles"]}


def run_cruise_bench(quick: bool = False, json_out: str | None = None) -> int:
    """Print the table (and write ``json_out``); exit 0 when every continuous flight on the paper
    maps reached its goal with no breach, 1 otherwise (a measurement, not a test)."""
    import math
    import platform
    import statistics
    import sys

    from rich.console import Console
    from rich.table import Table

    if json_out is not None:
        from companion.fileio import check_output_path

        check_output_path(json_out, "--json")
    rows = bench_cruise(quick)
    con = Console() if sys.stdout.isatty() else Console(width=160)
    t = Table(title=f"continuous flight beside step by step, mock vehicle (realistic tracking), --rate 20, speedup 10 "
                    f"({platform.processor() or platform.machine()}, {platform.python_version()})")
    for c in ("map", "dialect", "seed", "pace", "exit", "legs s", "mean m/s", "% of 5 m/s", "min clear m", "breaches",
              "path m", "steps"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(r["map"], r["dialect"], str(r["seed"]), r["pace"], str(r["exit"]), f"{r['legs_s']}", f"{r['mean_mps']:.2f}",
                  f"{100 * r['share']:.0f}", f"{r['min_clear_m']}", str(r["breaches"]), f"{r['path_m']}", str(r["cycles"]))
    con.print(t)
    for m in sorted({r["map"] for r in rows}):
        for d in sorted({r["dialect"] for r in rows}):
            cont = [r["legs_s"] for r in rows if r["map"] == m and r["dialect"] == d and r["pace"] == "continuous"]
            step = [r["legs_s"] for r in rows if r["map"] == m and r["dialect"] == d and r["pace"] != "continuous"]
            if cont and step and all(math.isfinite(x) and x > 0 for x in cont + step):
                a, b = statistics.median(cont), statistics.median(step)
                con.print(f"{m} {d}: takeoff → arrival {a} s continuous vs {b} s step by step (medians of {len(cont)}: "
                          f"{a / b:.2f}x)")
    if json_out is not None:
        with open(json_out, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    paper = [r for r in rows if r["pace"] == "continuous" and r["map"] in ("map1", "map2")]
    return 0 if all(r["exit"] == 0 and r["breaches"] == 0 for r in paper) else 1
