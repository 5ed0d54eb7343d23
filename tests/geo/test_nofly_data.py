"""Real no-fly data (issue 15 item 6): GeoJSON airports with radius spellings and no-fly words,
KML/KMZ polygons, and a national file cropped to the mission's reach with an STRtree —
through the public interface (``load_fences`` / ``Reach`` / ``plan_path`` / ``beeline``)."""

from __future__ import annotations

import json
import logging
import sys
import zipfile
from pathlib import Path

import numpy as np
import pymap3d
import pytest
import shapely

from companion.cli import main
from companion.errors import FenceFileError
from companion.geo.formats import load_fences
from companion.geo.frames import LocalFrame
from companion.geo.nearby import Reach
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.planner import plan_path

pytestmark = pytest.mark.timeout(300)

DATA = Path(__file__).resolve().parents[1] / "data"
NATIONAL = DATA / "nofly_airports_sample.geojson"
KML = DATA / "nofly_zones_sample.kml"
sys.path.insert(0, str(DATA))
import make_nofly_samples  # noqa: E402


def fc(*features: dict) -> dict:
    return {"type": "FeatureCollection", "features": list(features)}


def point(lon: float, lat: float, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Point", "coordinates": [lon, lat]}}


def write(tmp_path: Path, name: str, obj) -> str:
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return str(p)


def geodesic_distance_m(lat0: float, lon0: float, lat1: float, lon1: float) -> float:
    """Reference distance: straight-line ECEF distance (within 0.01 % of the geodesic at 50 km)."""
    a = np.array(pymap3d.geodetic2ecef(lat0, lon0, 0.0))
    b = np.array(pymap3d.geodetic2ecef(lat1, lon1, 0.0))
    return float(np.linalg.norm(a - b))


# ------------------------------------------------------------------ GeoJSON spellings


@pytest.mark.parametrize("props, radius_m", [
    ({"radius": 500}, 500.0),
    ({"radius_m": 500, "restriction": "NO_FLY"}, 500.0),
    ({"radius_km": 2.5, "type": "airport"}, 2500.0),
    ({"radius_km": "3", "restriction": "NO_FLY"}, 3000.0),
    ({"radius_nm": 1, "class": "no-fly zone"}, 1852.0),
    ({"radius_km": 1, "role": "NO_FLY"}, 1000.0),
    ({"radius_km": 1, "category": "Restricted Area"}, 1000.0),
])
def test_point_radius_spellings_and_no_fly_words_make_circle_exclusions(tmp_path, props, radius_m):
    fs = load_fences(write(tmp_path, "z.geojson", fc(point(10.0, 52.0, name="A", **props))))
    (z,) = fs.zones
    assert (z.role, z.kind, z.name) == ("exclusion", "circle", "A")
    assert z.radius_m == pytest.approx(radius_m)


def test_polygon_with_no_fly_word_is_an_exclusion(tmp_path):
    ring = [[10.0, 52.0], [10.01, 52.0], [10.01, 52.01], [10.0, 52.01], [10.0, 52.0]]
    feats = [{"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}}
             for props in ({"role": "NO_FLY"}, {"type": "airport"}, {"zone_type": "NO_FLY_ZONE", "role": "restricted"})]
    fs = load_fences(write(tmp_path, "p.geojson", fc(*feats)))
    assert [z.role for z in fs.zones] == ["exclusion"] * 3


def test_no_fly_point_without_radius_is_one_clear_error(tmp_path):
    p = write(tmp_path, "a.geojson", fc(point(10.0, 52.0, name="Field", type="airport")))
    with pytest.raises(FenceFileError) as e:
        load_fences(p)
    msg = str(e.value)
    assert "\n" not in msg and p in msg and "feature 0" in msg and "needs radius_m" in msg and "airport" in msg


def test_role_less_points_without_radius_are_ignored_with_one_counted_warning(tmp_path, caplog):
    p = write(tmp_path, "n.geojson", fc(point(10.0, 52.0, radius_km=1, type="airport"),
                                        point(10.1, 52.0, name="VOR 1", type="navaid"), point(10.2, 52.0)))
    with caplog.at_level(logging.WARNING, logger="companion.geo.formats"):
        fs = load_fences(p)
    assert len(fs.zones) == 1
    warned = [r.getMessage() for r in caplog.records if "ignored" in r.getMessage()]
    assert len(warned) == 1 and "2 Point(s)" in warned[0] and "VOR 1" in warned[0]


def test_explicit_unknown_role_still_refused(tmp_path):
    with pytest.raises(FenceFileError, match="unknown role 'landmark'"):
        load_fences(write(tmp_path, "u.geojson", fc(point(10.0, 52.0, role="landmark"))))


# ------------------------------------------------------------------ the national file


def test_national_file_loads_every_zone():
    obj = json.loads(NATIONAL.read_text())
    airports = [f for f in obj["features"] if f["properties"].get("type") == "airport"]
    areas = [f for f in obj["features"] if f["geometry"]["type"] == "Polygon"]
    fs = load_fences(NATIONAL)
    assert len(airports) >= 200 and len(fs.zones) == len(airports) + len(areas)
    assert all(z.role == "exclusion" for z in fs.zones)
    circles = [z for z in fs.zones if z.kind == "circle"]
    assert sorted(z.radius_m for z in circles) == sorted(f["properties"]["radius_km"] * 1000 for f in airports)


def _oracle_in_reach(obj: dict, points, radius_m: float) -> set[str]:
    """Names of zones within ``radius_m`` of any point, by brute force: every zone, every point,
    distances measured on a tangent plane at the point with shapely (circles densified)."""
    names = set()
    for f in obj["features"]:
        g, props = f["geometry"], f["properties"]
        if g["type"] == "Point" and "radius_km" not in props:
            continue
        for lat, lon in points:
            fr = LocalFrame(lat, lon)
            if g["type"] == "Point":
                clon, clat = g["coordinates"]
                d = geodesic_distance_m(lat, lon, clat, clon) - props["radius_km"] * 1000
            else:
                ring = np.asarray(g["coordinates"][0])
                d = shapely.Polygon(fr.to_local(ring[:, 1], ring[:, 0])).distance(shapely.Point(0, 0))
            if d <= radius_m:
                names.add(props["name"])
    return names


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reach_selects_exactly_the_nearby_zones(seed):
    """Against a brute-force oracle, at random mission points (seeded) across the country."""
    obj = json.loads(NATIONAL.read_text())
    rng = np.random.default_rng(seed)
    la0, lo0, la1, lo1 = make_nofly_samples.COUNTRY
    pts = [(float(rng.uniform(la0, la1)), float(rng.uniform(lo0, lo1))) for _ in range(3)]
    radius = float(rng.uniform(5_000, 40_000))
    fs = load_fences(NATIONAL, reach=Reach.around(pts, radius))
    got = {z.name for z in fs.zones}
    want = _oracle_in_reach(obj, pts, radius)
    # the oracle and the selection measure on different planes: only zones at the edge may differ
    assert got == want or all(abs(_edge_gap(obj, n, pts) - radius) < 30.0 for n in got ^ want)
    assert fs.frame == LocalFrame(pts[0][0], pts[0][1], 0.0)  # no origin in the file: the first reach point


def _edge_gap(obj: dict, name: str, pts) -> float:
    f = next(f for f in obj["features"] if f["properties"].get("name") == name)
    lon, lat = np.asarray(f["geometry"]["coordinates"], dtype=float).reshape(-1, 2).mean(axis=0)
    return min(geodesic_distance_m(a, b, lat, lon) for a, b in pts) - f["properties"].get("radius_km", 0) * 1000


def test_reach_box_and_no_zone_in_reach():
    fs = load_fences(NATIONAL, reach=Reach.box(50.0, 8.0, 51.0, 9.5))
    assert 0 < len(fs.zones) < 40
    far = load_fences(NATIONAL, reach=Reach.around([(-33.9, 18.4)], 20_000))  # another continent: nothing to avoid
    assert far.zones == () and far.frame == LocalFrame(-33.9, 18.4, 0.0)


def test_ten_thousand_zone_file_loads_cropped(tmp_path):
    """10 000 zones (9 000 airports, 1 000 polygons): the whole file and a cropped load both
    finish (the time is reported in docs/usage.md, not asserted)."""
    p = write(tmp_path, "big.geojson", make_nofly_samples.national_file(9_000, 1_000, 50, seed=7))
    reach = Reach.around([(51.0, 10.0), (51.1, 10.2)], 20_000)
    near = load_fences(p, reach=reach)
    assert 0 < len(near.zones) < 200
    assert len(load_fences(p).zones) == 10_000


def test_mission_near_an_airport_goes_around_it():
    """Start and goal on either side of one airport of the national file: the straight line
    crosses it, the planned path (profile guided) keeps clear of every zone in reach."""
    obj = json.loads(NATIONAL.read_text())
    f = obj["features"][0]
    lon, lat = f["geometry"]["coordinates"]
    r = f["properties"]["radius_km"] * 1000
    centre = LocalFrame(lat, lon)
    la, lo = centre.to_geodetic(np.array([[0.0, -(r + 3000)], [0.0, r + 3000]]))
    start, goal = (float(la[0]), float(lo[0])), (float(la[1]), float(lo[1]))
    fs = load_fences(NATIONAL, reach=Reach.around([start, goal], 20_000))
    assert f["properties"]["name"] in {z.name for z in fs.zones} and len(fs.zones) < 10
    s = fs.frame.to_local(np.array([start[0]]), np.array([start[1]]))[0]
    g = fs.frame.to_local(np.array([goal[0]]), np.array([goal[1]]))[0]
    airport = next(z for z in fs.zones if z.name == f["properties"]["name"]).to_shapely()
    assert shapely.LineString([s, g]).intersects(airport)
    cfg = PlannerConfig(region_m=1000.0, profile="guided", sensing="known", margin_m=50.0)
    res = plan_path(ObstacleSet.from_fences(fs, margin_m=50.0), s, g, cfg, np.random.default_rng(15))
    assert res.success, res.reason
    path = shapely.LineString(res.path)
    assert all(path.distance(z.to_shapely()) >= 50.0 - 1e-6 for z in fs.zones)


# ------------------------------------------------------------------ KML / KMZ


def test_kml_sample_loads_polygons_multigeometry_and_inclusion(caplog):
    with caplog.at_level(logging.WARNING, logger="companion.geo.formats"):
        fs = load_fences(KML)
    assert [(z.role, z.name) for z in fs.zones] == [
        ("exclusion", "No-fly 0"), ("exclusion", "No-fly 1"), ("exclusion", "Twin block 0"),
        ("exclusion", "Twin block 1"), ("inclusion", "Flying field")]
    assert all(z.kind == "polygon" and len(z.vertices_ne) >= 4 for z in fs.zones)
    assert any("1 Placemark(s) without a Polygon ignored" in r.getMessage() for r in caplog.records)


def test_kml_vertices_match_the_file():
    fs = load_fences(KML, origin=LocalFrame(52.0, 10.0))
    text = KML.read_text()
    first = text.split("<coordinates>")[1].split("</coordinates>")[0].split()
    lon, lat, _ = (float(v) for v in first[0].split(","))
    assert np.allclose(fs.zones[0].vertices_ne[0], LocalFrame(52.0, 10.0).to_local(np.array([lat]), np.array([lon]))[0])


def test_kmz_and_kml_without_namespace(tmp_path):
    kmz = tmp_path / "zones.kmz"
    with zipfile.ZipFile(kmz, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("files/readme.txt", "icons")
        zf.writestr("doc.kml", KML.read_text())
    a, b = load_fences(kmz), load_fences(KML)
    assert [z.name for z in a.zones] == [z.name for z in b.zones]
    bare = KML.read_text().replace(' xmlns="http://www.opengis.net/kml/2.2"', "")
    assert len(load_fences(write(tmp_path, "bare.kml", bare)).zones) == 5
    # content dispatch: a KML saved as .xml is still KML
    assert len(load_fences(write(tmp_path, "zones.xml", bare)).zones) == 5


def test_kml_with_reach():
    near = load_fences(KML, reach=Reach.around([(52.02, 10.0)], 800.0))
    assert {z.name for z in near.zones} == {"No-fly 0", "Flying field"}


BAD_KML = [
    ("truncated", "<kml><Document><Placemark>", "malformed KML"),
    ("entity bomb", '<?xml version="1.0"?><!DOCTYPE kml [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;">]><kml>&b;</kml>',
     "DOCTYPE or ENTITY"),
    ("latlon swapped", "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>52,100 52.1,100 52.1,100.1"
     "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></kml>", "latitude 100"),
    ("two points", "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>10,52 10.1,52"
     "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></kml>", "at least 3 coordinates"),
    ("hole", "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>10,52 10.1,52 10.1,52.1"
     "</coordinates></LinearRing></outerBoundaryIs><innerBoundaryIs/></Polygon></Placemark></kml>", "holes"),
    ("no polygon", "<kml><Placemark><Point><coordinates>10,52</coordinates></Point></Placemark></kml>", "no Placemark with a Polygon"),
    ("words", "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>10,52 x,52 10.1,52.1"
     "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></kml>", "not numbers"),
]


@pytest.mark.parametrize("name, text, needle", BAD_KML, ids=[b[0] for b in BAD_KML])
def test_bad_kml_is_one_line(tmp_path, name, text, needle):
    p = write(tmp_path, "bad.kml", text)
    with pytest.raises(FenceFileError) as e:
        load_fences(p)
    assert "\n" not in str(e.value) and p in str(e.value) and needle in str(e.value)


def test_bad_kmz_is_one_line(tmp_path):
    p = tmp_path / "bad.kmz"
    p.write_bytes(b"PK\x03\x04 this is not really a zip")
    with pytest.raises(FenceFileError, match="not a valid KMZ"):
        load_fences(p)
    empty = tmp_path / "empty.kmz"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("a.txt", "x")
    with pytest.raises(FenceFileError, match="holds no .kml"):
        load_fences(empty)


def test_cli_bad_kml_exits_2_with_one_line(tmp_path, capsys):
    p = write(tmp_path, "bad.kml", "<kml><Document>")
    with pytest.raises(SystemExit) as info:
        main(["fences", "show", p])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert info.value.code == 2 and len(err) == 1 and p in err[0] and "malformed KML" in err[0]


def test_cli_shows_a_kml_file(capsys):
    with pytest.raises(SystemExit) as info:
        main(["fences", "show", str(KML)])
    assert info.value.code in (0, None)
    assert "zones: 4 exclusion, 1 inclusion" in capsys.readouterr().out


def test_beeline_plan_with_a_national_file_crops_to_the_route(tmp_path, capsys):
    """`beeline plan` with --start/--goal as LAT,LON either side of an airport: only the zones
    near the route are planned against (the whole file would not fit the planner's graph), the
    written mission keeps clear of the airport, the .plan's fence holds the nearby zones only."""
    obj = json.loads(NATIONAL.read_text())
    f = obj["features"][0]
    lon, lat = f["geometry"]["coordinates"]
    r = f["properties"]["radius_km"] * 1000
    centre = LocalFrame(lat, lon)
    la, lo = centre.to_geodetic(np.array([[0.0, -(r + 3000)], [0.0, r + 3000]]))
    out = tmp_path / "m.plan"
    with pytest.raises(SystemExit) as info:
        main(["plan", str(NATIONAL), "--start", f"{la[0]:.7f},{lo[0]:.7f}", "--goal", f"{la[1]:.7f},{lo[1]:.7f}",
              "--region", "1000", "--profile", "guided", "--sensing", "known", "--margin", "50", "--out", str(out)])
    assert info.value.code in (0, None), capsys.readouterr()
    from companion.geo.formats import load_mission

    plan = json.loads(out.read_text())
    n_fence = len(plan["geoFence"]["circles"]) + len(plan["geoFence"]["polygons"])
    assert 1 <= n_fence < 10
    m = load_mission(out, origin=centre)
    path = shapely.LineString(m.waypoints_ne)
    assert path.distance(shapely.Point(0.0, 0.0)) >= r + 50.0 - 0.5


def test_reach_along_a_long_leg_keeps_the_zone_in_the_middle(tmp_path):
    p = write(tmp_path, "mid.geojson", fc(point(10.0, 52.0, radius_km=2, type="airport", name="mid")))
    ends = [(52.0, 9.25), (52.0, 10.75)]  # ~100 km leg, the airport ~50 km from either end
    assert load_fences(p, reach=Reach.around(ends, 20_000)).zones == ()
    assert [z.name for z in load_fences(p, reach=Reach.along(ends, 20_000)).zones] == ["mid"]


def test_reach_on_a_format_projected_first(tmp_path):
    """A .plan (read straight to local metres) is cropped after loading, with the same result."""
    from companion.geo.formats import save_fences

    plan = tmp_path / "zones.plan"
    save_fences(load_fences(KML), plan)
    reach = Reach.around([(52.02, 10.0)], 800.0)
    a, b = load_fences(plan, reach=reach), load_fences(KML, reach=reach)  # .plan keeps no names: compare shapes
    assert len(a.zones) == len(b.zones) == 2
    for za, zb in zip(a.zones, b.zones):
        lat, lon = a.frame.to_geodetic(za.vertices_ne)
        moved = shapely.Polygon(b.frame.to_local(lat, lon))  # the writer may reverse the ring
        assert za.role == zb.role and moved.symmetric_difference(zb.to_shapely()).area < 1.0


@pytest.mark.parametrize("make", [
    lambda: Reach.around([], 1000.0),
    lambda: Reach.around([(52.0, 10.0)], 0.0),
    lambda: Reach.around([(52.0, 10.0)], float("nan")),
    lambda: Reach.around([(95.0, 10.0)]),
    lambda: Reach.box(51.0, 8.0, 50.0, 9.0),
])
def test_bad_reach_is_a_config_error(make):
    from companion.errors import ConfigError

    with pytest.raises(ConfigError):
        make()
