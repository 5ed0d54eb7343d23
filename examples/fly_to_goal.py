"""Start the mock vehicle on loopback and fly it to its goal around a fence file, from Python.

    python examples/fly_to_goal.py [FENCES] [--speedup K] [--dry-run]

FENCES defaults to geofences/map2.json (paper map #2, the cup). The vehicle's home is the file's
start; the companion connects to it over UDP on 127.0.0.1 (a real autopilot or SITL: pass its URL
to companion.fly instead). Exit: the flight's exit code (0 = goal reached, no breach).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

import companion
from sim import MockVehicle, VehicleConfig

ROOT = Path(__file__).resolve().parents[1]


async def run(fences_path: str, speedup: float, dry_run: bool) -> int:
    fs = companion.load_fences(fences_path)
    if fs.frame is None or fs.start_ne is None or fs.goal_ne is None:
        print(f"error: {fences_path}: needs a geographic origin, a start and a goal", file=sys.stderr)
        return 2
    (lat0,), (lon0,) = fs.frame.to_geodetic(fs.start_ne[None])
    (glat,), (glon,) = fs.frame.to_geodetic(fs.goal_ne[None])
    vehicle_cfg = VehicleConfig(dialect="ardupilot", home=(float(lat0), float(lon0), fs.frame.alt_m, 0.0),
                                speedup=speedup, out=None, listen=("127.0.0.1", 0), fences_path=fences_path)
    async with MockVehicle(vehicle_cfg) as vehicle:           # the SITL stand-in, on this event loop
        host, port = vehicle.listen_address[:2]
        result = await companion.fly(f"udpout:{host}:{port}", fences_path, goal=(float(glat), float(glon)),
                                     time_scale=speedup, dry_run=dry_run, ready_timeout_s=30.0)
        breaches = vehicle.breach_count
    if dry_run:
        print(f"{result.reason}: {len(result.route_ne)} route points")
    else:
        for k, v in result.summary().items():
            print(f"{k:22s} {v}")
        print(f"{'vehicle breaches':22s} {breaches}")
    return result.exit_code if not breaches else companion.EXIT_BREACH


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fences", nargs="?", default=str(ROOT / "geofences" / "map2.json"))
    ap.add_argument("--speedup", type=float, default=10.0, help="simulated seconds per wall second")
    ap.add_argument("--dry-run", action="store_true", help="plan the route from the vehicle's position; never arm")
    args = ap.parse_args(argv)
    return asyncio.run(run(args.fences, args.speedup, args.dry_run))


if __name__ == "__main__":
    sys.exit(main())
