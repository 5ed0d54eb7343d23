"""Bad fence/mission files (SPEC §8): each gives a FenceFileError whose one-line message names
the file, the feature and what is wrong."""

from __future__ import annotations

import json

import pytest

from companion.errors import FenceFileError
from companion.geo.formats import load_fences, load_mission


def fc(*features) -> str:
    return json.dumps({"type": "FeatureCollection", "features": list(features)})


def poly(ring, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def point(lonlat, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Point", "coordinates": lonlat}}


SQ = [[8.5456, 47.3977], [8.5466, 47.3977], [8.5466, 47.3987], [8.5456, 47.3987], [8.5456, 47.3977]]
BOWTIE = [[8.5456, 47.3977], [8.5466, 47.3987], [8.5466, 47.3977], [8.5456, 47.3987], [8.5456, 47.3977]]
LINE = [[8.5456, 47.3977], [8.5461, 47.3982], [8.5466, 47.3987], [8.5456, 47.3977]]


def plan(polygons=(), circles=(), **over) -> str:
    d = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
         "mission": {"version": 2, "items": [], "plannedHomePosition": [47.3977, 8.5456, 488]},
         "geoFence": {"version": 2, "polygons": list(polygons), "circles": list(circles)},
         "rallyPoints": {"version": 2, "points": []}}
    d.update(over)
    return json.dumps(d)


PQ = [[47.3977, 8.5456], [47.3977, 8.5466], [47.3987, 8.5466], [47.3987, 8.5456]]
WPL_HEAD = "QGC WPL 110\n"


def wpl(*rows: str) -> str:
    return WPL_HEAD + "\n".join(rows) + "\n"


CASES = [
    # (name, file name, content, feature words, reason words)
    ("malformed geojson", "bad.geojson", '{"type": "FeatureCollection",\n "features": [', "line 2", "malformed GeoJSON"),
    ("malformed plan", "bad.plan", '{"fileType": "Plan" "version": 1}', "line 1 column", "malformed QGC plan JSON"),
    ("wrong fileType", "bad.plan", plan(fileType="Mission"), "fileType", "expected 'Plan'"),
    ("unknown role", "r.geojson", fc(poly(SQ, role="nofly")), "feature 0", "unknown role 'nofly'"),
    ("NaN coordinate", "n.geojson", fc(poly(SQ), poly([[float("nan"), 47.3977]] + SQ[1:])), "feature 1", "finite"),
    ("inf radius", "i.geojson", fc(point([8.5, 47.3], radius_m=float("inf"))), "feature 0", "finite"),
    ("latitude out of range", "l.geojson", fc(poly([[47.3977, 98.5456]] + SQ[1:])), "feature 0", "latitude 98.5456 outside"),
    ("longitude out of range", "l.plan", plan([{"polygon": [[47.3, 8.5], [47.3, 188.0], [47.4, 8.5]]}]),
     "geoFence.polygons[0].polygon[1]", "longitude 188.0 outside"),
    ("two distinct vertices", "d.geojson", fc(poly([SQ[0], SQ[1], SQ[0], SQ[1], SQ[0]])), "feature 0", "distinct vertices"),
    ("zero area", "z.geojson", fc(poly(LINE, name="thin")), "feature 0 ('thin')", "zero area"),
    ("self-intersecting geojson", "s.geojson", fc(poly(SQ), poly(BOWTIE)), "feature 1", "self-intersecting polygon"),
    ("self-intersecting plan", "s.plan", plan([{"polygon": PQ}, {"inclusion": False, "polygon": [PQ[0], PQ[2], PQ[1], PQ[3]]}]),
     "geoFence.polygons[1]", "self-intersecting"),
    ("plan polygon too short", "t.plan", plan([{"polygon": PQ[:2]}]), "geoFence.polygons[0]", "at least 3"),
    ("plan inclusion not bool", "b.plan", plan([{"polygon": PQ, "inclusion": "no"}]), "geoFence.polygons[0]", "'inclusion' must be"),
    ("circle radius zero", "c.geojson", fc(point([8.5456, 47.3977], radius_m=0)), "feature 0", "radius_m must be > 0"),
    ("circle radius missing plan", "c.plan", plan(circles=[{"inclusion": False, "circle": {"center": [47.3977, 8.5456]}}]),
     "geoFence.circles[0]", "no radius"),
    ("circle radius negative plan", "c.plan", plan(circles=[{"circle": {"center": [47.3977, 8.5456], "radius": -5}}]),
     "geoFence.circles[0]", "radius must be > 0"),
    ("point without radius", "p.geojson", fc(point([8.5456, 47.3977], role="exclusion")), "feature 0", "needs radius_m"),
    ("hole", "h.geojson", fc({"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [SQ, SQ]}}),
     "feature 0", "hole"),
    ("two starts", "two.geojson", fc(point([8.5, 47.3], role="start"), point([8.6, 47.3], role="start")), "feature 1",
     "second start"),
    ("unsupported geometry", "u.geojson", fc({"type": "Feature", "properties": {}, "geometry": {"type": "MultiPoint", "coordinates": []}}),
     "feature 0", "not supported"),
    ("empty collection", "e.geojson", fc(), "", "no zones"),
    ("empty file", "empty.geojson", "  \n", "", "empty file"),
    ("not json kind", "k.json", json.dumps({"hello": 1}), "", "neither a QGC plan"),
    ("scenario xmin >= xmax", "m.json", json.dumps({"bounds": [0, 0, 100, 100], "obstacles": [[1, 1, 2, 2], [5, 1, 5, 2]]}),
     "obstacles[1]", "xmin 5 must be < xmax 5"),
    ("scenario bounds inf", "m.json", '{"bounds": [0, 0, Infinity, 100], "obstacles": []}', "bounds", "finite"),
    ("scenario no bounds", "m.json", json.dumps({"frame": "local_ned", "obstacles": []}), "bounds", "missing 'bounds'"),
    ("scenario start outside", "m.json", json.dumps({"bounds": [0, 0, 100, 100], "start": [-5, 5], "obstacles": []}),
     "start", "outside the bounds"),
    ("scenario goal not a pair", "m.json", json.dumps({"bounds": [0, 0, 100, 100], "goal": [5], "obstacles": []}), "goal", "[x, y]"),
    ("scenario frame", "m.json", json.dumps({"frame": "enu", "bounds": [0, 0, 1, 1]}), "frame", "not supported"),
    ("scenario zone self-intersecting", "m.json",
     json.dumps({"bounds": [0, 0, 100, 100], "zones": [{"kind": "polygon", "vertices": [[0, 0], [10, 10], [10, 0], [0, 10]]}]}),
     "zones[0]", "self-intersecting"),
    ("wpl count mismatch", "f.waypoints", wpl("0\t0\t0\t5001\t5\t0\t0\t0\t47.1\t8.1\t0\t1", "1\t0\t0\t5001\t5\t0\t0\t0\t47.2\t8.1\t0\t1",
                                               "2\t0\t0\t5001\t5\t0\t0\t0\t47.2\t8.2\t0\t1"), "row 0 (line 2)", "declares 5 vertices"),
    ("wpl count changes mid-polygon", "f.waypoints",
     wpl("0\t0\t0\t5002\t3\t0\t0\t0\t47.1\t8.1\t0\t1", "1\t0\t0\t5002\t4\t0\t0\t0\t47.2\t8.1\t0\t1", "2\t0\t0\t5002\t3\t0\t0\t0\t47.2\t8.2\t0\t1"),
     "row 0 (line 2)", "row 1 (line 3) has command 5002 param1 4"),
    ("wpl circle radius zero", "f.waypoints", wpl("0\t0\t0\t5004\t0\t0\t0\t0\t47.1\t8.1\t0\t1"), "row 0", "radius"),
    ("wpl few fields", "f.waypoints", wpl("0\t0\t0\t5004\t10\t0\t0\t0\t47.1\t8.1\t0\t1", "1\t0\t0\t5004\t10\t0\t47.1\t8.1\t0\t1"),
     "row 1 (line 3)", "expected 12 fields"),
    ("wpl bad number", "f.waypoints", wpl("0\t0\t0\t5004\t10\t0\t0\t0\t47.1x\t8.1\t0\t1"), "row 0", "LAT is not a number"),
    ("wpl latitude range", "f.waypoints", wpl("0\t0\t0\t5004\t10\t0\t0\t0\t147.1\t8.1\t0\t1"), "row 0", "latitude 147.1 outside"),
    ("wpl no fence rows", "f.waypoints", wpl("0\t1\t0\t16\t0\t0\t0\t0\t47.1\t8.1\t400\t1", "1\t0\t3\t16\t0\t0\t0\t0\t47.2\t8.1\t20\t1"),
     "", "no fence items"),
    ("wpl bad header", "f.waypoints", "QGC WPL\n0\t1\t0\t16\t0\t0\t0\t0\t47.1\t8.1\t400\t1\n", "line 1", "not a QGC WPL file"),
    ("legacy too few", "fence.txt", "47.1 8.1\n47.2 8.1\n47.2 8.2\n47.2 8.1\n", "polygon", "needs at least 3"),
    ("legacy garbage", "fence.txt", "47.1 8.1\n47.2 8.1 12\n", "line 2", "expected 'lat lon'"),
    ("legacy out of range", "fence.txt", "47.1 8.1\n97.2 8.1\n47.2 8.2\n47.3 8.1\n97.2 8.1\n", "line 2", "latitude 97.2 outside"),
    ("rally file", "rally.txt", "RALLY 40.07\t-105.22\t0\t40\t0\t0\n", "line 1", "rally-point file"),
    ("unrecognised", "x.txt", "hello world\n", "", "unrecognised file format"),
]


@pytest.mark.parametrize("name, fname, content, feature, reason", CASES, ids=[c[0] for c in CASES])
def test_bad_fence_file_names_file_feature_and_problem(tmp_path, name, fname, content, feature, reason):
    p = tmp_path / fname
    p.write_text(content)
    with pytest.raises(FenceFileError) as ei:
        load_fences(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: "), msg
    assert ei.value.path == str(p)
    if feature:
        assert ei.value.feature is not None and feature in ei.value.feature, msg
        assert msg.startswith(f"{p}: {ei.value.feature}: ")
    assert reason in ei.value.reason, msg
    assert "\n" not in msg


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(FenceFileError, match="no such file"):
        load_fences(tmp_path / "nope.geojson")
    with pytest.raises(FenceFileError, match="is a directory"):
        load_fences(tmp_path)


def test_not_utf8(tmp_path):
    p = tmp_path / "bin.waypoints"
    p.write_bytes(b"QGC WPL 110\n\xff\xfe\x00")
    with pytest.raises(FenceFileError, match="not UTF-8"):
        load_fences(p)


@pytest.mark.parametrize(
    "fname, content, reason",
    [
        ("m.plan", plan([{"polygon": PQ}]), "no positional mission items"),
        ("m.geojson", fc(poly(SQ)), "no waypoints"),
        ("m.waypoints", wpl("0\t0\t0\t5004\t10\t0\t0\t0\t47.1\t8.1\t0\t1"), "no positional mission items"),
        ("m.json", json.dumps({"bounds": [0, 0, 1, 1], "obstacles": []}), "no mission waypoints"),
        ("m.txt", "47.1 8.1\n47.2 8.1\n47.2 8.2\n47.3 8.1\n47.2 8.1\n", "fence, not a mission"),
    ],
)
def test_mission_without_waypoints_rejected(tmp_path, fname, content, reason):
    p = tmp_path / fname
    p.write_text(content)
    with pytest.raises(FenceFileError, match=reason):
        load_mission(p)
