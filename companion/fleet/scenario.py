"""A fleet scenario: the local scenario JSON (companion/geo/formats/scenario.py) with optional keys

```
"vehicles": [{"start": [north, east], "goal": [north, east],   # required; inside "bounds", outside
              "priority": 0,                                   # every raw obstacle; a HIGHER priority
              "name": "v1"}, ...],                             # has the right of way; name: "v<i+1>"
"separation_m": 5,                                             # optional, > 0
"traffic": [{"icao": "A1B2C3",                                 # hex text or an int 0..0xFFFFFF
             "callsign": "DLH4AB",                             # optional, at most 8 characters
             "alt_m": 120,                                     # above the scenario origin's altitude
             "track": [[t_s, north, east], ...]}],             # >= 2 points, t strictly increasing
"traffic_clock": "boot"                                        # or "takeoff": traffic time 0 is the
                                                               # first vehicle's lift-off
```
(1..64 vehicles; vehicle i gets MAVLink system id i + 1; names unique; starts at least 1 m apart;
traffic times in simulated seconds since the start, >= 0). Unknown keys are ignored, as in the rest
of the format. ``load_scenario`` calls :func:`read_fleet` on every scenario, so ``load_fences``
refuses a bad fleet with a FenceFileError naming the file and the key (``vehicles[2].goal``).

This module reads the file's ``bounds``, ``obstacles`` and ``zones`` itself (never through
companion.geo.formats, which calls it: no import cycle); their full validation stays there.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import Zone, circle_zone, open_ring, rect_zone
from companion.geo.formats._common import load_json, number, read_text
from companion.geo.obstacles import ObstacleSet

MAX_VEHICLES = 64
MIN_START_GAP_M = 1.0
MAX_TRAFFIC = 1_000
MAX_TRACK_POINTS = 100_000
MAX_NAME_CHARS = 64
MAX_CALLSIGN_CHARS = 8
_HEX = re.compile(r"(0[xX])?[0-9a-fA-F]{1,6}")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FleetVehicle:
    """One vehicle: ``start_ne``/``goal_ne`` (2,) local ``[north_m, east_m]``; ``sysid`` = index + 1."""

    name: str
    start_ne: np.ndarray
    goal_ne: np.ndarray
    priority: int = 0
    sysid: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_ne", _frozen(np.reshape(self.start_ne, 2)))
        object.__setattr__(self, "goal_ne", _frozen(np.reshape(self.goal_ne, 2)))


@dataclass(frozen=True, eq=False)
class TrafficTrack:
    """A crewed aircraft: ICAO address (24 bit), callsign, altitude above the origin (m) and its
    ``track`` (K, 3) ``[t_s, north_m, east_m]`` (t strictly increasing)."""

    icao: int
    callsign: str
    alt_m: float
    track: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "track", _frozen(np.reshape(self.track, (-1, 3))))


@dataclass(frozen=True, eq=False)
class FleetScenario:
    vehicles: tuple[FleetVehicle, ...]
    traffic: tuple[TrafficTrack, ...] = ()
    separation_m: float | None = None
    #: "boot" (traffic times from the simulation's start) or "takeoff" (from the first lift-off)
    traffic_clock: str = "boot"


# ---- the scenario's own area and obstacles (raw, no margin) ----------------------------------
def _pair(path: str, feature: str, value: object) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise FenceFileError(path, f"expected [north, east] (metres), got {value!r}"[:200], feature)
    return np.array([number(path, feature, value[0], "north"), number(path, feature, value[1], "east")])


def _bounds(path: str, obj: dict) -> tuple[float, float, float, float]:
    b = obj.get("bounds")
    if not isinstance(b, (list, tuple)) or len(b) != 4:
        raise FenceFileError(path, "a fleet needs 'bounds': [xmin, ymin, xmax, ymax]", "bounds")
    x0, y0, x1, y1 = (number(path, "bounds", v, n) for v, n in zip(b, ("xmin", "ymin", "xmax", "ymax")))
    if not (x0 < x1 and y0 < y1):
        raise FenceFileError(path, "xmin < xmax and ymin < ymax are needed", "bounds")
    return x0, y0, x1, y1


def _raw_obstacles(path: str, obj: dict) -> tuple[list[tuple[str, Zone]], ObstacleSet]:
    """The exclusion zones as the file draws them (``obstacles`` rectangles, exclusion ``zones``),
    each with its key, and their ObstacleSet without a margin."""
    zones: list[tuple[str, Zone]] = []
    obstacles = obj.get("obstacles") or []
    for i, o in enumerate(obstacles if isinstance(obstacles, list) else []):
        if not isinstance(o, (list, tuple)) or len(o) != 4:
            raise FenceFileError(path, "expected [xmin, ymin, xmax, ymax]", f"obstacles[{i}]")
        x0, y0, x1, y1 = (number(path, f"obstacles[{i}]", v, "coordinate") for v in o)
        zones.append((f"obstacles[{i}]", rect_zone(x0, y0, x1, y1)))
    extra = obj.get("zones") or []
    for i, z in enumerate(extra if isinstance(extra, list) else []):
        if not isinstance(z, dict) or z.get("role", "exclusion") != "exclusion":
            continue
        feature = f"zones[{i}]"
        if z.get("kind", "polygon") == "circle":
            c = _pair(path, feature, z.get("centre", z.get("center")))
            zones.append((feature, circle_zone(c[0], c[1], number(path, feature, z.get("radius_m"), "radius_m"))))
        elif isinstance(z.get("vertices"), list):
            v = np.array([_pair(path, feature, p) for p in z["vertices"]]).reshape(-1, 2)
            zones.append((feature, Zone("exclusion", "polygon", open_ring(v))))
    for feature, zn in zones:
        why = zn.problem()
        if why is not None:
            raise FenceFileError(path, why, feature)
    return zones, ObstacleSet.from_zones([zn for _, zn in zones], margin_m=0.0)


def _place(path: str, feature: str, value: object, bounds, zones: list[tuple[str, Zone]],
           obstacles: ObstacleSet) -> np.ndarray:
    p = _pair(path, feature, value)
    if not (bounds[0] <= p[0] <= bounds[2] and bounds[1] <= p[1] <= bounds[3]):
        raise FenceFileError(path, f"({p[0]:g}, {p[1]:g}) is outside the bounds {list(bounds)}", feature)
    d = obstacles.distances(p)
    if d.size and float(d.min()) <= 0.0:
        import shapely

        pt = shapely.Point(p)
        which = next((key for key, zn in zones if zn.to_shapely().intersects(pt)), "an obstacle")
        raise FenceFileError(path, f"({p[0]:g}, {p[1]:g}) is inside {which}", feature)
    return p


# ---- the keys --------------------------------------------------------------------------------
def _vehicles(path: str, obj: dict) -> tuple[FleetVehicle, ...]:
    raw = obj["vehicles"]
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_VEHICLES:
        raise FenceFileError(path, f"must be a list of 1..{MAX_VEHICLES} vehicle objects", "vehicles")
    bounds = _bounds(path, obj)
    zones, obstacles = _raw_obstacles(path, obj)
    out: list[FleetVehicle] = []
    names: dict[str, int] = {}
    for i, v in enumerate(raw):
        feature = f"vehicles[{i}]"
        if not isinstance(v, dict):
            raise FenceFileError(path, "a vehicle must be an object {\"start\": [n, e], \"goal\": [n, e]}", feature)
        for key in ("start", "goal"):
            if v.get(key) is None:
                raise FenceFileError(path, f"missing '{key}': [north, east]", f"{feature}.{key}")
        start = _place(path, f"{feature}.start", v["start"], bounds, zones, obstacles)
        goal = _place(path, f"{feature}.goal", v["goal"], bounds, zones, obstacles)
        priority = v.get("priority", 0)
        if isinstance(priority, bool) or not isinstance(priority, int):
            raise FenceFileError(path, f"must be an integer, got {priority!r}", f"{feature}.priority")
        name = v.get("name", f"v{i + 1}")
        if not isinstance(name, str) or not name.strip() or len(name) > MAX_NAME_CHARS:
            raise FenceFileError(path, f"must be a non-empty text of at most {MAX_NAME_CHARS} characters, "
                                       f"got {name!r}"[:200], f"{feature}.name")
        if name in names:
            raise FenceFileError(path, f"name {name!r} is also vehicles[{names[name]}]'s", f"{feature}.name")
        names[name] = i
        for j, w in enumerate(out):
            gap = float(np.hypot(*(start - w.start_ne)))
            if gap < MIN_START_GAP_M:
                raise FenceFileError(path, f"{gap:.2f} m from vehicles[{j}].start; starts must be at least "
                                           f"{MIN_START_GAP_M:g} m apart", f"{feature}.start")
        out.append(FleetVehicle(name, start, goal, priority, sysid=i + 1))
    return tuple(out)


def _icao(path: str, feature: str, value: object) -> int:
    if isinstance(value, str) and _HEX.fullmatch(value.strip()):
        return int(value.strip(), 16)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 0xFFFFFF:
        return value
    raise FenceFileError(path, f"must be a 24-bit ICAO address: hex text such as 'A1B2C3' or an integer "
                               f"0..{0xFFFFFF}, got {value!r}"[:200], feature)


def _track(path: str, feature: str, value: object) -> np.ndarray:
    if not isinstance(value, list) or not 2 <= len(value) <= MAX_TRACK_POINTS:
        raise FenceFileError(path, f"must be a list of 2..{MAX_TRACK_POINTS} points [t_s, north, east]", feature)
    rows = []
    for k, p in enumerate(value):
        if not isinstance(p, (list, tuple)) or len(p) != 3:
            raise FenceFileError(path, f"expected [t_s, north, east], got {p!r}"[:200], f"{feature}[{k}]")
        rows.append([number(path, f"{feature}[{k}]", x, n) for x, n in zip(p, ("t_s", "north", "east"))])
    a = np.asarray(rows, dtype=float)
    if a[0, 0] < 0.0:
        raise FenceFileError(path, f"t_s {a[0, 0]:g} is before the start (0 s)", f"{feature}[0]")
    bad = np.flatnonzero(np.diff(a[:, 0]) <= 0.0)
    if len(bad):
        k = int(bad[0]) + 1
        raise FenceFileError(path, f"t_s {a[k, 0]:g} is not after the previous point's {a[k - 1, 0]:g} "
                                   "(times must increase strictly)", f"{feature}[{k}]")
    return a


def _traffic(path: str, obj: dict) -> tuple[TrafficTrack, ...]:
    raw = obj.get("traffic")
    if raw is None:
        return ()
    if not isinstance(raw, list) or len(raw) > MAX_TRAFFIC:
        raise FenceFileError(path, f"must be a list of at most {MAX_TRAFFIC} aircraft objects", "traffic")
    out: list[TrafficTrack] = []
    seen: dict[int, int] = {}
    for i, a in enumerate(raw):
        feature = f"traffic[{i}]"
        if not isinstance(a, dict):
            raise FenceFileError(path, "an aircraft must be an object {\"icao\", \"alt_m\", \"track\"}", feature)
        for key in ("icao", "alt_m", "track"):
            if a.get(key) is None:
                raise FenceFileError(path, f"missing '{key}'", f"{feature}.{key}")
        icao = _icao(path, f"{feature}.icao", a["icao"])
        if icao in seen:
            raise FenceFileError(path, f"ICAO address {icao:06X} is also traffic[{seen[icao]}]'s", f"{feature}.icao")
        seen[icao] = i
        cs = a.get("callsign", "")
        if not isinstance(cs, str) or len(cs) > MAX_CALLSIGN_CHARS or not (cs.isascii() and cs.isprintable()):
            raise FenceFileError(path, f"must be text of at most {MAX_CALLSIGN_CHARS} printable ASCII characters, "
                                       f"got {cs!r}"[:200], f"{feature}.callsign")
        alt = number(path, f"{feature}.alt_m", a["alt_m"], "alt_m")
        out.append(TrafficTrack(icao, cs, alt, _track(path, f"{feature}.track", a["track"])))
    return tuple(out)


def _separation(path: str, obj: dict) -> float | None:
    if obj.get("separation_m") is None:
        return None
    s = number(path, "separation_m", obj["separation_m"], "separation_m")
    if s <= 0.0:
        raise FenceFileError(path, f"must be > 0 m, got {s:g}", "separation_m")
    return s


def read_fleet(path: str, obj: object) -> FleetScenario | None:
    """The scenario's fleet, or None when it has no ``vehicles`` (``separation_m`` and ``traffic``
    are still checked). FenceFileError (exit 2) names the file and the key for bad input."""
    if not isinstance(obj, dict):
        return None
    separation = _separation(path, obj)
    traffic = _traffic(path, obj)
    clock = obj.get("traffic_clock", "boot")
    if clock not in ("boot", "takeoff"):
        raise FenceFileError(path, f"expected \"boot\" or \"takeoff\", got {clock!r}"[:200], "traffic_clock")
    if obj.get("vehicles") is None:
        return None
    return FleetScenario(_vehicles(path, obj), traffic, separation, clock)


def load_fleet(path: str | Path) -> FleetScenario:
    """The fleet of a scenario file; a file without ``vehicles`` is a FenceFileError (see
    :func:`is_fleet_map`). The zones themselves are read by ``companion.geo.formats.load_fences``."""
    p = str(path)
    fleet = read_fleet(p, load_json(p, read_text(p), "scenario JSON"))
    if fleet is None:
        raise FenceFileError(p, "not a fleet scenario: no 'vehicles': [{\"start\": [n, e], \"goal\": [n, e]}, ...]",
                             "vehicles")
    return fleet


def is_fleet_map(path: str | Path) -> bool:
    """True for a readable JSON object with a ``vehicles`` key (not validated: see :func:`load_fleet`)."""
    try:
        obj = load_json(str(path), read_text(str(path)), "scenario JSON")
    except FenceFileError:
        return False
    return isinstance(obj, dict) and obj.get("vehicles") is not None
