"""What every fence/mission reader and writer shares: number and coordinate checks that name
the file and the feature, the geodetic "document" a reader produces, its projection onto the
local NED frame (origin choice, zone validation), and atomic file writes.

Readers parse a file into a :class:`GeoDoc` (degrees, as in the file); :func:`to_fenceset`
chooses the origin and turns it into a :class:`~companion.geo.fences.FenceSet` in metres.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from companion.errors import ConfigError, FenceFileError
from companion.fileio import atomic_write  # noqa: F401  (re-exported for the writers)
from companion.geo.fences import FenceSet, Role, Zone, open_ring
from companion.geo.frames import LocalFrame

log = logging.getLogger("companion.geo.formats")

#: MAV_CMD numbers used by the formats.
NAV_WAYPOINT = 16
NAV_TAKEOFF = 22
FENCE_RETURN_POINT = 5000
FENCE_POLYGON_VERTEX_INCLUSION = 5001
FENCE_POLYGON_VERTEX_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
NAV_RALLY_POINT = 5100
FENCE_COMMANDS = frozenset({5000, 5001, 5002, 5003, 5004})

#: NAV commands whose x/y are a place the vehicle flies to (a waypoint of the path):
#: WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, LAND, TAKEOFF, LOITER_TO_ALT,
#: SPLINE_WAYPOINT, VTOL_TAKEOFF, VTOL_LAND, PAYLOAD_PLACE. Everything else (RTL, DO_*,
#: conditions, camera) carries no destination and is skipped.
POSITIONAL_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85, 94})
TAKEOFF_COMMANDS = frozenset({22, 84})

#: A take-off item this close to home (metres) is "take off here", not a waypoint.
TAKEOFF_AT_HOME_M = 1.0

#: Limits of what a fence/mission file may hold (docs/usage.md "Limits"): the largest real
#: files seen are ~30 kB with ~20 zones; these bound the memory and time of loading a hostile
#: or mistaken file. (The planner takes fewer zones still: planning.config.MAX_OBSTACLES.)
MAX_FILE_BYTES = 50_000_000
MAX_ZONES = 100_000


@dataclass
class GeoZone:
    """A zone as read from a file, in WGS84 degrees. ``lat``/``lon`` (K,) for a polygon,
    (1,) centre for a circle. ``feature`` names it in error messages."""

    role: str
    kind: str
    lat: np.ndarray
    lon: np.ndarray
    feature: str
    radius_m: float = 0.0
    name: str = ""


@dataclass
class GeoDoc:
    """Everything a geographic file holds, in degrees; ``home`` is the file's own origin
    (explicit origin, planned home, WPL home row) if it has one."""

    path: str
    zones: list[GeoZone] = field(default_factory=list)
    start: tuple[float, float] | None = None
    goal: tuple[float, float] | None = None
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    altitudes_m: list[float] = field(default_factory=list)
    home: LocalFrame | None = None
    home_kind: str = ""
    bounds_ne: tuple[float, float, float, float] | None = None
    complex_items: int = 0


# --------------------------------------------------------------------------- numbers


def number(path: str, feature: str, value: object, what: str) -> float:
    """``value`` as a finite float, or a FenceFileError naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FenceFileError(path, f"{what} must be a number, got {value!r}", feature)
    v = float(value)
    if not math.isfinite(v):
        raise FenceFileError(path, f"{what} must be finite, got {value!r}", feature)
    return v


def text_number(path: str, feature: str, token: str, what: str, allow_nan: bool = False) -> float:
    """A number written as text (WPL, legacy lists)."""
    try:
        v = float(token)
    except ValueError:
        raise FenceFileError(path, f"{what} is not a number: {token!r}", feature) from None
    if math.isinf(v) or (math.isnan(v) and not allow_nan):
        raise FenceFileError(path, f"{what} must be finite, got {token!r}", feature)
    return v


