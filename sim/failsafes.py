"""Failsafes: fence breach actions, GCS / datalink loss, low battery, PX4's offboard loss.

Each runs on the physics step (simulated seconds) and acts through a mode change or a disarm,
with the autopilot's own STATUSTEXT; parameters are the dialect's (FENCE_ACTION / GF_ACTION,
FS_GCS_* / NAV_DLL_ACT, BATT_* / COM_LOW_BAT_ACT, COM_OF_LOSS_T).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import modes, telemetry
from .autopilot.events import FAILSAFE_ACTION_WORD
from .autopilot.px4_failsafe import FailsafeInputs

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink


def fence_action_enabled(v: MockVehicle) -> int:
    """The configured fence action (0 = none)."""
    if v.dialect.is_px4:
        return int(v.params.get("GF_ACTION", 0))
    if int(v.params.get("FENCE_ENABLE", 0)) == 0:
        return 0
    return int(v.params.get("FENCE_ACTION", 0))


def on_breach(v: MockVehicle, b: Any) -> None:
    log.info("fence breach #%d at t=%.2f s (%.1f, %.1f) %s", v.fence.breach_count, b.time_s, b.north_m,
             b.east_m, b.zone)
    if v._log is not None:
        v._log.write({"event": "breach", "t_s": b.time_s, "north_m": b.north_m, "east_m": b.east_m,
                      "zone": b.zone, "kind": b.kind, "breach_count": v.fence.breach_count})
    telemetry.statustext(v, "Fence Breached" if not v.dialect.is_px4 else
                         "Geofence violation: approaching or outside geofence", M.MAV_SEVERITY_CRITICAL)
    telemetry.send_message_id(v, M.MAVLINK_MSG_ID_FENCE_STATUS)
    if not v._armed or v._pm.on_ground:
        return
    action = fence_action_enabled(v)
    if v.dialect.is_px4:
        mode = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}.get(action)
        if mode is not None:  # failsafe/framework.cpp: geofence is a generic cause
            telemetry.statustext(v, "Failsafe activated", M.MAV_SEVERITY_CRITICAL,
                                 f"geofence: {FAILSAFE_ACTION_WORD[mode]}")
        elif action == 1:  # GF_ACTION 1 (warning): PX4 SIH sent commander_failsafe_enter_generic_warn
            telemetry.statustext(v, "Failsafe warning:", M.MAV_SEVERITY_WARNING)
        if action == 4:
            modes.disarm(v, "geofence terminate")
    else:
        mode = {1: "RTL", 2: "LAND", 3: "RTL", 4: "BRAKE", 5: "RTL", 6: "BRAKE"}.get(action)
    if mode is not None:
        modes.set_mode(v, mode, reason="fence breach")


def step(v: MockVehicle, t: float) -> None:
    """All failsafes for the physics step at simulated time t."""
    if v.dialect.is_px4:  # offboard loss -> AUTO.RTL -> back to OFFBOARD (sim/px4_failsafe.py)
        v._px4_fs.step(FailsafeInputs(t, v._mode, v._armed, v._pm.on_ground, v._last_setpoint_s,
                                      v.params.get("COM_OF_LOSS_T", 1.0),
                                      int(v.params.get("COM_OBL_RC_ACT", 0))))
    battery_failsafe(v)
    # GCS / companion link loss
    if v._gcs_last_hb_s is None or not v._armed or v._pm.on_ground:
        return
    if v.dialect.is_px4:
        action, timeout = int(v.params.get("NAV_DLL_ACT", 0)), v.params.get("COM_DL_LOSS_T", 10.0)
        mode_for = {1: "AUTO.LOITER", 2: "AUTO.RTL", 3: "AUTO.LAND"}
        kill = action in (5, 6)
    else:
        action, timeout = int(v.params.get("FS_GCS_ENABLE", 0)), v.params.get("FS_GCS_TIMEOUT", 5.0)
        mode_for = {1: "RTL", 2: "RTL", 3: "RTL", 4: "RTL", 5: "LAND", 6: "RTL", 7: "BRAKE"}
        kill = False
    if action == 0 or v._gcs_failsafe or t - v._gcs_last_hb_s <= timeout:
        return
    v._gcs_failsafe = True
    telemetry.statustext(v, "GCS Failsafe" if not v.dialect.is_px4 else "Failsafe activated",
                         M.MAV_SEVERITY_CRITICAL, None if not v.dialect.is_px4 else "GCS connection loss: switching to RTL")
    if v._log is not None:
        v._log.write({"event": "gcs_failsafe", "t_s": t, "action": action})
    if kill:
        modes.disarm(v, "datalink loss")
    elif action in mode_for:
        modes.set_mode(v, mode_for[action], reason="GCS failsafe")


def battery_failsafe(v: MockVehicle) -> None:
    if v._battery_low:
        return
    if v.dialect.is_px4:
        low = v._battery_pct / 100.0 <= v.params.get("BAT_LOW_THR", 0.15)
        action = int(v.params.get("COM_LOW_BAT_ACT", 0))
        mode_for = {1: "AUTO.RTL", 2: "AUTO.LAND", 3: "AUTO.RTL"}
    else:
        low = telemetry.battery_mv(v) / 1000.0 <= v.params.get("BATT_LOW_VOLT", 10.5)
        action = int(v.params.get("BATT_FS_LOW_ACT", 0))
        mode_for = {1: "LAND", 2: "RTL", 3: "RTL", 4: "RTL"}
    if not low:
        return
    v._battery_low = True
    telemetry.statustext(v, "Battery 1 is low" if not v.dialect.is_px4 else "Low battery level, return advised",
                         M.MAV_SEVERITY_CRITICAL)
    if v._log is not None:
        v._log.write({"event": "battery_low", "t_s": v._sim_time_s, "remaining_pct": v._battery_pct})
    if not v._armed or v._pm.on_ground:
        return
    if action == 5 and not v.dialect.is_px4:
        modes.disarm(v, "battery failsafe terminate")
    elif action in mode_for:
        modes.set_mode(v, mode_for[action], reason="battery failsafe")


