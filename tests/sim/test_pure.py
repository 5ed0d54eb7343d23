"""Pure-core tests (no sockets): dynamics, dialect mode encoding, parameter encoding, fence readers."""

from __future__ import annotations

import json
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import VehicleConfig
from sim.autopilot.dialects import ARDUPILOT, PX4, get_dialect
from sim.physics.point_mass import GoTo, Idle, Land, Limits, PointMass, Velocity, step
from sim.world.fences import FenceError, FenceMonitor, Origin, Zone, load_fence_file
from sim.autopilot.params import ARDUPILOT_DEFAULTS, PX4_DEFAULTS, ParamStore

ORIGIN = Origin(47.3977, 8.5456, 488.0)


def _run(s, cmd, seconds, limits=Limits(), dt=0.02):
    track = [s]
    for _ in range(int(round(seconds / dt))):
        s = step(s, cmd, limits, dt)
        track.append(s)
    return s, track


@settings(max_examples=40, deadline=None)
@given(st.floats(-60, 60), st.floats(-60, 60), st.floats(1, 30))
def test_goto_arrives_without_overshoot_within_limits(n, e, alt):
    start = PointMass(down_m=-5.0, on_ground=False)
    lim = Limits()
    end, track = _run(start, GoTo(n, e, -alt), 60.0, lim)
    assert math.dist((end.north_m, end.east_m, end.down_m), (n, e, -alt)) < 0.05
    d0 = math.hypot(n, e)
    for a, b in zip(track, track[1:]):
        assert math.hypot(b.vn_mps, b.ve_mps) <= lim.max_speed_h_mps + 1e-9
        assert -b.vd_mps <= lim.max_climb_mps + 1e-9 and b.vd_mps <= lim.max_descent_mps + 1e-9
        dv = math.hypot(b.vn_mps - a.vn_mps, b.ve_mps - a.ve_mps) / 0.02
        assert dv <= lim.max_accel_h_mps2 + 1e-6
        if d0 > 0:  # progress along the line never passes the target by more than 0.3 m
            along = (b.north_m * n + b.east_m * e) / d0
            assert along <= d0 + 0.3


def test_velocity_land_idle():
    s, _ = _run(PointMass(down_m=-10, on_ground=False), Velocity(9.0, 0.0, 0.0), 10.0)
    assert s.vn_mps == pytest.approx(5.0)  # clipped to the speed limit
    s, _ = _run(s, Land(s.north_m, s.east_m), 30.0)
    assert s.on_ground and s.down_m == 0.0 and s.vn_mps == 0.0
    s2, _ = _run(PointMass(down_m=-2, on_ground=False), Idle(), 2.0)
    assert s2.on_ground  # motors off in the air: it falls
    g, _ = _run(PointMass(), GoTo(5.0, 0.0, 0.0), 5.0)
    assert g.north_m == 0.0  # on the ground, not asked to climb: no sliding


def test_limits_validated():
    with pytest.raises(ValueError):
        Limits(max_speed_h_mps=0.0)


@pytest.mark.parametrize("name,number", [("STABILIZE", 0), ("AUTO", 3), ("GUIDED", 4), ("LOITER", 5), ("RTL", 6),
                                         ("LAND", 9), ("BRAKE", 17)])
def test_ardupilot_modes(name, number):
    assert ARDUPILOT.custom_mode(name) == number and ARDUPILOT.decode_custom_mode(number) == name
    assert ARDUPILOT.mode_from_do_set_mode(float(number), 0.0) == name


@pytest.mark.parametrize("name,value", [("OFFBOARD", 393216), ("AUTO.LOITER", 50593792), ("AUTO.TAKEOFF", 33816576),
                                        ("AUTO.LAND", 100925440), ("AUTO.RTL", (4 << 16) | (5 << 24)),
                                        ("AUTO.MISSION", (4 << 16) | (4 << 24)), ("POSCTL", 3 << 16)])
def test_px4_modes(name, value):
    assert PX4.custom_mode(name) == value and PX4.decode_custom_mode(value) == name
    assert PX4.mode_from_do_set_mode(float((value >> 16) & 0xFF), float(value >> 24)) == name


def test_dialect_lookup():
    assert get_dialect("px4") is PX4
    with pytest.raises(ValueError):
        get_dialect("inav")


def test_param_encoding():
    px4 = ParamStore(PX4_DEFAULTS, bytewise=True)
    p = px4.by_name("NAV_DLL_ACT")
    px4.set("NAV_DLL_ACT", 2)
    assert struct.unpack("<i", struct.pack("<f", px4.encode_value(p)))[0] == 2
    wire = struct.unpack("<f", struct.pack("<i", 1234))[0]
    assert px4.decode_set(p, wire, 6) == 1234.0
    ap = ParamStore(ARDUPILOT_DEFAULTS, bytewise=False, overrides={"fence_enable": 1, "MY_NEW": 2.5})
    assert ap.get("FENCE_ENABLE") == 1.0 and ap.encode_value(ap.by_name("RTL_ALT")) == 1500.0
    assert ap.get("MY_NEW") == 2.5 and ap.index_of("MY_NEW") == len(ap) - 1


@pytest.mark.parametrize("kwargs", [dict(dialect="x"), dict(sysid=0), dict(speedup=0), dict(loss=1.5),
                                    dict(home=(95, 0, 0, 0)), dict(signing_key=b"short"),
                                    dict(require_signing=True), dict(outage=(1, 0)), dict(out=("h", 0)),
                                    dict(params={"A": float("nan")})])
def test_config_validation(kwargs):
    with pytest.raises(ValueError):
        VehicleConfig(**kwargs)


