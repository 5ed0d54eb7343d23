"""RouteAhead: the polyline a continuous flight plans ahead and flies from its start."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from companion.flight.route_ahead import RouteAhead

coord = st.floats(-50, 50, allow_nan=False).map(lambda x: round(x, 3))  # no denormals: shapely is the oracle
points = st.lists(st.tuples(coord, coord), min_size=2, max_size=8)


def _route(pts) -> RouteAhead:
    r = RouteAhead(np.array(pts[0], dtype=float))
    for p in pts[1:]:
        r.append(np.array(p, dtype=float))
    return r


@settings(max_examples=80, deadline=None)
@given(pts=points, s=st.lists(st.floats(-10, 400, allow_nan=False), min_size=1, max_size=6))
def test_points_at_lie_on_the_polyline_at_their_arc_length(pts, s):
    r = _route(pts)
    line = LineString(pts) if len({tuple(p) for p in pts}) > 1 else None
    if line is not None:
        assert abs(r.length_m - line.length) < 1e-9
    got = r.points_at(np.array(s))
    for q, si in zip(got, s):
        if line is not None:
            assert line.distance(Point(q)) < 1e-6  # on the route
            want = line.interpolate(min(max(si, 0.0), r.length_m))  # shapely's arc length is the oracle
            assert np.hypot(*(q - np.array(want.coords[0]))) < 1e-6


@settings(max_examples=80, deadline=None)
@given(pts=points, walk=st.lists(st.tuples(coord, coord), min_size=1, max_size=10))
def test_progress_never_goes_back(pts, walk):
    r = _route(pts)
    last = 0.0
    for p in walk:
        s = r.project(np.array(p, dtype=float))
        assert s >= last - 1e-12
        assert 0.0 <= s <= r.length_m + 1e-9
        last = s


def test_projection_follows_the_vehicle_along_a_folded_route():
    # out along y = 0 and back along y = 1: a vehicle on the way back is not snapped to the way out
    r = _route([(0, 0), (20, 0), (20, 1), (0, 1)])
    assert abs(r.project(np.array([10.0, 0.1])) - 10.0) < 1e-9
    r.project(np.array([19.9, 0.5]))
    s = r.project(np.array([15.0, 1.0]))
    assert abs(s - 26.0) < 1e-9
    assert r.ahead_m() == r.length_m - s


@settings(max_examples=100, deadline=None)
@given(points, st.lists(st.tuples(coord, coord), min_size=1, max_size=6))
def test_off_route_is_the_distance_to_the_point_at_the_progress(pts, walk):
    r = _route(pts)
    for w in walk:
        p = np.array(w, dtype=float)
        r.project(p)
        at = r.points_at(np.array([r.s]))[0]
        assert abs(r.off_route_m(p) - float(np.hypot(*(at - p)))) < 1e-6
