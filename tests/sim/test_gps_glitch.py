"""A GPS glitch shows the signals a real autopilot shows (issue 9) and they clear afterwards."""

from __future__ import annotations

import pytest
from pymavlink import mavutil

from sim.faults import GPS_GLITCH_DURATION_S, Faults

MAV = mavutil.mavlink
GPS_BIT = MAV.MAV_SYS_STATUS_SENSOR_GPS


def test_glitch_edges_and_health_are_pure_functions_of_time():
    f = Faults(gps_glitch_at_s=2.0)
    assert f.glitch_edge(1.0) is None and f.gps_fix(1.0).fix_type == 3
    assert f.glitch_edge(2.0) == "start" and f.glitch_edge(3.0) is None
    h = f.estimator_health(3.0)
    assert h.glitching and not h.ekf_flags & MAV.EKF_POS_HORIZ_ABS and h.ekf_flags & MAV.EKF_GPS_GLITCHING
    assert h.estimator_flags(False) & MAV.ESTIMATOR_GPS_GLITCH and h.pos_horiz_ratio > 1.0
    assert f.glitch_edge(2.0 + GPS_GLITCH_DURATION_S) == "end"
    ok = f.estimator_health(2.0 + GPS_GLITCH_DURATION_S)
    assert ok.ekf_flags == 831
    assert ok.estimator_flags(False) == 0x37F and ok.estimator_flags(True) == 0x3FF  # PX4 SIH in flight / at rest


def _text(c, needle: str, timeout_s: float):
    return c.recv("STATUSTEXT", timeout_s, cond=lambda m: needle in m.text)


@pytest.mark.timeout(90)
def test_ardupilot_glitch_signals_and_their_clearing(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, gps_glitch_at_s=2.0)
    c = client_factory(v.listen_address[1])
    ekf = c.recv("EKF_STATUS_REPORT", 5.0)  # streamed by default (~1 Hz)
    assert ekf is not None
    with c.heartbeating():
        start = _text(c, "GPS Glitch or Compass error", 15.0)
        assert start is not None and start.severity == MAV.MAV_SEVERITY_CRITICAL
        bad = c.recv("EKF_STATUS_REPORT", 5.0, cond=lambda m: m.flags & MAV.EKF_GPS_GLITCHING)
        assert bad is not None and not bad.flags & MAV.EKF_POS_HORIZ_ABS and bad.pos_horiz_variance > 1.0
        gps = c.recv("GPS_RAW_INT", 5.0, cond=lambda m: m.fix_type < 3)
        assert gps is not None and gps.satellites_visible <= 6 and gps.eph >= 300
        st = c.recv("SYS_STATUS", 5.0, cond=lambda m: not m.onboard_control_sensors_health & GPS_BIT)
        assert st is not None and st.onboard_control_sensors_present & GPS_BIT
        lp = c.recv("LOCAL_POSITION_NED", 5.0, cond=lambda m: m.x > 10)
        assert lp is not None and v.state.north_m == 0.0  # the reported position jumped, the truth did not
        assert _text(c, "Glitch cleared", 20.0) is not None
        good = c.recv("EKF_STATUS_REPORT", 5.0, cond=lambda m: not m.flags & MAV.EKF_GPS_GLITCHING)
        assert good is not None and good.flags & MAV.EKF_POS_HORIZ_ABS and good.pos_horiz_variance < 0.5
        assert c.recv("GPS_RAW_INT", 5.0, cond=lambda m: m.fix_type >= 3 and m.satellites_visible > 10) is not None
        assert c.recv("SYS_STATUS", 5.0, cond=lambda m: m.onboard_control_sensors_health & GPS_BIT) is not None
        assert c.recv("LOCAL_POSITION_NED", 5.0, cond=lambda m: abs(m.x) < 1) is not None
    assert c.recv("ESTIMATOR_STATUS", 2.5) is None  # ArduPilot does not send PX4's message


@pytest.mark.timeout(90)
def test_px4_glitch_shows_in_estimator_status(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=5.0, gps_glitch_at_s=2.0)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        bad = c.recv("ESTIMATOR_STATUS", 15.0, cond=lambda m: m.flags & MAV.ESTIMATOR_GPS_GLITCH)
        assert bad is not None and not bad.flags & MAV.ESTIMATOR_POS_HORIZ_ABS
        assert bad.pos_horiz_accuracy > 10 and bad.pos_horiz_ratio > 1.0
        assert c.recv("GPS_RAW_INT", 5.0, cond=lambda m: m.fix_type < 3) is not None
        good = c.recv("ESTIMATOR_STATUS", 20.0, cond=lambda m: not m.flags & MAV.ESTIMATOR_GPS_GLITCH)
        assert good is not None and good.flags & MAV.ESTIMATOR_POS_HORIZ_ABS and good.pos_horiz_accuracy < 1.0
        assert good.flags & MAV.ESTIMATOR_CONST_POS_MODE  # PX4 ekf2: at rest on the ground (disarmed)
        assert c.recv("GPS_RAW_INT", 5.0, cond=lambda m: m.fix_type >= 3) is not None
        assert c.recv("EKF_STATUS_REPORT", 2.5) is None  # PX4 does not send ArduPilot's message
    assert v.state.time_s > 12.0
