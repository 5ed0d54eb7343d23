"""Write map #2 with its cup's walls at another thickness (issue 14): ``map2_thin.json`` and variants.

``map2.json``'s cup is three 7 m walls (floor north 56–63, sides east 32–39 and 61–68, from the
mouth at north 40). This script keeps every wall's *inner* face where it is — the cup's interior,
16 m deep and 22 m wide, where the agent is trapped, does not change — and moves the outer faces
in to the given thickness. Start, goal, bounds, origin and the ten scattered rectangles are
map2's. A wall thinner than the agent's reach (half the 10 m region: 5 m along an axis) can be
stepped over by the points-only ``paper`` profile.

Run from the repository root:

    python geofences/make_map2_walls.py                        # geofences/map2_thin.json (3 m)
    python geofences/make_map2_walls.py --thickness 4.5 --out /tmp/map2_w4.5.json
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The cup's inner faces in map2.json (metres, x north, y east): the floor's, and the two sides'.
FLOOR_NORTH_M, WEST_EAST_M, EAST_EAST_M, MOUTH_NORTH_M = 56.0, 39.0, 61.0, 40.0
CUP_WALLS = 3  # the first three obstacles of map2.json are the cup: floor, west side, east side


def cup_walls(thickness_m: float) -> list[list[float]]:
    """The cup's three rectangles [xmin, ymin, xmax, ymax] with walls ``thickness_m`` thick."""
    if not 0 < thickness_m <= 16:
        raise ValueError(f"thickness must be in (0, 16] m, got {thickness_m}")
    t = float(thickness_m)
    west, east = WEST_EAST_M - t, EAST_EAST_M + t
    return [[FLOOR_NORTH_M, west, FLOOR_NORTH_M + t, east],
            [MOUTH_NORTH_M, west, FLOOR_NORTH_M + t, WEST_EAST_M],
            [MOUTH_NORTH_M, EAST_EAST_M, FLOOR_NORTH_M + t, east]]


def map2_walls(thickness_m: float, name: str) -> dict:
    """map2.json's scenario with the cup's walls ``thickness_m`` thick, named ``name``."""
    m = json.loads((HERE / "map2.json").read_text())
    m["name"] = name
    m["description"] = (
        f"Map #2 with {thickness_m:g} m walls (issue 14): geofences/map2.json with the U-shaped cup's three walls "
        f"thinned from 7 m to {thickness_m:g} m, each keeping its inner face (the cup's interior, 16 m deep from the "
        f"mouth at north 40 to the floor at north 56 and 22 m wide between east 39 and 61, is unchanged; the outer "
        f"faces move in). A wall thinner than the agent's reach (5 m, half the 10 m region) can be stepped over by "
        f"the points-only `paper` profile. Start, goal and the ten scattered rectangles are map2's. Written by "
        f"geofences/make_map2_walls.py.")
    m["obstacles"][:CUP_WALLS] = cup_walls(thickness_m)
    return {k: m[k] for k in ("name", "description", "frame", "origin", "bounds", "start", "goal", "obstacles")}


def dumps(m: dict) -> str:
    """JSON in map2.json's layout: one rectangle (or point) per line."""
    s = json.dumps(m, indent=2)
    flat = re.sub(r"\[([^\[\]{}\"]*)\]", lambda g: "[" + ", ".join(v.strip() for v in g.group(1).split(",")) + "]", s)
    return flat + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=3.0, help="wall thickness, metres (default 3)")
    ap.add_argument("--out", type=Path, default=None, help="output file (default geofences/map2_thin.json)")
    a = ap.parse_args(argv)
    out = a.out or HERE / "map2_thin.json"
    out.write_text(dumps(map2_walls(a.thickness, out.stem)))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
