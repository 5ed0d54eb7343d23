"""Simulated crewed traffic (sim/world/traffic.py): the file's validation, interpolation, ADSB_VEHICLE on the
wire (decoded by pymavlink) and the vehicle's truth of its closest approach."""

from __future__ import annotations

import json
import math

import pymap3d
import pytest
from pymavlink import mavutil

from sim import VehicleConfig
from sim.world.traffic import TrafficSet, TrafficTruth, load_traffic

MAV = mavutil.mavlink
LAT0, LON0, ALT0 = 47.3977, 8.5456, 488.0
HOME = (LAT0, LON0, ALT0, 0.0)


def ll(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, LAT0, LON0, ALT0)
    return float(lat), float(lon)


def _obj(**aircraft) -> dict:
    a = {"icao": "A1B2C3", "callsign": "N123AB", "track": [[0, LAT0, LON0, 600], [10, LAT0 + 0.001, LON0, 600]]}
    a.update(aircraft)
    return {"aircraft": [a]}


@pytest.mark.parametrize("obj, key", [
    ([], "expected a JSON object"),
    ({}, "traffic.json: aircraft: missing"),
    ({"aircraft": []}, "traffic.json: aircraft: expected a non-empty list"),
    ({"aircraft": [1]}, "traffic.json: aircraft[0]: expected an object"),
    (_obj(icao="XYZ"), "aircraft[0].icao: expected 1..6 hex digits"),
    (_obj(icao="1234567"), "aircraft[0].icao"),
    (_obj(icao=0x1000000), "aircraft[0].icao: expected a hex string or an int"),
    (_obj(icao=True), "aircraft[0].icao"),
    (_obj(callsign="TOOLONG99"), "aircraft[0].callsign: expected at most 8"),
    (_obj(callsign="N\u00e91"), "aircraft[0].callsign"),
    (_obj(callsgin="x"), "aircraft[0].callsgin: unknown key"),
    (_obj(track=[[0, LAT0, LON0, 600]]), "aircraft[0].track: expected a list of >= 2 points"),
    (_obj(track="no"), "aircraft[0].track: expected a list"),
    (_obj(track=[[0, LAT0, LON0, 600], [0, LAT0, LON0, 600]]), "aircraft[0].track[1]: t_s 0 must be greater"),
    (_obj(track=[[5, LAT0, LON0, 600], [1, LAT0, LON0, 600]]), "aircraft[0].track[1]: t_s 1 must be greater"),
    (_obj(track=[[0, 91, LON0, 600], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: lat_deg"),
    (_obj(track=[[0, LAT0, 181, 600], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: lon_deg"),
    (_obj(track=[[0, LAT0, LON0, 1e6], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: alt_m"),
    (_obj(track=[[-1, LAT0, LON0, 600], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: t_s must be >= 0"),
    (_obj(track=[[0, LAT0, LON0], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: expected [t_s"),
    (_obj(track=[[0, LAT0, "x", 600], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]: expected a finite number"),
    (_obj(track=[[0, LAT0, LON0, float("nan")], [1, LAT0, LON0, 600]]), "aircraft[0].track[0]"),
])
def test_bad_traffic_names_the_file_and_the_key(obj, key):
    with pytest.raises(ValueError) as ei:
        TrafficSet.from_obj(obj, "traffic.json")
    assert key in str(ei.value) and str(ei.value).startswith("traffic.json: ")


def test_second_aircraft_errors_and_duplicate_icao():
    good = _obj()["aircraft"][0]
    with pytest.raises(ValueError, match=r"traffic.json: aircraft\[1\]\.track\[0\]: "):
        TrafficSet.from_obj({"aircraft": [good, dict(good, icao=1, track=[[0, 95, 0, 0], [1, 0, 0, 0]])]},
                            "traffic.json")
    with pytest.raises(ValueError, match=r"aircraft\[1\]\.icao: A1B2C3 is aircraft\[0\]'s too"):
        TrafficSet.from_obj({"aircraft": [good, dict(good, icao=0xA1B2C3)]}, "traffic.json")


def test_load_traffic_reports_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="missing.json: cannot read"):
        load_traffic(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{nope", encoding="utf-8")
    with pytest.raises(ValueError, match="bad.json: not valid JSON"):
        load_traffic(bad)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError, match="bin.json: not a text file"):
        load_traffic(binary)
    good = tmp_path / "traffic.json"
    good.write_text(json.dumps(_obj(icao=0xABC)), encoding="utf-8")
    ts = load_traffic(good)
    assert ts.aircraft[0].icao == 0xABC and ts.aircraft[0].callsign == "N123AB"


def test_interpolation_heading_speed_and_climb():
    # 100 m north in 10 s climbing 20 m, then 50 m east in 10 s level
    p0, p1, p2 = ll(0, 0), ll(100, 0), ll(100, 50)
    ts = TrafficSet.from_obj({"aircraft": [{"icao": 7, "track": [[10, *p0, 500], [20, *p1, 520], [30, *p2, 520]]}]})
    assert ts.state_at(9.99) == [] and ts.state_at(30.01) == []
    s = ts.state_at(15.0)
    assert len(s) == 1
    a, lat, lon, alt, hdg, gs, climb = s[0]
    assert a.icao == 7 and a.callsign == ""
    assert lat == pytest.approx((p0[0] + p1[0]) / 2, abs=1e-12) and lon == pytest.approx(LON0, abs=1e-12)
    assert alt == pytest.approx(510.0)
    assert hdg == pytest.approx(0.0, abs=0.01) or hdg == pytest.approx(360.0, abs=0.01)
    assert gs == pytest.approx(10.0, rel=1e-3) and climb == pytest.approx(2.0)
    _, lat, lon, alt, hdg, gs, climb = ts.state_at(25.0)[0]
    n, e, _ = pymap3d.geodetic2ned(lat, lon, ALT0, LAT0, LON0, ALT0)
    assert (n, e) == (pytest.approx(100.0, abs=0.01), pytest.approx(25.0, abs=0.01))
    assert hdg == pytest.approx(90.0, abs=0.01) and gs == pytest.approx(5.0, rel=1e-3) and climb == 0.0
    assert ts.state_at(10.0)[0].lat_deg == p0[0] and ts.state_at(30.0)[0].lon_deg == pytest.approx(p2[1])
    # the segment's values hold at the last point too (its own segment is the last one)
    assert ts.state_at(30.0)[0].heading_deg == pytest.approx(90.0, abs=0.01)


def test_truth_distances_by_hand():
    ts = TrafficSet.from_obj({"aircraft": [
        {"icao": 1, "track": [[0, *ll(-50, 30), 600], [10, *ll(0, 30), 600], [20, *ll(50, 30), 600]]},
        {"icao": 2, "track": [[100, *ll(0, 5), 600], [110, *ll(0, 5), 600]]}]})
    truth = TrafficTruth(ts, LAT0, LON0, ALT0)
    d = truth.distances([5.0, 10.0, 50.0, 105.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    assert d[0] == pytest.approx(math.hypot(25.0, 30.0), abs=0.01)
    assert d[1] == pytest.approx(30.0, abs=0.01) and d[2] == math.inf and d[3] == pytest.approx(4.0, abs=0.01)
    assert truth.consume([(5.0, 0.0, 0.0, 0.0)]) == pytest.approx(math.hypot(25.0, 30.0), abs=0.01)
    assert truth.consume([(10.0, 0.0, 0.0, 0.0), (5.0, 0, 0, 0)]) == pytest.approx(30.0, abs=0.01)
    assert truth.consume([(10.0, 0.0, 0.0, 0.0)]) == pytest.approx(30.0, abs=0.01)  # nothing new


def test_config_validates_the_traffic_fields():
    with pytest.raises(ValueError, match="traffic must be a TrafficSet"):
        VehicleConfig(traffic={"aircraft": []})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="traffic_rate_hz"):
        VehicleConfig(traffic_rate_hz=0.0)
    cfg = VehicleConfig(traffic=TrafficSet.from_obj(_obj()))
    assert hash(cfg) == hash(VehicleConfig(traffic=TrafficSet.from_obj(_obj())))


def _passing_traffic() -> TrafficSet:
    """A1B2C3 flies north 30 m east of home (closest at t = 10 s), 0xABCDEF circles far away, static."""
    return TrafficSet.from_obj({"aircraft": [
        {"icao": "A1B2C3", "callsign": "N123AB",
         "track": [[0, *ll(-50, 30), 600], [10, *ll(0, 30), 620], [20, *ll(50, 30), 600]]},
        {"icao": 0xABCDEF, "track": [[0, *ll(500, 500), 900], [1000, *ll(500, 500), 900]]}]})


@pytest.mark.timeout(60)
def test_vehicle_publishes_adsb_vehicle_and_keeps_the_truth(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=10.0, home=HOME, ideal=True, traffic=_passing_traffic())
    c = client_factory(v.listen_address[1])
    # ArduPilot forwards ADS-B only when asked (SRn_ADSB defaults to 0): at the receiver's rate
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE, 0) == 0
    got: dict[int, object] = {}
    while len(got) < 2:
        m = c.recv("ADSB_VEHICLE", 5.0)
        assert m is not None
        got[m.ICAO_address] = m
    a = got[0xA1B2C3]
    assert a.get_srcSystem() == 1 and a.altitude_type == MAV.ADSB_ALTITUDE_TYPE_GEOMETRIC
    assert a.callsign == "N123AB  " and a.emitter_type == MAV.ADSB_EMITTER_TYPE_LIGHT
    assert a.tslc == 1 and a.squawk == 1200
    assert a.flags == (MAV.ADSB_FLAGS_VALID_COORDS | MAV.ADSB_FLAGS_VALID_ALTITUDE | MAV.ADSB_FLAGS_VALID_HEADING
                       | MAV.ADSB_FLAGS_VALID_VELOCITY | MAV.ADSB_FLAGS_VALID_CALLSIGN | MAV.ADSB_FLAGS_SIMULATED)
    assert a.heading <= 1 or a.heading >= 35999  # due north (cdeg)
    assert 495 <= a.hor_velocity <= 505 and a.ver_velocity in (200, -200)
    n, e, _ = pymap3d.geodetic2ned(a.lat / 1e7, a.lon / 1e7, ALT0, LAT0, LON0, ALT0)
    assert abs(e - 30.0) < 0.05 and -50.5 <= n <= 50.5 and 600_000 <= a.altitude <= 620_000
    b = got[0xABCDEF]
    assert b.callsign == "" or b.callsign.strip() == ""
    assert (b.lat, b.lon, b.altitude, b.hor_velocity, b.ver_velocity) == (
        int(round(ll(500, 500)[0] * 1e7)), int(round(ll(500, 500)[1] * 1e7)), 900_000, 0, 0)
    v.wait_until_blocking(lambda s: s.time_s > 21.0, 30)
    # the vehicle sat at home: the closest approach is A1B2C3's at t = 10 s, 30 m east (hand computation)
    n_c, e_c, _ = pymap3d.geodetic2ned(*ll(0, 30), 620.0, LAT0, LON0, ALT0)
    assert v.min_traffic_distance_m == pytest.approx(math.hypot(n_c, e_c), abs=0.02)


@pytest.mark.timeout(30)
def test_no_traffic_no_adsb_and_infinite_distance(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=10.0)
    c = client_factory(v.listen_address[1])
    assert c.recv("ADSB_VEHICLE", 1.0) is None
    assert v.min_traffic_distance_m == math.inf
    # and ADSB_VEHICLE's interval is refused like any message the vehicle cannot produce
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE, 100_000) != 0


@pytest.mark.timeout(30)
def test_traffic_goes_through_the_stream_schedule(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, traffic=_passing_traffic(), traffic_rate_hz=4.0)
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_GET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE) == 0
    mi = c.recv("MESSAGE_INTERVAL", 2.0, cond=lambda m: m.message_id == MAV.MAVLINK_MSG_ID_ADSB_VEHICLE)
    assert mi is not None and mi.interval_us == -1  # ArduPilot: SRn_ADSB 0, off until asked
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE, 0) == 0  # the default rate
    assert c.command(MAV.MAV_CMD_GET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE) == 0
    mi = c.recv("MESSAGE_INTERVAL", 2.0, cond=lambda m: m.message_id == MAV.MAVLINK_MSG_ID_ADSB_VEHICLE)
    assert mi is not None and mi.interval_us == 250_000
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE, -1) == 0
    c.drain()
    assert c.recv("ADSB_VEHICLE", 1.0) is None  # off
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE) == 0
    assert c.recv("ADSB_VEHICLE", 2.0) is not None  # on request still
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ADSB_VEHICLE, 0) == 0  # default again
    assert c.recv("ADSB_VEHICLE", 2.0) is not None
    v.start_outage(1000.0)  # the link's faults apply to it as to all telemetry
    t0 = v.state.time_s
    v.wait_until_blocking(lambda s: s.time_s > t0 + 1.0, 10)
    c.drain()
    assert c.recv("ADSB_VEHICLE", 0.5) is None and v.counters["dropped_by_outage"] > 0


def test_a_takeoff_clock_starts_at_the_first_lift_off():
    """``"clock": "takeoff"``: no aircraft before any vehicle sharing the set lifts off; afterwards
    the track runs from that moment (ADS-B and the truth alike); a copy in another process
    (pickle) starts its own clock."""
    import pickle

    obj = _obj(track=[[0, LAT0, LON0, 600], [10, LAT0 + 0.001, LON0, 600]])
    boot = TrafficSet.from_obj(obj, "t.json")
    assert len(boot.state_at(5.0)) == 1 and boot.clock.clock == "boot"
    ts = TrafficSet.from_obj({**obj, "clock": "takeoff"}, "t.json")
    truth = TrafficTruth(ts, LAT0, LON0, ALT0)
    assert ts.state_at(5.0) == [] and math.isinf(truth.distances([5.0], [0.0], [0.0])[0])
    ts.clock.took_off(100.0)
    ts.clock.took_off(130.0)  # a second vehicle: the first lift-off counts
    assert ts.state_at(99.0) == [] and ts.state_at(111.0) == []
    s = ts.state_at(105.0)[0]
    assert s.lat_deg == pytest.approx(LAT0 + 0.0005)
    assert truth.distances([105.0], [0.0], [0.0])[0] == pytest.approx(111.2 / 2, rel=0.01)
    assert pickle.loads(pickle.dumps(ts)).state_at(105.0) == []
    with pytest.raises(ValueError, match="t.json: clock: expected boot or takeoff"):
        TrafficSet.from_obj({**obj, "clock": "noon"}, "t.json")
    with pytest.raises(ValueError, match="t.json: clocks: unknown key"):
        TrafficSet.from_obj({**obj, "clocks": "boot"}, "t.json")
