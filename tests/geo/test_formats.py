"""Fence/mission file formats (companion.geo.formats): every writer's file loads back to the
same zones within 1 cm; .plan output is valid QGC JSON; origins; atomic writes; fence items."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import shapely

from companion.errors import ConfigError, FenceFileError
from companion.geo.fences import FenceSet, Zone, circle_zone, rect_zone
from companion.geo.formats import (
    FenceItem,
    fence_items,
    fences_from_items,
    load_fences,
    load_mission,
    save_fences,
    save_mission,
)
from companion.geo.frames import LocalFrame

ORIGIN = LocalFrame(47.3977, 8.5456, 488.0)
TOL_M = 0.01


def rotated_rect(cn: float, ce: float, length: float, width: float, angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([cn, ce])
    return np.array([c + s * length / 2 * u + t * width / 2 * v for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def sample_fences(frame: LocalFrame | None = ORIGIN) -> FenceSet:
    return FenceSet(
        zones=(
            rect_zone(-200, -200, 200, 200, "inclusion", name="area"),
            rect_zone(20, 10, 40, 30, name="block"),
            Zone("exclusion", "polygon", rotated_rect(-50, 60, 40, 15, 30), name="rotated"),
            Zone("exclusion", "polygon", [[60, -60], [100, -60], [100, -20], [80, -45], [60, -20]], name="concave"),
            circle_zone(-80, -80, 25.0, name="tower"),
            circle_zone(0, 0, 190.0, "inclusion"),
        ),
        frame=frame,
        start_ne=[-150, -150],
        goal_ne=[150, 150],
        waypoints_ne=[[-150, -150], [0, 100], [150, 150]],
        altitudes_m=(20.0, 25.0, 30.0),
    )


def _match(z: Zone, zones: tuple[Zone, ...], frame_a, frame_b) -> bool:
    verts = z.vertices_ne if frame_a is None or frame_b is None else frame_a.reproject(z.vertices_ne, frame_b)
    for w in zones:
        if (w.role, w.kind) != (z.role, z.kind):
            continue
        if z.kind == "circle":
            if np.hypot(*(w.vertices_ne[0] - verts[0])) < TOL_M and abs(w.radius_m - z.radius_m) < TOL_M:
                return True
        elif len(w.vertices_ne) == len(verts) and shapely.hausdorff_distance(
            shapely.Polygon(verts), shapely.Polygon(w.vertices_ne)
        ) < TOL_M:
            return True
    return False


def assert_same_zones(a: FenceSet, b: FenceSet) -> None:
    assert len(a.zones) == len(b.zones)
    for z in a.zones:
        assert _match(z, b.zones, a.frame, b.frame), f"zone {z.name or z} not found after the round trip"


def _close(p, q):
    return np.max(np.abs(np.asarray(p) - np.asarray(q))) < TOL_M


@pytest.mark.parametrize("ext", [".geojson", ".plan", ".waypoints", ".txt", ".json"])
def test_save_fences_round_trip_same_zones(tmp_path, ext):
    fs = sample_fences()
    out = tmp_path / f"fence{ext}"
    save_fences(fs, out)
    back = load_fences(out)
    assert back.frame is not None
    assert_same_zones(fs, back)
    assert back.source == str(out)


def test_geojson_round_trip_keeps_points_origin_and_roles(tmp_path):
    fs = sample_fences()
    out = tmp_path / "f.geojson"
    save_fences(fs, out)
    data = json.loads(out.read_text())
    assert data["type"] == "FeatureCollection" and data["origin"] == [47.3977, 8.5456, 488.0]
    polys = [f for f in data["features"] if f["geometry"]["type"] == "Polygon"]
    for f in polys:  # closed rings, counter-clockwise (RFC 7946), [lon, lat]
        ring = np.array(f["geometry"]["coordinates"][0])
        assert (ring[0] == ring[-1]).all()
        x, y = ring[:-1, 0], ring[:-1, 1]
        assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
        assert abs(ring[0, 0] - 8.5) < 0.1 and abs(ring[0, 1] - 47.4) < 0.1
    back = load_fences(out)
    assert back.frame == ORIGIN
    assert _close(back.start_ne, fs.start_ne) and _close(back.goal_ne, fs.goal_ne)
    assert _close(back.waypoints_ne, fs.waypoints_ne) and back.altitudes_m == fs.altitudes_m
    assert len(back.inclusions) == 2 and len(back.exclusions) == 4
    assert {z.name for z in back.zones} >= {"area", "block", "rotated", "concave", "tower"}


def test_scenario_round_trip_keeps_bounds_and_rectangles(tmp_path):
    fs = FenceSet(zones=(rect_zone(10, 10, 20, 40), rect_zone(50, 5, 60, 15), circle_zone(70, 70, 5)),
                  bounds=(0, 0, 100, 100), start_ne=[5, 5], goal_ne=[90, 90])
    out = tmp_path / "map.json"
    save_fences(fs, out)
    data = json.loads(out.read_text())
    assert data["frame"] == "local_ned" and data["bounds"] == [0, 0, 100, 100]
    assert data["obstacles"] == [[10, 10, 20, 40], [50, 5, 60, 15]] and len(data["zones"]) == 1
    back = load_fences(out)
    assert back.frame is None and back.bounds == (0, 0, 100, 100)
    assert_same_zones(fs, back)
    assert all(z.is_axis_rect for z in back.zones[:2])
    assert _close(back.start_ne, [5, 5]) and _close(back.goal_ne, [90, 90])


def test_scenario_with_origin_saves_as_geojson_with_bounds(tmp_path):
    fs = FenceSet(zones=(rect_zone(10, 10, 20, 40),), bounds=(0, 0, 100, 100), start_ne=[5, 5], goal_ne=[90, 90],
                  frame=ORIGIN)
    out = tmp_path / "map.geojson"
    save_fences(fs, out)
    back = load_fences(out)
    assert back.frame == ORIGIN and back.bounds == pytest.approx((0, 0, 100, 100))
    assert_same_zones(fs, back)


def test_scenario_origin_argument_reprojects(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"frame": "local_ned", "origin": [47.3977, 8.5456, 488], "bounds": [0, 0, 100, 100],
                             "obstacles": [[10, 10, 20, 20]]}))
    other = LocalFrame(47.3977 + 0.001, 8.5456, 488)
    fs = load_fences(p, origin=other)
    assert fs.frame == other
    assert fs.zones[0].bbox()[0] == pytest.approx(10 - 111.2, abs=0.3)
    no_origin = tmp_path / "n.json"
    no_origin.write_text(json.dumps({"bounds": [0, 0, 100, 100], "obstacles": [[10, 10, 20, 20]]}))
    fs2 = load_fences(no_origin, origin=other)
    assert fs2.frame == other and fs2.zones[0].bbox() == (10, 10, 20, 20)


def test_poly_round_trip(tmp_path):
    fs = FenceSet(zones=(Zone("inclusion", "polygon", [[0, 0], [300, 20], [250, 280], [-30, 200]]),), frame=ORIGIN)
    out = tmp_path / "area.poly"
    save_fences(fs, out)
    assert out.read_text().startswith("#saved by")
    back = load_fences(out, origin=ORIGIN)
    assert_same_zones(fs, back)
    with pytest.raises(FenceFileError, match="exactly one inclusion polygon"):
        save_fences(sample_fences(), tmp_path / "many.poly")


def test_fence_items_round_trip_and_layout():
    fs = sample_fences()
    items = fence_items(fs)
    cmds = [it.command for it in items]
    assert cmds == [5001] * 4 + [5002] * 4 + [5002] * 4 + [5002] * 5 + [5004, 5003]
    assert all(isinstance(it.lat_e7, int) and isinstance(it.lon_e7, int) for it in items)
    assert items[0].param1 == 4 and items[-1].param1 == pytest.approx(190.0) and items[-2].param1 == 25.0
    assert abs(items[0].lat_e7 - 473977000) < 200000
    back = fences_from_items(items, ORIGIN)
    assert_same_zones(fs, back)
    # polygons go up clockwise (as QGC sends them): negative area in (lon, lat)
    v = np.array([[it.lon_e7, it.lat_e7] for it in items[:4]], dtype=float)
    assert np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]) < 0


def test_fences_from_items_errors_name_the_item():
    good = [FenceItem(5002, 4, lat_e7=473977000 + d, lon_e7=85456000 + e) for d, e in ((0, 0), (1000, 0), (1000, 1000), (0, 1000))]
    with pytest.raises(FenceFileError, match=r"item 0: polygon declares 4 vertices"):
        fences_from_items(good[:3], ORIGIN)
    with pytest.raises(FenceFileError, match=r"item 1: circle radius"):
        fences_from_items([good[0]] * 0 + [FenceItem(5000, 0, lat_e7=473977000, lon_e7=85456000),
                                            FenceItem(5004, 0.0, lat_e7=473977000, lon_e7=85456000)], ORIGIN)
    with pytest.raises(FenceFileError, match=r"item 0: command 16 is not a fence item"):
        fences_from_items([FenceItem(16, 0)], ORIGIN)
    assert len(fences_from_items([FenceItem(5000, 0, lat_e7=473977000, lon_e7=85456000)] + good, ORIGIN).zones) == 1


def test_local_only_fence_set_cannot_be_written_geographically(tmp_path):
    fs = sample_fences(frame=None)
    for ext in (".geojson", ".plan", ".waypoints"):
        with pytest.raises(ConfigError, match="no origin"):
            save_fences(fs, tmp_path / f"x{ext}")
    with pytest.raises(ConfigError):
        fence_items(fs)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ missions

PATH_NE = np.array([[0.0, 0.0], [40.0, 25.0], [80.0, 60.0], [100.0, 100.0]])


def test_save_mission_plan_is_valid_qgc_json(tmp_path):
    fs = sample_fences()
    out = tmp_path / "mission.plan"
    save_mission(out, PATH_NE, ORIGIN, 15.0, fences=fs)
    plan = json.loads(out.read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1 and plan["groundStation"] == "Beeline"
    m = plan["mission"]
    assert m["version"] == 2 and m["vehicleType"] == 2 and isinstance(m["firmwareType"], int)
    assert m["plannedHomePosition"] == [47.3977, 8.5456, 488.0]
    assert "cruiseSpeed" in m and "hoverSpeed" in m
    items = m["items"]
    assert [it["command"] for it in items] == [22] + [16] * len(PATH_NE)
    for k, it in enumerate(items, start=1):
        assert it["type"] == "SimpleItem" and it["frame"] == 3 and it["autoContinue"] is True
        assert it["doJumpId"] == k and len(it["params"]) == 7 and it["params"][6] == 15.0
    g = plan["geoFence"]
    assert g["version"] == 2 and len(g["polygons"]) == 4 and len(g["circles"]) == 2
    assert all(p["version"] == 1 and isinstance(p["inclusion"], bool) and len(p["polygon"]) >= 3 for p in g["polygons"])
    assert [p["inclusion"] for p in g["polygons"]] == [True, False, False, False]
    assert [c["inclusion"] for c in g["circles"]] == [False, True]
    assert g["circles"][0]["circle"]["radius"] == 25.0 and len(g["circles"][0]["circle"]["center"]) == 2
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    back = load_mission(out)
    assert back.frame == ORIGIN
    assert _close(back.waypoints_ne, PATH_NE) and back.altitudes_m == (15.0,) * len(PATH_NE)
    assert_same_zones(fs, back)


def test_save_mission_waypoints_has_home_row_and_loads_back(tmp_path):
    out = tmp_path / "mission.waypoints"
    save_mission(out, PATH_NE, ORIGIN, 12.5, fences=sample_fences())
    lines = out.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    home = lines[1].split("\t")
    assert home[:4] == ["0", "1", "0", "16"] and float(home[8]) == 47.3977 and float(home[10]) == 488.0
    assert lines[2].split("\t")[3] == "22"
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    back = load_mission(out)
    assert back.frame == ORIGIN and not back.zones
    assert _close(back.waypoints_ne, PATH_NE) and back.altitudes_m == pytest.approx((12.5,) * len(PATH_NE))


def test_save_mission_geojson_linestring_and_zones(tmp_path):
    fs = sample_fences()
    out = tmp_path / "mission.geojson"
    save_mission(out, PATH_NE, ORIGIN, 20.0, fences=fs)
    data = json.loads(out.read_text())
    lines = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    assert len(lines) == 1 and len(lines[0]["geometry"]["coordinates"]) == len(PATH_NE)
    back = load_mission(out)
    assert _close(back.waypoints_ne, PATH_NE) and back.altitudes_m == (20.0,) * len(PATH_NE)
    assert_same_zones(fs, back)


def test_save_mission_with_other_frame_fences(tmp_path):
    other = LocalFrame(47.3985, 8.5470, 490.0)
    fs = sample_fences().with_frame(other)
    out = tmp_path / "m.plan"
    save_mission(out, PATH_NE, ORIGIN, 10.0, fences=fs)
    back = load_mission(out)
    assert back.frame == ORIGIN
    assert_same_zones(fs, back)


@pytest.mark.parametrize("ext", [".plan", ".waypoints", ".geojson"])
def test_save_mission_rejects_bad_input_and_writes_nothing(tmp_path, ext):
    out = tmp_path / f"m{ext}"
    with pytest.raises(FenceFileError, match="no waypoints"):
        save_mission(out, np.zeros((0, 2)), ORIGIN, 10.0)
    with pytest.raises(FenceFileError, match="finite"):
        save_mission(out, [[0, 0], [np.nan, 1]], ORIGIN, 10.0)
    with pytest.raises(FenceFileError, match="finite"):
        save_mission(out, PATH_NE, ORIGIN, float("inf"))
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ origins and dispatch


def _write(tmp_path: Path, name: str, obj) -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return p


SQUARE = [[8.5456, 47.3977], [8.5466, 47.3977], [8.5466, 47.3987], [8.5456, 47.3987], [8.5456, 47.3977]]


def test_geojson_origin_is_start_point_else_centroid(tmp_path):
    feats = [{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [SQUARE]}}]
    start = {"type": "Feature", "properties": {"role": "start"}, "geometry": {"type": "Point", "coordinates": [8.5450, 47.3970]}}
    fs = load_fences(_write(tmp_path, "a.geojson", {"type": "FeatureCollection", "features": feats + [start]}))
    assert fs.frame.lat_deg == 47.3970 and fs.frame.lon_deg == 8.5450 and _close(fs.start_ne, [0, 0])
    fs = load_fences(_write(tmp_path, "b.geojson", {"type": "FeatureCollection", "features": feats}))
    assert fs.frame.lat_deg == pytest.approx(47.3982) and fs.frame.lon_deg == pytest.approx(8.5461)
    z = fs.zones[0]
    assert len(z.vertices_ne) == 4 and z.role == "exclusion"  # closing vertex dropped, default role
    assert np.ptp(z.vertices_ne[:, 0]) == pytest.approx(111.2, abs=0.3)
    fs = load_fences(_write(tmp_path, "c.geojson", {"type": "FeatureCollection", "origin": [47.3977, 8.5456, 500],
                                                    "features": feats + [start]}))
    assert fs.frame == LocalFrame(47.3977, 8.5456, 500) and z.bbox() != fs.zones[0].bbox()
    assert fs.zones[0].bbox()[:2] == pytest.approx((0, 0), abs=0.01)
    mine = LocalFrame(47.39, 8.54, 0)
    assert load_fences(_write(tmp_path, "d.geojson", {"type": "FeatureCollection", "features": feats}), origin=mine).frame == mine


def test_geojson_feature_geometry_multipolygon_circle_waypoints(tmp_path):
    ring2 = [[lon + 0.002, lat] for lon, lat in SQUARE]
    fs = load_fences(_write(tmp_path, "f.geojson", {"type": "Feature", "properties": {"role": "Inclusion"},
                                                    "geometry": {"type": "MultiPolygon", "coordinates": [[SQUARE], [ring2]]}}))
    assert [z.role for z in fs.zones] == ["inclusion", "inclusion"]
    fs = load_fences(_write(tmp_path, "g.geojson", {"type": "Polygon", "coordinates": [SQUARE]}))
    assert len(fs.zones) == 1
    pts = [
        {"type": "Feature", "properties": {"role": "waypoint", "order": 2}, "geometry": {"type": "Point", "coordinates": [8.547, 47.399, 30]}},
        {"type": "Feature", "properties": {"role": "waypoint", "order": 1}, "geometry": {"type": "Point", "coordinates": [8.546, 47.398, 20]}},
        {"type": "Feature", "properties": {"radius_m": 30, "role": "exclusion"}, "geometry": {"type": "Point", "coordinates": [8.5456, 47.3977]}},
        {"type": "Feature", "properties": {"role": "goal"}, "geometry": {"type": "Point", "coordinates": [8.548, 47.400]}},
        {"type": "Feature", "properties": {"name": "nothing"}, "geometry": None},
    ]
    fs = load_mission(_write(tmp_path, "h.geojson", {"type": "FeatureCollection", "features": pts}))
    assert fs.altitudes_m == (20.0, 30.0)
    lat, _ = fs.frame.to_geodetic(fs.waypoints_ne)
    assert lat.tolist() == pytest.approx([47.398, 47.399])
    assert fs.zones[0].kind == "circle" and fs.zones[0].radius_m == 30 and fs.goal_ne is not None


def test_plan_missing_inclusion_means_inclusion_and_origin_is_home(tmp_path):
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "plannedHomePosition": [47.3977, 8.5456, 488.0], "items": [
                {"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, 47.3977, 8.5456, 10]},
                {"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 5, -1, 0, 0, 0, 0]},
                {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, None, 47.3987, 8.5456, 10]},
                {"type": "ComplexItem", "complexItemType": "survey"},
                {"type": "SimpleItem", "command": 16, "frame": 0, "params": [0, 0, 0, None, 47.3987, 8.5466, 500]},
                {"type": "SimpleItem", "command": 20, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0]}]},
            "geoFence": {"version": 2, "polygons": [{"version": 1, "polygon": [[47.3990, 8.5440], [47.3990, 8.5460], [47.3980, 8.5460]]},
                                                    {"version": 1, "inclusion": False, "inclusionGroup": 3,
                                                     "polygon": [[47.3985, 8.545], [47.3985, 8.5452], [47.3983, 8.5452]]}],
                         "circles": [{"version": 1, "inclusion": False, "circle": {"center": [47.3977, 8.5456], "radius": 5}}]},
            "rallyPoints": {"version": 2, "points": [[47.3975, 8.5450, 20.0]]}}
    fs = load_mission(_write(tmp_path, "p.plan", plan))
    assert fs.frame == ORIGIN
    assert [z.role for z in fs.zones] == ["inclusion", "exclusion", "exclusion"]
    assert len(fs.waypoints_ne) == 2 and fs.altitudes_m == (10.0, 12.0)  # AMSL 500 -> 12 m above home
    assert fs.waypoints_ne[0] == pytest.approx([111.2, 0], abs=0.3)


def test_wpl_fence_file_tolerates_real_world_formatting(tmp_path):
    rows = [
        "\ufeffQGC\tWPL\t110\t\t",
        "# a comment",
        "0\t0\t0\t5002\t4\t0\t0\t0\t47.399000\t8.544000\t0\t1",
        "1 0 0 5002 4 0 0 0 47.399000   8.546000 0 1",
        "",
        "2\t0\t0\t5002\t4\t0\t0\t0\t47.398000\t8.546000\t0\t1",
        "3\t0\t0\t5002\t4\t0\t0\t0\t47.398000\t8.544000\t0\t1",
        "4\t0\t0\t5000\t0\t0\t0\t0\t47.397000\t8.545000\t0\t1",
        "5\t0\t0\t5004\t20\t0\t0\t0\t47.397000\t8.545000\t0\t1",
    ]
    p = tmp_path / "fence.waypoints"
    p.write_bytes("\r\n".join(rows).encode("utf-8"))  # CRLF, no final newline
    fs = load_fences(p)
    assert [(z.role, z.kind) for z in fs.zones] == [("exclusion", "polygon"), ("exclusion", "circle")]
    assert fs.zones[1].radius_m == 20


def test_content_beats_extension(tmp_path):
    fs = sample_fences()
    out = tmp_path / "fence.geojson"
    save_fences(fs, out)
    renamed = tmp_path / "fence.json"
    renamed.write_text(out.read_text())
    assert_same_zones(fs, load_fences(renamed))
    plan = tmp_path / "x.plan"
    save_fences(fs, plan)
    txt = tmp_path / "x.txt"
    txt.write_text(plan.read_text())
    assert_same_zones(fs, load_fences(txt))


# ------------------------------------------------------------------ atomic writes


def test_failed_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    out = tmp_path / "fence.geojson"
    out.write_text("old contents")
    with pytest.raises(ConfigError):
        save_fences(sample_fences(frame=None), out)
    assert out.read_text() == "old contents"

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_fences(sample_fences(), out)
    assert out.read_text() == "old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fence.geojson"]


def test_unknown_extension_rejected(tmp_path):
    with pytest.raises(FenceFileError, match="cannot write fences"):
        save_fences(sample_fences(), tmp_path / "f.kml")
    with pytest.raises(FenceFileError, match="cannot write a mission"):
        save_mission(tmp_path / "m.json", PATH_NE, ORIGIN, 10)
