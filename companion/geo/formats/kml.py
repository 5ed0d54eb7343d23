"""KML and KMZ (zipped KML) zones, as drawn in Google Earth or Mission Planner: every
Placemark Polygon (``outerBoundaryIs/LinearRing/coordinates`` of ``lon,lat[,alt]`` tuples),
including the polygons of a ``MultiGeometry``, is a zone.

The role is ``exclusion`` unless the Placemark's ExtendedData (``<Data name="role">`` or
``<SimpleData name="role">``) says ``inclusion``; a no-fly word there (``NO_FLY``, ``airport``,
see :data:`~companion.geo.formats.geojson.NO_FLY_WORDS`) is an exclusion too. Polygons with
holes (``innerBoundaryIs``) are refused, as in GeoJSON. Points, LineStrings and other
geometries carry no zone: one warning counts them. KML namespaces (2.2, Google's 2.0/2.1,
none) are all read. The file is parsed with the standard library's ``xml.etree``; since
that parser expands internal entities, any ``<!DOCTYPE``/``<!ENTITY`` is refused before
parsing (no "billion laughs"). A KMZ is read with :mod:`zipfile`: its ``doc.kml``, else its
first ``.kml`` member, bounded in size like every fence file.
"""

from __future__ import annotations

import re
import zipfile
import xml.etree.ElementTree as ET

import numpy as np

from companion.errors import FenceFileError
from companion.geo.fences import FenceSet
from companion.geo.formats._common import (
    MAX_FILE_BYTES,
    read_bytes,
    GeoDoc,
    GeoZone,
    check_latlon,
    check_zone_count,
    log,
    to_fenceset,
)
from companion.geo.frames import LocalFrame

KML_EXTENSIONS = (".kml", ".kmz")
_ZIP_MAGIC = b"PK\x03\x04"
_DTD = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_HINT = " (KML coordinates are lon,lat[,alt])"


def looks_like_kml(text: str) -> bool:
    """A ``<kml`` root element within the first few kB (after any XML declaration/comments)."""
    head = text.lstrip()[:4000]
    return head.startswith("<") and re.search(r"<(\w+:)?kml[\s>]", head) is not None


