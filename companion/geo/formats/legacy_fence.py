"""ArduPilot's legacy fence list (MAVProxy ``fence load file.txt``, pre-4.0 FENCE_POINTs) and
Mission Planner's ``.poly``: ``lat lon`` per line (tabs or spaces), ``#`` comments.

Both describe one INCLUSION polygon — the operating area.
- Legacy list: the first line is the return point (not a vertex), then the vertices, then a
  closing line that repeats the first vertex; at least 5 lines.
- ``.poly``: ``#saved by Mission Planner ...``, then the vertices, usually closed (the last
  line repeats the first).
The two are told apart by content: if the last point repeats the second, the first is a
return point; if it repeats the first, there is none; otherwise the extension decides
(``.poly`` = no return point). A MAVProxy rally file (``RALLY`` lines) is rejected by name.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet
from companion.geo.formats._common import GeoDoc, GeoZone, check_latlon, require_frame, text_number, to_fenceset, zone_latlon
from companion.geo.frames import LocalFrame


def parse_points(path: str, text: str) -> list[tuple[str, float, float]]:
    pts: list[tuple[str, float, float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.replace("\ufeff", "").strip()
        if not s or s.startswith("#"):
            continue
        label = f"line {lineno}"
        tok = s.replace(",", " ").split()
        if tok[0].upper() == "RALLY":
            raise FenceFileError(path, "this is a MAVProxy rally-point file (RALLY lines), not a fence", label)
        if len(tok) != 2:
            raise FenceFileError(path, f"expected 'lat lon' (2 numbers), found {len(tok)} field(s): {s[:40]!r}", label)
        lat = text_number(path, label, tok[0], "latitude")
        lon = text_number(path, label, tok[1], "longitude")
        check_latlon(path, label, lat, lon)
        pts.append((label, lat, lon))
    if not pts:
        raise FenceFileError(path, "no 'lat lon' lines: not a fence list")
    return pts


def looks_like_legacy(text: str) -> bool:
    for line in text.splitlines():
        s = line.replace("\ufeff", "").strip()
        if not s or s.startswith("#"):
            continue
        tok = s.replace(",", " ").split()
        if tok and tok[0].upper() == "RALLY":
            return True
        try:
            return len(tok) == 2 and all(abs(float(t)) < 1e9 for t in tok)
        except ValueError:
            return False
    return False


def load_legacy(path: str, text: str, origin: LocalFrame | None) -> FenceSet:
    pts = parse_points(path, text)
    same = lambda a, b: abs(a[1] - b[1]) < 1e-9 and abs(a[2] - b[2]) < 1e-9  # noqa: E731
    is_poly = Path(path).suffix.lower() == ".poly"
    if len(pts) >= 3 and same(pts[-1], pts[1]) and not same(pts[-1], pts[0]):
        verts = pts[1:]  # return point, vertices, closing point
    elif len(pts) >= 2 and same(pts[-1], pts[0]):
        verts = pts  # closed ring without a return point (.poly style)
    else:
        verts = pts if is_poly else pts[1:]
    if len(verts) and same(verts[-1], verts[0]) and len(verts) > 1:
        verts = verts[:-1]
    feature = f"polygon ({verts[0][0]}–{verts[-1][0]})" if verts else "polygon"
    if len(verts) < 3:
        kind = ".poly" if is_poly else "legacy fence list (return point, >= 3 vertices, closing point)"
        raise FenceFileError(path, f"{len(verts)} vertices; a {kind} needs at least 3", feature)
    zone = GeoZone("inclusion", "polygon", np.array([v[1] for v in verts]), np.array([v[2] for v in verts]), feature,
                   name="fence")
    return to_fenceset(GeoDoc(path, zones=[zone]), origin)


def dump_poly(fences: FenceSet, path: str) -> str:
    """The one inclusion polygon of ``fences`` as a Mission Planner ``.poly`` (closed ring)."""
    frame = require_frame(fences, path)
    polys = [z for z in fences.zones if z.kind == "polygon" and z.role == "inclusion"]
    if len(polys) != 1 or len(fences.zones) != 1:
        raise FenceFileError(path, "a .poly holds exactly one inclusion polygon; this fence set has "
                                   f"{len(fences.zones)} zone(s) — write .geojson, .plan or .waypoints instead")
    lat, lon = zone_latlon(polys[0], frame)
    lines = ["#saved by Beeline"] + [f"{a:.10f} {o:.10f}" for a, o in zip(lat, lon)] + [f"{lat[0]:.10f} {lon[0]:.10f}"]
    return "\n".join(lines) + "\n"
