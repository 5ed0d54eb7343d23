"""GeoJSON (RFC 7946) fences and missions: coordinates are ``[lon, lat]`` (optionally
``[lon, lat, alt]``), WGS84.

Reading a FeatureCollection, a single Feature or a bare geometry:
- Polygon: one zone (outer ring; holes are rejected: split such an area into separate
  zones); MultiPolygon: one zone per polygon. ``properties.role`` = ``exclusion`` (default)
  or ``inclusion`` (the operating area).
- Point with a radius: a circle zone (role exclusion by default, or inclusion). Radius
  spellings (:data:`RADIUS_KEYS`): ``radius_m`` or ``radius`` (metres), ``radius_km``,
  ``radius_nm`` (nautical miles), ``radius_ft``; a number or a numeric string.
- No-fly data as published (airports, restricted areas): a Point or (Multi)Polygon whose
  ``role``, ``type``, ``class``, ``restriction``, ``category``, ``kind`` or ``zone_type``
  property names a no-fly word (:data:`NO_FLY_WORDS`: ``NO_FLY``/``no-fly``, ``airport``,
  ``aerodrome``, ``heliport``, ``prohibited``, ``restricted``, ``danger``, ...; case and
  ``-``/space/``_`` ignored) is an exclusion zone. Such a Point without a radius is an error
  (a no-fly zone is never dropped silently).
- Point without radius: ``role`` ``start``, ``goal`` or ``waypoint`` (+ optional ``order``;
  waypoints are sorted by it, file order otherwise; altitude from the third coordinate or
  ``alt_m``). A Point with no ``role`` at all, no radius and no no-fly word (a navaid, a
  landmark in a public file) is ignored: one warning counts them and names the first.
- LineString: a mission path (its vertices are the waypoints, unless waypoint Points exist).
- GeometryCollection: each member with the feature's properties. Null geometry: skipped.
Beeline's foreign members (RFC 7946 §6.1): ``"origin": [lat, lon, alt]`` (the local frame's
anchor; written on every file) and ``"bounds_ne": [xmin, ymin, xmax, ymax]`` (the scenario's
map area in metres in that frame, written when the fence set has bounds).
"""

from __future__ import annotations

