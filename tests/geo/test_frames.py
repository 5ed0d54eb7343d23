"""Geodetic <-> local NED conversion (companion.geo.frames): round trips and placement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import ConfigError
from companion.geo.frames import LocalFrame

ORIGINS = st.tuples(st.floats(-80, 80), st.floats(-179, 179), st.floats(-100, 3000))
OFFSETS = st.lists(st.tuples(st.floats(-1000, 1000), st.floats(-1000, 1000)), min_size=1, max_size=20)


@settings(max_examples=200, deadline=None)
@given(ORIGINS, OFFSETS)
def test_geodetic_local_geodetic_round_trip_within_1cm_over_2km(origin, offsets):
    frame = LocalFrame(*origin)
    ne = np.array(offsets)
    lat, lon = frame.to_geodetic(ne)
    back = frame.to_local(lat, lon)
    assert np.max(np.hypot(*(back - ne).T)) < 0.01
    lat2, lon2 = frame.to_geodetic(back)
    assert np.allclose(lat2, lat, atol=1e-9) and np.allclose(lon2, lon, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(ORIGINS, st.tuples(st.floats(-0.009, 0.009), st.floats(-0.009, 0.009)))
def test_local_geodetic_local_from_degrees(origin, d):
    frame = LocalFrame(*origin)
    lat = np.array([frame.lat_deg + d[0]])
    lon = np.array([frame.lon_deg + d[1]])
    ne = frame.to_local(lat, lon)
    lat2, lon2 = frame.to_geodetic(ne)
    # 1 cm is about 9e-8 degrees of latitude
    assert abs(lat2[0] - lat[0]) < 9e-8 and abs((lon2[0] - lon[0]) * np.cos(np.radians(lat[0]))) < 9e-8


def test_rectangle_in_latlon_lands_where_it_should():
    frame = LocalFrame(47.3977, 8.5456, 488.0)
    lat = np.array([47.3977, 47.3987, 47.3987, 47.3977])
    lon = np.array([8.5456, 8.5456, 8.5466, 8.5466])
    ne = frame.to_local(lat, lon)
    assert ne[0] == pytest.approx([0.0, 0.0], abs=1e-6)
    # 0.001 deg of latitude ~ 111.2 m north, 0.001 deg of longitude ~ 111.3 cos(lat) m east
    assert ne[1, 0] == pytest.approx(111.2, abs=0.3) and abs(ne[1, 1]) < 0.01
    assert ne[3, 1] == pytest.approx(111.32 * np.cos(np.radians(47.3977)), abs=0.3) and abs(ne[3, 0]) < 0.01
    assert ne[2] == pytest.approx([ne[1, 0], ne[3, 1]], abs=0.05)


def test_reproject_between_origins_is_consistent():
    a = LocalFrame(47.3977, 8.5456, 488.0)
    b = LocalFrame(47.3990, 8.5470, 480.0)
    ne = np.array([[10.0, 20.0], [-300.0, 150.0]])
    assert np.allclose(b.reproject(a.reproject(ne, b), a), ne, atol=0.01)
    assert np.allclose(a.reproject(ne, a), ne)


@pytest.mark.parametrize("bad", [(91.0, 0.0), (0.0, 181.0), (float("nan"), 0.0), (0.0, 0.0, float("inf"))])
def test_bad_origin_rejected(bad):
    with pytest.raises(ConfigError):
        LocalFrame(*bad)
