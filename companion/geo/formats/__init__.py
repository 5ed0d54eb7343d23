"""Fence and mission files in and out: one reader/writer module per format, one facade.

Formats (module): GeoJSON (:mod:`.geojson`), QGroundControl ``.plan`` (:mod:`.qgc_plan`),
QGC WPL text missions and fences (:mod:`.wpl`), ArduPilot's legacy fence list and Mission
Planner ``.poly`` (:mod:`.legacy_fence`), the local scenario JSON (:mod:`.scenario`), KML and
KMZ zones from Google Earth / Mission Planner (:mod:`.kml`, read only) and the MAVLink fence
items a vehicle uploads/downloads (:mod:`.mavlink_items`).

Reading dispatches on content (JSON object kind, ``<kml`` root or zip archive, ``QGC WPL``
header, ``lat lon`` lines), not only on the extension. A ``reach``
(:class:`~companion.geo.nearby.Reach`) keeps only the zones near the mission — for GeoJSON and
KML/KMZ before anything is projected, so a national no-fly file loads in seconds.
Geographic files are projected onto a local NED frame whose origin is: the ``origin`` argument; else the file's own (GeoJSON ``origin`` member, ``.plan``
``plannedHomePosition``, WPL home row 0); else the GeoJSON start point; else the centroid of
all coordinates. ``FenceSet.frame`` keeps it, so the set can be re-projected
(``FenceSet.with_frame``) onto the vehicle's origin. Every problem is a
:class:`~companion.errors.FenceFileError` naming the file, the feature and what is wrong.
Writers build the whole text first and replace the target atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet
from companion.geo.formats import geojson as _geojson
from companion.geo.formats import kml as _kml
from companion.geo.formats import legacy_fence as _legacy
from companion.geo.formats import qgc_plan as _plan
from companion.geo.formats import scenario as _scenario
from companion.geo.formats import wpl as _wpl
from companion.geo.formats._common import atomic_write, load_json, read_text, require_frame
from companion.geo.formats.mavlink_items import FenceItem, fence_items, fences_from_items
from companion.geo.frames import LocalFrame

__all__ = [
    "FenceItem",
    "fence_items",
    "fences_from_items",
    "load_fences",
    "load_mission",
    "save_fences",
    "save_mission",
]

_JSON_EXT = {".json", ".geojson", ".plan"}


def _json_kind(path: str, obj: object) -> str:
    if _plan.looks_like_plan(obj):
        return "plan"
    if _geojson.looks_like_geojson(obj):
        return "geojson"
    if _scenario.looks_like_scenario(obj):
        return "scenario"
    ext = Path(path).suffix.lower()
    if ext == ".plan":
        return "plan"
    if ext == ".geojson":
        return "geojson"
    keys = ", ".join(list(obj)[:6]) if isinstance(obj, dict) else type(obj).__name__
    raise FenceFileError(path, f"JSON is neither a QGC plan (fileType), GeoJSON (type) nor a scenario "
                               f"(bounds/obstacles); found {keys}")


def _load(path: str | os.PathLike, origin: LocalFrame | None, want: str, reach=None) -> FenceSet:
    fs, selected = _load_any(path, origin, want, reach)
    if reach is not None and not selected:
        from companion.geo.nearby import select_fenceset

        return select_fenceset(fs, reach)
    return fs


def _load_any(path: str | os.PathLike, origin: LocalFrame | None, want: str, reach) -> tuple[FenceSet, bool]:
    """The file's FenceSet, and whether ``reach`` was already applied (GeoJSON and KML select
    before projecting; the other formats are small and are cropped afterwards)."""
    p = str(path)
    ext = Path(p).suffix.lower()
    if ext in _kml.KML_EXTENSIONS:
        return _kml.load_kml(p, _kml.read_kml_source(p), origin, want, reach), True
    text = read_text(p)
    head = text.lstrip()
    if _kml.looks_like_kml(text):
        return _kml.load_kml(p, text, origin, want, reach), True
    if head.startswith(("{", "[")) or ext in _JSON_EXT:
        what = {".plan": "QGC plan JSON", ".geojson": "GeoJSON"}.get(ext, "JSON")
        obj = load_json(p, text, what)
        kind = _json_kind(p, obj)
        if kind == "plan":
            return _plan.load_plan(p, obj, origin, want), False
        if kind == "geojson":
            return _geojson.load_geojson(p, obj, origin, want, reach), True
        fs = _scenario.load_scenario(p, obj, origin)
        if want == "mission" and not len(fs.waypoints_ne):
            raise FenceFileError(p, "a scenario has no mission waypoints (add 'waypoints': [[x, y], ...])")
        return fs, False
    if _wpl.looks_like_wpl(text):
        return (_wpl.load_wpl_mission(p, text, origin) if want == "mission" else _wpl.load_wpl_fences(p, text, origin)), False
    if _legacy.looks_like_legacy(text):
        if want == "mission":
            _legacy.parse_points(p, text)  # a rally file is named as such
            raise FenceFileError(p, "a 'lat lon' fence list or .poly is a fence, not a mission")
        return _legacy.load_legacy(p, text, origin), False
    first = head.splitlines()[0][:40]
    raise FenceFileError(p, f"unrecognised file format (first line {first!r}); expected GeoJSON, a QGC .plan, "
                            "a QGC WPL file, a 'lat lon' fence list, a .poly, KML/KMZ or a scenario JSON")


def load_fences(path: str | os.PathLike, origin: LocalFrame | None = None, reach=None) -> FenceSet:
    """Read a fence file of any supported format into a FenceSet (local NED metres).

    Also returns whatever else the file holds (start/goal, mission waypoints). Fence-only
    formats (WPL fence, legacy list, .poly, KML) must contain at least one zone.
    ``reach`` (:class:`~companion.geo.nearby.Reach`, e.g. ``Reach.around([start, goal],
    20_000)``) keeps only the zones within the mission's reach; the origin is then ``origin``,
    else the file's own, else its start, else the reach's first point. No zone in reach is
    not an error (nothing to avoid there).
    """
    return _load(path, origin, "fences", reach)


def load_mission(path: str | os.PathLike, origin: LocalFrame | None = None) -> FenceSet:
    """Read a mission: the waypoints (W, 2) and altitudes (m, relative to home) of a ``.plan``,
    a QGC WPL file, GeoJSON waypoint Points / LineString, or a scenario's ``waypoints``; the
    file's fences come along when it has them. No waypoint at all is an error."""
    return _load(path, origin, "mission")