import json
import math

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet, _reproject_bounds
from companion.geo.formats._common import (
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

GEOMETRY_TYPES = {"Point", "MultiPoint", "LineString", "MultiLineString", "Polygon", "MultiPolygon", "GeometryCollection"}
ZONE_ROLES = {"exclusion", "inclusion"}
POINT_ROLES = {"start", "goal", "waypoint"}
_HINT = " (GeoJSON coordinates are [lon, lat])"

#: Radius properties of a circle zone and their factor to metres, in order of preference.
RADIUS_KEYS = {"radius_m": 1.0, "radius": 1.0, "radius_km": 1000.0, "radius_nm": 1852.0, "radius_ft": 0.3048}
#: Properties that may say a feature is a no-fly zone (case-insensitive keys).
NO_FLY_KEYS = ("role", "type", "class", "restriction", "category", "kind", "zone_type")
#: Words (upper case, separators as ``_``) marking a no-fly zone, as whole ``_``-separated words.
NO_FLY_WORDS = frozenset({
    "NO_FLY", "NO_FLY_ZONE", "NFZ", "EXCLUSION", "PROHIBITED", "RESTRICTED", "DANGER",
    "AIRPORT", "AERODROME", "AIRFIELD", "HELIPORT", "CTR", "ATZ",
})


def _norm_word(value: str) -> str:
    return "_".join(value.strip().upper().replace("-", " ").replace("_", " ").split())


def no_fly_word(props: dict) -> str | None:
    """The ``key=value`` that marks ``props`` as a no-fly zone, or None. A value matches when
    it is one of :data:`NO_FLY_WORDS`, contains ``NO_FLY``, or contains one of the words as a
    whole word (``NO_FLY_ZONE_A``, ``Restricted Area``, ``small_airport``); ``restriction:
    none`` and ``nofly`` (one word) do not match."""
    lower = {str(k).lower(): v for k, v in props.items()}
    for key in NO_FLY_KEYS:
        v = lower.get(key)
        if not isinstance(v, str) or not v.strip():
            continue
        w = _norm_word(v)
        parts = w.split("_")
        if w in NO_FLY_WORDS or "NO_FLY" in w or any(p in NO_FLY_WORDS for p in parts if p not in ("NO", "FLY")):
            return f"{key}={v!r}"
    return None


def _radius_m(path: str, label: str, props: dict) -> tuple[str, float] | None:
    """(key, radius in metres) from the first radius property present, or None."""
    for key, factor in RADIUS_KEYS.items():
        if key not in props:
            continue
        v = props[key]
        if v is None:
            raise FenceFileError(path, f"circle {key} is missing (null)", label)
        if isinstance(v, str):
            try:
                v = float(v.strip())
            except ValueError:
                raise FenceFileError(path, f"{key} must be a number, got {props[key]!r}", label) from None
        r = number(path, label, v, key) * factor
        if r <= 0:
            raise FenceFileError(path, f"circle {key} must be > 0, got {props[key]!r}", label)
        return key, r
    return None


def looks_like_geojson(obj: object) -> bool:
    return isinstance(obj, dict) and obj.get("type") in GEOMETRY_TYPES | {"Feature", "FeatureCollection"}


def _position(path: str, feature: str, value: object) -> tuple[float, float, float | None]:
    """A GeoJSON position -> (lat, lon, alt or None)."""
    if not isinstance(value, (list, tuple)) or len(value) < 2:
        raise FenceFileError(path, f"a position must be [lon, lat] or [lon, lat, alt], got {value!r}", feature)
    lon = number(path, feature, value[0], "longitude")
    lat = number(path, feature, value[1], "latitude")
    check_latlon(path, feature, lat, lon, _HINT)
    alt = number(path, feature, value[2], "altitude") if len(value) >= 3 and value[2] is not None else None
    return lat, lon, alt


def _ring(path: str, feature: str, ring: object) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(ring, list):
        raise FenceFileError(path, f"a linear ring must be a list of positions, got {ring!r}", feature)
    pts = [_position(path, feature, p) for p in ring]
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


class _Reader:
    def __init__(self, path: str) -> None:
        self.path = path
        self.doc = GeoDoc(path)
        self.waypoints: list[tuple[float, int, float, float, float | None]] = []  # (order, seq, lat, lon, alt)
        self.lines: list[tuple[str, list[tuple[float, float, float | None]]]] = []
        self.start_from = self.goal_from = ""
        self.ignored: list[str] = []  # role-less Points without a radius

    def feature(self, idx_label: str, feat: object) -> None:
        path = self.path
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise FenceFileError(path, "expected a Feature object", idx_label)
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise FenceFileError(path, "'properties' must be an object", idx_label)
        name = props.get("name", props.get("NAME", ""))
        label = f"{idx_label} ({name!r})" if name not in (None, "") else idx_label
        geom = feat.get("geometry")
        if geom is None:
            log.warning("%s: %s has no geometry; skipped", path, label)
            return
        self.geometry(label, geom, props, "" if name is None else str(name))

    def geometry(self, label: str, geom: object, props: dict, name: str) -> None:
        path = self.path
        if not isinstance(geom, dict) or geom.get("type") not in GEOMETRY_TYPES:
            got = geom.get("type") if isinstance(geom, dict) else type(geom).__name__
            raise FenceFileError(path, f"geometry type {got!r} is not a GeoJSON geometry", label)
        gtype = geom["type"]
        role_raw = props.get("role")
        if role_raw is not None and not isinstance(role_raw, str):
            raise FenceFileError(path, f"role must be a string, got {role_raw!r}", label)
        role = None if role_raw is None else role_raw.strip().lower()
        if gtype == "GeometryCollection":
            for k, g in enumerate(geom.get("geometries") or []):
                self.geometry(f"{label} geometries[{k}]", g, props, name)
            return
        coords = geom.get("coordinates")
        marked = no_fly_word(props)
        if gtype in ("Polygon", "MultiPolygon"):
            r = role or "exclusion"
            if r not in ZONE_ROLES and marked:
                r = "exclusion"
            if r not in ZONE_ROLES:
                raise FenceFileError(path, f"unknown role {role_raw!r} for a {gtype} (expected 'exclusion' or 'inclusion', "
                                           "or a no-fly word such as NO_FLY or airport)", label)
            polys = [coords] if gtype == "Polygon" else coords
            if not isinstance(polys, list) or not polys:
                raise FenceFileError(path, f"{gtype} has no coordinates", label)
            for k, poly in enumerate(polys):
                plabel = label if gtype == "Polygon" else f"{label} polygon {k}"
                if not isinstance(poly, list) or not poly:
                    raise FenceFileError(path, "polygon has no rings", plabel)
                if len(poly) > 1:
                    raise FenceFileError(path, f"polygon has {len(poly) - 1} hole(s); holes are not supported "
                                               "(draw the area as separate zones)", plabel)
                rlat, rlon = _ring(path, plabel, poly[0])
                zname = name if gtype == "Polygon" or not name else f"{name} {k}"
                self.doc.zones.append(GeoZone(r, "polygon", rlat, rlon, plabel, name=zname))
            return
        if gtype == "Point":
            lat, lon, alt = _position(path, label, coords)
            rad = _radius_m(path, label, props)
            if rad is not None:
                key, radius = rad
                r = role or "exclusion"
                if r not in ZONE_ROLES and marked:
                    r = "exclusion"
                if r not in ZONE_ROLES:
                    raise FenceFileError(path, f"a Point with {key} is a circle zone: role must be 'exclusion' or "
                                               f"'inclusion' (or a no-fly word), got {role_raw!r}", label)
                self.doc.zones.append(GeoZone(r, "circle", np.array([lat]), np.array([lon]), label, radius_m=radius,
                                              name=name))
                return
            if role in ZONE_ROLES or (marked and role not in POINT_ROLES):
                why = f"role {role!r}" if role in ZONE_ROLES else f"no-fly {marked}"
                raise FenceFileError(path, f"a Point with {why} is a circle and needs radius_m (or radius, radius_km, "
                                           "radius_nm)", label)
            if role is None:
                self.ignored.append(label)
                return
            if role not in POINT_ROLES:
                raise FenceFileError(path, f"unknown role {role_raw!r} for a Point (expected start, goal, waypoint, "
                                           "or a circle with radius_m)", label)
            if role == "start":
                if self.doc.start is not None:
                    raise FenceFileError(path, f"a second start point ({self.start_from} is already the start)", label)
                self.doc.start, self.start_from = (lat, lon), label
            elif role == "goal":
                if self.doc.goal is not None:
                    raise FenceFileError(path, f"a second goal point ({self.goal_from} is already the goal)", label)
                self.doc.goal, self.goal_from = (lat, lon), label
            else:
                order = props.get("order")
                o = float(len(self.waypoints)) if order is None else number(path, label, order, "order")
                if alt is None and props.get("alt_m") is not None:
                    alt = number(path, label, props["alt_m"], "alt_m")
                self.waypoints.append((o, len(self.waypoints), lat, lon, alt))
            return
        if gtype == "LineString":
            if role not in (None, "path", "mission", "waypoint"):
                raise FenceFileError(path, f"unknown role {role_raw!r} for a LineString (a mission path)", label)
            if not isinstance(coords, list) or len(coords) < 1:
                raise FenceFileError(path, "LineString has no coordinates", label)
            pts = [_position(path, label, c) for c in coords]
            if props.get("alt_m") is not None:
                a = number(path, label, props["alt_m"], "alt_m")
                pts = [(p[0], p[1], a if p[2] is None else p[2]) for p in pts]
            self.lines.append((label, pts))
            return
        raise FenceFileError(path, f"{gtype} is not supported (use Polygon, MultiPolygon, Point or LineString)", label)

    def finish(self) -> GeoDoc:
        doc = self.doc
        if self.ignored:
            log.warning("%s: %d Point(s) without role, radius or no-fly word ignored (first: %s)", self.path,
                        len(self.ignored), self.ignored[0])
        if self.waypoints:
            wps = sorted(self.waypoints)
            if self.lines:
                log.warning("%s: waypoint Points given; LineString path(s) ignored", self.path)
            pts = [(w[2], w[3], w[4]) for w in wps]
        elif self.lines:
            if len(self.lines) > 1:
                log.warning("%s: %d LineStrings; their vertices are joined in file order", self.path, len(self.lines))
            pts = [p for _, line in self.lines for p in line]
        else:
            pts = []
        doc.waypoints = [(p[0], p[1]) for p in pts]
        alts = [p[2] for p in pts if p[2] is not None]
        doc.altitudes_m = alts if pts and len(alts) == len(pts) else []
        return doc


def parse_geojson(path: str, obj: object) -> GeoDoc:
    if not isinstance(obj, dict):
        raise FenceFileError(path, f"GeoJSON must be an object, got {type(obj).__name__}")
    reader = _Reader(path)
    t = obj.get("type")
    crs = obj.get("crs")
    if isinstance(crs, dict):
        crs_name = str((crs.get("properties") or {}).get("name", ""))
        if crs_name and not any(k in crs_name.upper() for k in ("CRS84", "4326")):
            raise FenceFileError(path, f"coordinate reference system {crs_name!r} is not WGS84 lon/lat", "crs")
    if t == "FeatureCollection":
        feats = obj.get("features")
        if not isinstance(feats, list):
            raise FenceFileError(path, "'features' must be a list", "FeatureCollection")
        for i, f in enumerate(feats):
            reader.feature(f"feature {i}", f)
    elif t == "Feature":
        reader.feature("feature 0", obj)
    elif t in GEOMETRY_TYPES:
        reader.geometry("geometry", obj, {}, "")
    else:
        raise FenceFileError(path, f"type {t!r} is not a GeoJSON FeatureCollection, Feature or geometry", "type")
    doc = reader.finish()
    if obj.get("origin") is not None:
        doc.home = origin_from(path, "origin", obj["origin"])
        doc.home_kind = "origin member"
    b = obj.get("bounds_ne")
    if b is not None:
        if not isinstance(b, list) or len(b) != 4:
            raise FenceFileError(path, f"must be [xmin, ymin, xmax, ymax], got {b!r}", "bounds_ne")
        vals = tuple(number(path, "bounds_ne", v, "bound") for v in b)
        if not (vals[0] < vals[2] and vals[1] < vals[3]):
            raise FenceFileError(path, f"needs xmin < xmax and ymin < ymax, got {list(vals)}", "bounds_ne")
        if doc.home is None:
            raise FenceFileError(path, "bounds_ne (metres) needs an 'origin' to be placed", "bounds_ne")
        doc.bounds_ne = (vals[0], vals[1], vals[2], vals[3])
    return doc


def load_geojson(path: str, obj: object, origin: LocalFrame | None, want: str, reach=None) -> FenceSet:
    """``reach`` (:class:`~companion.geo.nearby.Reach`): keep only the zones near the mission,
    selected before anything is projected (a national no-fly file)."""
    doc = parse_geojson(path, obj)
    if want == "mission" and not doc.waypoints:
        raise FenceFileError(path, "no waypoints (Points with role 'waypoint', or a LineString path)")
    if want == "fences" and not (doc.zones or doc.waypoints or doc.start or doc.goal):
        raise FenceFileError(path, "no zones, start, goal or waypoints in this GeoJSON")
    if reach is not None:
        from companion.geo.nearby import select_doc

        doc = select_doc(doc, reach)
    return to_fenceset(doc, origin)


def _ll(lat: float, lon: float, alt: float | None = None) -> list[float]:
    return [float(lon), float(lat)] if alt is None else [float(lon), float(lat), float(alt)]


def dump_geojson(path: str, fences: FenceSet | None, frame: LocalFrame,
                 path_ne: np.ndarray | None = None, path_alt_m=None) -> str:
    """A FeatureCollection: zones (Polygon rings closed and counter-clockwise, circles as Points
    with radius_m), start/goal Points, waypoint Points with ``order`` — or, for a mission,
    one LineString ``role: "mission"`` with [lon, lat, alt] positions (``path_alt_m``: one
    altitude above home for all, or one per point)."""
    feats: list[dict] = []
    bounds = None
    if fences is not None:
        ff = require_frame(fences, path)
        for z, (lat, lon) in zip(fences.zones, zones_latlon(fences.zones, ff)):
            props: dict = {"role": z.role}
            if z.name:
                props["name"] = z.name
            if z.kind == "circle":
                props["radius_m"] = float(z.radius_m)
                feats.append({"type": "Feature", "properties": props,
                              "geometry": {"type": "Point", "coordinates": _ll(lat[0], lon[0])}})
                continue
            if signed_area(lon, lat) < 0:  # RFC 7946: exterior rings counter-clockwise
                lat, lon = lat[::-1], lon[::-1]
            ring = [_ll(a, o) for a, o in zip(lat, lon)]
            ring.append(ring[0])
            feats.append({"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}})
        for role, p in (("start", fences.start_ne), ("goal", fences.goal_ne)):
            if p is not None:
                lat, lon = surface_latlon(ff, np.asarray(p).reshape(1, 2))
                feats.append({"type": "Feature", "properties": {"role": role},
                              "geometry": {"type": "Point", "coordinates": _ll(lat[0], lon[0])}})
        if path_ne is None and len(fences.waypoints_ne):
            lat, lon = surface_latlon(ff, fences.waypoints_ne)
            alts = fences.altitudes_m if len(fences.altitudes_m) == len(lat) else [None] * len(lat)
            for k, (a, o, h) in enumerate(zip(lat, lon, alts)):
                feats.append({"type": "Feature", "properties": {"role": "waypoint", "order": k},
                              "geometry": {"type": "Point", "coordinates": _ll(a, o, h)}})
        if fences.bounds is not None:
            b = fences.bounds if ff == frame else _reproject_bounds(fences.bounds, ff, frame)
            bounds = [float(v) for v in b]
    if path_ne is not None:
        pne = np.asarray(path_ne, dtype=float).reshape(-1, 2)
        if path_alt_m is None:
            raise FenceFileError(path, "mission altitude must be finite, got None")
        malts = [float(path_alt_m)] * len(pne) if np.ndim(path_alt_m) == 0 else [float(a) for a in path_alt_m]
        if len(malts) != len(pne) or not all(math.isfinite(a) for a in malts):
            raise FenceFileError(path, f"mission altitude must be finite, one per point, got {path_alt_m!r}")
        lat, lon = surface_latlon(frame, pne)
        props = {"role": "mission"}
        if len(set(malts)) == 1:
            props["alt_m"] = malts[0]
        feats.append({"type": "Feature", "properties": props,
                      "geometry": {"type": "LineString", "coordinates": [_ll(a, o, h) for a, o, h in zip(lat, lon, malts)]}})
    out: dict = {"type": "FeatureCollection", "origin": [frame.lat_deg, frame.lon_deg, frame.alt_m]}
    if bounds is not None:
        out["bounds_ne"] = [float(v) for v in bounds]
    out["features"] = feats
    return json.dumps(out, indent=1, allow_nan=False) + "\n"