def test_config_out_forms():
    assert VehicleConfig(out=("127.0.0.1", 14550)).out_targets == (("127.0.0.1", 14550),)
    two = VehicleConfig(out=(("127.0.0.1", 1), ("127.0.0.1", 2)))
    assert two.out_targets == (("127.0.0.1", 1), ("127.0.0.1", 2))
    assert VehicleConfig().out_targets == ()


# ---- fence readers -----------------------------------------------------------------------

def _ll(n, e):
    lat, lon = ORIGIN.to_latlon(n, e)
    return lat, lon


def test_geojson_reader(tmp_path):
    ring = [list(reversed(_ll(n, e))) for n, e in ((10, -5), (10, 5), (20, 5), (20, -5), (10, -5))]
    area = [list(reversed(_ll(n, e))) for n, e in ((-100, -100), (-100, 100), (100, 100), (100, -100))]
    lat, lon = _ll(0, 40)
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"role": "inclusion"}, "geometry": {"type": "Polygon", "coordinates": [area]}},
        {"type": "Feature", "properties": {"role": "exclusion", "radius_m": 5},
         "geometry": {"type": "Point", "coordinates": [lon, lat]}},
        {"type": "Feature", "properties": {"role": "start"}, "geometry": {"type": "Point", "coordinates": [lon, lat]}},
    ]}
    p = tmp_path / "f.geojson"
    p.write_text(json.dumps(fc))
    zones = load_fence_file(p, ORIGIN)
    assert [z.inclusion for z in zones] == [False, True, False]
    assert zones[0].contains(15, 0) and not zones[0].contains(5, 0)
    assert zones[2].contains(0, 37) and not zones[2].contains(0, 30)


def test_plan_wpl_scenario_and_legacy_readers(tmp_path):
    plan = {"fileType": "Plan", "version": 1, "geoFence": {"version": 2,
            "polygons": [{"version": 1, "inclusion": False, "polygon": [list(_ll(n, e)) for n, e in
                                                                         ((10, -5), (10, 5), (20, 5), (20, -5))]}],
            "circles": [{"version": 1, "inclusion": True, "circle": {"center": list(_ll(0, 0)), "radius": 300.0}}]}}
    (tmp_path / "a.plan").write_text(json.dumps(plan))
    zones = load_fence_file(tmp_path / "a.plan", ORIGIN)
    assert [z.inclusion for z in zones] == [False, True] and zones[0].contains(15, 0)

    rows = ["QGC WPL 110"]
    for i, (n, e) in enumerate(((10, -5), (10, 5), (20, 5), (20, -5))):
        lat, lon = _ll(n, e)
        rows.append(f"{i}\t0\t0\t5002\t4\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    lat, lon = _ll(-20, 0)
    rows.append(f"4\t0\t0\t5004\t3\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    (tmp_path / "f.waypoints").write_text("\n".join(rows) + "\n")
    zones = load_fence_file(tmp_path / "f.waypoints", ORIGIN)
    assert len(zones) == 2 and zones[0].contains(15, 0) and zones[1].contains(-20, 1)

    scen = {"frame": "local_ned", "bounds": [-50, -50, 50, 50], "start": [0, 0], "goal": [40, 0],
            "obstacles": [[10, -5, 20, 5]]}
    (tmp_path / "s.json").write_text(json.dumps(scen))
    zones = load_fence_file(tmp_path / "s.json", ORIGIN)
    assert zones[0].contains(15, 0) and zones[1].inclusion and not zones[1].contains(60, 0)
    # with an origin 100 m north of home, the same rectangle moves 100 m north
    lat, lon = _ll(100, 0)
    scen["origin"] = [lat, lon, 488.0]
    (tmp_path / "s2.json").write_text(json.dumps(scen))
    zones = load_fence_file(tmp_path / "s2.json", ORIGIN)
    assert zones[0].contains(115, 0) and not zones[0].contains(15, 0)

    legacy = "\n".join(f"{la} {lo}" for la, lo in (_ll(0, 0), _ll(-50, -50), _ll(-50, 50), _ll(50, 50), _ll(50, -50),
                                                    _ll(-50, -50)))
    (tmp_path / "legacy.txt").write_text(legacy)
    zones = load_fence_file(tmp_path / "legacy.txt", ORIGIN)
    assert len(zones) == 1 and zones[0].inclusion and zones[0].contains(0, 0)


@pytest.mark.parametrize("content", ["{not json", '{"type": "FeatureCollection", "features": [{"geometry": '
                                     '{"type": "Polygon", "coordinates": [[[0,0],[1,1],[1,0],[0,1]]]}}]}',
                                     '{"frame": "local_ned", "obstacles": [[0, 0, 0, 5]]}', "[1, 2]",
                                     "QGC WPL 110\n0\t0\t0\t5002\t4\n"])
def test_bad_fence_files_rejected_with_a_message(tmp_path, content):
    p = tmp_path / "bad.json"
    p.write_text(content)
    with pytest.raises(FenceError, match="bad.json"):
        load_fence_file(p, ORIGIN)


def test_monitor_edge_triggered():
    m = FenceMonitor([Zone(False, polygon_ne=((0, 0), (10, 0), (10, 10), (0, 10))),
                      Zone(True, centre_ne=(0, 0), radius_m=50)])
    seq = [(-5, 5), (5, 5), (6, 5), (15, 5), (5, 5), (60, 0), (70, 0), (-1, -1)]
    counts = [len(m.update(i, n, e)) for i, (n, e) in enumerate(seq)]
    assert counts == [0, 1, 0, 0, 1, 1, 0, 0] and m.breach_count == 3 and not m.breached
