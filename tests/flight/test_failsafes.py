"""TakeoverWatch tells the autopilot's own link-loss failsafe from a pilot's mode change."""

from __future__ import annotations

import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.control import Control, Owner
from companion.flight.dialects import ARDUPILOT, PX4
from companion.flight.failsafes import FailsafeConfig, TakeoverWatch
from companion.flight.vehicle import VehicleState


class _FakeVehicle:
    def __init__(self, dialect) -> None:
        self.dialect = dialect
        self.target = (1, 1)
        self.state = VehicleState()
        self.last_stream_gap = None
        self.time_scale = 1.0
        self.control = Control()
        self.control.hold_at(np.array([5.0, 5.0]), "flying")

    @property
    def commanding(self) -> bool:
        return self.control.commanding

    @property
    def setpoint_ne(self) -> np.ndarray | None:
        return self.control.target_ne

    def position_ne(self) -> np.ndarray:
        return np.array([1.0, 2.0])

    def hold_here(self) -> None:
        self.control.hold_at(self.position_ne(), "hold here")


def _hb(dialect, mode: str):
    if dialect.is_px4:
        main, sub = {"AUTO.RTL": (4, 5), "AUTO.LOITER": (4, 3), "OFFBOARD": (6, 0), "POSCTL": (3, 0),
                     "MANUAL": (1, 0)}[mode]
        custom = main << 16 | sub << 24
    else:
        custom = {"GUIDED": 4, "RTL": 6, "LOITER": 5, "STABILIZE": 0}[mode]
    m = mav2.MAVLink_heartbeat_message(2, dialect.autopilot, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                       | mav2.MAV_MODE_FLAG_SAFETY_ARMED, custom, 4, 3)
    m._header = mav2.MAVLink_header(0, srcSystem=1, srcComponent=1)
    return m


def test_px4_rtl_right_after_a_short_outage_is_a_link_event_not_a_takeover():
    v = _FakeVehicle(PX4)
    now = time.monotonic()
    v.state.last_outage = (now - 2.5, now)  # 2.5 s silence: below the 3 s link-loss threshold
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "AUTO.RTL"))
    assert w.mode_seen is None and w.failsafe_mode == "AUTO.RTL"
    # hold where it is now (PX4 returns to OFFBOARD once setpoints flow), not the old target
    assert v.commanding and np.array_equal(v.setpoint_ne, [1.0, 2.0])


def test_a_mode_change_without_a_gap_is_a_pilot():
    v = _FakeVehicle(PX4)
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "AUTO.RTL"))
    assert w.mode_seen == "AUTO.RTL" and not v.commanding and v.control.owner is Owner.PILOT


def test_a_non_failsafe_mode_after_a_gap_is_still_a_pilot():
    v = _FakeVehicle(PX4)
    now = time.monotonic()
    v.state.last_outage = (now - 2.0, now)
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "MANUAL"))
    assert w.mode_seen == "MANUAL"


def test_our_own_stream_stall_counts_as_a_gap():
    v = _FakeVehicle(PX4)
    now = time.monotonic()
    v.last_stream_gap = (now - 1.3, now - 0.2)
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "AUTO.RTL"))
    assert w.failsafe_mode == "AUTO.RTL"


def test_ardupilot_failsafe_after_a_gap_stops_commanding():
    v = _FakeVehicle(ARDUPILOT)
    now = time.monotonic()
    v.state.last_outage = (now - 4.0, now)
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(ARDUPILOT, "RTL"))
    assert w.failsafe_mode == "RTL" and not v.commanding and w.mode_seen is None
    assert v.control.owner is Owner.AUTOPILOT


def test_the_vehicle_saying_its_failsafe_fired_is_a_link_event_even_without_a_gap_we_saw():
    """A stall on the vehicle's side: PX4 says "Failsafe: offboard signal lost" and leaves OFFBOARD."""
    v = _FakeVehicle(PX4)
    v.last_failsafe_text = time.monotonic()
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "AUTO.RTL"))
    assert w.failsafe_mode == "AUTO.RTL" and w.mode_seen is None


def test_px4_geofence_hold_after_its_breach_event_is_the_autopilots_geofence_not_a_pilot():
    """GF_ACTION 2: PX4 reports check_gf_violation_custom_gf, then goes AUTO.LOITER (no link gap)."""
    import asyncio

    import pytest

    from companion.flight.errors import AutopilotGeofence
    from companion.flight.failsafes import guard

    v = _FakeVehicle(PX4)
    v.last_breach_report = (time.monotonic(), "Geofence violation: approaching or outside geofence")
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "AUTO.LOITER"))
    assert w.mode_seen is None and w.failsafe_mode is None
    assert w.geofence == ("AUTO.LOITER", "Geofence violation: approaching or outside geofence")
    assert v.control.owner is Owner.AUTOPILOT  # the stream stopped; not the pilot's
    with pytest.raises(AutopilotGeofence) as exc:
        asyncio.run(guard(v, w, FailsafeConfig()))
    assert exc.value.exit_code == 8 and "geofence" in str(exc.value)


def test_a_mode_change_long_after_a_breach_report_is_still_a_pilot():
    v = _FakeVehicle(PX4)
    v.last_breach_report = (time.monotonic() - 60.0, "Geofence violation: approaching or outside geofence")
    w = TakeoverWatch(v, FailsafeConfig())
    w.expect_guided()
    w.on_message(_hb(PX4, "POSCTL"))
    assert w.mode_seen == "POSCTL" and w.geofence is None
