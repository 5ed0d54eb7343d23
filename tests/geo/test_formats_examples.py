"""The example files in geofences/: they load, and the GeoJSON maps match their local scenarios."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from companion.geo.formats import load_fences, load_mission

GEOFENCES = Path(__file__).resolve().parents[2] / "geofences"


def test_example_plan():
    fs = load_mission(GEOFENCES / "example.plan")
    assert fs.frame is not None and abs(fs.frame.lat_deg - 47.3977) < 1e-6
    kinds = sorted((z.role, z.kind, z.is_axis_rect) for z in fs.zones)
    assert kinds == [("exclusion", "circle", False), ("exclusion", "polygon", False), ("inclusion", "polygon", False)]
    assert len(fs.waypoints_ne) == 3
    inside = shapely.Polygon(fs.inclusions[0].vertices_ne)
    for p in fs.waypoints_ne:
        assert inside.contains(shapely.Point(p))
        assert all(not z.to_shapely().contains(shapely.Point(p)) for z in fs.exclusions)


@pytest.mark.parametrize("name", ["map1", "map2"])
def test_geojson_map_matches_local_scenario(name):
    local_path, geo_path = GEOFENCES / f"{name}.json", GEOFENCES / f"{name}.geojson"
    if not (local_path.exists() and geo_path.exists()):
        pytest.skip(f"{name}.json / {name}.geojson not present yet")
    local, geo = load_fences(local_path), load_fences(geo_path)
    assert geo.frame is not None and abs(geo.frame.lat_deg - 47.3977) < 1e-6
    assert geo.bounds == pytest.approx(local.bounds, abs=0.01)
    assert len(geo.inclusions) == 1 and np.allclose(geo.inclusions[0].bbox(), local.bounds, atol=0.01)
    assert len(geo.exclusions) == len(local.exclusions)
    for a, b in zip(local.exclusions, geo.exclusions):
        assert np.allclose(a.bbox(), b.bbox(), atol=0.01)
    for p, q in ((local.start_ne, geo.start_ne), (local.goal_ne, geo.goal_ne)):
        assert (p is None) == (q is None)
        if p is not None:
            assert np.allclose(p, q, atol=0.01)
