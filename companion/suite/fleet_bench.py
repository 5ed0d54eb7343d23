"""``beeline bench fleet``: the shipped fleet scenarios (geofences/fleet_*.json,
traffic_crossing.json) and seeded random fleet scenarios on the suite maps
(companion/suite/fleet_scenarios.py: 3..8 vehicles each), every one flown by one companion
against the mock fleet (its own process) at ``--speedup`` (default 5). ``beeline bench
fleet-scale``: 2, 5, 10 and 20 vehicles in parallel lanes on one open map at ``--speedup``
(default 1, the real rate): is every vehicle's setpoint stream held (max gap ≤ 2 periods),
the planning p99, the companion's CPU.

Each flight runs in a child process (its own session: a hang is killed with its planner and
mock processes), one at a time. Measured from the vehicles' truth: every vehicle arrived (the
companion's word and exit 0), breaches, the least 3-D distance between two vehicles against
the separation, the closest approach to traffic; from the companion: planning p99, the longest
setpoint gap, the longest wait for others.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion import defaults

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ("fleet_square4.json", "fleet_gap2.json", "fleet_map1_6.json", "traffic_crossing.json")
RESULT_PREFIX = "FLEET-RESULT "
TIMEOUT_S = 900.0
SCALE_VEHICLES = (2, 5, 10, 20)
RANDOM_MAPS = 50
FLEET_SPEEDUP = 5.0


def lanes_scenario(n: int, lane_m: float = 20.0, trip_m: float = 60.0) -> dict:
    """``n`` vehicles in parallel lanes ``lane_m`` apart, each ``trip_m`` north: no interaction,
    so the measure is the companion's load, not the right of way."""
    width = lane_m * (n + 1)
    vehicles = [{"name": f"v{i + 1}", "start": [10.0, lane_m * (i + 1)], "goal": [10.0 + trip_m, lane_m * (i + 1)]}
                for i in range(n)]
    return {"name": f"lanes{n}", "frame": "local_ned", "origin": [47.3977, 8.5456, 488.0],
            "bounds": [0, 0, trip_m + 20.0, width], "obstacles": [], "start": vehicles[0]["start"],
            "goal": vehicles[0]["goal"], "separation_m": defaults.SEPARATION_M, "vehicles": vehicles}


async def fly_scenario(path: Path, speedup: float, seed: int) -> dict:
    """One fleet flight; the measured fields of a result row."""
    from companion.app.demo_fleet import run_fleet_demo

    t0, r0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
    res = await run_fleet_demo(path, speedup=speedup, seed=seed)
    wall = time.monotonic() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    rc = resource.getrusage(resource.RUSAGE_CHILDREN)  # the planner pool and the mock fleet, once they ended
    cpu_self = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    members = res.fleet.members
    plans = np.concatenate([np.asarray(m.result.plan_times_s, dtype=float) for m in members]) if members else np.zeros(0)
    rates = [m.result.setpoint_rate_hz / speedup for m in members]
    gaps = [m.result.max_stream_gap_s for m in members]
    traffic = [d for d in res.min_traffic_m.values() if math.isfinite(d)]
    return {"vehicles": len(members), "arrived": sum(bool(m.result.reached) for m in members), "exit_code": res.exit_code,
            "ok": res.ok, "reason": res.reason[:300], "breaches": sum(res.breaches.values()),
            "min_separation_m": res.min_separation_m if math.isfinite(res.min_separation_m) else None,
            "separation_m": res.separation_m, "separation_held": res.separation_held,
            "min_traffic_m": min(traffic) if traffic else None,
            "plan_p50_ms": float(np.percentile(plans, 50) * 1e3) if len(plans) else None,
            "plan_p99_ms": float(np.percentile(plans, 99) * 1e3) if len(plans) else None,
            "setpoint_rate_hz_min": min(rates) if rates else None,
            "max_setpoint_gap_ms": max(gaps) * 1e3 if gaps else None,
            "setpoint_period_ms": 1e3 / (defaults.RATE_HZ * speedup),
            "longest_wait_s": max((m.longest_wait_s for m in members), default=0.0),
            "cpu_companion_pct": 100.0 * cpu_self / wall if wall > 0 else None,
            "cpu_children_s": rc.ru_utime + rc.ru_stime, "flight_wall_s": wall}


