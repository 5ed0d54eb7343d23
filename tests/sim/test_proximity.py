"""The mock vehicle's unmapped obstacles, its 360° proximity sensor and the collision truth.

Sensor geometry against shapely (both messages, yaw 0 and yaw != 0), the ray caster against
shapely as an oracle (hypothesis), seeded noise / dropouts, nothing in range = max + 1, the
outage window, collisions counted edge-triggered in the truth log, the yaw the vehicle flies
with, and the command-line options.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as MAV
from shapely import affinity
from shapely.geometry import LineString, Polygon, box

from sim import cli
from sim.world.collisions import CollisionMonitor
from sim.world.fences import FenceError, Origin
from sim.log import read_log
from sim.world.obstacles import Obstacle, ObstacleField, load_obstacle_file, obstacles_from_shapes
from sim.world.proximity import SUBRAYS, ProximitySensor

HOME = (47.3977, 8.5456, 488.0)


def _field(*shapes) -> ObstacleField:
    return ObstacleField(obstacles_from_shapes(shapes))


def _oracle_cm(field: ObstacleField, sensor: ProximitySensor, n: float, e: float, yaw: float) -> list[int]:
    """Per element: shapely's distance to the nearest hit over the element's beams, in cm (max+1 none)."""
    union = shapely.union_all([o.polygon for o in field.obstacles])
    out = []
    for i in range(sensor.sectors):
        best = math.inf
        for j in range(SUBRAYS):
            ang = yaw + math.radians(i * sensor.increment_deg + (j - (SUBRAYS - 1) / 2) * sensor.increment_deg / SUBRAYS)
            ray = LineString([(n, e), (n + sensor.range_m * math.cos(ang), e + sensor.range_m * math.sin(ang))])
            hit = ray.intersection(union)
            if not hit.is_empty:
                best = min(best, shapely.Point(n, e).distance(hit))
        out.append(sensor.max_cm + 1 if not math.isfinite(best) else max(20, min(sensor.max_cm, round(best * 100))))
    return out


# --- geometry ------------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, -135.0])
def test_a_box_at_a_known_bearing_lands_in_the_right_sectors(yaw_deg):
    field = _field((5.0, -1.0, 7.0, 1.0))  # 5 m north of home, 2 m wide
    sensor = ProximitySensor(field, range_m=12.0, sectors=72, noise_m=0.0)
    yaw = math.radians(yaw_deg)
    scan = sensor.scan(1.0, 0.0, 0.0, yaw)
    assert scan is not None and not scan.dropped
    assert list(scan.distances_cm) == _oracle_cm(field, sensor, 0.0, 0.0, yaw)
    # the box's centre is at bearing 0 (north): body angle -yaw, clockwise from the nose (FRD)
    centre = round((-yaw_deg % 360.0) / 5.0) % 72
    assert scan.distances_cm[centre] == 500
    seen = {i for i, d in enumerate(scan.distances_cm) if d <= sensor.max_cm}
    assert seen == {(centre + k) % 72 for k in (-2, -1, 0, 1, 2)}  # atan(1/5) = 11.3°: beams of 5 sectors hit
    # DISTANCE_SENSOR: the minimum of the 45° body sector that holds the box's centre
    mins = sensor.sector_minima_cm(scan)
    k = int(((-yaw_deg % 360.0) + 22.5) % 360.0 // 45.0)
    assert mins[k] == 500
    assert all(m == 1201 for i, m in enumerate(mins) if i != k and not (seen & _ds_elements(i)))


def _ds_elements(k: int) -> set[int]:
    return {i for i in range(72) if int(((i * 5.0) + 22.5) % 360.0 // 45.0) == k}


def test_messages_of_a_scan_follow_the_mavlink_fields():
    field = _field((5.0, -1.0, 7.0, 1.0))
    sensor = ProximitySensor(field, range_m=12.0, sectors=36, noise_m=0.0)
    yaw = math.radians(90.0)  # facing east: the box is on the left (body 270°)
    scan = sensor.scan(2.5, 0.0, 0.0, yaw)
    mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    od = sensor.obstacle_distance(mav, scan)
    assert od.frame == MAV.MAV_FRAME_BODY_FRD and od.angle_offset == 0.0
    assert od.increment_f == 10.0 and od.increment == 10
    assert od.min_distance == 20 and od.max_distance == 1200 and od.time_usec == 2_500_000
    assert od.distances[27] == 500                         # body 270°
    assert list(od.distances[36:]) == [65535] * 36        # beyond the sectors: unknown
    # DISTANCE_SENSOR as ArduPilot's send_proximity: a sector that never saw anything is not sent
    ds = sensor.distance_sensors(mav, scan)
    assert [m.orientation for m in ds] == [MAV.MAV_SENSOR_ROTATION_YAW_270]
    m = ds[0]
    assert m.id == 10 + 6 and m.current_distance == 500 and m.type == MAV.MAV_DISTANCE_SENSOR_LASER
    assert m.time_boot_ms == 2500 and m.min_distance == 20 and m.max_distance == 1200
    assert m.horizontal_fov == 0.0 and m.vertical_fov == 0.0 and m.covariance == 0
    # turned away: the sector that saw the box is sent at max_distance (lost), the new one is sent
    later = sensor.distance_sensors(mav, sensor.scan(2.6, 0.0, 0.0, 0.0))
    assert {(x.orientation, x.id, x.current_distance) for x in later} == {(6, 16, 1200), (0, 10, 500)}
    for x in [od, *ds]:  # round trip through the codec
        assert mav.decode(bytearray(x.pack(mav))).get_type() == x.get_type()


def test_nothing_in_range_is_max_plus_one():
    sensor = ProximitySensor(_field((50.0, 50.0, 60.0, 60.0)), range_m=12.0)
    scan = sensor.scan(0.1, 0.0, 0.0, 0.3)
    assert set(scan.distances_cm) == {1201}
    assert sensor.sector_minima_cm(scan) == [1201] * 8
    assert set(ProximitySensor(ObstacleField(), range_m=3.0).scan(0.0, 0, 0, 0).distances_cm) == {301}


rect = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.2, 15), st.floats(0.2, 15))


@settings(max_examples=60, deadline=None)
@given(st.lists(rect, min_size=1, max_size=6), st.floats(-40, 40), st.floats(-40, 40),
       st.lists(st.floats(-math.pi, math.pi), min_size=1, max_size=40), st.floats(1.0, 60.0),
       st.floats(0, 2 * math.pi))
def test_ray_caster_matches_shapely(rects, n, e, bearings, range_m, rot):
    polys = []
    for x, y, w, h in rects:  # rotated rectangles: general edge directions
        p = affinity.rotate(box(x, y, x + w, y + h), rot, origin="centroid", use_radians=True)
        polys.append(p)
    field = ObstacleField([Obstacle(f"o{i}", p) for i, p in enumerate(polys)])
    union = shapely.union_all(polys)
    assume(not union.intersects(shapely.Point(n, e)))  # the sensor outside every obstacle
    got = field.cast(n, e, np.array(bearings), range_m)
    for b, d in zip(bearings, got):
        ray = LineString([(n, e), (n + range_m * math.cos(b), e + range_m * math.sin(b))])
        hit = ray.intersection(union)
        want = math.inf if hit.is_empty else shapely.Point(n, e).distance(hit)
        # a ray grazing an edge within floating-point noise (hypothesis finds edges 1e-176 m away)
        # may be a hit for one and a miss for the other: then the caster's hit must lie on an obstacle
        on_obstacle = math.isfinite(d) and shapely.Point(n + d * math.cos(b), e + d * math.sin(b)).distance(union) < 1e-6
        # ... and a shapely hit that only touches (the ray never enters the obstacle shrunk by 1e-7 m;
        # hypothesis found a sensor 7.7e-226 m below a box's edge, the ray along it) may be a miss
        grazing = not hit.is_empty and ray.intersection(union.buffer(-1e-7)).is_empty
        if math.isinf(want):
            assert math.isinf(d) or d >= range_m - 1e-6 or on_obstacle
        else:
            assert d == pytest.approx(want, abs=1e-6) or (d <= want and on_obstacle) or grazing


def test_ray_caster_with_polygons_and_holes_matches_shapely():
    ring = Polygon([(-10, -10), (10, -10), (10, 10), (-10, 10)], [[(-6, -6), (6, -6), (6, 6), (-6, 6)]])
    tri = Polygon([(2, 2), (4, 2), (3, 4)])
    field = ObstacleField([Obstacle("ring", ring), Obstacle("tri", tri)])
    bearings = np.linspace(-math.pi, math.pi, 361)
    got = field.cast(0.0, 0.0, bearings, 20.0)
    union = shapely.union_all([ring, tri])
    for b, d in zip(bearings, got):
        hit = LineString([(0, 0), (20 * math.cos(b), 20 * math.sin(b))]).intersection(union)
        assert d == pytest.approx(shapely.Point(0, 0).distance(hit), abs=1e-6)
    assert field.containing(8.0, 0.0) == [0] and field.containing(0.0, 0.0) == [] and field.containing(3, 2.5) == [1]


# --- noise, dropouts, outage ---------------------------------------------------------------------
def _scans(seed: int, dropout: float = 0.0, n: int = 100, yaw_step: float = 0.01):
    s = ProximitySensor(_field((3.0, -4.0, 4.0, 4.0)), noise_m=0.05, dropout=dropout, seed=seed)
    return [s.scan(0.1 * k, 0.0, 0.0, yaw_step * k) for k in range(n)]


def test_noise_and_dropouts_are_seeded():
    a, b, c = _scans(7, dropout=0.3), _scans(7, dropout=0.3), _scans(8, dropout=0.3)
    assert a == b and a != c
    dropped = sum(s.dropped for s in a)
    assert 15 <= dropped <= 45
    # noise: 1-sigma 5 cm around the exact range (3 m dead ahead)
    assert ProximitySensor(_field((3.0, -4.0, 4.0, 4.0)), noise_m=0.0).scan(0.0, 0, 0, 0).distances_cm[0] == 300
    res = np.array([s.distances_cm[0] for s in _scans(3, n=200, yaw_step=0.0)]) - 300
    assert 2.0 < res.std() < 8.0 and abs(res.mean()) < 2.0
    # the same time and pose give the same scan, whatever was scanned before
    s1 = ProximitySensor(_field((3.0, -4.0, 4.0, 4.0)), noise_m=0.05, seed=1)
    s2 = ProximitySensor(_field((3.0, -4.0, 4.0, 4.0)), noise_m=0.05, seed=1)
    s1.scan(0.2, 1.0, 1.0, 0.0)
    assert s1.scan(0.5, 0.0, 0.0, 0.0) == s2.scan(0.5, 0.0, 0.0, 0.0)


def test_outage_window_has_no_scans():
    s = ProximitySensor(ObstacleField(), outage=(2.0, 1.5))
    assert s.scan(1.99, 0, 0, 0) is not None and s.scan(2.0, 0, 0, 0) is None
    assert s.scan(3.49, 0, 0, 0) is None and s.scan(3.5, 0, 0, 0) is not None


def _sensor_times(client, seconds_wall: float) -> list[float]:
    import time
    out, t0 = [], time.monotonic()
    while time.monotonic() - t0 < seconds_wall:
        m = client.recv(["OBSTACLE_DISTANCE", "DISTANCE_SENSOR"], timeout_s=0.3)
        if m is not None:
            out.append(m.time_usec / 1e6 if m.get_type() == "OBSTACLE_DISTANCE" else m.time_boot_ms / 1e3)
    return out


@pytest.mark.timeout(60)
def test_vehicle_publishes_scans_with_its_heading_and_honours_the_outage(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=4.0, ideal=True, home=(*HOME, 30.0), unmapped=((5.0, -1.0, 7.0, 1.0),),
                         sensor_noise_m=0.0, sensor_outage=(2.0, 2.0))
    c = client_factory(v.listen_address[1])
    od = c.recv("OBSTACLE_DISTANCE", cond=lambda m: m.time_usec > 0)
    att = c.recv("ATTITUDE")
    assert math.degrees(att.yaw) == pytest.approx(30.0, abs=1e-3)  # PX4 keeps the home heading
    assert od.frame == MAV.MAV_FRAME_BODY_FRD and od.distances[66] == 500  # north = body 330°
    ds = c.recv("DISTANCE_SENSOR", cond=lambda m: m.orientation == MAV.MAV_SENSOR_ROTATION_YAW_315)
    assert ds.current_distance == 500
    times = _sensor_times(c, 1.6)  # ~6.4 s simulated
    assert times and not [t for t in times if 2.0 <= t < 4.0]
    assert max(times) >= 4.0
    # SET_MESSAGE_INTERVAL works for both ids
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, -1) == 0
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_DISTANCE_SENSOR, 500_000) == 0
    c.drain()
    assert c.recv("OBSTACLE_DISTANCE", timeout_s=0.5) is None
    assert c.recv("DISTANCE_SENSOR") is not None


@pytest.mark.timeout(60)
def test_ardupilot_sends_sectors_only_and_refuses_obstacle_distance(threaded_vehicle, client_factory):
    """ArduPilot forwards its proximity sectors as DISTANCE_SENSOR; it has no OBSTACLE_DISTANCE
    stream (DENIED, with its text); SYS_STATUS shows the proximity sensor healthy, then failed in
    an outage."""
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, ideal=True, unmapped=((5.0, -1.0, 7.0, 1.0),),
                         sensor_noise_m=0.0, sensor_outage=(8.0, 4.0))
    c = client_factory(v.listen_address[1])
    ds = c.recv("DISTANCE_SENSOR", cond=lambda m: m.time_boot_ms > 0)
    assert ds.time_boot_ms < 8000, "the sensor's outage began before the test could look"
    assert ds.orientation == 0 and ds.id == 10 and ds.current_distance == 500
    assert c.recv("OBSTACLE_DISTANCE", timeout_s=0.5) is None
    bit = MAV.MAV_SYS_STATUS_SENSOR_PROXIMITY
    st = c.recv("SYS_STATUS")
    assert st.onboard_control_sensors_present & st.onboard_control_sensors_enabled & bit
    assert st.onboard_control_sensors_health & bit
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, 100_000) == \
        MAV.MAV_RESULT_DENIED
    text = c.recv("STATUSTEXT", cond=lambda m: "ap_message" in m.text)
    assert text.text == "No ap_message for mavlink id (330)"
    st = c.recv("SYS_STATUS", cond=lambda m: not m.onboard_control_sensors_health & bit, timeout_s=10.0)
    assert st is not None and st.onboard_control_sensors_present & bit


@pytest.mark.timeout(60)
def test_no_sensors_publishes_nothing_and_denies_the_rate(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, sensors=False, unmapped=((5.0, -1.0, 7.0, 1.0),))
    c = client_factory(v.listen_address[1])
    assert c.recv(["OBSTACLE_DISTANCE", "DISTANCE_SENSOR"], timeout_s=1.0) is None
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, 100_000) == \
        MAV.MAV_RESULT_DENIED


# --- collisions and yaw --------------------------------------------------------------------------
def test_collision_monitor_is_edge_triggered():
    mon = CollisionMonitor(_field((0.0, 0.0, 2.0, 2.0), ((5.0, 5.0), (7.0, 5.0), (6.0, 7.0))))
    assert mon.update(0.0, -1.0, -1.0) == [] and not mon.in_collision
    hits = mon.update(0.1, 1.0, 1.0)
    assert [h.obstacle for h in hits] == ["unmapped 0"] and mon.in_collision
    assert mon.update(0.2, 1.5, 1.0) == [] and mon.collision_count == 1
    mon.update(0.3, 3.0, 3.0)
    mon.update(0.4, 1.0, 1.0)
    mon.update(0.5, 6.0, 5.5)
    assert mon.collision_count == 3 and mon.last_collision_time_s == 0.5


def _guided_airborne(v, c, alt=4.0):
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0
    v.wait_until_blocking(lambda s: s.rel_alt_m > alt - 0.3, 30)


@pytest.mark.timeout(90)
@pytest.mark.parametrize("through", [True, False])
def test_flying_into_an_unmapped_obstacle_is_a_collision(threaded_vehicle, client_factory, tmp_path, through):
    log = tmp_path / "truth.jsonl"
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, log_path=str(log), ideal=True, sensor_noise_m=0.0,
                         unmapped=((-10.0, 8.0, 20.0, 9.0),))
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        _guided_airborne(v, c)
        east = 14.0 if through else 6.0
        c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 0.0, east, -4.0,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
        s = v.wait_until_blocking(lambda s: abs(s.east_m - east) < 0.3 and abs(s.ve) < 0.1, 30)
        # ArduCopter's default WP_YAW_BEHAVIOR: the nose turned towards the direction of travel (east)
        assert s.yaw_deg == pytest.approx(90.0, abs=3.0)
        att = c.recv("ATTITUDE", cond=lambda m: m.time_boot_ms > s.time_s * 1000)
        assert math.degrees(att.yaw) == pytest.approx(s.yaw_deg, abs=3.0)
        # the wall 2 m ahead (forward sector), or 5 m behind after flying through it
        k, cm = (4, 100 * (s.east_m - 9.0)) if through else (0, 100 * (8.0 - s.east_m))
        ds = c.recv("DISTANCE_SENSOR", cond=lambda m: m.orientation == k and m.time_boot_ms > s.time_s * 1000)
        assert ds.current_distance == pytest.approx(cm, abs=5)
    assert v.collision_count == (1 if through else 0) == v.state.collision_count
    # the truth log is line-buffered: the collision event is already there
    events = [r for r in read_log(log) if r.get("event") == "collision"]
    assert len(events) == (1 if through else 0)
    if through:
        assert events[0]["obstacle"] == "unmapped 0" and 8.0 <= events[0]["east_m"] <= 8.2
    start = read_log(log)[0]
    assert start["event"] == "start" and len(start["unmapped"]) == 1


@pytest.mark.timeout(60)
def test_wp_yaw_behavior_zero_keeps_the_heading(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, params={"WP_YAW_BEHAVIOR": 0})
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        _guided_airborne(v, c)
        c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 0.0, 8.0, -4.0,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
        s = v.wait_until_blocking(lambda s: s.east_m > 7.0, 30)
    assert s.yaw_deg == pytest.approx(0.0, abs=1e-6)


# --- files and the command line --------------------------------------------------------------------
def test_obstacle_files_geojson_and_scenario(tmp_path):
    origin = Origin(*HOME)
    ring = [origin.to_latlon(n, e) for n, e in ((5, -1), (7, -1), (7, 1), (5, 1), (5, -1))]
    gj = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "wall"},
         "geometry": {"type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in ring]]}},
        {"type": "Feature", "properties": {"role": "start"}, "geometry": {"type": "Point", "coordinates": [8.5, 47.3]}}]}
    p = tmp_path / "obs.geojson"
    p.write_text(json.dumps(gj))
    obs = load_obstacle_file(p, origin)
    assert [o.name for o in obs] == ["wall"]
    assert obs[0].polygon.symmetric_difference(box(5, -1, 7, 1)).area < 1e-6
    sc = {"origin": list(origin.to_latlon(10.0, 0.0)) + [488.0],
          "unmapped": [[0, 0, 2, 1], {"polygon": [[0, 3], [1, 3], [0, 4]]}, [[4, 4], [5, 4], [5, 5]]]}
    q = tmp_path / "scenario.json"
    q.write_text(json.dumps(sc))
    obs = load_obstacle_file(q, origin)
    assert len(obs) == 3 and obs[0].polygon.bounds == pytest.approx((10, 0, 12, 1), abs=1e-3)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"unmapped": [[0, 0, 0, 1]]}))
    with pytest.raises(FenceError, match=r"unmapped\[0\]"):
        load_obstacle_file(bad, origin)


def test_cli_sensor_options_parse():
    ns = cli.build_parser().parse_args(["--sensor-range", "8", "--sensor-sectors", "36", "--sensor-noise", "0",
                                        "--sensor-dropout", "0.1", "--sensor-outage", "5:2", "--sensor-rate", "5"])
    cfg = cli.config_from_args(ns)
    assert (cfg.sensor_range_m, cfg.sensor_sectors, cfg.sensor_noise_m, cfg.sensor_dropout) == (8.0, 36, 0.0, 0.1)
    assert cfg.sensor_outage == (5.0, 2.0) and cfg.sensor_rate_hz == 5.0 and cfg.sensors
    assert not cli.config_from_args(cli.build_parser().parse_args(["--no-sensors"])).sensors


@pytest.mark.parametrize("argv, word", [
    (["--sensor-range", "-1"], "--sensor-range"), (["--sensor-range", "nan"], "--sensor-range"),
    (["--sensor-sectors", "100"], "--sensor-sectors"), (["--sensor-noise", "x"], "--sensor-noise"),
    (["--sensor-dropout", "1.5"], "--sensor-dropout"), (["--sensor-outage", "3"], "--sensor-outage"),
    (["--sensor-outage", "1:0"], "--sensor-outage"), (["--obstacles", "/nonexistent/obs.json"], "--obstacles"),
])
def test_cli_bad_sensor_values_exit_2_with_one_line(argv, word, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]


@pytest.mark.parametrize("content", ['{"unmapped": [[1, 2, 3]]}', "not json", '{"type": "FeatureCollection", '
                                     '"features": [{"geometry": {"type": "Polygon", "coordinates": [[[0, 0]]]}}]}',
                                     '[1, 2]', '{"frame": "local_ned"}'])
def test_cli_bad_obstacle_files_exit_2_with_one_line(tmp_path, content, capsys):
    p = tmp_path / "obs.json"
    p.write_text(content)
    assert cli.main(["--obstacles", str(p), "--out", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--obstacles" in err[0]


def test_vehicle_config_validates_and_normalises_the_sensing_fields():
    from sim.config import VehicleConfig
    cfg = VehicleConfig(unmapped=([0, 1, 2, 3], [[0, 0], [1, 0], [0, 1]], {"polygon": [[5, 5], [6, 5], [5, 6]]}))
    assert cfg.unmapped == ((0.0, 1.0, 2.0, 3.0), ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)),
                            ((5.0, 5.0), (6.0, 5.0), (5.0, 6.0)))
    hash(cfg)
    for bad in (dict(unmapped=((0, 1),)), dict(unmapped=(((0, 0), (1, 1), (0, 1), (1, 0)),)),
                dict(sensor_sectors=3), dict(sensor_range_m=0.0), dict(sensor_range_m=float("nan")),
                dict(sensor_outage=(1.0, 0.0)), dict(sensor_dropout=1.5), dict(sensor_rate_hz=0.0),
                dict(sensor_noise_m=-0.1), dict(sensors=1)):
        with pytest.raises(ValueError):
            VehicleConfig(**bad)