def read_kml_source(path: str) -> str:
    """The KML text of ``path``: a plain KML file, or the ``doc.kml`` (else first ``.kml``)
    member of a KMZ zip archive. Bounded reads; every problem is one FenceFileError."""
    raw = read_bytes(path)
    if raw.startswith(_ZIP_MAGIC) or (path.lower().endswith(".kmz") and not raw.lstrip().startswith(b"<")):
        raw = _kmz_member(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FenceFileError(path, f"KML is not UTF-8 text (byte {e.start})") from None
    if not text.strip():
        raise FenceFileError(path, "empty file")
    return text


def _kmz_member(path: str) -> bytes:
    try:
        with zipfile.ZipFile(path) as zf:
            kmls = [i for i in zf.infolist() if i.filename.lower().endswith(".kml") and not i.is_dir()]
            if not kmls:
                raise FenceFileError(path, "the KMZ archive holds no .kml file")
            pick = next((i for i in kmls if i.filename.lower() == "doc.kml"), None)
            pick = pick or min(kmls, key=lambda i: (i.filename.count("/"), zf.infolist().index(i)))
            if pick.file_size > MAX_FILE_BYTES:
                raise FenceFileError(path, f"{pick.filename} in the KMZ is larger than the limit of "
                                           f"{MAX_FILE_BYTES // 1_000_000} MB")
            with zf.open(pick) as f:
                data = f.read(MAX_FILE_BYTES + 1)  # a lying header cannot make this unbounded
            if len(data) > MAX_FILE_BYTES:
                raise FenceFileError(path, f"{pick.filename} in the KMZ is larger than the limit")
            return data
    except zipfile.BadZipFile as e:
        raise FenceFileError(path, f"not a valid KMZ (zip) archive: {e}") from None
    except (RuntimeError, NotImplementedError, OSError, EOFError) as e:  # encrypted, unknown compression, truncated
        raise FenceFileError(path, f"cannot read the KMZ archive: {e}") from None


def _local(tag: object) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _text_of(el: ET.Element, name: str) -> str:
    c = _children(el, name)
    return (c[0].text or "").strip() if c else ""


def _extended(placemark: ET.Element) -> dict[str, str]:
    """ExtendedData ``Data name=..>value`` and ``SchemaData/SimpleData name=..`` as a dict."""
    out: dict[str, str] = {}
    for ed in _children(placemark, "ExtendedData"):
        for el in ed.iter():
            tag = _local(el.tag)
            if tag == "Data" and el.get("name"):
                out[el.get("name", "")] = _text_of(el, "value")
            elif tag == "SimpleData" and el.get("name"):
                out[el.get("name", "")] = (el.text or "").strip()
    return out


def _coordinates(path: str, feature: str, text: str) -> tuple[np.ndarray, np.ndarray]:
    """``lon,lat[,alt]`` tuples separated by whitespace -> (lat (K,), lon (K,))."""
    lats: list[float] = []
    lons: list[float] = []
    for tup in re.sub(r"\s*,\s*", ",", text.strip()).split():
        parts = tup.split(",")
        if len(parts) not in (2, 3):
            raise FenceFileError(path, f"a coordinate must be lon,lat or lon,lat,alt, got {tup!r}", feature)
        try:
            lon, lat = float(parts[0]), float(parts[1])
        except ValueError:
            raise FenceFileError(path, f"coordinate {tup!r} is not numbers", feature) from None
        check_latlon(path, feature, lat, lon, _HINT)
        lats.append(lat)
        lons.append(lon)
    if len(lats) < 3:
        raise FenceFileError(path, f"a polygon ring needs at least 3 coordinates, got {len(lats)}", feature)
    return np.array(lats), np.array(lons)


def parse_kml(path: str, text: str) -> GeoDoc:
    """Every Placemark Polygon of a KML document as a zone (degrees, as in the file)."""
    if _DTD.search(text):
        raise FenceFileError(path, "KML with a DOCTYPE or ENTITY declaration is refused (entity expansion)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise FenceFileError(path, f"malformed KML: {e}") from None
    if _local(root.tag) != "kml":
        raise FenceFileError(path, f"root element is <{_local(root.tag)}>, not <kml>")
    from companion.geo.formats.geojson import no_fly_word  # the shared no-fly vocabulary

    doc = GeoDoc(path)
    skipped: list[str] = []
    for i, pm in enumerate(el for el in root.iter() if _local(el.tag) == "Placemark"):
        name = _text_of(pm, "name")
        label = f"Placemark {i} ({name!r})" if name else f"Placemark {i}"
        props = _extended(pm)
        role = props.get("role", "").strip().lower() or "exclusion"
        if role not in ("exclusion", "inclusion"):
            if not no_fly_word(props):
                raise FenceFileError(path, f"unknown role {props.get('role')!r} (expected 'exclusion' or "
                                           "'inclusion', or a no-fly word such as NO_FLY)", label)
            role = "exclusion"
        polys = [el for el in pm.iter() if _local(el.tag) == "Polygon"]
        others = [_local(el.tag) for el in pm.iter() if _local(el.tag) in ("Point", "LineString", "Model", "Track")]
        if not polys:
            skipped.append(f"{label} ({others[0] if others else 'no geometry'})")
            continue
        for k, poly in enumerate(polys):
            plabel = label if len(polys) == 1 else f"{label} polygon {k}"
            if _children(poly, "innerBoundaryIs"):
                raise FenceFileError(path, "polygon has holes (innerBoundaryIs); holes are not supported "
                                           "(draw the area as separate zones)", plabel)
            outer = _children(poly, "outerBoundaryIs")
            rings = _children(outer[0], "LinearRing") if outer else []
            coords = _children(rings[0], "coordinates") if rings else []
            if not coords:
                raise FenceFileError(path, "polygon has no outerBoundaryIs/LinearRing/coordinates", plabel)
            lat, lon = _coordinates(path, plabel, coords[0].text or "")
            zname = name if len(polys) == 1 or not name else f"{name} {k}"
            doc.zones.append(GeoZone(role, "polygon", lat, lon, plabel, name=zname))
            check_zone_count(path, len(doc.zones))
    if skipped:
        log.warning("%s: %d Placemark(s) without a Polygon ignored (first: %s)", path, len(skipped), skipped[0])
    return doc


def load_kml(path: str, text: str, origin: LocalFrame | None, want: str, reach=None) -> FenceSet:
    """KML/KMZ zones as a FenceSet; ``reach`` (:class:`~companion.geo.nearby.Reach`) keeps
    only the zones near the mission before projecting."""
    if want == "mission":
        raise FenceFileError(path, "a KML/KMZ file holds zones, not a mission (use a .plan, .waypoints or GeoJSON)")
    doc = parse_kml(path, text)
    if not doc.zones:
        raise FenceFileError(path, "no Placemark with a Polygon in this KML")
    if reach is not None:
        from companion.geo.nearby import select_doc

        doc = select_doc(doc, reach)
    return to_fenceset(doc, origin)
