"""ADSB_VEHICLE reports as moving obstacles: where, how large, which are ignored."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2
from shapely.geometry import Point

from companion.fleet.config import FleetConfig
from companion.fleet.traffic import TrafficWatch
from companion.geo.frames import LocalFrame

FRAME = LocalFrame(47.3977, 8.5456, 488.0)
VALID = (mav2.ADSB_FLAGS_VALID_COORDS | mav2.ADSB_FLAGS_VALID_ALTITUDE | mav2.ADSB_FLAGS_VALID_HEADING
         | mav2.ADSB_FLAGS_VALID_VELOCITY)


def report(icao: int, north: float, east: float, alt_m: float, heading_deg: float, speed: float, flags: int = VALID):
    lat, lon = FRAME.to_geodetic(np.array([[north, east]]))
    return mav2.MAVLink_adsb_vehicle_message(icao, int(round(lat[0] * 1e7)), int(round(lon[0] * 1e7)),
                                             mav2.ADSB_ALTITUDE_TYPE_GEOMETRIC, int(alt_m * 1000),
                                             int(heading_deg * 100) % 36000, int(speed * 100), 0, b"N123AB",
                                             mav2.ADSB_EMITTER_TYPE_LIGHT, 1, flags, 1200)


def test_an_aircraft_is_a_capsule_along_its_velocity():
    cfg = FleetConfig(traffic_radius_m=20.0, traffic_lookahead_s=8.0)
    w = TrafficWatch(cfg)
    w.on_message(report(0xABC123, 100.0, 0.0, 600.0, 90.0, 10.0), now_s=50.0)  # heading east at 10 m/s
    obs = w.obstacles(FRAME, now_s=50.0, alt_amsl_m=500.0)
    assert [o.id for o in obs] == ["traffic:ABC123"]
    g = obs[0].geom
    assert g.covers(Point(100, 0)) and g.covers(Point(100, 80)) and g.covers(Point(100, 99))  # 80 m ahead + 20 m
    assert not g.covers(Point(100, -21)) and not g.covers(Point(121, 40))
    # one second later it is dead-reckoned 10 m east
    g1 = w.obstacles(FRAME, now_s=51.0, alt_amsl_m=500.0)[0].geom
    assert g1.covers(Point(100, 109)) and not g1.covers(Point(100, -11))


def test_far_above_stale_and_invalid_reports_are_ignored():
    cfg = FleetConfig(traffic_vertical_m=150.0, traffic_timeout_s=3.0)
    w = TrafficWatch(cfg)
    w.on_message(report(1, 0, 0, 2000.0, 0, 50), now_s=0.0)         # 1500 m above
    w.on_message(report(2, 0, 0, 520.0, 0, 50), now_s=0.0)          # near
    w.on_message(report(3, 0, 0, 520.0, 0, 50, flags=0), now_s=0.0)  # no valid coordinates
    assert [o.id for o in w.obstacles(FRAME, 1.0, 500.0)] == ["traffic:000002"]
    assert w.obstacles(FRAME, 3.5, 500.0) == []  # not heard for 3.5 s
    assert w.received == 2
