"""geofences/make_map2_walls.py: map2_thin.json is its 3 m output, 7 m gives map2.json's cup back,
and the .geojson twin holds the same zones, start and goal."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
GEOFENCES = ROOT / "geofences"


@pytest.fixture(scope="module")
def walls():
    spec = importlib.util.spec_from_file_location("make_map2_walls", GEOFENCES / "make_map2_walls.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_map2_thin_is_the_scripts_3_m_output(walls):
    assert (GEOFENCES / "map2_thin.json").read_text() == walls.dumps(walls.map2_walls(3.0, "map2_thin"))


def test_7_m_walls_are_map2s_and_only_the_cup_changes(walls, tmp_path):
    out = tmp_path / "m7.json"
    walls.main(["--thickness", "7", "--out", str(out)])
    m2, m7 = json.loads((GEOFENCES / "map2.json").read_text()), json.loads(out.read_text())
    assert m7["obstacles"] == m2["obstacles"]
    thin = json.loads((GEOFENCES / "map2_thin.json").read_text())
    assert thin["obstacles"][3:] == m2["obstacles"][3:]
    assert all(thin[k] == m2[k] for k in ("start", "goal", "bounds", "origin", "frame"))
    floor, west, east = np.array(thin["obstacles"][:3])
    assert floor[2] - floor[0] == west[3] - west[1] == east[3] - east[1] == 3.0
    assert (floor[0], west[3], east[1]) == (56.0, 39.0, 61.0)  # the inner faces stay


@pytest.mark.parametrize("t", [0.0, -1.0, 17.0])
def test_a_thickness_outside_the_cup_is_refused(walls, t):
    with pytest.raises(ValueError):
        walls.cup_walls(t)


def test_the_geojson_twin_holds_the_same_map():
    from companion.geo.formats import load_fences

    a, b = load_fences(GEOFENCES / "map2_thin.json"), load_fences(GEOFENCES / "map2_thin.geojson")
    boxes = [np.array([z.bbox() for z in fs.zones if z.role == "exclusion"]) for fs in (a, b)]
    assert np.allclose(boxes[0], boxes[1], atol=1e-6)
    assert np.allclose(a.start_ne, b.start_ne, atol=1e-6) and np.allclose(a.goal_ne, b.goal_ne, atol=1e-6)
