"""The local scenario JSON of the research maps: metres in the local NED frame.

```
{"frame": "local_ned",                      # optional; the only frame accepted
 "origin": [lat, lon, alt],                 # optional: places the map on the Earth
 "bounds": [xmin, ymin, xmax, ymax],        # required: the map area (x north, y east)
 "start": [x, y], "goal": [x, y],           # optional here (the CLI can give them); inside bounds
 "obstacles": [[xmin, ymin, xmax, ymax], ...],   # axis-aligned exclusion rectangles
 "zones": [                                 # optional, Beeline's extension for other shapes
   {"role": "exclusion", "kind": "polygon", "vertices": [[x, y], ...], "name": "..."},
   {"role": "inclusion", "kind": "circle", "centre": [x, y], "radius_m": r}],
 "waypoints": [[x, y], ...],                # optional
 "unmapped": [[xmin, ymin, xmax, ymax],     # optional: physical obstacles NO fence holds (the mock
              {"polygon": [[x, y], ...]},   # vehicle's sensors find them); never in the FenceSet
              [[x, y], [x, y], [x, y], ...]]}
```
``FenceSet.bounds`` = bounds; each obstacle becomes ``rect_zone(...)``; ``frame`` = the origin
(None without one). Unknown keys are ignored. Start/goal inside an obstacle is the planner's
check, not the format's. ``unmapped`` is validated here (a bad shape is a FenceFileError naming
the file and ``unmapped[i]``) but kept out of the FenceSet: :func:`read_unmapped` reads it for
``beeline demo``, which gives it to the mock vehicle, never to the companion.
"""

from __future__ import annotations

import json

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet, Zone, circle_zone, open_ring, rect_zone
from companion.geo.formats._common import check_zone_count, number, origin_from
from companion.geo.frames import LocalFrame

#: How far (m) a scenario's bounds may reach from its origin: the local north-east frame is a
#: tangent plane, and over 1 000 km (a 78 km drop of the earth's surface) it is not a map any more.
MAX_EXTENT_M = 1_000_000.0


def looks_like_scenario(obj: object) -> bool:
    return isinstance(obj, dict) and ("obstacles" in obj or obj.get("frame") == "local_ned" or "bounds" in obj)


def _xy(path: str, feature: str, value: object) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise FenceFileError(path, f"expected [x, y] (metres), got {value!r}", feature)
    return np.array([number(path, feature, value[0], "x"), number(path, feature, value[1], "y")])


