"""Large fence files (issue 14): a GeoJSON of many polygons loads through the bulk path
(one projection, rings validated together) into exactly the zones the one-by-one path makes,
and a bad polygon among thousands is still refused naming its feature."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.errors import FenceFileError
from companion.geo.fences import Zone, sound_rings
from companion.geo.formats import load_fences
from companion.geo.formats._common import zone_to_local
from companion.geo.frames import LocalFrame

N = 5000


def _write(path, rings_lonlat, extra=()):
    feats = [{"type": "Feature", "properties": {"role": "exclusion", "name": f"z{i}"},
              "geometry": {"type": "Polygon", "coordinates": [r]}} for i, r in enumerate(rings_lonlat)]
    feats += list(extra)
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))


def _rings(n, seed=0):
    rng = np.random.default_rng(seed)
    fr = LocalFrame(47.0, 8.0, 0.0)
    c = rng.uniform(-3000, 3000, (n, 2))
    s = rng.uniform(4, 30, (n, 2))
    t = rng.uniform(0, np.pi, n)  # rotated rectangles: polygons, not the rectangle fast path
    out = []
    for (x, y), (w, h), a in zip(c, s, t):
        pts = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        ne = pts @ rot.T + [x, y]
        lat, lon = fr.to_geodetic(ne)
        ring = [[float(lo), float(la)] for la, lo in zip(lat, lon)]
        out.append(ring + ring[:1])
    return out


def test_a_large_geojson_loads_into_the_same_zones_as_one_by_one(tmp_path):
    p = tmp_path / "many.geojson"
    rings = _rings(N)
    _write(p, rings)
    fs = load_fences(p)
    assert len(fs.zones) == N and all(z.role == "exclusion" for z in fs.zones)
    from companion.geo.formats import _common, geojson

    doc = geojson.parse_geojson(str(p), json.loads(p.read_text()))
    frame = _common.choose_origin(doc, None)
    for i in (0, 1, 17, N // 2, N - 1):  # the one-by-one path gives the very same zones
        want = zone_to_local(str(p), doc.zones[i], frame)
        assert np.array_equal(fs.zones[i].vertices_ne, want.vertices_ne) and fs.zones[i].name == want.name


def test_a_bad_polygon_among_many_is_named(tmp_path):
    p = tmp_path / "bad.geojson"
    rings = _rings(N)
    a, b, c, d = rings[123][:4]
    rings[123] = [a, c, b, d, a]  # a bow tie: self-intersecting
    _write(p, rings)
    with pytest.raises(FenceFileError, match="self-intersecting") as exc:
        load_fences(p)
    assert "123" in str(exc.value)


def test_sound_rings_only_passes_what_zone_problem_passes():
    rng = np.random.default_rng(1)
    rings = rng.uniform(0, 10, (400, 4, 2))
    rings[:50, 2] = rings[:50, 1] + 1e-4  # repeated vertices
    rings[50:60] = np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]])  # on one line
    rings[60, 0, 0] = np.nan
    ok = sound_rings(rings)
    for r, k in zip(rings, ok):
        if k:
            assert Zone("exclusion", "polygon", r).problem() is None
    assert not ok[:61].any() and ok.any()
