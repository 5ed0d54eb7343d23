"""Regenerate the geographic example files in this folder with Beeline's own writers.

- ``map1.geojson`` / ``map2.geojson`` / ``map2_thin.geojson``: the paper's maps (``map1.json`` /
  ``map2.json``, local metres, and map #2 with its cup's walls thinned to 3 m, issue 14) placed at a real location — origin 47.3977 N, 8.5456 E, 488 m AMSL, next to PX4's
  default SITL home — as exclusion polygons, an inclusion polygon for the map bounds, and the
  start/goal points (plus the ``origin`` and ``bounds_ne`` members so they load back exactly).
- ``example.plan``: a small QGroundControl plan near the same origin with a rotated-rectangle
  exclusion, a circle exclusion, an inclusion polygon and a 3-waypoint mission.

Run from the repository root: ``python geofences/make_geojson.py``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from companion.geo.fences import FenceSet, Zone, circle_zone, rect_zone
from companion.geo.formats import load_fences, save_fences, save_mission
from companion.geo.frames import LocalFrame

HERE = Path(__file__).resolve().parent
ORIGIN = LocalFrame(47.3977, 8.5456, 488.0)


def rotated_rect(north_m: float, east_m: float, length_m: float, width_m: float, heading_deg: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle centred at (north, east), its long side along ``heading_deg``."""
    a = np.radians(heading_deg)
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([north_m, east_m])
    return np.array([c + s * length_m / 2 * u + t * width_m / 2 * v for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def place_map(name: str) -> Path | None:
    src = HERE / f"{name}.json"
    if not src.exists():
        print(f"{src.name} not found; skipped")
        return None
    local = load_fences(src)
    fs = local.with_frame(ORIGIN) if local.frame is None else local
    zones = list(fs.zones)
    if fs.bounds is not None:
        zones.insert(0, rect_zone(*fs.bounds, role="inclusion", name="map area"))
    out = HERE / f"{name}.geojson"
    save_fences(replace(fs, zones=tuple(zones)), out)
    return out


def example_plan() -> Path:
    fences = FenceSet(
        zones=(
            Zone("inclusion", "polygon", [[-60, -80], [-70, 150], [120, 190], [230, 60], [170, -90]], name="flight area"),
            Zone("exclusion", "polygon", rotated_rect(60, 40, 50, 18, 35), name="hangar"),
            circle_zone(110, 110, 22.0, name="mast"),
        ),
        frame=ORIGIN,
    )
    out = HERE / "example.plan"
    save_mission(out, np.array([[0.0, 0.0], [150, 60], [60, 140]]), ORIGIN, 25.0, fences=fences)
    return out


def main() -> None:
    for p in (place_map("map1"), place_map("map2"), place_map("map2_thin"), example_plan()):
        if p is not None:
            print(f"wrote {p.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
