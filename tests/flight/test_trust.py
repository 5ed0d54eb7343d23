"""PositionTrust: the GPS/EKF signals and jumps that make a position unfit to plan from."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.trust import PositionTrust, TrustConfig

M = mav2.MAVLink(None, srcSystem=1, srcComponent=1)


def _sys_status(gps_healthy: bool):
    bits = mav2.MAV_SYS_STATUS_SENSOR_GPS | mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    health = bits if gps_healthy else bits & ~mav2.MAV_SYS_STATUS_SENSOR_GPS
    return mav2.MAVLink_sys_status_message(bits, bits, health, 0, 12000, 0, 90, 0, 0, 0, 0, 0, 0)


def test_healthy_by_default_and_with_a_steady_track():
    t = PositionTrust()
    for k in range(50):
        t.on_position(0.5 * k * 0.1 * 10, 0.0, 5.0, 0.0, k * 0.1)  # 5 m/s north, 10 Hz
    assert t.reason(5.0) is None
    assert t.jumps == 0


def test_a_21_m_jump_is_not_trusted_until_it_settles():
    t = PositionTrust(TrustConfig(settle_s=3.0))
    t.on_position(10.0, 10.0, 0.0, 0.0, 0.0)
    t.on_position(10.0, 10.0, 0.0, 0.0, 0.1)
    t.on_position(25.0, 25.0, 0.0, 0.0, 0.2)  # the mock's glitch: +15 m, +15 m
    assert "jumped 21.2 m" in t.reason(0.3)
    assert t.reason(3.1) is not None  # settles 3 s after the jump at t = 0.2
    assert t.reason(3.3) is None
    assert t.jumps == 1


def test_a_position_after_an_outage_is_not_a_jump():
    t = PositionTrust()
    t.on_position(0.0, 0.0, 0.0, 0.0, 0.0)
    t.on_position(15.0, 0.0, 5.0, 0.0, 3.0)  # 3 s silence: the vehicle flew on
    assert t.reason(3.0) is None


def test_gps_fix_sys_status_ekf_and_estimator_flags():
    t = PositionTrust(TrustConfig(settle_s=1.0))
    t.on_message(mav2.MAVLink_gps_raw_int_message(0, 2, 0, 0, 0, 100, 100, 0, 0, 6), 0.0)
    assert "fix lost" in t.reason(0.0)
    t.on_message(mav2.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 100, 100, 0, 0, 12), 0.1)
    assert "settling" in t.reason(0.1) and "fix lost" in t.reason(1.0)  # settle_s after it cleared
    assert t.reason(1.2) is None
    t.on_message(_sys_status(False), 2.0)
    assert "SYS_STATUS" in t.reason(2.0)
    t.on_message(_sys_status(True), 2.1)
    assert t.reason(3.2) is None
    good = mav2.EKF_ATTITUDE | mav2.EKF_POS_HORIZ_ABS | mav2.EKF_POS_HORIZ_REL
    t.on_message(mav2.MAVLink_ekf_status_report_message(good | mav2.EKF_GPS_GLITCHING, 0.1, 0.9, 0.1, 0.1, 0.1), 4.0)
    assert "EKF_STATUS_REPORT" in t.reason(4.0)
    t.on_message(mav2.MAVLink_ekf_status_report_message(good, 0.1, 0.1, 0.1, 0.1, 0.1), 4.1)
    assert t.reason(5.2) is None
    bad_est = mav2.ESTIMATOR_ATTITUDE  # no absolute horizontal position
    t.on_message(mav2.MAVLink_estimator_status_message(0, bad_est, 0, 0, 0, 0, 0, 0, 0, 0), 6.0)
    assert "ESTIMATOR_STATUS" in t.reason(6.0)


def test_the_last_glitched_position_after_the_clearing_text_is_not_trusted():
    """The clearing messages can come before the position has returned (the mock: "Glitch cleared"
    and a healthy EKF report, then the position jumps back 21 m): that last glitched sample, in a
    zone, was once counted as a breach. settle_s keeps it untrusted."""
    t = PositionTrust()
    t.on_position(9.0, 6.0, 0.0, 0.0, 0.0)
    t.on_message(mav2.MAVLink_statustext_message(2, b"GPS Glitch or Compass error"), 0.1)
    t.on_position(24.0, 21.0, 0.0, 0.0, 0.2)  # glitched
    t.on_position(24.0, 21.0, 0.0, 0.0, 10.1)  # still glitched, 10 s later (a gap: not compared)
    t.on_message(mav2.MAVLink_statustext_message(6, b"Glitch cleared"), 10.2)
    assert t.reason(10.25) is not None  # the glitched position is still what the vehicle reports
    t.on_position(9.0, 6.0, 0.0, 0.0, 10.3)  # back: a jump
    assert t.reason(13.0) is not None
    assert t.reason(13.4) is None


def test_glitch_statustext_until_cleared_or_expired():
    t = PositionTrust(TrustConfig(text_hold_s=10.0))
    t.on_message(mav2.MAVLink_statustext_message(2, b"GPS Glitch or Compass error"), 1.0)
    assert "GPS glitch" in t.reason(2.0)
    t.on_message(mav2.MAVLink_statustext_message(6, b"Glitch cleared"), 3.0)
    assert "settling" in t.reason(3.0)  # settle_s (3 s) after the text cleared it
    assert t.reason(6.1) is None
    t.on_message(mav2.MAVLink_statustext_message(2, b"GPS Glitch"), 7.0)
    assert t.reason(16.9) is not None
    assert t.reason(17.1) is None  # a lost "cleared" text does not ground the flight forever


def test_px4_at_rest_const_pos_mode_beside_an_absolute_position_is_trusted():
    """PX4 ekf2 raises CONST_POS_MODE whenever the vehicle is at rest (0x3ff on PX4 SIH, on the ground
    while "Ready for takeoff!"): with POS_HORIZ_ABS beside it, the position is good."""
    t = PositionTrust()
    t.on_message(mav2.MAVLink_estimator_status_message(0, 0x3FF, 0, 0, 0, 0, 0, 0, 0.5, 0.8), 0.0)
    assert t.reason(0.0) is None
    # a fake position (no aiding): PX4 clears POS_HORIZ_ABS, and that is untrusted
    t.on_message(mav2.MAVLink_estimator_status_message(0, 0x3FF & ~mav2.ESTIMATOR_POS_HORIZ_ABS, 0, 0, 0, 0, 0, 0, 0, 0),
                 0.1)
    assert "ESTIMATOR_STATUS" in t.reason(0.1)


def test_ardupilot_const_pos_mode_is_untrusted():
    """ArduPilot's EKF3 sets const_pos_mode only with no aiding at all (AID_NONE)."""
    t = PositionTrust()
    good = mav2.EKF_ATTITUDE | mav2.EKF_POS_HORIZ_ABS | mav2.EKF_POS_HORIZ_REL
    t.on_message(mav2.MAVLink_ekf_status_report_message(good | mav2.EKF_CONST_POS_MODE, 0.1, 0.1, 0.1, 0.1, 0.1), 0.0)
    assert "EKF_STATUS_REPORT" in t.reason(0.0)