def _box(path: str, feature: str, value: object) -> tuple[float, float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise FenceFileError(path, f"expected [xmin, ymin, xmax, ymax], got {value!r}", feature)
    b = tuple(number(path, feature, v, name) for v, name in zip(value, ("xmin", "ymin", "xmax", "ymax")))
    if not b[0] < b[2]:
        raise FenceFileError(path, f"xmin {b[0]:g} must be < xmax {b[2]:g}", feature)
    if not b[1] < b[3]:
        raise FenceFileError(path, f"ymin {b[1]:g} must be < ymax {b[3]:g}", feature)
    return b[0], b[1], b[2], b[3]


def _zone(path: str, feature: str, z: object) -> Zone:
    if not isinstance(z, dict):
        raise FenceFileError(path, "a zone must be an object", feature)
    role = z.get("role", "exclusion")
    if role not in ("exclusion", "inclusion"):
        raise FenceFileError(path, f"unknown role {role!r} (expected 'exclusion' or 'inclusion')", feature)
    kind = z.get("kind", "polygon")
    name = str(z.get("name", ""))
    if kind == "circle":
        c = _xy(path, feature, z.get("centre", z.get("center")))
        if z.get("radius_m") is None:
            raise FenceFileError(path, "circle needs radius_m", feature)
        zone = circle_zone(c[0], c[1], number(path, feature, z["radius_m"], "radius_m"), role, name)
    elif kind == "polygon":
        verts = z.get("vertices")
        if not isinstance(verts, list):
            raise FenceFileError(path, "polygon needs 'vertices': [[x, y], ...]", feature)
        v = np.array([_xy(path, f"{feature}.vertices[{k}]", p) for k, p in enumerate(verts)]).reshape(-1, 2)
        zone = Zone(role, "polygon", open_ring(v), name=name)
    else:
        raise FenceFileError(path, f"unknown zone kind {kind!r} (expected 'polygon' or 'circle')", feature)
    why = zone.problem()
    if why is not None:
        raise FenceFileError(path, why, feature)
    return zone


def _unmapped_shape(path: str, feature: str, u: object) -> np.ndarray:
    """One ``unmapped`` entry as its (V, 2) polygon ring (open, counter-clockwise not required)."""
    import shapely

    if isinstance(u, dict):
        if set(u) - {"polygon", "name"} or "polygon" not in u:
            raise FenceFileError(path, "expected [xmin, ymin, xmax, ymax], {\"polygon\": [[x, y], ...]} or "
                                       "[[x, y], ...]", feature)
        u = u["polygon"]
        if not isinstance(u, list) or not all(isinstance(p, (list, tuple)) for p in u):
            raise FenceFileError(path, "polygon must be [[x, y], ...]", feature)
    if isinstance(u, (list, tuple)) and len(u) == 4 and not any(isinstance(v, (list, tuple)) for v in u):
        x0, y0, x1, y1 = _box(path, feature, u)
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    if not isinstance(u, (list, tuple)) or not all(isinstance(p, (list, tuple)) for p in u):
        raise FenceFileError(path, f"expected [xmin, ymin, xmax, ymax] or a polygon [[x, y], ...], got {u!r}"[:200],
                             feature)
    v = np.array([_xy(path, f"{feature}[{k}]", p) for k, p in enumerate(u)], dtype=float).reshape(-1, 2)
    v = open_ring(v)
    if len(v) < 3:
        raise FenceFileError(path, f"a polygon needs at least 3 vertices, got {len(v)}", feature)
    poly = shapely.Polygon(v)
    if not poly.is_valid or poly.area <= 0.0:
        raise FenceFileError(path, "the polygon is not simple (self-intersecting or without area)", feature)
    return v


def read_unmapped(path: str, obj: object) -> list[np.ndarray]:
    """A scenario's ``unmapped`` obstacles: one (V, 2) vertex array per obstacle (x north, y
    east, the scenario's local frame; a rectangle as its 4 corners). Empty when the key is
    absent. FenceFileError (exit 2) names the file and ``unmapped[i]`` for a bad shape."""
    if not isinstance(obj, dict) or obj.get("unmapped") is None:
        return []
    raw = obj["unmapped"]
    if not isinstance(raw, list):
        raise FenceFileError(path, "must be a list of [xmin, ymin, xmax, ymax] or polygons", "unmapped")
    check_zone_count(path, len(raw))
    return [_unmapped_shape(path, f"unmapped[{i}]", u) for i, u in enumerate(raw)]


def load_scenario(path: str, obj: object, origin: LocalFrame | None) -> FenceSet:
    if not isinstance(obj, dict):
        raise FenceFileError(path, f"a scenario must be a JSON object, got {type(obj).__name__}")
    fr = obj.get("frame", "local_ned")
    if fr != "local_ned":
        raise FenceFileError(path, f"frame {fr!r} is not supported (only 'local_ned': x north, y east, metres)", "frame")
    if "bounds" not in obj:
        raise FenceFileError(path, "missing 'bounds': [xmin, ymin, xmax, ymax]", "bounds")
    bounds = _box(path, "bounds", obj["bounds"])
    if max(abs(float(v)) for v in bounds) > MAX_EXTENT_M:
        raise FenceFileError(path, f"{list(bounds)} reach beyond {MAX_EXTENT_M / 1000:g} km from the origin: "
                                   "a local north-east frame does not stretch that far", "bounds")
    frame = origin_from(path, "origin", obj["origin"]) if obj.get("origin") is not None else None
    obstacles = obj.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise FenceFileError(path, "must be a list of [xmin, ymin, xmax, ymax]", "obstacles")
    extra = obj.get("zones", [])
    if not isinstance(extra, list):
        raise FenceFileError(path, "must be a list of zone objects", "zones")
    check_zone_count(path, len(obstacles) + len(extra))
    read_unmapped(path, obj)  # validated with the file, but never a zone: the companion must not know them
    zones = [rect_zone(*_box(path, f"obstacles[{i}]", o), name=f"obstacle {i}") for i, o in enumerate(obstacles)]
    zones += [_zone(path, f"zones[{i}]", z) for i, z in enumerate(extra)]
    from companion.fleet.scenario import read_fleet

    read_fleet(path, obj)  # the fleet keys (vehicles, separation_m, traffic), validated with the file
    pts: dict[str, np.ndarray | None] = {}
    for key in ("start", "goal"):
        if obj.get(key) is None:
            pts[key] = None
            continue
        p = _xy(path, key, obj[key])
        if not (bounds[0] <= p[0] <= bounds[2] and bounds[1] <= p[1] <= bounds[3]):
            raise FenceFileError(path, f"{key} ({p[0]:g}, {p[1]:g}) is outside the bounds {list(bounds)}", key)
        pts[key] = p
    wps = obj.get("waypoints", [])
    if not isinstance(wps, list):
        raise FenceFileError(path, "must be a list of [x, y]", "waypoints")
    wp = np.array([_xy(path, f"waypoints[{i}]", w) for i, w in enumerate(wps)]).reshape(-1, 2)
    fs = FenceSet(zones=tuple(zones), frame=frame, bounds=bounds, start_ne=pts["start"], goal_ne=pts["goal"],
                  waypoints_ne=wp, source=path)
    if origin is not None:
        fs = fs.with_frame(origin)
    return fs


def dump_scenario(fences: FenceSet, path: str) -> str:
    """The fence set as a scenario JSON: axis-aligned exclusion rectangles in ``obstacles``,
    every other zone in ``zones``. Bounds: the set's own, else its extent."""
    obstacles, zones = [], []
    for z in fences.zones:
        if z.role == "exclusion" and z.is_axis_rect:
            obstacles.append([float(v) for v in z.bbox()])
        elif z.kind == "circle":
            zones.append({"role": z.role, "kind": "circle", "centre": [float(v) for v in z.vertices_ne[0]],
                          "radius_m": float(z.radius_m), **({"name": z.name} if z.name else {})})
        else:
            zones.append({"role": z.role, "kind": "polygon", "vertices": z.vertices_ne.tolist(),
                          **({"name": z.name} if z.name else {})})
    out: dict = {"frame": "local_ned"}
    if fences.frame is not None:
        f = fences.frame
        out["origin"] = [f.lat_deg, f.lon_deg, f.alt_m]
    out["bounds"] = [float(v) for v in (fences.bounds if fences.bounds is not None else fences.extent())]
    for key, p in (("start", fences.start_ne), ("goal", fences.goal_ne)):
        if p is not None:
            out[key] = [float(p[0]), float(p[1])]
    out["obstacles"] = obstacles
    if zones:
        out["zones"] = zones
    if len(fences.waypoints_ne):
        out["waypoints"] = fences.waypoints_ne.tolist()
    return json.dumps(out, indent=1, allow_nan=False) + "\n"
