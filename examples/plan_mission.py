"""Plan a mission file offline around its fences and write it as a QGroundControl .plan.

    python examples/plan_mission.py [FENCES] [OUT.plan] [--seed N] [--margin M]

FENCES defaults to geofences/example.plan (a QGC plan with fences and waypoints), OUT to
mission.plan. Exit 0 when a safe path was written, 1 when the planner gave up (nothing written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import companion

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fences", nargs="?", default=str(ROOT / "geofences" / "example.plan"))
    ap.add_argument("out", nargs="?", default="mission.plan")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--margin", type=float, default=2.0, help="metres kept from every zone")
    ap.add_argument("--alt", type=float, default=15.0, help="mission altitude above home, metres")
    args = ap.parse_args(argv)

    fences = companion.load_fences(args.fences)
    config = companion.offline_config(margin_m=args.margin)
    result = companion.plan(fences, config=config, seed=args.seed)   # start, waypoints, goal: the file's
    print(f"{args.fences}: {len(fences.zones)} zones, {len(result.stops)} stops -> {result.reason}, "
          f"{result.length_m:.1f} m in {result.steps} steps")
    if not result.success:
        print(f"{args.out} not written", file=sys.stderr)
        return 1
    result.save(args.out, alt_m=args.alt)                             # refuses an unsafe path
    print(f"wrote {args.out} ({len(result.path) - 1} waypoints at {args.alt:g} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
