"""QGroundControl ``.plan`` files (JSON, ``fileType`` "Plan", ``version`` 1): geofence zones and
mission waypoints.

Reading:
- ``geoFence.polygons[i]``: ``polygon`` [[lat, lon], ...] and ``inclusion``; a missing
  ``inclusion`` means inclusion, as QGC and MAVSDK read it (``inclusion: false`` is a no-fly
  zone). ``geoFence.circles[i]``: ``circle.center`` [lat, lon], ``circle.radius`` (m).
  Unknown keys (``inclusionGroup``, altitude bands ...) are ignored; so are rally points.
- ``mission.items``: SimpleItems with a positional NAV command and coordinates in params[4:7]
  become waypoints (a take-off at the planned home is "take off here", not a waypoint);
  non-positional commands are skipped; ComplexItems (surveys, corridor scans) are skipped
  with a warning. ``plannedHomePosition`` (may be [null, null, null]) is the file's origin.
Writing: the layout QGC itself writes (see :func:`dump_plan`).
"""

from __future__ import annotations

import json
import math

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet
from companion.geo.formats._common import (
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    POSITIONAL_COMMANDS,
    TAKEOFF_AT_HOME_M,
    TAKEOFF_COMMANDS,
    GeoDoc,
    GeoZone,
    check_latlon,
    log,
    surface_latlon,
    number,
    origin_from,
    require_frame,
    signed_area,
    to_fenceset,
    zones_latlon,
)
from companion.geo.frames import LocalFrame

_AMSL_FRAMES = {0, 5}


def looks_like_plan(obj: object) -> bool:
    return isinstance(obj, dict) and ("fileType" in obj or ("geoFence" in obj and "mission" in obj))


def _latlon_pair(path: str, feature: str, value: object) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) < 2:
        raise FenceFileError(path, f"expected [lat, lon], got {value!r}", feature)
    lat = number(path, feature, value[0], "latitude")
    lon = number(path, feature, value[1], "longitude")
    check_latlon(path, feature, lat, lon)
    return lat, lon


def _fence(path: str, doc: GeoDoc, fence: object) -> None:
    if fence is None:
        return
    if not isinstance(fence, dict):
        raise FenceFileError(path, f"must be an object, got {type(fence).__name__}", "geoFence")
    polygons = fence.get("polygons", [])
    circles = fence.get("circles", [])
    if not isinstance(polygons, list):
        raise FenceFileError(path, "must be a list", "geoFence.polygons")
    if not isinstance(circles, list):
        raise FenceFileError(path, "must be a list", "geoFence.circles")
    for i, p in enumerate(polygons):
        feat = f"geoFence.polygons[{i}]"
        if not isinstance(p, dict) or not isinstance(p.get("polygon"), list):
            raise FenceFileError(path, "expected an object with a 'polygon' list of [lat, lon]", feat)
        inclusion = p.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise FenceFileError(path, f"'inclusion' must be true or false, got {inclusion!r}", feat)
        pts = [_latlon_pair(path, f"{feat}.polygon[{k}]", v) for k, v in enumerate(p["polygon"])]
        if len(pts) < 3:
            raise FenceFileError(path, f"polygon has {len(pts)} vertices; at least 3 are needed", feat)
        doc.zones.append(GeoZone("inclusion" if inclusion else "exclusion", "polygon",
                                 np.array([q[0] for q in pts]), np.array([q[1] for q in pts]), feat,
                                 name=str(p.get("name", "")) if p.get("name") is not None else ""))
    for i, c in enumerate(circles):
        feat = f"geoFence.circles[{i}]"
        if not isinstance(c, dict) or not isinstance(c.get("circle"), dict):
            raise FenceFileError(path, "expected an object with a 'circle' {center, radius}", feat)
        inclusion = c.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise FenceFileError(path, f"'inclusion' must be true or false, got {inclusion!r}", feat)
        if "radius" not in c["circle"]:
            raise FenceFileError(path, "circle has no radius", feat)
        lat, lon = _latlon_pair(path, f"{feat}.circle.center", c["circle"].get("center"))
        r = number(path, feat, c["circle"]["radius"], "circle radius")
        if r <= 0:
            raise FenceFileError(path, f"circle radius must be > 0 m, got {r:g}", feat)
        doc.zones.append(GeoZone("inclusion" if inclusion else "exclusion", "circle",
                                 np.array([lat]), np.array([lon]), feat, radius_m=r))


def _mission(path: str, doc: GeoDoc, mission: object) -> None:
    if mission is None:
        return
    if not isinstance(mission, dict):
        raise FenceFileError(path, f"must be an object, got {type(mission).__name__}", "mission")
    home = mission.get("plannedHomePosition")
    if isinstance(home, list) and len(home) >= 2 and home[0] is not None and home[1] is not None:
        vals = list(home[:3]) if len(home) >= 3 and home[2] is not None else list(home[:2])
        doc.home = origin_from(path, "mission.plannedHomePosition", vals)
        doc.home_kind = "plannedHomePosition"
    items = mission.get("items", [])
    if not isinstance(items, list):
        raise FenceFileError(path, "must be a list", "mission.items")
    home_alt = doc.home.alt_m if doc.home is not None else 0.0
    complex_items = 0
    for i, it in enumerate(items):
        feat = f"mission.items[{i}]"
        if not isinstance(it, dict):
            raise FenceFileError(path, "mission item must be an object", feat)
        kind = it.get("type")
        if kind == "ComplexItem":
            complex_items += 1
            log.warning("%s: %s is a %s ComplexItem; complex items are not supported and are skipped",
                        path, feat, it.get("complexItemType", "survey"))
            continue
        if kind != "SimpleItem":
            log.warning("%s: %s has type %r; skipped", path, feat, kind)
            continue
        cmd = it.get("command")
        if isinstance(cmd, bool) or not isinstance(cmd, int):
            raise FenceFileError(path, f"'command' must be an integer, got {cmd!r}", feat)
        if cmd not in POSITIONAL_COMMANDS:
            continue
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise FenceFileError(path, "'params' must be a list of 7 values", feat)
        lat, lon, alt = params[4], params[5], params[6]
        if lat is None or lon is None:
            continue
        lat = number(path, feat, lat, "latitude (params[4])")
        lon = number(path, feat, lon, "longitude (params[5])")
        if lat == 0 and lon == 0:
            continue
        check_latlon(path, feat, lat, lon)
        if cmd in TAKEOFF_COMMANDS and doc.home is not None:
            ne = doc.home.to_local(np.array([lat]), np.array([lon]))[0]
            if float(np.hypot(*ne)) <= TAKEOFF_AT_HOME_M:
                continue
        a = 0.0 if alt is None else number(path, feat, alt, "altitude (params[6])")
        if it.get("frame") in _AMSL_FRAMES:
            a -= home_alt
        doc.waypoints.append((lat, lon))
        doc.altitudes_m.append(a)
    doc.complex_items = complex_items


