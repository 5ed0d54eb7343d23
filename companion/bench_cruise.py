"""`beeline bench cruise`: continuous flight (issues 16 and 24) measured against the time-optimal
time of the route it planned, on the mock vehicle: the paper maps (and, without ``--quick``, one
generated map of each suite family), both dialects, at 3, 5 and 10 m/s, with the trajectory's
targets streamed as position + velocity (the default) and as position-only carrots; ``--rate 20``,
speedup 10.

Each row is one flight: the legs' time (vehicle s, takeoff done → goal) and the *lower bound* —
the time-optimal time of the route the flight planned (its start and every planned step, as
flown), from rest to rest under the vehicle's limits read back (cruise speed, acceleration, the
lateral acceleration a turn allows; companion/flight/trajectory.py ``time_optimal_s``) — and
their ratio; the measured path against that route; the fallbacks to step-by-step cycles
(``cruise_paused``); the track's least clearance to the raw zones; the mean ground speed; the
breaches the vehicle counted (its truth).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from companion.defaults import ACCEPTANCE_M

ROOT = Path(__file__).resolve().parent.parent
SUITE_FAMILIES = ("sparse", "dense", "corridors", "traps", "mazes")
SPEEDS_MPS = (3.0, 5.0, 10.0)
TARGETS = ("pos+vel", "position")
#: The wind rows: 8 m/s from the east (SITL's SIM_WIND_SPD 8, SIM_WIND_DIR 90), the paper maps,
#: position + velocity targets — the calm rows beside them are the baseline.
WIND = (8.0, 90.0)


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


def bench_cruise(quick: bool = False, rate_hz: float = 20.0, speedup: float = 10.0,
                 speeds: tuple[float, ...] = SPEEDS_MPS, targets: tuple[str, ...] = TARGETS) -> list[dict]:
    """One row per (map, dialect, speed, target type); seed 0 for the planner and the mock."""
    import tempfile

    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        maps = [ROOT / "geofences" / "map1.json", ROOT / "geofences" / "map2.json"]
        if not quick:
            maps += suite_sample(Path(tmp))
        for m in maps:
            for d in ("ardupilot", "px4"):
                for speed in speeds:
                    for target in targets:
                        rows.append(_fly(m, d, speed, target, rate_hz, speedup))
                    if m.stem in ("map1", "map2") and "pos+vel" in targets:
                        rows.append(_fly(m, d, speed, "pos+vel", rate_hz, speedup, wind=WIND))
    return rows


def route_of(flight) -> np.ndarray:
    """(K, 2) the route a flight planned and flew: where its track starts, then every planned step
    — but where it planned afresh from the vehicle's position (``route_restarts``) the route
    planned beyond that point is dropped: it is cut at its point nearest the vehicle, and goes on
    with the steps planned from there (else a re-plan would count the dropped plan, and the way
    back, as route)."""
    start = flight.track_ne[:1] if len(flight.track_ne) else np.zeros((0, 2))
    targets = np.asarray(flight.targets_ne, dtype=float).reshape(-1, 2)
    restarts = dict((int(k), np.asarray(p, dtype=float)) for k, p in getattr(flight, "route_restarts", []))
    pts = [q for q in start]
    for i, t in enumerate(targets):
        if i in restarts and len(pts) > 1:
            pts = _cut_at_nearest(pts, restarts[i])
        pts.append(t)
    return np.array(pts).reshape(-1, 2)


def _cut_at_nearest(pts: list[np.ndarray], p: np.ndarray) -> list[np.ndarray]:
    """``pts`` up to its point nearest ``p`` (that point ends it)."""
    a, b = np.asarray(pts[:-1]), np.asarray(pts[1:])
    d = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    u = np.clip(np.einsum("ij,ij->i", p - a, d) / L2, 0.0, 1.0)
    q = a + u[:, None] * d
    i = int(np.argmin(np.hypot(*(q - p).T)))
    return list(pts[:i + 1]) + [q[i]]


def lower_bound_s(flight, arrive_within_m: float = ACCEPTANCE_M) -> float:
    """The time-optimal time (s) of the flight's planned route under the limits its ``pace``
    event names, to where it comes within the acceptance radius of its end (the flight's own
    arrival; NaN without a pace: a step-by-step flight)."""
    from companion.flight.trajectory import Limits, time_optimal_s

    pace = next((e for e in flight.events if e.get("event") == "pace"), None)
    route = route_of(flight)
    if pace is None or len(route) < 2:
        return float("nan")
    lat = pace.get("lat_accel_mps2") or pace["accel_mps2"]
    return time_optimal_s(route, Limits(pace["speed_mps"], pace["accel_mps2"], lat), arrive_within_m)


def _fly(m: Path, d: str, speed: float, target: str, rate_hz: float, speedup: float,
         wind: tuple[float, float] | None = None) -> dict:
    import asyncio
    from dataclasses import replace

    from companion.app.configs import mission_config
    from companion.app.demo import run_demo
    from companion.flight.cruise import CruiseConfig

    cruise = CruiseConfig(speed_mps=speed, feed_forward=target == "pos+vel")
    cfg = replace(mission_config(rate_hz=rate_hz, time_scale=speedup, seed=0), cruise=cruise)
    from sim.physics.wind import WindConfig

    overrides: dict = {"seed": 0} | ({} if wind is None else {"wind": WindConfig(*wind)})
    res = asyncio.run(run_demo(m, d, speedup, mission_cfg=cfg, vehicle_overrides=overrides))
    f = res.flight
    sm = f.summary()
    route = route_of(f)
    route_m = float(np.sum(np.hypot(*np.diff(route, axis=0).T))) if len(route) > 1 else float("nan")
    bound = lower_bound_s(f)
    legs = sm["takeoff_to_arrival_s"]
    ok = legs is not None and np.isfinite(legs) and np.isfinite(bound) and bound > 0
    return {"map": m.stem, "dialect": d, "speed_mps": speed, "target": target,
            "wind": "calm" if wind is None else f"{wind[0]:g} m/s from {wind[1]:g}°", "exit": res.exit_code,
            "legs_s": legs, "bound_s": round(bound, 1), "ratio": round(legs / bound, 2) if ok else float("nan"),
            "path_m": sm["path_length_m"], "route_m": round(route_m, 1),
            "path_ratio": round(sm["path_length_m"] / route_m, 3) if sm["path_length_m"] and route_m > 0 else float("nan"),
            "fallbacks": sum(1 for e in f.events if e.get("event") == "cruise_paused"),
            "min_clear_m": sm["min_clearance_m"], "mean_mps": sm["mean_speed_mps"], "breaches": res.breaches,
            "cycles": sm["planning_cycles"]}


def run_cruise_bench(quick: bool = False, json_out: str | None = None) -> int:
    """Print the table (and write ``json_out``); exit 0 when every flight on the paper maps reached
    its goal with no breach, 1 otherwise (a measurement, not a test)."""
    import platform
    import statistics
    import sys

    from rich.console import Console
    from rich.table import Table

    if json_out is not None:
        from companion.fileio import check_output_path

        check_output_path(json_out, "--json")
    rows = bench_cruise(quick)
    con = Console() if sys.stdout.isatty() else Console(width=170)
    t = Table(title=f"continuous flight against the time-optimal time of its route, mock vehicle, --rate 20, speedup 10 "
                    f"({platform.processor() or platform.machine()}, {platform.python_version()})")
    for c in ("map", "dialect", "m/s", "target", "wind", "exit", "legs s", "bound s", "ratio", "path m", "route m", "path/route",
              "fallbacks", "min clear m", "mean m/s", "breaches"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(r["map"], r["dialect"], f"{r['speed_mps']:g}", r["target"], r["wind"], str(r["exit"]), f"{r['legs_s']}",
                  f"{r['bound_s']}", f"{r['ratio']}", f"{r['path_m']}", f"{r['route_m']}", f"{r['path_ratio']}",
                  str(r["fallbacks"]), f"{r['min_clear_m']}", f"{r['mean_mps']}", str(r["breaches"]))
    con.print(t)
    for target, wind in sorted({(r["target"], r["wind"]) for r in rows}):
        for speed in sorted({r["speed_mps"] for r in rows}):
            sel = [r for r in rows if r["target"] == target and r["wind"] == wind and r["speed_mps"] == speed
                   and r["ratio"] == r["ratio"]]
            if sel:
                con.print(f"{target}, {wind}, at {speed:g} m/s: time / bound median {statistics.median(r['ratio'] for r in sel):.2f} "
                          f"(worst {max(r['ratio'] for r in sel):.2f}), path / route worst "
                          f"{max(r['path_ratio'] for r in sel):.3f}, fallbacks {sum(r['fallbacks'] for r in sel)} "
                          f"over {len(sel)} flights")
    if json_out is not None:
        with open(json_out, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    paper = [r for r in rows if r["map"] in ("map1", "map2")]
    return 0 if all(r["exit"] == 0 and r["breaches"] == 0 for r in paper) else 1