def check_latlon(path: str, feature: str, lat: float, lon: float, hint: str = "") -> None:
    """Latitude in [-90, 90], longitude in [-180, 180] (finite); ``hint`` is appended."""
    for v, what in ((lat, "latitude"), (lon, "longitude")):
        if not math.isfinite(v):
            raise FenceFileError(path, f"{what} must be finite, got {v!r}", feature)
    if not -90.0 <= lat <= 90.0:
        raise FenceFileError(path, f"latitude {lat} outside [-90, 90]{hint}", feature)
    if not -180.0 <= lon <= 180.0:
        raise FenceFileError(path, f"longitude {lon} outside [-180, 180]{hint}", feature)


def origin_from(path: str, feature: str, value: object) -> LocalFrame:
    """A ``[lat, lon]`` or ``[lat, lon, alt]`` list as a LocalFrame."""
    if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
        raise FenceFileError(path, f"must be [lat, lon, alt] or [lat, lon], got {value!r}", feature)
    lat = number(path, feature, value[0], "latitude")
    lon = number(path, feature, value[1], "longitude")
    alt = number(path, feature, value[2], "altitude") if len(value) == 3 else 0.0
    check_latlon(path, feature, lat, lon)
    return LocalFrame(lat, lon, alt)


def load_json(path: str, text: str, what: str) -> object:
    """Parse JSON; a syntax error becomes a FenceFileError naming its line and column."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise FenceFileError(path, f"malformed {what}: {e.msg}", f"line {e.lineno} column {e.colno}") from None
    except RecursionError:
        raise FenceFileError(path, f"malformed {what}: nested too deeply") from None


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, at most :data:`MAX_FILE_BYTES` (a bounded read: also safe on a pipe or
    /dev/zero); a missing, unreadable or too large file is a FenceFileError."""
    p = str(path)
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise FenceFileError(p, "no such file") from None
    except IsADirectoryError:
        raise FenceFileError(p, "is a directory, not a file") from None
    except OSError as e:
        raise FenceFileError(p, f"cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise FenceFileError(p, f"larger than the limit of {MAX_FILE_BYTES // 1_000_000} MB for a fence or mission file")
    return raw


def read_text(path: str | os.PathLike) -> str:
    """The file as text: UTF-8 with or without a BOM; unreadable or empty files are errors."""
    p = str(path)
    raw = read_bytes(p)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FenceFileError(p, f"not UTF-8 text (byte {e.start})") from None
    if not text.strip():
        raise FenceFileError(p, "empty file")
    return text


def check_zone_count(path: str, count: int) -> None:
    """Refuse a file with more than :data:`MAX_ZONES` zones (before they are built)."""
    if count > MAX_ZONES:
        raise FenceFileError(path, f"{count} zones; a fence file may hold at most {MAX_ZONES}")


# --------------------------------------------------------------------------- projection


def centroid_frame(doc: GeoDoc) -> LocalFrame | None:
    """Mean position of every coordinate in the document (altitude 0), or None if it has none."""
    lats: list[float] = []
    lons: list[float] = []
    for z in doc.zones:
        la, lo = np.asarray(z.lat, dtype=float), np.asarray(z.lon, dtype=float)
        if len(la) > 1 and la[0] == la[-1] and lo[0] == lo[-1]:
            la, lo = la[:-1], lo[:-1]  # a closing vertex would weigh the first corner twice
        lats.extend(la.tolist())
        lons.extend(lo.tolist())
    for p in [doc.start, doc.goal, *doc.waypoints]:
        if p is not None:
            lats.append(p[0])
            lons.append(p[1])
    if not lats:
        return None
    lon = np.asarray(lons)
    # mean longitude on the circle, so fences across the antimeridian get a sane origin
    mean_lon = math.degrees(math.atan2(np.sin(np.radians(lon)).mean(), np.cos(np.radians(lon)).mean()))
    return LocalFrame(float(np.mean(lats)), mean_lon, 0.0)


def choose_origin(doc: GeoDoc, origin: LocalFrame | None) -> LocalFrame:
    """The caller's origin, else the file's own (origin / planned home / home row), else the
    start point, else the centroid of all coordinates."""
    if origin is not None:
        return origin
    if doc.home is not None:
        return doc.home
    if doc.start is not None:
        return LocalFrame(doc.start[0], doc.start[1], 0.0)
    c = centroid_frame(doc)
    if c is None:
        raise FenceFileError(doc.path, "no coordinates in the file")
    return c


_LOCATION = re.compile(r"\[(-?[0-9.eE+-]+) (-?[0-9.eE+-]+)\]")


def _geodetic_reason(reason: str, frame: LocalFrame) -> str:
    """Rewrite shapely's ``[north east]`` location in a reason as lat/lon."""
    m = _LOCATION.search(reason)
    if not m:
        return reason
    lat, lon = surface_latlon(frame, np.array([[float(m.group(1)), float(m.group(2))]]))
    return reason[: m.start()] + f" near lat {float(lat[0]):.7f}, lon {float(lon[0]):.7f}" + reason[m.end() :]


def zone_to_local(path: str, gz: GeoZone, frame: LocalFrame) -> Zone:
    """One geodetic zone -> a validated local Zone (closing vertex dropped)."""
    ne = frame.to_local(np.asarray(gz.lat, dtype=float), np.asarray(gz.lon, dtype=float))
    role = cast(Role, gz.role)  # as read: zone.problem() below refuses an unknown role
    if gz.kind == "polygon":
        zone = Zone(role, "polygon", open_ring(ne), name=gz.name)
    else:
        zone = Zone(role, "circle", ne[:1], radius_m=gz.radius_m, name=gz.name)
    why = zone.problem()
    if why is not None:
        raise FenceFileError(path, _geodetic_reason(why, frame), gz.feature)
    return zone


def zones_to_local(path: str, zones: list[GeoZone], frame: LocalFrame) -> tuple[Zone, ...]:
    """Every zone of a file -> validated local Zones, in file order, as :func:`zone_to_local`
    would make them one by one — but fast for many (issue 14: 100 000 zones load in seconds):
    all vertices are projected in one call, and polygons with the same vertex count whose
    rings are plain (finite, no repeated vertex but the closing one) are validated together
    (:func:`~companion.geo.fences.sound_rings`); any other zone, and any that fails there, goes
    through :func:`zone_to_local`, which names the problem."""
    if len(zones) < 64:
        return tuple(zone_to_local(path, z, frame) for z in zones)
    lat = [np.asarray(z.lat, dtype=float).reshape(-1) for z in zones]
    lon = [np.asarray(z.lon, dtype=float).reshape(-1) for z in zones]
    counts = np.array([len(a) for a in lat])
    if len(counts) and int(counts.min()) == 0 or any(len(a) != len(b) for a, b in zip(lat, lon)):
        return tuple(zone_to_local(path, z, frame) for z in zones)
    ne_all = frame.to_local(np.concatenate(lat), np.concatenate(lon)).reshape(-1, 2)
    ne = np.split(ne_all, np.cumsum(counts)[:-1])
    out: list[Zone | None] = [None] * len(zones)
    groups: dict[int, list[int]] = {}
    for i, z in enumerate(zones):
        if z.kind == "polygon" and z.role in ("exclusion", "inclusion") and counts[i] >= 4:
            groups.setdefault(int(counts[i]), []).append(i)
    from companion.geo.fences import sound_rings

    for n, idx in groups.items():
        v = np.stack([ne[i] for i in idx])  # (Z, n, 2), rings as read
        closed = np.max(np.abs(v[:, -1] - v[:, 0]), axis=1) <= 1e-3
        if not closed.all():
            keep = np.flatnonzero(closed)
            idx = [idx[k] for k in keep]
            v = v[keep]
        if not idx:
            continue
        ring = v[:, :-1]  # the open ring: what open_ring gives when no other vertex repeats
        ok = sound_rings(ring)
        for k in np.flatnonzero(ok):
            i = idx[int(k)]
            gz = zones[i]
            out[i] = Zone(cast(Role, gz.role), "polygon", ring[k], name=gz.name)
    return tuple(z if z is not None else zone_to_local(path, zones[i], frame) for i, z in enumerate(out))


def to_fenceset(doc: GeoDoc, origin: LocalFrame | None) -> FenceSet:
    """Project a geodetic document onto the local NED frame at the chosen origin."""
    check_zone_count(doc.path, len(doc.zones))
    frame = choose_origin(doc, origin)
    if origin is None:
        log.info("%s: local origin %s (%.7f, %.7f, %.1f m)", doc.path, doc.home_kind or "from content",
                 frame.lat_deg, frame.lon_deg, frame.alt_m)
    zones = zones_to_local(doc.path, doc.zones, frame)

    def pt(p):
        return None if p is None else frame.to_local(np.array([p[0]]), np.array([p[1]]))[0]

    wps = (
        frame.to_local(np.array([w[0] for w in doc.waypoints]), np.array([w[1] for w in doc.waypoints]))
        if doc.waypoints
        else np.zeros((0, 2))
    )
    alts = tuple(doc.altitudes_m) if len(doc.altitudes_m) == len(doc.waypoints) else ()
    bounds = doc.bounds_ne
    if bounds is not None and doc.home is not None and doc.home != frame:
        from companion.geo.fences import _reproject_bounds

        bounds = _reproject_bounds(bounds, doc.home, frame)
    return FenceSet(
        zones=zones,
        frame=frame,
        bounds=bounds,
        start_ne=pt(doc.start),
        goal_ne=pt(doc.goal),
        waypoints_ne=wps,
        altitudes_m=alts,
        source=doc.path,
    )


def require_frame(fences: FenceSet, path: str) -> LocalFrame:
    """The fence set's geodetic anchor, needed to write a geographic file."""
    if fences.frame is None:
        raise ConfigError(
            f"{path}: the fence set is local-only (no origin); give it one (--origin LAT,LON[,ALT], a scenario "
            "'origin', or FenceSet.with_frame(LocalFrame(lat, lon, alt))) to write a geographic file"
        )
    return fences.frame


def surface_latlon(frame: LocalFrame, ne: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local (K, 2) ``[north_m, east_m]`` -> (lat (K,), lon (K,)) at the origin's altitude: the
    exact inverse of ``frame.to_local`` (see :meth:`LocalFrame.to_geodetic`)."""
    lat, lon = frame.to_geodetic(np.asarray(ne, dtype=float).reshape(-1, 2))
    return np.asarray(lat, dtype=float).reshape(-1), np.asarray(lon, dtype=float).reshape(-1)


def zones_latlon(zones, frame: LocalFrame) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`zone_latlon` of every zone, with one projection call for all of them (writing a
    file of 10 000 zones: 8 s one by one); the same numbers (the projection is elementwise)."""
    zones = list(zones)
    if not zones:
        return []
    counts = [len(z.vertices_ne) for z in zones]
    lat, lon = surface_latlon(frame, np.vstack([z.vertices_ne for z in zones]))
    cuts = np.cumsum(counts)[:-1]
    return list(zip(np.split(lat, cuts), np.split(lon, cuts)))


def zone_latlon(zone: Zone, frame: LocalFrame) -> tuple[np.ndarray, np.ndarray]:
    """A zone's vertices (or circle centre) in degrees, (K,) each."""
    return surface_latlon(frame, zone.vertices_ne)


def signed_area(x: np.ndarray, y: np.ndarray) -> float:
    """Shoelace area of an open ring: > 0 counter-clockwise in (x, y)."""
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# --------------------------------------------------------------------------- writing


