"""ArduPilot's proximity sectors on a real-time stream (issue 23, item 8): the mock vehicle
(ArduPilot dialect: 8 DISTANCE_SENSOR sectors as GCS_MAVLINK::send_proximity sends them, 10 Hz,
nothing sent before a sector first sees something) and the companion on loopback at speedup 1,
flying 60 m north through an unmapped wall (north 30-33 m, east ±12 m) it must sense; the
setpoint stream and fusion + planning per cycle from the flight's summary.

    python3 tools/bench_sectors.py [--flights N] [--speedup X] [--inline]

``--inline`` runs the grid work on the event loop (as before issue 23) instead of a worker thread,
for a side-by-side run. One JSON line per flight; exit 0. Loopback only."""

from __future__ import annotations

import argparse
import asyncio
import json
import types

import numpy as np

import companion.flight.plan_loop as plan_loop
from companion.flight.commands import FlyOptions, fly_async
from companion.flight.failsafes import FailsafeConfig
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M, MissionConfig
from companion.planning.config import PlannerConfig
from companion.sensing import SensorConfig
from sim import MockVehicle, VehicleConfig

WALL = (30.0, -12.0, 33.0, 12.0)
GOAL_NE = (60.0, 0.0)


async def _same_thread(fn, *args):
    return fn(*args)


async def fly(speedup: float, seed: int) -> dict:
    mcfg = MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=2.0,
                                               tracking_budget_m=FLIGHT_TRACKING_BUDGET_M),
                         time_scale=speedup, failsafe=FailsafeConfig(), sensors=SensorConfig())
    cfg = VehicleConfig(dialect="ardupilot", speedup=speedup, out=None, listen=("127.0.0.1", 0), seed=seed,
                        unmapped=(WALL,), home=(47.3977, 8.5456, 488.0, 30.0))
    async with MockVehicle(cfg) as v:
        opts = FlyOptions(connect=f"udpout:127.0.0.1:{v.listen_address[1]}", goal_ne=GOAL_NE, mission_cfg=mcfg,
                          allow_no_fences=True)
        r = await fly_async(opts)
        collisions = v.collision_count
    sm = r.summary()
    fuse = np.asarray(r.fuse_times_s) * 1e3
    return dict(exit=r.exit_code, reason=r.reason, collisions=collisions, setpoint_rate_hz=sm["setpoint_rate_hz"],
                max_setpoint_gap_ms=sm["max_setpoint_gap_ms"], setpoint_interval_p99_ms=sm["setpoint_interval_p99_ms"],
                fuse_plan_p99_ms=sm.get("fuse_plan_p99_ms"), plan_p99_ms=sm["plan_p99_ms"],
                fuse_p99_ms=round(float(np.percentile(fuse, 99)), 2) if len(fuse) else None,
                readings=r.sensor_readings)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=2)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--inline", action="store_true")
    ns = ap.parse_args()
    if ns.inline:  # the grid work on the loop: asyncio.to_thread replaced by a plain call
        shim = types.SimpleNamespace(**{k: getattr(asyncio, k) for k in dir(asyncio) if not k.startswith("__")})
        shim.to_thread = _same_thread
        plan_loop.asyncio = shim  # type: ignore[assignment]
    for seed in range(ns.flights):
        row = asyncio.run(fly(ns.speedup, seed))
        print(json.dumps({"seed": seed, "fusion": "inline" if ns.inline else "worker thread", **row}), flush=True)


if __name__ == "__main__":
    main()
