"""The fence model (companion.geo.fences): zone validation, ring normalisation, re-projection."""

from __future__ import annotations

import numpy as np
import pytest

from companion.geo.fences import FenceSet, Zone, circle_zone, open_ring, rect_zone
from companion.geo.frames import LocalFrame


def test_sound_zones_have_no_problem():
    assert rect_zone(0, 0, 10, 5).problem() is None
    assert circle_zone(3, 4, 2.5, "inclusion").problem() is None
    rotated = Zone("exclusion", "polygon", [[0, 5], [5, 0], [10, 5], [5, 10]])
    concave = Zone("exclusion", "polygon", [[0, 0], [10, 0], [10, 10], [5, 3], [0, 10]])
    assert rotated.problem() is None and not rotated.is_axis_rect
    assert concave.problem() is None


@pytest.mark.parametrize(
    "zone, words",
    [
        (Zone("exclusion", "polygon", [[0, 0], [10, 10], [10, 0], [0, 10]]), "self-intersecting"),
        (Zone("exclusion", "polygon", [[0, 0], [5, 5], [10, 10]]), "zero area"),
        (Zone("exclusion", "polygon", [[0, 0], [1, 1], [0, 0]]), "distinct"),
        (Zone("exclusion", "polygon", [[0, 0], [np.nan, 1], [1, 0]]), "finite"),
        (circle_zone(0, 0, 0.0), "radius"),
        (circle_zone(0, 0, -1.0), "radius"),
        (circle_zone(0, 0, float("nan")), "radius"),
        (Zone("keepout", "polygon", [[0, 0], [1, 0], [0, 1]]), "role"),  # type: ignore[arg-type]
    ],
)
def test_bad_zones_say_why(zone, words):
    why = zone.problem()
    assert why is not None and words in why


def test_open_ring_drops_closing_and_repeated_vertices():
    v = open_ring([[0, 0], [1, 0], [1, 0], [1, 1], [0, 0]])
    assert v.tolist() == [[0, 0], [1, 0], [1, 1]]
    assert open_ring([[0, 0], [1, 0], [1, 1]]).shape == (3, 2)


def test_with_frame_reprojects_every_coordinate():
    a = LocalFrame(47.3977, 8.5456, 488.0)
    b = LocalFrame(47.3980, 8.5460, 488.0)
    fs = FenceSet(zones=(rect_zone(10, 10, 20, 30), circle_zone(50, 50, 5)), frame=a, start_ne=[0, 0],
                  goal_ne=[60, 60], waypoints_ne=[[1, 2], [3, 4]])
    moved = fs.with_frame(b)
    back = moved.with_frame(a)
    for z0, z1 in zip(fs.zones, back.zones):
        assert np.allclose(z0.vertices_ne, z1.vertices_ne, atol=0.01)
    assert np.allclose(back.start_ne, [0, 0], atol=0.01) and np.allclose(back.goal_ne, [60, 60], atol=0.01)
    shift = b.to_local(np.array([a.lat_deg]), np.array([a.lon_deg]))[0]
    assert np.allclose(moved.start_ne, shift, atol=0.01)