def child_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m companion.suite.fleet_bench")
    p.add_argument("--child", required=True, help="a fleet scenario file")
    p.add_argument("--speedup", type=float, default=FLEET_SPEEDUP)
    p.add_argument("--seed", type=int, default=0)
    ns = p.parse_args(argv)
    res = asyncio.run(fly_scenario(Path(ns.child), ns.speedup, ns.seed))
    print(RESULT_PREFIX + json.dumps(res), flush=True)
    return 0


def run_one(path: Path, name: str, speedup: float, seed: int, timeout_s: float = TIMEOUT_S) -> dict:
    """Fly ``path`` in a child process (own session, killed with its children on timeout)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "companion.suite.fleet_bench", "--child", str(path), "--speedup", repr(speedup),
           "--seed", str(seed)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
        hang = False
    except subprocess.TimeoutExpired:
        hang, out, err = True, "", ""
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    row: dict[str, Any] = {"name": name, "wall_s": round(time.monotonic() - t0, 1)}
    if hang:
        return {**row, "outcome": "hang", "ok": False, "reason": f"no result within {timeout_s:g} s"}
    res = next((json.loads(ln[len(RESULT_PREFIX):]) for ln in (out or "").splitlines() if ln.startswith(RESULT_PREFIX)), None)
    if res is None:
        tail = [ln for ln in (err or "").strip().splitlines() if ln.strip()]
        return {**row, "outcome": "crash", "ok": False, "reason": (tail[-1] if tail else "no result line")[:300]}
    return {**row, **res, "outcome": "ok" if res["ok"] else "failed"}


def scenarios(n_random: int, seed: int, workdir: Path) -> list[tuple[str, Path]]:
    """The shipped scenarios, then ``n_random`` random ones written to ``workdir``."""
    from companion.suite.fleet_scenarios import random_fleet_scenarios

    out = [(name, ROOT / "geofences" / name) for name in SHIPPED]
    for k, sc in enumerate(random_fleet_scenarios(n_random, seed)):
        p = workdir / f"random{k:02d}.json"
        p.write_text(json.dumps(sc), encoding="utf-8")
        out.append((str(sc.get("name", p.stem)), p))
    return out


def _print_rows(console, title: str, rows: list[dict], cols: list[tuple[str, str]]) -> None:
    from rich.table import Table

    t = Table(title=title)
    for head, _ in cols:
        t.add_column(head, justify="right")
    for r in rows:
        t.add_row(*[_fmt(r.get(k)) for _, k in cols])
    console.print(t)


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}"
    return str(v)


def run_fleet_bench(n_random: int = RANDOM_MAPS, speedup: float = FLEET_SPEEDUP, seed: int = 0,
                    json_out: str | None = None) -> int:
    """Fly the shipped and random scenarios; print the table and the totals; exit 0 when every
    vehicle of every flight arrived with 0 breaches and separation held."""
    from rich.console import Console

    console = Console() if sys.stdout.isatty() else Console(width=170)
    rows = []
    with tempfile.TemporaryDirectory(prefix="beeline-fleet-bench-") as tmpd:
        todo = scenarios(n_random, seed, Path(tmpd))
        console.print(f"bench fleet: {len(todo)} scenarios ({len(SHIPPED)} shipped, {len(todo) - len(SHIPPED)} random), "
                      f"speedup {speedup:g}, seed {seed}")
        for i, (name, path) in enumerate(todo):
            r = run_one(path, name, speedup, seed)
            rows.append(r)
            console.print(f"  [{i + 1}/{len(todo)}] {name}: {r['outcome']}, {r.get('arrived', 0)}/{r.get('vehicles', '?')} "
                          f"arrived, breaches {r.get('breaches', '?')}, min separation {_fmt(r.get('min_separation_m'))} m, "
                          f"{r['wall_s']:.0f} s" + (f" — {r.get('reason')}" if not r.get("ok") else ""))
    cols = [("scenario", "name"), ("vehicles", "vehicles"), ("arrived", "arrived"), ("breaches", "breaches"),
            ("min sep m", "min_separation_m"), ("held", "separation_held"), ("traffic m", "min_traffic_m"),
            ("plan p99 ms", "plan_p99_ms"), ("max gap ms", "max_setpoint_gap_ms"), ("wait s", "longest_wait_s"),
            ("wall s", "wall_s")]
    _print_rows(console, f"bench fleet: speedup {speedup:g}, seed {seed}", rows, cols)
    total = {"flights": len(rows), "vehicles": sum(r.get("vehicles", 0) for r in rows),
             "arrived": sum(r.get("arrived", 0) for r in rows), "breaches": sum(r.get("breaches", 0) or 0 for r in rows),
             "separation_lost": sum(1 for r in rows if r.get("separation_held") is False),
             "crash_or_hang": sum(1 for r in rows if r["outcome"] in ("crash", "hang")),
             "min_separation_m": min((r["min_separation_m"] for r in rows if r.get("min_separation_m") is not None),
                                     default=None)}
    console.print(f"total: {total['arrived']}/{total['vehicles']} vehicles arrived in {total['flights']} flights, "
                  f"{total['breaches']} breaches, separation lost in {total['separation_lost']}, "
                  f"crash/hang {total['crash_or_hang']}, least separation {_fmt(total['min_separation_m'])} m")
    if json_out is not None:
        Path(json_out).write_text(json.dumps({"speedup": speedup, "seed": seed, "total": total, "rows": rows}, indent=1))
    ok = total["arrived"] == total["vehicles"] and not total["breaches"] and not total["separation_lost"] \
        and not total["crash_or_hang"]
    return 0 if ok else 1


def run_scale_bench(counts: tuple[int, ...] = SCALE_VEHICLES, speedup: float = 1.0, seed: int = 0,
                    json_out: str | None = None) -> int:
    """N vehicles in parallel lanes for each N of ``counts``: setpoint stream, planning p99, CPU.
    Exit 0 when every vehicle arrived and every stream's longest gap was at most 2 periods."""
    from rich.console import Console

    console = Console() if sys.stdout.isatty() else Console(width=170)
    rows = []
    with tempfile.TemporaryDirectory(prefix="beeline-fleet-scale-") as tmpd:
        for n in counts:
            p = Path(tmpd) / f"lanes{n}.json"
            p.write_text(json.dumps(lanes_scenario(n)), encoding="utf-8")
            r = run_one(p, f"{n} vehicles", speedup, seed)
            r["gap_periods"] = (r["max_setpoint_gap_ms"] / r["setpoint_period_ms"]) if r.get("max_setpoint_gap_ms") else None
            rows.append(r)
            console.print(f"  {n} vehicles: {r['outcome']}, {r.get('arrived', 0)}/{n} arrived, max gap "
                          f"{_fmt(r.get('max_setpoint_gap_ms'))} ms ({_fmt(r.get('gap_periods'))} periods), plan p99 "
                          f"{_fmt(r.get('plan_p99_ms'))} ms, companion CPU {_fmt(r.get('cpu_companion_pct'))} %")
    cols = [("fleet", "name"), ("arrived", "arrived"), ("rate Hz, min", "setpoint_rate_hz_min"),
            ("max gap ms", "max_setpoint_gap_ms"), ("period ms", "setpoint_period_ms"), ("gap / period", "gap_periods"),
            ("plan p50 ms", "plan_p50_ms"), ("plan p99 ms", "plan_p99_ms"), ("companion CPU %", "cpu_companion_pct"),
            ("children CPU s", "cpu_children_s"), ("flight wall s", "flight_wall_s")]
    _print_rows(console, f"bench fleet-scale: parallel lanes, speedup {speedup:g}, --rate {defaults.RATE_HZ:g}", rows, cols)
    if json_out is not None:
        Path(json_out).write_text(json.dumps({"speedup": speedup, "seed": seed, "rows": rows}, indent=1))
    ok = all(r.get("ok") and r.get("gap_periods") is not None and r["gap_periods"] <= 2.0 for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(child_main())
