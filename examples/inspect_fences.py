"""Print what a fence file holds: its frame, operating area, every zone, start, goal and waypoints.

    python examples/inspect_fences.py [FILE ...] [--plot OUT.png]

FILE defaults to the shipped maps. Any format `beeline fences show` reads works.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import companion

ROOT = Path(__file__).resolve().parents[1]


def describe(path: str) -> None:
    fs = companion.load_fences(path)
    frame = f"origin {fs.frame.lat_deg:.6f}, {fs.frame.lon_deg:.6f}" if fs.frame is not None else "local only"
    print(f"{path}: {len(fs.zones)} zones ({len(fs.exclusions)} exclusion, {len(fs.inclusions)} inclusion), {frame}")
    if fs.bounds is not None:
        print(f"  map bounds (N, E min/max, m): {[round(v, 1) for v in fs.bounds]}")
    for i, z in enumerate(fs.zones):
        n0, e0, n1, e1 = z.bbox()
        print(f"  zone {i:2d} {z.role:9s} {z.name or '-':14s} N {n0:7.1f}..{n1:7.1f}  E {e0:7.1f}..{e1:7.1f}")
    for name in ("start_ne", "goal_ne"):
        p = getattr(fs, name)
        if p is not None:
            print(f"  {name[:-3]:5s} N {p[0]:.1f}  E {p[1]:.1f}")
    if len(fs.waypoints_ne):
        print(f"  {len(fs.waypoints_ne)} waypoints")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=[str(ROOT / "geofences" / n) for n in ("map1.json", "map2.geojson", "example.plan")])
    ap.add_argument("--plot", help="draw the first file's zones to this PNG")
    args = ap.parse_args(argv)
    try:
        for path in args.files:
            describe(path)
    except companion.BeelineError as exc:  # a file that cannot be read: one line, exit 2
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        from companion.plotting import plot_scenario

        plot_scenario(companion.load_fences(args.files[0]), args.plot, margin_m=2.0)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
