"""Fences as MAVLink mission items (MAV_MISSION_TYPE_FENCE): what a vehicle uploads and
downloads, and the grouping rules the QGC WPL fence files share.

Items (``common.xml``): 5001 FENCE_POLYGON_VERTEX_INCLUSION / 5002 …_EXCLUSION — one item per
vertex, sent consecutively, param1 = the polygon's vertex count on every vertex (param2 =
inclusion group for 5001); 5003 FENCE_CIRCLE_INCLUSION / 5004 …_EXCLUSION — param1 = radius
(m); 5000 FENCE_RETURN_POINT (ignored here: not a zone). x/y are lat/lon degE7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet
from companion.geo.formats._common import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_COMMANDS,
    FENCE_POLYGON_VERTEX_EXCLUSION,
    FENCE_POLYGON_VERTEX_INCLUSION,
    FENCE_RETURN_POINT,
    NAV_RALLY_POINT,
    GeoDoc,
    GeoZone,
    check_latlon,
    log,
    require_frame,
    signed_area,
    to_fenceset,
    zone_latlon,
)
from companion.geo.frames import LocalFrame

#: MAV_FRAME_GLOBAL: what QGC uses for fence items.
MAV_FRAME_GLOBAL = 0

VEHICLE = "vehicle fence"


@dataclass(frozen=True)
class FenceItem:
    """One fence mission item as on the wire (MISSION_ITEM_INT): ``lat_e7``/``lon_e7`` are
    degrees × 1e7, ``param1`` the vertex count or the radius in metres."""

    command: int
    param1: float
    param2: float = 0
    param3: float = 0
    param4: float = 0
    lat_e7: int = 0
    lon_e7: int = 0
    alt_m: float = 0
    frame: int = MAV_FRAME_GLOBAL


@dataclass(frozen=True)
class FenceRow:
    """A fence item in degrees, with the label that names it in errors ("row 7", "item 3")."""

    feature: str
    command: int
    param1: float
    lat: float
    lon: float


def zones_from_rows(path: str, rows: list[FenceRow]) -> list[GeoZone]:
    """Group fence rows into zones. Polygon vertices must be consecutive rows with the same
    command and the same count in param1; a count that does not match the rows present is an
    error naming the polygon's first row. Return and rally points are skipped."""
    zones: list[GeoZone] = []
    i = 0
    n_poly = n_circle = 0
    while i < len(rows):
        r = rows[i]
        if r.command in (FENCE_RETURN_POINT, NAV_RALLY_POINT):
            i += 1
            continue
        if r.command not in FENCE_COMMANDS:
            raise FenceFileError(path, f"command {r.command} is not a fence item (5000–5004)", r.feature)
        check_latlon(path, r.feature, r.lat, r.lon)
        if r.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            role = "inclusion" if r.command == FENCE_CIRCLE_INCLUSION else "exclusion"
            if not math.isfinite(r.param1) or r.param1 <= 0:
                raise FenceFileError(path, f"circle radius (param1) must be > 0 m, got {r.param1!r}", r.feature)
            zones.append(GeoZone(role, "circle", np.array([r.lat]), np.array([r.lon]), r.feature, radius_m=r.param1,
                                 name=f"circle {n_circle}"))
            n_circle += 1
            i += 1
            continue
        role = "inclusion" if r.command == FENCE_POLYGON_VERTEX_INCLUSION else "exclusion"
        count_f = r.param1
        if not math.isfinite(count_f) or count_f != int(count_f) or count_f < 3:
            raise FenceFileError(path, f"polygon vertex count (param1) must be an integer >= 3, got {count_f!r}", r.feature)
        count = int(count_f)
        group = [r]
        j = i + 1
        while len(group) < count and j < len(rows) and rows[j].command == r.command and rows[j].param1 == count_f:
            group.append(rows[j])
            j += 1
        if len(group) < count:
            nxt = f"; {rows[j].feature} has command {rows[j].command} param1 {rows[j].param1:g}" if j < len(rows) else ""
            raise FenceFileError(
                path,
                f"polygon declares {count} vertices (param1) but only {len(group)} consecutive vertex rows "
                f"with command {r.command} follow{nxt}",
                r.feature,
            )
        for g in group[1:]:
            check_latlon(path, g.feature, g.lat, g.lon)
        zones.append(GeoZone(role, "polygon", np.array([g.lat for g in group]), np.array([g.lon for g in group]),
                             r.feature, name=f"polygon {n_poly}"))
        n_poly += 1
        i = j
    return zones


def fence_rows_deg(fences: FenceSet, path: str = VEHICLE) -> list[tuple[int, float, float, float]]:
    """The zones as fence items ``(command, param1, lat_deg, lon_deg)`` in full precision.
    Polygons run clockwise, as QGC sends them."""
    frame = require_frame(fences, path)
    rows: list[tuple[int, float, float, float]] = []
    for z in fences.zones:
        lat, lon = zone_latlon(z, frame)
        if z.kind == "circle":
            cmd = FENCE_CIRCLE_INCLUSION if z.role == "inclusion" else FENCE_CIRCLE_EXCLUSION
            rows.append((cmd, float(z.radius_m), float(lat[0]), float(lon[0])))
            continue
        if signed_area(lon, lat) > 0:
            lat, lon = lat[::-1], lon[::-1]
        cmd = FENCE_POLYGON_VERTEX_INCLUSION if z.role == "inclusion" else FENCE_POLYGON_VERTEX_EXCLUSION
        rows.extend((cmd, float(len(lat)), float(a), float(o)) for a, o in zip(lat, lon))
    return rows


def fence_items(fences: FenceSet) -> list[FenceItem]:
    """The fence set's zones as MAVLink fence items for upload (5001–5004, MAV_FRAME_GLOBAL,
    lat/lon degE7, polygons clockwise). Start, goal and waypoints are not fence items."""
    return [FenceItem(cmd, p1, lat_e7=round(lat * 1e7), lon_e7=round(lon * 1e7))
            for cmd, p1, lat, lon in fence_rows_deg(fences)]


def fences_from_items(items: list[FenceItem], frame: LocalFrame) -> FenceSet:
    """A vehicle's fence download -> a FenceSet in ``frame`` (errors name "item N")."""
    rows = [FenceRow(f"item {i}", int(it.command), float(it.param1), it.lat_e7 / 1e7, it.lon_e7 / 1e7)
            for i, it in enumerate(items)]
    skipped = sum(1 for r in rows if r.command in (FENCE_RETURN_POINT, NAV_RALLY_POINT))
    if skipped:
        log.info("%s: %d return/rally point item(s) ignored", VEHICLE, skipped)
    doc = GeoDoc(VEHICLE, zones=zones_from_rows(VEHICLE, rows))
    return to_fenceset(doc, frame)