def save_fences(fences: FenceSet, path: str | os.PathLike) -> None:
    """Write ``fences`` by extension: ``.geojson``; ``.plan`` (geoFence, plus the set's
    waypoints as a mission); ``.waypoints``/``.txt`` (QGC WPL 110 fence items); ``.poly``
    (one inclusion polygon); ``.json`` (local scenario — works without a geodetic frame).
    Geographic formats need ``fences.frame``."""
    p = str(path)
    ext = Path(p).suffix.lower()
    if ext == ".geojson":
        text = _geojson.dump_geojson(p, fences, require_frame(fences, p))
    elif ext == ".plan":
        frame = require_frame(fences, p)
        wps = fences.waypoints_ne if len(fences.waypoints_ne) else None
        alts = list(fences.altitudes_m) if len(fences.altitudes_m) == len(fences.waypoints_ne) else [0.0] * len(fences.waypoints_ne)
        text = _plan.dump_plan(p, frame, wps, alts, fences)
    elif ext in (".waypoints", ".txt"):
        text = _wpl.dump_wpl_fences(fences, p)
    elif ext == ".poly":
        text = _legacy.dump_poly(fences, p)
    elif ext == ".json":
        text = _scenario.dump_scenario(fences, p)
    else:
        raise FenceFileError(p, f"cannot write fences as {ext or 'a file without extension'!r}; "
                                "use .geojson, .plan, .waypoints, .txt, .poly or .json")
    atomic_write(p, text)


def save_mission(path: str | os.PathLike, waypoints_ne: np.ndarray, frame: LocalFrame, alt_m,
                 fences: FenceSet | None = None) -> None:
    """Write a mission through ``waypoints_ne`` (K, 2) metres in ``frame`` at ``alt_m`` above home
    (one altitude for all, or a sequence of one per waypoint; written relative to home, frame 3).

    ``.plan``: take-off at home then MAV_CMD_NAV_WAYPOINT (16) items, plannedHomePosition =
    ``frame``'s origin, geoFence = ``fences``' zones. ``.waypoints``/``.txt``: QGC WPL 110 with
    home row 0 and a take-off row (WPL missions cannot carry fences: save them separately
    with :func:`save_fences`). ``.geojson``: one LineString (``role: "mission"``) plus the zones.
    """
    p = str(path)
    wp = np.asarray(waypoints_ne, dtype=float).reshape(-1, 2)
    if not len(wp):
        raise FenceFileError(p, "nothing to write: the mission has no waypoints")
    if not np.all(np.isfinite(wp)):
        raise FenceFileError(p, "waypoints must be finite (found NaN or inf)")
    alts = [float(alt_m)] * len(wp) if np.ndim(alt_m) == 0 else [float(a) for a in np.asarray(alt_m).reshape(-1)]
    if len(alts) != len(wp) or not np.all(np.isfinite(alts)):
        raise FenceFileError(p, f"mission altitude must be finite, one for all or one per waypoint, got {alt_m!r}")
    ext = Path(p).suffix.lower()
    if ext == ".plan":
        text = _plan.dump_plan(p, frame, wp, alts, fences)
    elif ext in (".waypoints", ".txt"):
        if fences is not None and fences.zones:
            from companion.geo.formats._common import log

            log.warning("%s: a QGC WPL mission cannot hold fences; %d zone(s) not written", p, len(fences.zones))
        text = _wpl.dump_wpl_mission(p, wp, frame, alts)
    elif ext == ".geojson":
        text = _geojson.dump_geojson(p, fences, frame, path_ne=wp, path_alt_m=alts)
    else:
        raise FenceFileError(p, f"cannot write a mission as {ext or 'a file without extension'!r}; "
                                "use .plan, .waypoints or .geojson")
    atomic_write(p, text)
