"""pymavlink (mavutil) as the client, ArduPilot dialect: flight, missions and fences with loss."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

MAV = mavutil.mavlink
NAN = float("nan")
HOME = (47.3977, 8.5456, 488.0, 0.0)


@pytest.mark.timeout(90)
def test_guided_flight_takeoff_goto_land(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0)
    c = client_factory(v.listen_address[1])
    hb = c.wait_heartbeat()
    assert hb is not None and hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == MAV.MAV_TYPE_QUADROTOR
    assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    assert c.command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == MAV.MAV_RESULT_ACCEPTED
    assert c.wait_heartbeat(cond=lambda h: h.custom_mode == 4) is not None
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert c.wait_heartbeat(cond=lambda h: h.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == MAV.MAV_RESULT_ACCEPTED
    v.wait_until_blocking(lambda s: s.rel_alt_m > 9.5, 30)

    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 20, 0, -10,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    s = v.wait_until_blocking(lambda s: math.hypot(s.north_m - 20, s.east_m) < 1.0 and abs(s.vn) < 0.2, 40)
    assert abs(s.rel_alt_m - 10) < 0.5
    # what the client sees agrees with the truth
    c.drain()
    lp = c.recv("LOCAL_POSITION_NED", cond=lambda m: m.x > 18)
    gp = c.recv("GLOBAL_POSITION_INT", cond=lambda m: m.relative_alt > 9000)
    assert lp is not None and gp is not None
    assert abs(lp.x - 20) < 1.0 and abs(lp.z + 10) < 0.5
    assert abs(gp.lat / 1e7 - v.state.lat_deg) < 2e-5 and abs(gp.relative_alt / 1000 - 10) < 0.5
    assert c.recv("POSITION_TARGET_LOCAL_NED", timeout_s=1.0) is None  # ArduCopter: only when asked for
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 1e5) == 0
    pt = c.recv("POSITION_TARGET_LOCAL_NED")
    assert pt is not None and abs(pt.x - 20) < 1e-3 and pt.type_mask == 3576
    assert 20.0 < max(t[1] for t in v.track) < 20.8  # ArduCopter SITL overshot a 20 m step by 0.58 m

    assert c.command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, NAN) == MAV.MAV_RESULT_ACCEPTED
    v.wait_until_blocking(lambda s: s.landed and not s.armed, 40)
    assert c.wait_heartbeat(cond=lambda h: not h.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED and h.custom_mode == 9)
    ess = c.recv("EXTENDED_SYS_STATE")
    assert ess is not None and ess.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND


@pytest.mark.timeout(60)
def test_arming_checks_and_command_acks(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, reject_arm=True)
    c = client_factory(v.listen_address[1])
    assert c.wait_heartbeat() is not None
    # takeoff outside GUIDED / disarmed fails; arming refused by the injected fault; force works
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == MAV.MAV_RESULT_FAILED
    c.m.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    seen = {}
    while len(seen) < 2:
        m = c.recv(["STATUSTEXT", "COMMAND_ACK"], 3.0)
        assert m is not None
        seen[m.get_type()] = m
    assert "denied" in seen["STATUSTEXT"].text.lower() and seen["COMMAND_ACK"].result == MAV.MAV_RESULT_FAILED
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == MAV.MAV_RESULT_ACCEPTED
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0) == MAV.MAV_RESULT_ACCEPTED
    v.set_faults(loss=0.0)
    v.set_faults()
    # RTL mode does not allow arming
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 6) == MAV.MAV_RESULT_ACCEPTED
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_FAILED
    # unknown command -> UNSUPPORTED; duplicates are all answered
    assert c.command(31337) == MAV.MAV_RESULT_UNSUPPORTED
    for _ in range(3):
        c.m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0)
    acks = [c.recv("COMMAND_ACK", cond=lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE) for _ in range(3)]
    assert all(a is not None and a.result == 0 and a.target_system == 255 and a.target_component == 190 for a in acks)
    # COMMAND_INT goes through the same handler
    c.m.mav.command_int_send(1, 1, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_CMD_DO_SET_MODE, 0, 0,
                             1, 4, 0, 0, 0, 0, 0)
    ack = c.recv("COMMAND_ACK", cond=lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == 0
    assert c.wait_heartbeat(cond=lambda h: h.custom_mode == 4) is not None
    # REQUEST_MESSAGE AUTOPILOT_VERSION -> ACK then the message with honest capability bits
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    av = c.recv("AUTOPILOT_VERSION")
    assert av is not None and av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert not av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_FTP
    # SET_MESSAGE_INTERVAL: disable then re-enable a stream
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_VFR_HUD, -1) == 0
    c.drain()
    assert c.recv("VFR_HUD", timeout_s=1.0) is None
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_VFR_HUD, 100000) == 0
    assert c.recv("VFR_HUD", timeout_s=1.0) is not None
    # REQUEST_DATA_STREAM (Mission Planner style): stop POSITION, then restart it at 2 Hz
    c.m.mav.request_data_stream_send(1, 1, MAV.MAV_DATA_STREAM_POSITION, 0, 0)
    time.sleep(0.3)
    c.drain()
    assert c.recv("GLOBAL_POSITION_INT", timeout_s=1.0) is None
    c.m.mav.request_data_stream_send(1, 1, MAV.MAV_DATA_STREAM_POSITION, 2, 1)
    assert c.recv("GLOBAL_POSITION_INT", timeout_s=1.0) is not None
    # PING and TIMESYNC
    c.m.mav.ping_send(123456, 7, 0, 0)
    ping = c.recv("PING", cond=lambda p: p.seq == 7)
    assert ping is not None and ping.target_system == 255
    c.m.mav.timesync_send(0, 42)
    ts = c.recv("TIMESYNC", cond=lambda t: t.ts1 == 42)
    assert ts is not None and ts.tc1 > 0


@pytest.mark.timeout(60)
def test_params_ardupilot_cast(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=2.0, params={"FENCE_ACTION": 2})
    c = client_factory(v.listen_address[1])
    c.m.mav.param_request_list_send(1, 1)
    got = {}
    while True:
        pv = c.recv("PARAM_VALUE", timeout_s=2.0)
        if pv is None:
            break
        got[pv.param_id] = pv
    for name in ("SYSID_THISMAV", "WPNAV_SPEED", "FENCE_ENABLE", "FENCE_ACTION", "FENCE_MARGIN", "GUID_TIMEOUT",
                 "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "SYSID_MYGCS", "RTL_ALT"):
        assert name in got, name
    assert len(got) == got["WPNAV_SPEED"].param_count
    assert sorted(p.param_index for p in got.values()) == list(range(len(got)))
    assert got["FENCE_ACTION"].param_value == 2.0
    c.m.mav.param_set_send(1, 1, b"WPNAV_SPEED", 300.0, MAV.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "WPNAV_SPEED")
    assert pv is not None and pv.param_value == 300.0
    c.m.mav.param_set_send(1, 1, b"FENCE_ENABLE", 1.0, MAV.MAV_PARAM_TYPE_INT8)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "FENCE_ENABLE")
    assert pv is not None and pv.param_value == 1.0 and pv.param_type == MAV.MAV_PARAM_TYPE_INT8
    c.m.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "RTL_ALT")
    assert pv is not None and pv.param_value == 1500.0


def _fence_items():
    """A 4-vertex exclusion polygon and an inclusion circle (lat/lon degE7)."""
    lat0, lon0 = HOME[0], HOME[1]
    d = 0.0002
    poly = [(lat0 + d, lon0 - d), (lat0 + d, lon0 + d), (lat0 + 2 * d, lon0 + d), (lat0 + 2 * d, lon0 - d)]
    items = [dict(command=5002, param1=4, x=int(la * 1e7), y=int(lo * 1e7)) for la, lo in poly]
    items.append(dict(command=5003, param1=300.0, x=int(lat0 * 1e7), y=int(lon0 * 1e7)))
    return items


def _mission_items():
    lat0, lon0 = HOME[0], HOME[1]
    return [
        dict(command=16, frame=0, x=int(lat0 * 1e7), y=int(lon0 * 1e7), z=HOME[2]),          # home
        dict(command=22, frame=3, x=0, y=0, z=10.0),
        dict(command=16, frame=3, x=int((lat0 + 0.0001) * 1e7), y=int(lon0 * 1e7), z=10.0),
        dict(command=16, frame=3, x=int((lat0 + 0.0001) * 1e7), y=int((lon0 + 0.0001) * 1e7), z=12.0),
        dict(command=20, frame=3, x=0, y=0, z=0.0),
    ]


@pytest.mark.timeout(90)
@pytest.mark.parametrize("loss", [0.0, 0.2])
def test_mission_and_fence_round_trip_with_loss(threaded_vehicle, client_factory, loss):
    v = threaded_vehicle(dialect="ardupilot", speedup=1.0, loss=loss, seed=3)
    c = client_factory(v.listen_address[1])
    assert c.wait_heartbeat(timeout_s=10) is not None
    for mission_type, items in ((MAV.MAV_MISSION_TYPE_MISSION, _mission_items()),
                                (MAV.MAV_MISSION_TYPE_FENCE, _fence_items()),
                                (MAV.MAV_MISSION_TYPE_RALLY, [dict(command=5100, frame=3, x=int(HOME[0] * 1e7),
                                                                   y=int(HOME[1] * 1e7), z=20.0)])):
        assert c.upload(items, mission_type) == MAV.MAV_MISSION_ACCEPTED
        down = c.download(mission_type)
        assert down is not None and len(down) == len(items)
        for got, want in zip(down, items):
            assert got.command == want["command"] and got.x == want["x"] and got.y == want["y"]
            assert got.param1 == pytest.approx(want.get("param1", 0.0))
    assert len(v.fence.zones) == 2
    # clear the fence
    for _ in range(30):
        c.m.mav.mission_clear_all_send(1, 1, MAV.MAV_MISSION_TYPE_FENCE)
        ack = c.recv("MISSION_ACK", 0.3, cond=lambda a: a.mission_type == MAV.MAV_MISSION_TYPE_FENCE)
        if ack is not None:
            break
    assert ack is not None and ack.type == 0
    assert v.fence.zones == []
    if loss:
        assert v.counters["dropped_by_loss"] > 0


@pytest.mark.timeout(60)
def test_partial_upload_times_out_and_keeps_old_list(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=1.0)
    c = client_factory(v.listen_address[1])
    assert c.upload(_fence_items(), MAV.MAV_MISSION_TYPE_FENCE) == 0
    c.m.mav.mission_count_send(1, 1, 3, MAV.MAV_MISSION_TYPE_FENCE)
    reqs = 0
    ack = None
    for _ in range(40):
        msg = c.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 0.5, cond=lambda x: x.mission_type == 1)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            ack = msg
            break
        reqs += 1
    assert reqs >= 3  # the vehicle re-requested item 0
    assert ack is not None and ack.type == MAV.MAV_MISSION_OPERATION_CANCELLED
    assert len(v.fence.zones) == 2
    down = c.download(MAV.MAV_MISSION_TYPE_FENCE)
    assert down is not None and len(down) == 5


@pytest.mark.timeout(90)
def test_auto_mission_flies_and_rtl_lands(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=10.0)
    c = client_factory(v.listen_address[1])
    assert c.upload(_mission_items(), MAV.MAV_MISSION_TYPE_MISSION) == 0
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_MISSION_START, 0, 0) == 0
    s = v.wait_until_blocking(lambda s: s.north_m > 10 and s.east_m > 6, 60)
    assert 9 < s.rel_alt_m < 13
    v.wait_until_blocking(lambda s: s.landed and not s.armed, 90)
    s = v.state
    assert math.hypot(s.north_m, s.east_m) < 1.0
    assert s.mode == "RTL"
