"""The checks every exported path passes (planning/offline.py) and the operating area written with it."""

from __future__ import annotations

import numpy as np

from companion.geo.fences import FenceSet, circle_zone, rect_zone
from companion.geo.formats.convert import with_operating_area
from companion.geo.obstacles import ObstacleSet
from companion.planning.offline import path_altitudes, path_crossings


def _set(*zones, bounds=None):
    return FenceSet(zones=zones, bounds=bounds)


def test_a_segment_through_a_zone_names_leg_and_zone():
    fs = _set(rect_zone(0, 0, 1, 1, name="shed"), rect_zone(10, 10, 20, 20, name="B"), circle_zone(50, 50, 3, name="mast"))
    obstacles = ObstacleSet.from_fences(fs)
    path = np.array([[5.0, 5.0], [5.0, 30.0], [25.0, 30.0], [25.0, 15.0], [5.0, 15.0], [30.0, 45.0], [45.0, 45.0],
                     [55.0, 55.0]])
    got = path_crossings(fs, obstacles, path)
    # leg 4 runs (25, 15) -> (5, 15) through B (zone 1); leg 7 through the circle (zone 2)
    assert [c.leg for c in got] == [4, 7]
    assert "zone 1 'B'" in got[0].zone and "zone 2 'mast'" in got[1].zone
    line = got[0].describe("map.json")
    assert line.startswith("map.json: leg 4 (25.00, 15.00) -> (5.00, 15.00) crosses zone 1 'B'")


def test_points_outside_zones_do_not_make_the_segment_clear():
    fs = _set(rect_zone(10, 10, 20, 20))
    path = np.array([[15.0, 5.0], [15.0, 25.0]])  # both ends clear, the segment through the block
    assert ObstacleSet.from_fences(fs).point_violations(path).sum() == 0
    assert len(path_crossings(fs, ObstacleSet.from_fences(fs), path)) == 1


def test_margin_inflates_the_zones_checked():
    fs = _set(rect_zone(10, 10, 20, 20))
    path = np.array([[5.0, 21.0], [25.0, 21.0]])  # 1 m from the block
    assert path_crossings(fs, ObstacleSet.from_fences(fs), path) == []
    got = path_crossings(fs, ObstacleSet.from_fences(fs, margin_m=2.0), path)
    assert len(got) == 1 and "2 m margin" in got[0].zone


def test_leaving_the_map_bounds_or_the_inclusion_zone_is_a_crossing():
    fs = _set(rect_zone(40, 40, 50, 50), bounds=(0, 0, 100, 100))
    got = path_crossings(fs, ObstacleSet.from_fences(fs), np.array([[10.0, 10.0], [10.0, 120.0]]))
    assert len(got) == 1 and "map bounds" in got[0].zone
    fs = _set(rect_zone(0, 0, 100, 100, role="inclusion"))
    got = path_crossings(fs, ObstacleSet.from_fences(fs), np.array([[10.0, 10.0], [10.0, 120.0]]))
    assert len(got) == 1 and "inclusion zone 0" in got[0].zone


def test_a_clear_path_has_no_crossing():
    fs = _set(rect_zone(10, 10, 20, 20), bounds=(0, 0, 100, 100))
    assert path_crossings(fs, ObstacleSet.from_fences(fs), np.array([[5.0, 5.0], [5.0, 30.0], [30.0, 30.0]])) == []


def test_operating_area_becomes_the_inclusion_fence_once():
    fs = _set(rect_zone(10, 10, 20, 20), bounds=(0, 0, 100, 100))
    out = with_operating_area(fs)
    assert len(out.inclusions) == 1 and out.inclusions[0].bbox() == (0, 0, 100, 100)
    assert with_operating_area(out) is out  # an inclusion zone already is the area
    plain = _set(rect_zone(1, 1, 2, 2))
    assert with_operating_area(plain) is plain  # no bounds: nothing to add


def test_path_altitudes_keep_each_stop_and_fly_the_higher_between():
    stops = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    path = np.array([[0.0, 0.0], [5.0, 1.0], [10.0, 0.0], [15.0, 1.0], [20.0, 0.0]])
    assert path_altitudes(path, stops, [None, 25.0, 15.0], 10.0) == [10.0, 25.0, 25.0, 25.0, 15.0]
    assert path_altitudes(path, stops, [None, None, None], 12.0) == [12.0] * 5


def test_best_path_figures_mark_crossing_segments(tmp_path, monkeypatch):
    from companion import plotting
    from companion.experiments.report import plot_paths
    from companion.experiments.runner import Scenario

    seen = []
    real = plotting.draw_crossings
    monkeypatch.setattr(plotting, "draw_crossings", lambda ax, segs, **kw: (seen.append(segs), real(ax, segs, **kw)))
    fs = _set(rect_zone(10, 10, 20, 20), bounds=(0, 0, 30, 30))
    sc = Scenario("t", fs, ObstacleSet.from_fences(fs), np.array([5.0, 15.0]), np.array([25.0, 15.0]), fs.bounds)
    cut = np.array([[5.0, 15.0], [25.0, 15.0]])
    around = np.array([[5.0, 15.0], [5.0, 25.0], [25.0, 25.0], [25.0, 15.0]])
    out = plot_paths(sc, [("cut", cut, True), ("around", around, True)], tmp_path / "f.png")
    assert out.stat().st_size > 5_000
    assert len(seen) == 1 and np.allclose(seen[0][0][0], [5, 15]) and np.allclose(seen[0][0][1], [25, 15])
