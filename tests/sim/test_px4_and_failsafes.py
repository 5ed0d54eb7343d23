"""PX4 conventions and failsafes, driven with pymavlink: OFFBOARD proof-of-life, offboard loss, bytewise
params, NaN takeoff, auto-disarm; ArduPilot GUID_TIMEOUT, position hold, GCS failsafe."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink import mavutil

MAV = mavutil.mavlink
NAN = float("nan")
OFFBOARD = 6 << 16
HOLD = (4 << 16) | (3 << 24)


def _stream(c, n, e, d, seconds, rate_hz=20.0, mask=3576):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
        time.sleep(1.0 / rate_hz)


@pytest.mark.timeout(90)
def test_px4_offboard_proof_of_life_and_loss(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=4.0)
    c = client_factory(v.listen_address[1])
    hb = c.wait_heartbeat()
    assert hb.autopilot == MAV.MAV_AUTOPILOT_PX4 and hb.custom_mode == HOLD
    # no setpoint stream: OFFBOARD is temporarily rejected
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 6, 0) == MAV.MAV_RESULT_TEMPORARILY_REJECTED
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, NAN, NAN, NAN, NAN, NAN) == 0
    # NaN takeoff -> MIS_TAKEOFF_ALT (2.5 m), AUTO.TAKEOFF then AUTO.LOITER
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN) == 0
    assert c.wait_heartbeat(cond=lambda h: h.custom_mode == ((4 << 16) | (2 << 24))) is not None
    s = v.wait_until_blocking(lambda s: s.mode == "AUTO.LOITER", 20)
    assert abs(s.rel_alt_m - 2.5) < 0.35
    # stream, then OFFBOARD is accepted and flown
    _stream(c, 0, 0, -4, 0.3)
    c.m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0)
    _stream(c, 0, 0, -4, 0.2)
    assert v.state.mode == "OFFBOARD"
    _stream(c, 5, 0, -4, 1.5)
    assert v.state.north_m > 0.5
    # stop streaming: after COM_OF_LOSS_T (1 s simulated) + the failsafe delay the vehicle leaves OFFBOARD;
    # COM_OBL_RC_ACT=0 (position mode) needs RC, so without one PX4 returns (AUTO.RTL), as observed
    c.drain()
    assert c.recv("STATUSTEXT", 5, cond=lambda t: t.text == "Failsafe activated") is not None
    s = v.wait_until_blocking(lambda s: s.mode != "OFFBOARD", 5)
    assert s.mode == "AUTO.RTL"
    # land -> auto disarm ~2 s after touchdown
    assert c.command(MAV.MAV_CMD_NAV_LAND, NAN, NAN, NAN, NAN, NAN, NAN, NAN) == 0
    v.wait_until_blocking(lambda s: s.landed, 30)
    s = v.wait_until_blocking(lambda s: not s.armed, 10)
    ess = c.recv("EXTENDED_SYS_STATE", cond=lambda m: m.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND)
    assert ess is not None


@pytest.mark.timeout(60)
def test_px4_params_are_bytewise(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=2.0)
    c = client_factory(v.listen_address[1])
    c.m.mav.param_request_read_send(1, 1, b"COM_DL_LOSS_T", -1)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "COM_DL_LOSS_T")
    assert pv.param_type == MAV.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 10
    wire = struct.unpack("<f", struct.pack("<i", 3))[0]
    c.m.mav.param_set_send(1, 1, b"NAV_DLL_ACT", wire, MAV.MAV_PARAM_TYPE_INT32)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "NAV_DLL_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
    assert v.params.get("NAV_DLL_ACT") == 3
    c.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.5, MAV.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert pv.param_value == 7.5 and pv.param_type == MAV.MAV_PARAM_TYPE_REAL32


def _guided_airborne(v, c, alt=5.0):
    assert c.wait_heartbeat() is not None
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0
    v.wait_until_blocking(lambda s: s.rel_alt_m > alt - 0.3, 30)


@pytest.mark.timeout(60)
def test_ardupilot_velocity_target_times_out_position_target_holds(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0)
    c = client_factory(v.listen_address[1])
    _guided_airborne(v, c)
    # velocity target 2 m/s east, sent once: after GUID_TIMEOUT (3 s simulated) the vehicle stops
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, 0, 2.0, 0,
                                               0, 0, 0, 0, 0)
    v.wait_until_blocking(lambda s: s.ve > 1.9, 10)
    s = v.wait_until_blocking(lambda s: s.time_s > 0 and abs(s.ve) < 0.01 and s.east_m > 4, 20)
    assert s.east_m < 2.0 * 3.0 + 3.0  # stopped after ~3 s of motion (plus braking)
    # a position target is held indefinitely (no timeout); SET_POSITION_TARGET_GLOBAL_INT works too
    lat, lon = v.origin.to_latlon(-6.0, 3.0)
    c.m.mav.set_position_target_global_int_send(0, 1, 1, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 3576,
                                                int(round(lat * 1e7)), int(round(lon * 1e7)), 7.0,
                                                0, 0, 0, 0, 0, 0, 0, 0)
    v.wait_until_blocking(lambda s: math.dist((s.north_m, s.east_m, s.down_m), (-6, 3, -7)) < 0.3, 20)
    t0 = v.state.time_s
    v.wait_until_blocking(lambda s: s.time_s > t0 + 10, 10)
    assert math.dist((v.state.north_m, v.state.east_m, v.state.down_m), (-6, 3, -7)) < 0.3
    # BODY_OFFSET_NED: 2 m forward of the current position, along the heading (which followed the
    # direction of travel: ArduCopter's default WP_YAW_BEHAVIOR)
    s0 = v.state
    yaw = math.radians(s0.yaw_deg)
    assert abs(math.remainder(s0.yaw_deg, 360.0)) > 10  # it flew east, then back: the nose is not north
    want = (s0.north_m + 2 * math.cos(yaw), s0.east_m + 2 * math.sin(yaw))
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_BODY_OFFSET_NED, 3576, 2, 0, 0,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    v.wait_until_blocking(lambda s: math.dist((s.north_m, s.east_m), want) < 0.3, 20)


@pytest.mark.timeout(60)
def test_ardupilot_position_velocity_target_stops_advancing_after_guid_timeout(threaded_vehicle, client_factory):
    """ModeGuided moves a position + velocity target on by its velocity, and zeroes the velocity
    once no setpoint came for GUID_TIMEOUT: a stream that stops leaves the vehicle ~3 s of the
    velocity past the last target, not flying on for ever."""
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0)
    c = client_factory(v.listen_address[1])
    _guided_airborne(v, c)
    s0 = v.state
    # one setpoint: here, moving 3 m/s north (type mask 3520: position + velocity)
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3520, s0.north_m, s0.east_m, -5.0,
                                               3.0, 0, 0, 0, 0, 0, 0, 0)
    v.wait_until_blocking(lambda s: s.vn > 2.5, 10)
    s = v.wait_until_blocking(lambda s: abs(s.vn) < 0.02 and s.north_m > s0.north_m + 4.0, 20)
    t0 = s.time_s
    v.wait_until_blocking(lambda s: s.time_s > t0 + 3.0, 10)
    moved = v.state.north_m - s0.north_m
    assert 3.0 * 3.0 - 1.5 < moved < 3.0 * 3.0 + 2.0, moved  # GUID_TIMEOUT 3 s at 3 m/s, then held


@pytest.mark.timeout(60)
def test_ardupilot_gcs_failsafe_rtl(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, params={"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0})
    c = client_factory(v.listen_address[1], source_system=255)
    with c.heartbeating():
        _guided_airborne(v, c, alt=4.0)
        c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 8, 0, -4, 0, 0, 0,
                                                   0, 0, 0, 0, 0)
        v.wait_until_blocking(lambda s: s.north_m > 7.5, 20)
        assert v.state.mode == "GUIDED"
    # the GCS goes silent (we stop reading and heartbeating): RTL, then landing at home and disarm
    s = v.wait_until_blocking(lambda s: s.mode == "RTL", 10)
    s = v.wait_until_blocking(lambda s: s.landed and not s.armed, 60)
    assert math.hypot(s.north_m, s.east_m) < 1.0
    assert max(-d for (_t, _n, _e, d) in v.track) >= 14.7  # climbed to RTL_ALT (15 m) first


@pytest.mark.timeout(60)
def test_gps_glitch_reports_jump_and_blocks_arming(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, gps_glitch_at_s=0.0)
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_FAILED
    lp = c.recv("LOCAL_POSITION_NED")
    assert lp is not None and lp.x > 10 and v.state.north_m == 0.0
    st = c.recv("SYS_STATUS")
    assert not st.onboard_control_sensors_health & 0x20
