"""The autopilots' own local frames against WGS-84 (companion/geo/autopilot_frames.py): the
scales per axis match ArduPilot's Location::get_distance_NE and PX4's azimuthal-equidistant
MapProjection, written out here from their sources as the oracle, on points placed by pymap3d."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.geo.autopilot_frames import axis_scales, frame_mismatch_m, second_order_m

LATLON_TO_M = 0.011131884502145034  # ArduPilot: metres per 1e-7 degree (AP_Common/Location.h)
PX4_R = 6_371_000.0                 # PX4: CONSTANTS_RADIUS_OF_EARTH (lib/geo)


def ardupilot_ne(lat, lon, lat0, lon0):
    """Location::get_distance_NE: degree differences on the LATLON_TO_M sphere, cos of the mean latitude."""
    return ((lat - lat0) * 1e7 * LATLON_TO_M,
            (lon - lon0) * 1e7 * LATLON_TO_M * math.cos(math.radians((lat + lat0) / 2)))


def px4_ne(lat, lon, lat0, lon0):
    """MapProjection::project: azimuthal equidistant on a sphere."""
    la, lo, la0, lo0 = map(math.radians, (lat, lon, lat0, lon0))
    arg = math.sin(la0) * math.sin(la) + math.cos(la0) * math.cos(la) * math.cos(lo - lo0)
    c = math.acos(max(-1.0, min(1.0, arg)))
    k = c / math.sin(c) if c > 0 else 1.0
    return (k * (math.cos(la0) * math.sin(la) - math.sin(la0) * math.cos(la) * math.cos(lo - lo0)) * PX4_R,
            k * math.cos(la) * math.sin(lo - lo0) * PX4_R)


@settings(max_examples=60, deadline=None)
@given(lat0=st.floats(-70, 70), n=st.floats(-2000, 2000), e=st.floats(-2000, 2000))
def test_the_scales_are_the_autopilots_own(lat0, n, e):
    lon0 = 8.5
    lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, lat0, lon0, 0.0)
    for model, own in (("ardupilot", ardupilot_ne), ("px4", px4_ne)):
        sn, se = axis_scales(lat0, model)
        an, ae = own(float(lat), float(lon), lat0, lon0)
        # the per-axis scale is the first-order difference; the rest (the mean latitude, the
        # projection's curvature) stays within SECOND_ORDER of the distance, which frame_mismatch_m adds
        tol = float(second_order_m(math.hypot(n, e), lat0)) + 1e-3
        assert abs(an - n * sn) <= tol and abs(ae - e * se) <= tol


def test_what_sitl_showed_at_map_one():
    # ArduCopter and PX4 SITL at 47.398° N: WGS-84 positions x0.9989 / x1.0020 (ArduPilot) and
    # x0.9997 / x1.0030 (PX4) of the autopilot's own LOCAL_POSITION_NED
    an, ae = axis_scales(47.398, "ardupilot")
    pn, pe = axis_scales(47.398, "px4")
    assert 1 / an == pytest.approx(0.9989, abs=0.0003) and 1 / ae == pytest.approx(1.0020, abs=0.0003)
    assert 1 / pn == pytest.approx(0.9997, abs=0.0003) and 1 / pe == pytest.approx(1.0030, abs=0.0003)


def test_a_zone_a_kilometre_away_is_misplaced_by_more_than_the_margin():
    assert 2.9 <= frame_mismatch_m(np.array([[0.0, 1000.0]]), 47.4, "px4") <= 3.3
    assert 2.2 <= frame_mismatch_m(np.array([[1000.0, 1000.0]]), 47.4, "ardupilot") <= 3.0
    assert frame_mismatch_m(np.array([[10.0, 10.0]]), 47.4, "px4") < 0.05
    assert frame_mismatch_m(np.zeros((0, 2)), 47.4, "px4") == 0.0
