"""The vehicle's own fence truth: a minimal fence-file reader, fence mission items, and breach detection.

Geometry is in the vehicle's local frame: x = north_m, y = east_m from the EKF origin (home).
Readers: GeoJSON FeatureCollection (Polygon, Point+radius_m; properties.role exclusion|inclusion),
QGC .plan geoFence, QGC WPL 110 fence rows (5001-5004), the local scenario JSON
({"frame": "local_ned", ...}), and ArduPilot's legacy "lat lon" fence list (return point first).
Deliberately independent of `companion` (the mock vehicle must not share the code it tests).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import pymap3d
import shapely
from shapely.geometry import Polygon

CMD_POLY_INCLUSION = 5001
CMD_POLY_EXCLUSION = 5002
CMD_CIRCLE_INCLUSION = 5003
CMD_CIRCLE_EXCLUSION = 5004
CMD_RETURN_POINT = 5000
FENCE_COMMANDS = (CMD_POLY_INCLUSION, CMD_POLY_EXCLUSION, CMD_CIRCLE_INCLUSION, CMD_CIRCLE_EXCLUSION)


class FenceError(ValueError):
    """A fence file or fence upload the vehicle cannot use (message names the source and the reason)."""


@dataclass(frozen=True, slots=True)
class Origin:
    """Geodetic origin of the local frame (deg, deg, m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = pymap3d.geodetic2ned(lat_deg, lon_deg, self.alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        return float(n), float(e)

    def to_latlon(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon)


@dataclass(frozen=True, slots=True)
class Zone:
    """One fence zone. polygon_ne: (K, 2) vertices (north_m, east_m); or a circle centre_ne + radius_m."""

    inclusion: bool
    polygon_ne: tuple[tuple[float, float], ...] | None = None
    centre_ne: tuple[float, float] | None = None
    radius_m: float | None = None
    name: str = ""
    _poly: Polygon | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.polygon_ne is not None:
            if len(self.polygon_ne) < 3:
                raise FenceError(f"zone {self.name!r}: a polygon needs at least 3 vertices")
            poly = Polygon(self.polygon_ne)
            if not poly.is_valid or poly.area <= 0:
                raise FenceError(f"zone {self.name!r}: polygon is self-intersecting or degenerate")
            object.__setattr__(self, "_poly", poly)
            return
        if self.centre_ne is None or self.radius_m is None or not (self.radius_m > 0):
            raise FenceError(f"zone {self.name!r}: a circle needs a centre and a radius > 0")

    def contains(self, north_m: float, east_m: float) -> bool:
        if self.polygon_ne is not None:
            return bool(shapely.intersects_xy(self._poly, north_m, east_m))  # boundary counts as inside
        cn, ce = self.centre_ne  # type: ignore[misc]
        return math.hypot(north_m - cn, east_m - ce) <= self.radius_m  # type: ignore[operator]

    @property
    def shape(self) -> Polygon:
        if self.polygon_ne is not None:
            return self._poly
        return shapely.Point(self.centre_ne).buffer(self.radius_m, quad_segs=32)


# --------------------------------------------------------------------------------------------
# readers

def load_fence_file(path: str | Path, origin: Origin) -> list[Zone]:
    """Zones of a fence file, in the local frame of `origin`. Raises FenceError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FenceError(f"{path}: cannot read ({exc.strerror})") from None
    stripped = text.lstrip()
    try:
        if stripped.startswith("{"):
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise FenceError(f"{path}: malformed JSON ({exc.msg} at line {exc.lineno})") from None
            if not isinstance(data, dict):
                raise FenceError(f"{path}: expected a JSON object")
            if data.get("type") == "FeatureCollection":
                return from_geojson(data, origin)
            if data.get("fileType") == "Plan" or "geoFence" in data:
                return _from_plan(data, origin)
            if data.get("frame") == "local_ned":
                return _from_scenario(data, origin)
            raise FenceError("unrecognised JSON (not a FeatureCollection, .plan or local_ned scenario)")
        if stripped.upper().startswith("QGC WPL"):
            return _from_wpl(text, origin)
        return _from_legacy_list(text, origin)
    except FenceError as exc:
        msg = str(exc)
        raise FenceError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FenceError(f"{path}: invalid fence data ({exc})") from None


def _num(v: object, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise FenceError(f"{what}: not a finite number ({v!r})")
    return float(v)


def from_geojson(data: dict, origin: Origin) -> list[Zone]:
    zones: list[Zone] = []
    for i, feat in enumerate(data.get("features") or []):
        geom = feat.get("geometry") or {}
        props = feat.get("properties") or {}
        role = str(props.get("role", "exclusion")).lower()
        name = str(props.get("name", f"feature {i}"))
        gtype = geom.get("type")
        if gtype == "Polygon":
            if role not in ("exclusion", "inclusion"):
                raise FenceError(f"feature {i}: unknown role {role!r} for a polygon")
            ring = geom["coordinates"][0]
            pts = [origin.to_ne(_num(p[1], f"feature {i} lat"), _num(p[0], f"feature {i} lon")) for p in ring]
            if len(pts) > 1 and pts[0] == pts[-1]:
                pts = pts[:-1]
            zones.append(Zone(role == "inclusion", polygon_ne=tuple(pts), name=name))
        elif gtype == "Point" and "radius_m" in props:
            if role not in ("exclusion", "inclusion"):
                continue
            lon, lat = geom["coordinates"][:2]
            zones.append(Zone(role == "inclusion", centre_ne=origin.to_ne(_num(lat, "lat"), _num(lon, "lon")),
                              radius_m=_num(props["radius_m"], f"feature {i} radius_m"), name=name))
        # start/goal/waypoint points are not fences
    return zones


def _from_plan(data: dict, origin: Origin) -> list[Zone]:
    fence = data.get("geoFence") or {}
    zones: list[Zone] = []
    for i, poly in enumerate(fence.get("polygons") or []):
        pts = tuple(origin.to_ne(_num(p[0], "lat"), _num(p[1], "lon")) for p in poly["polygon"])
        zones.append(Zone(bool(poly.get("inclusion", True)), polygon_ne=pts, name=f"polygon {i}"))
    for i, circ in enumerate(fence.get("circles") or []):
        c = circ["circle"]
        zones.append(Zone(bool(circ.get("inclusion", True)),
                          centre_ne=origin.to_ne(_num(c["center"][0], "lat"), _num(c["center"][1], "lon")),
                          radius_m=_num(c["radius"], "radius"), name=f"circle {i}"))
    return zones


def _from_scenario(data: dict, origin: Origin) -> list[Zone]:
    if data.get("origin") is not None:
        lat, lon, alt = (list(data["origin"]) + [origin.alt_m])[:3]
        src = Origin(_num(lat, "origin lat"), _num(lon, "origin lon"), _num(alt, "origin alt"))
    else:
        src = origin

    def conv(n: float, e: float) -> tuple[float, float]:
        if src == origin:
            return (n, e)
        return origin.to_ne(*src.to_latlon(n, e))

    zones: list[Zone] = []
    for i, ob in enumerate(data.get("obstacles") or []):
        xmin, ymin, xmax, ymax = (_num(v, f"obstacle {i}") for v in ob)
        if not (xmax > xmin and ymax > ymin):
            raise FenceError(f"obstacle {i}: degenerate rectangle {ob}")
        corners = [conv(xmin, ymin), conv(xmax, ymin), conv(xmax, ymax), conv(xmin, ymax)]
        zones.append(Zone(False, polygon_ne=tuple(corners), name=f"obstacle {i}"))
    if data.get("bounds") is not None:
        xmin, ymin, xmax, ymax = (_num(v, "bounds") for v in data["bounds"])
        corners = [conv(xmin, ymin), conv(xmax, ymin), conv(xmax, ymax), conv(xmin, ymax)]
        zones.append(Zone(True, polygon_ne=tuple(corners), name="bounds"))
    return zones


def _from_wpl(text: str, origin: Origin) -> list[Zone]:
    rows: list[tuple[int, float, float, float]] = []  # command, param1, lat, lon
    for lineno, line in enumerate(text.splitlines()[1:], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        f = line.split()
        if len(f) < 12:
            raise FenceError(f"line {lineno}: expected 12 fields, got {len(f)}")
        cmd = int(float(f[3]))
        if cmd in FENCE_COMMANDS:
            rows.append((cmd, float(f[4]), float(f[8]), float(f[9])))
    return zones_from_rows(rows, origin.to_ne)


def _from_legacy_list(text: str, origin: Origin) -> list[Zone]:
    pts = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        f = line.split()
        if len(f) != 2:
            raise FenceError(f"line {lineno}: expected 'lat lon'")
        pts.append(origin.to_ne(float(f[0]), float(f[1])))
    if len(pts) < 5:
        raise FenceError("legacy fence list needs a return point and at least 3 vertices plus the closing point")
    return [Zone(True, polygon_ne=tuple(pts[1:-1]), name="legacy fence")]


def zones_from_rows(rows: Iterable[tuple[int, float, float, float]],
                    to_ne: Callable[[float, float], tuple[float, float]]) -> list[Zone]:
    """Zones from fence mission rows (command, param1, lat_deg, lon_deg) in upload order."""
    zones: list[Zone] = []
    rows = list(rows)
    i = 0
    while i < len(rows):
        cmd, p1, lat, lon = rows[i]
        if cmd in (CMD_CIRCLE_INCLUSION, CMD_CIRCLE_EXCLUSION):
            zones.append(Zone(cmd == CMD_CIRCLE_INCLUSION, centre_ne=to_ne(lat, lon), radius_m=p1,
                              name=f"item {i}"))
            i += 1
            continue
        if cmd in (CMD_POLY_INCLUSION, CMD_POLY_EXCLUSION):
            n = int(p1)
            if n < 3:
                raise FenceError(f"item {i}: polygon vertex count {n} < 3")
            group = rows[i:i + n]
            if len(group) < n or any(r[0] != cmd or int(r[1]) != n for r in group):
                raise FenceError(f"item {i}: polygon of {n} vertices is incomplete or mixed")
            zones.append(Zone(cmd == CMD_POLY_INCLUSION, polygon_ne=tuple(to_ne(r[2], r[3]) for r in group),
                              name=f"item {i}"))
            i += n
            continue
        i += 1  # return point or anything else
    return zones


def storage_bytes(zones: Iterable[Zone], return_points: int = 0) -> int:
    """Bytes ArduPilot's fence store needs for ``zones`` (AC_PolyFence_loader::
    fence_storage_space_required): a 4 B header, per polygon 1 type + 1 count + 8 per vertex,
    per circle 1 + 12, per return point 1 + 8. The 1 B end marker written after them is not counted."""
    total = 4 + 9 * return_points
    for z in zones:
        total += 2 + 8 * len(z.polygon_ne) if z.polygon_ne is not None else 13
    return total


def rows_from_zones(zones: Iterable[Zone], origin: Origin) -> list[tuple[int, float, float, float]]:
    """Fence mission rows (command, param1, lat_deg, lon_deg) describing `zones` (for download)."""
    rows: list[tuple[int, float, float, float]] = []
    for z in zones:
        if z.polygon_ne is not None:
            cmd = CMD_POLY_INCLUSION if z.inclusion else CMD_POLY_EXCLUSION
            for n, e in z.polygon_ne:
                rows.append((cmd, float(len(z.polygon_ne)), *origin.to_latlon(n, e)))
        else:
            cmd = CMD_CIRCLE_INCLUSION if z.inclusion else CMD_CIRCLE_EXCLUSION
            rows.append((cmd, float(z.radius_m), *origin.to_latlon(*z.centre_ne)))  # type: ignore[misc, arg-type]
    return rows


# --------------------------------------------------------------------------------------------
# breach detection

@dataclass(frozen=True, slots=True)
class Breach:
    """One breach event: an exclusion zone entered, or the inclusion area left."""

    time_s: float
    north_m: float
    east_m: float
    zone: str
    kind: str  # "exclusion" | "inclusion"


class FenceMonitor:
    """Edge-triggered breach counting against the true position (every entry counts once)."""

    def __init__(self, zones: Iterable[Zone] = ()):
        self.breach_count = 0
        self.last_breach_time_s: float | None = None
        self.set_zones(zones)

    def set_zones(self, zones: Iterable[Zone]) -> None:
        """Replace the geometry (breach_count is kept; current inside/outside state re-evaluated next update)."""
        self.zones = list(zones)
        self._inside_exclusion = [False] * len(self.zones)
        self._outside_inclusion = False
        self._primed = False

    @property
    def breached(self) -> bool:
        return any(self._inside_exclusion) or self._outside_inclusion

    def violates(self, north_m: float, east_m: float) -> bool:
        """Would a vehicle at this point be in breach?"""
        incl = [z for z in self.zones if z.inclusion]
        if incl and not any(z.contains(north_m, east_m) for z in incl):
            return True
        return any(z.contains(north_m, east_m) for z in self.zones if not z.inclusion)

    def update(self, t_s: float, north_m: float, east_m: float) -> list[Breach]:
        """Check the true position; returns the new breaches (edge-triggered)."""
        events: list[Breach] = []
        if not self.zones:
            return events
        incl = [z for z in self.zones if z.inclusion]
        for i, z in enumerate(self.zones):
            if z.inclusion:
                continue
            inside = z.contains(north_m, east_m)
            if inside and not self._inside_exclusion[i]:
                events.append(Breach(t_s, north_m, east_m, z.name, "exclusion"))
            self._inside_exclusion[i] = inside
        if incl:
            outside = not any(z.contains(north_m, east_m) for z in incl)
            if outside and not self._outside_inclusion:
                events.append(Breach(t_s, north_m, east_m, "inclusion area", "inclusion"))
            self._outside_inclusion = outside
        self._primed = True
        if events:
            self.breach_count += len(events)
            self.last_breach_time_s = t_s
        return events