def parse_plan(path: str, obj: object) -> GeoDoc:
    if not isinstance(obj, dict):
        raise FenceFileError(path, f"a .plan must be a JSON object, got {type(obj).__name__}")
    ft = obj.get("fileType")
    if ft != "Plan":
        raise FenceFileError(path, f"fileType is {ft!r}, expected 'Plan'", "fileType")
    v = obj.get("version")
    if isinstance(v, bool) or not isinstance(v, int):
        raise FenceFileError(path, f"version must be an integer, got {v!r}", "version")
    if v != 1:
        log.warning("%s: .plan version %d (QGC writes 1); reading it anyway", path, v)
    doc = GeoDoc(path)
    _mission(path, doc, obj.get("mission"))
    _fence(path, doc, obj.get("geoFence"))
    return doc


def load_plan(path: str, obj: object, origin: LocalFrame | None, want: str) -> FenceSet:
    """``want`` = "fences" (zones or waypoints required) or "mission" (waypoints required)."""
    doc = parse_plan(path, obj)
    skipped = doc.complex_items
    note = f"; {skipped} ComplexItem(s) (survey) skipped, not supported" if skipped else ""
    if want == "mission" and not doc.waypoints:
        raise FenceFileError(path, f"no positional mission items (waypoints){note}", "mission.items")
    if want == "fences" and not doc.zones and not doc.waypoints:
        assert isinstance(obj, dict)  # parse_plan refused anything else
        rally = obj.get("rallyPoints", {}).get("points") if isinstance(obj.get("rallyPoints"), dict) else None
        extra = f" (only {len(rally)} rally point(s), which are not fences)" if rally else ""
        raise FenceFileError(path, f"no geofence zones and no mission waypoints{extra}{note}")
    return to_fenceset(doc, origin)


def _item(seq: int, command: int, lat: float, lon: float, alt_m: float) -> dict:
    return {"autoContinue": True, "command": command, "doJumpId": seq, "frame": 3,
            "params": [0, 0, 0, None, lat, lon, alt_m], "type": "SimpleItem"}


def dump_plan(path: str, frame: LocalFrame, waypoints_ne: np.ndarray | None, alts_m: list[float] | None,
              fences: FenceSet | None, firmware_type: int = 12, vehicle_type: int = 2) -> str:
    """A QGC plan: version 1, mission version 2 (take-off at home, then NAV_WAYPOINTs frame 3,
    altitudes ``alts_m`` relative to home, one per waypoint), geoFence version 2 (polygons clockwise, circles), empty
    rallyPoints. ``firmware_type`` = MAV_AUTOPILOT (12 PX4, 3 ArduPilot)."""
    items: list[dict] = []
    if waypoints_ne is not None and len(waypoints_ne):
        wp = np.asarray(waypoints_ne, dtype=float).reshape(-1, 2)
        alts = list(alts_m or [])
        if len(alts) != len(wp) or not all(math.isfinite(a) for a in alts):
            raise FenceFileError(path, f"need one finite altitude per waypoint, got {alts!r}")
        lat, lon = surface_latlon(frame, wp)
        items.append(_item(1, NAV_TAKEOFF, frame.lat_deg, frame.lon_deg, float(alts[0])))
        items.extend(_item(k, NAV_WAYPOINT, float(a), float(o), float(h))
                     for k, (a, o, h) in enumerate(zip(lat, lon, alts), start=2))
    polygons, circles = [], []
    if fences is not None:
        ff = require_frame(fences, path)
        for z, (zl, zo) in zip(fences.zones, zones_latlon(fences.zones, ff)):
            if z.kind == "circle":
                circles.append({"circle": {"center": [float(zl[0]), float(zo[0])], "radius": float(z.radius_m)},
                                "inclusion": z.role == "inclusion", "version": 1})
                continue
            if signed_area(zo, zl) > 0:  # QGC draws polygons clockwise
                zl, zo = zl[::-1], zo[::-1]
            polygons.append({"inclusion": z.role == "inclusion",
                             "polygon": [[float(a), float(o)] for a, o in zip(zl, zo)], "version": 1})
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": circles, "polygons": polygons, "version": 2},
        "groundStation": "Beeline",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": firmware_type,
            "hoverSpeed": 5,
            "items": items,
            "plannedHomePosition": [frame.lat_deg, frame.lon_deg, frame.alt_m],
            "vehicleType": vehicle_type,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(plan, indent=4, allow_nan=False) + "\n"
