"""Flight modes and arming: mode changes (what each one resets), arm / disarm with their pre-arm
checks and texts, takeoff completion, touchdown and the automatic disarm on the ground.

Positions are local NED metres relative to home; times simulated seconds.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import guidance, telemetry
from .autopilot.dialects import GUIDED, LAND, MISSION, RTL, TAKEOFF
from .state import LANDED_IN_AIR, LANDED_LANDING, LANDED_ON_GROUND, LANDED_TAKEOFF, Target

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink
MAV_RESULT_ACCEPTED = M.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = M.MAV_RESULT_DENIED
MAV_RESULT_FAILED = M.MAV_RESULT_FAILED


def landed_state(v: MockVehicle) -> int:
    pm = v._pm
    if pm.on_ground:
        return LANDED_ON_GROUND
    beh = v.dialect.behaviour(v._mode)
    if v._takeoff_alt_m is not None:
        return LANDED_TAKEOFF
    if beh == LAND or (beh == RTL and v._rtl_phase == 3):
        return LANDED_LANDING
    return LANDED_IN_AIR


def capture_hold(v: MockVehicle, stopping_point: bool = False) -> None:
    """Hold here, or (stopping_point) where braking at the acceleration limit ends, as LOITER/BRAKE do."""
    pm = v._pm
    if not stopping_point or pm.on_ground:
        v._hold_point = (pm.north_m, pm.east_m, pm.down_m)
        return
    lim = v._limits
    k_h = 1.0 / (2.0 * lim.max_accel_h_mps2)
    k_v = 1.0 / (2.0 * lim.max_accel_v_mps2)
    sp_h = math.hypot(pm.vn_mps, pm.ve_mps)
    d = pm.down_m + pm.vd_mps * abs(pm.vd_mps) * k_v
    v._hold_point = (pm.north_m + pm.vn_mps * sp_h * k_h, pm.east_m + pm.ve_mps * sp_h * k_h, min(d, 0.0))


def set_mode(v: MockVehicle, mode: str, reason: str = "") -> None:
    if mode == v._mode:
        return
    old = v._mode
    v._mode = mode
    beh = v.dialect.behaviour(mode)
    capture_hold(v, stopping_point=True)
    v._takeoff_alt_m = None  # a takeoff belongs to the mode that started it
    if beh == GUIDED:
        v._target = v._offboard_sp if v.dialect.is_px4 else None
    if beh == RTL:
        v._rtl_phase = 0
        if v.dialect.is_px4:
            v._rtl_alt_m = max(-v._pm.down_m, v.params.get("RTL_RETURN_ALT", 30.0))
        else:
            v._rtl_alt_m = max(-v._pm.down_m, v.params.get("RTL_ALT", 1500.0) / 100.0)
    if beh == MISSION and old != mode:
        v._mission_wait_until_s = None
    log.info("mode %s -> %s%s", old, mode, f" ({reason})" if reason else "")
    if v._log is not None:
        v._log.write({"event": "mode", "t_s": v._sim_time_s, "from": old, "to": mode, "reason": reason})
    v._px4_fs.on_mode_change(mode, reason)
    v._state_changed()


def request_mode(v: MockVehicle, mode: str | None) -> int:
    if mode is None:
        return v.dialect.invalid_mode_result  # ArduPilot FAILED, PX4 DENIED
    if mode == v._mode:
        return MAV_RESULT_ACCEPTED
    beh = v.dialect.behaviour(mode)
    if beh == GUIDED and v.dialect.is_px4 and not setpoints_fresh(v, 0.5):
        telemetry.statustext(v, "Switching to mode 'Offboard' is currently not possible", M.MAV_SEVERITY_CRITICAL)
        return MAV_RESULT_TEMPORARILY_REJECTED
    if beh == MISSION and not guidance.mission_items(v):
        return MAV_RESULT_DENIED if v.dialect.is_px4 else MAV_RESULT_FAILED
    if beh == MISSION:
        v._mission_idx = 0
    set_mode(v, mode, reason="command")
    if beh == TAKEOFF:
        v._takeoff_alt_m = v.params.get("MIS_TAKEOFF_ALT", 2.5)
    return MAV_RESULT_ACCEPTED


def takeoff_done(v: MockVehicle) -> None:
    alt = v._takeoff_alt_m or 0.0
    v._takeoff_alt_m = None
    pm = v._pm
    v._hold_point = (pm.north_m, pm.east_m, -alt)
    if v._target is not None and v._target.kind == "takeoff":
        pm = v._pm
        v._target = Target("pos", pm.north_m, pm.east_m, -alt, t_s=v._sim_time_s, type_mask=0x0DF8)
    if v._mode == "AUTO.TAKEOFF":
        set_mode(v, "AUTO.LOITER", reason="takeoff complete")


def on_touchdown(v: MockVehicle) -> None:
    v._takeoff_alt_m = None
    capture_hold(v)
    if v._log is not None:
        v._log.write({"event": "touchdown", "t_s": v._sim_time_s})


def auto_disarm(v: MockVehicle, t: float) -> None:
    if not v._armed or not v._pm.on_ground or v._ground_since_s is None:
        return
    if v._takeoff_alt_m is not None:
        return
    beh = v.dialect.behaviour(v._mode)
    if v.dialect.is_px4:
        if beh == GUIDED and v._target is not None and v._target.kind == "pos" and v._target.d < -0.5:
            return  # offboard setpoint above ground: about to take off
        delay = v.params.get("COM_DISARM_LAND" if v._flew_since_arm else "COM_DISARM_PRFLT", 2.0)
    else:
        delay = 1.0 if (beh in (LAND, RTL) or v._flew_since_arm) else v.params.get("DISARM_DELAY", 10.0)
    if delay > 0 and t - v._ground_since_s >= delay:
        disarm(v, "auto disarm after landing" if v._flew_since_arm else "auto disarm (not flying)")


def arm(v: MockVehicle, force: bool) -> int:
    if v._armed:
        return MAV_RESULT_ACCEPTED
    reason = None
    if not force:
        # the injected fault is what PX4 SITL refused a companion with no GCS heartbeat for
        if v.faults.reject_arm:
            reason = "PreArm: Arming denied (injected fault)" if not v.dialect.is_px4 else \
                "Preflight Fail: No connection to the GCS"
        elif v.faults.gps_glitching(v._sim_time_s):
            reason = "PreArm: GPS glitch" if not v.dialect.is_px4 else \
                "Preflight Fail: GPS Horizontal Position Error too high"
        elif not v.dialect.allows_arming(v._mode):
            reason = "Preflight Fail: Mode not suitable for arming" if v.dialect.is_px4 else \
                "PreArm: Mode not armable"
        elif v.dialect.is_px4 and v._mode == "OFFBOARD" and not setpoints_fresh(v, 0.5):
            reason = "Preflight Fail: No offboard signal"
    if reason is not None:
        telemetry.statustext(v, reason, M.MAV_SEVERITY_CRITICAL)
        if v.dialect.is_px4:  # Commander.cpp: the refusal after the failing check
            telemetry.statustext(v, "Arming denied: Resolve system health failures first", M.MAV_SEVERITY_CRITICAL)
        return MAV_RESULT_TEMPORARILY_REJECTED if v.dialect.is_px4 else MAV_RESULT_FAILED
    v._armed = True
    v._armed_at_s = v._sim_time_s
    v._flew_since_arm = False
    v._ap_flying = False
    v._ground_since_s = v._sim_time_s if v._pm.on_ground else None
    capture_hold(v)
    telemetry.statustext(v, "Arming motors" if not v.dialect.is_px4 else "Armed by external command",
                         M.MAV_SEVERITY_INFO)
    if v._log is not None:
        v._log.write({"event": "armed", "t_s": v._sim_time_s})
    v._state_changed()
    return MAV_RESULT_ACCEPTED


def disarm(v: MockVehicle, reason: str = "", force: bool = True) -> int:
    if not v._armed:
        return MAV_RESULT_ACCEPTED
    if not force and not v._pm.on_ground:
        telemetry.statustext(v, "Disarming denied: not landed", M.MAV_SEVERITY_CRITICAL)
        return MAV_RESULT_FAILED if not v.dialect.is_px4 else MAV_RESULT_DENIED
    v._armed = False
    v._takeoff_alt_m = None
    v._target = None
    v._gcs_failsafe = False
    telemetry.statustext(v, "Disarming motors" if not v.dialect.is_px4 else f"Disarmed by {_px4_disarm_reason(reason)}",
                         M.MAV_SEVERITY_INFO)
    if v._log is not None:
        v._log.write({"event": "disarmed", "t_s": v._sim_time_s, "reason": reason})
    v._state_changed()
    return MAV_RESULT_ACCEPTED


def _px4_disarm_reason(reason: str) -> str:
    """PX4's arm_disarm_reason_t word for why the mock disarmed."""
    if reason == "command":
        return "external command"
    if reason.startswith("auto disarm"):
        return "landing" if "landing" in reason else "preflight inaction"
    return "failsafe"


def setpoints_fresh(v: MockVehicle, window_s: float) -> bool:
    return v._sim_time_s - v._last_setpoint_s <= window_s


