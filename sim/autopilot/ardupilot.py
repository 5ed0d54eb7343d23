"""ArduCopter: its modes, arming checks, texts, failsafes, setpoint frames and command rules."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..link.hardening import position_problem
from ..physics import point_mass as dyn
from ..state import Target
from .base import ACCEPTED, DENIED, FAILED, Autopilot
from .commands import FollowUps
from .dialects import ARDUPILOT, GUIDED, LAND, RTL
from .params import ARDUPILOT_DEFAULTS
from .setpoints import BODY_OFFSET_NED, LOCAL_OFFSET_NED

#: ArduCopter BRAKE's deceleration (config.h BRAKE_MODE_DECEL_RATE, 750 cm/s²)
BRAKE_MODE_DECEL_MPS2 = 7.5

M = mavlink


class ArduCopter(Autopilot):
    """ArduCopter 4.5 as SITL was seen flying without RC."""

    DIALECT = ARDUPILOT
    DEFAULT_PARAMS = ARDUPILOT_DEFAULTS
    SYSID_PARAM = "SYSID_THISMAV"
    ALLOWS_FLOAT_MISSION_REQUESTS = True
    SKIPS_HOME_ITEM = True
    LOCAL_FRAMES = frozenset({LOCAL_OFFSET_NED, BODY_OFFSET_NED})
    #: no OBSTACLE_DISTANCE stream (no ap_message for 330): proximity goes out as DISTANCE_SENSOR only
    UNSUPPORTED_IDS = frozenset({M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE})

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._flying = False  # took off since arming (GUIDED needs NAV_TAKEOFF first)

    # --- modes and arming ----------------------------------------------------------------------
    def _hold_command(self) -> dyn.Command:
        if self._mode == "BRAKE":  # ModeBrake: the velocity to zero at 7.5 m/s², from where it is
            return dyn.Velocity(0.0, 0.0, 0.0, None, BRAKE_MODE_DECEL_MPS2, reinit=True)
        return super()._hold_command()

    def _rtl_altitude_param_m(self) -> float:
        return self.params.get("RTL_ALT", 1500.0) / 100.0

    def _armed_now(self) -> None:
        self._flying = False

    def _touched_down(self) -> None:
        self._flying = False

    def _disarm_delay_s(self, behaviour: str) -> float | None:
        return 1.0 if (behaviour in (LAND, RTL) or self._flew_since_arm) else self.params.get("DISARM_DELAY", 10.0)

    def _prearm_failure(self) -> str | None:
        if self.faults.reject_arm:
            return "PreArm: Arming denied (injected fault)"
        if self.faults.gps_glitching(self.host.time_s):
            return "PreArm: GPS glitch"
        if not self.dialect.allows_arming(self._mode):
            return "PreArm: Mode not armable"
        return None

    def ack_set_mode(self, result: int, src: tuple[int, int]) -> None:
        # ArduPilot ACKs SET_MODE with command = message id 11
        self.host.send(self.host.mav.command_ack_encode(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, src[0], src[1]))

    # --- guidance ------------------------------------------------------------------------------
    def _limit_params(self) -> tuple[float, float, float, float, float]:
        p = self.params
        return (p.get("WPNAV_SPEED", 500.0) / 100.0, p.get("WPNAV_SPEED_UP", 250.0) / 100.0,
                p.get("WPNAV_SPEED_DN", 150.0) / 100.0, p.get("WPNAV_ACCEL", 250.0) / 100.0,
                p.get("LAND_SPEED", 150.0) / 100.0)

    def _guided_on_ground(self, pm: dyn.PointMass) -> dyn.Command | None:
        if pm.on_ground and not self._flying:
            return dyn.GoTo(pm.north_m, pm.east_m, 0.0)  # ArduPilot needs NAV_TAKEOFF first
        return None

    def applied_target(self, t: float) -> Target | None:
        """ModeGuided moves a position + velocity target on by its velocity every loop
        (``input_pos_vel_accel`` updates ``guided_pos_target_cm``) until GUID_TIMEOUT zeroes the
        velocity; POSITION_TARGET_LOCAL_NED reports that moving target, not the one received."""
        tg = self._target
        if tg is None or tg.kind != "pos" or tg.type_mask & 0b111000:
            return tg
        timeout = self.params.get("GUID_TIMEOUT", 3.0)
        age = min(max(t - tg.t_s, 0.0), timeout)
        stale = t - tg.t_s > timeout
        return dataclasses.replace(tg, n=tg.n + tg.vn * age, e=tg.e + tg.ve * age, d=tg.d + tg.vd * age,
                                   vn=0.0 if stale else tg.vn, ve=0.0 if stale else tg.ve,
                                   vd=0.0 if stale else tg.vd)

    def _velocity_timed_out(self, tg: Target, t: float) -> bool:
        return t - tg.t_s > self.params.get("GUID_TIMEOUT", 3.0)

    def auto_yaw(self) -> float | None:
        """WP_YAW_BEHAVIOR 1..3 (default 2): the nose follows the direction of travel once the
        horizontal speed exceeds 5 % of the speed limit (AC_PosControl's yaw from the velocity
        target), turning at most Limits.yaw_rate_max_rps; 0 = never change yaw."""
        if int(self.params.get("WP_YAW_BEHAVIOR", 2.0)) == 0:
            return None
        pm = self.host.body
        if math.hypot(pm.vn_mps, pm.ve_mps) < 0.05 * self.current_limits().max_speed_h_mps:
            return None
        return math.atan2(pm.ve_mps, pm.vn_mps)

    # --- setpoints and commands ----------------------------------------------------------------
    def _accept_setpoint(self, tg: Target, use_pos: bool) -> None:
        # only in GUIDED; destinations inside the fence are silently rejected
        if self.dialect.behaviour(self._mode) != GUIDED:
            self.host.counters["setpoints_rejected"] += 1
            return
        if use_pos and self.fence_action() and self.fence.violates(tg.n, tg.e):
            self.host.counters["setpoints_rejected"] += 1
            return
        self._last_setpoint_s = tg.t_s
        if self._takeoff_alt_m is not None and use_pos:
            self._takeoff_alt_m = None  # a new target replaces the takeoff
        self._target = tg

    def takeoff_command(self, p7: float, frame: int) -> int:
        # param7 is the altitude above home; must be GUIDED and armed, and not already flying
        alt = p7 if math.isfinite(p7) else 0.0
        if self._mode != "GUIDED" or not self._armed:
            return FAILED
        if position_problem(0.0, 0.0, -alt) is not None:
            self.refuse_target("takeoff altitude out of range")
            return FAILED
        if self._takeoff_alt_m is not None:
            self._takeoff_alt_m = max(alt, 0.5)
            return ACCEPTED
        if not self.host.body.on_ground:
            return FAILED
        self.capture_hold()
        self._takeoff_alt_m = max(alt, 0.5)
        self._flying = True
        self._target = Target("takeoff", t_s=self.host.time_s)
        return ACCEPTED

    def _reposition_to(self, n: float, e: float, d: float, yaw: float | None, flags: float) -> int:
        if self._mode != "GUIDED":
            if int(flags) & 1 if math.isfinite(flags) else False:
                self.set_mode("GUIDED", reason="DO_REPOSITION")
            else:
                return DENIED
        self._flying = True
        self._target = Target("pos", n, e, d, yaw=yaw, t_s=self.host.time_s)
        return ACCEPTED

    def fence_enable_command(self, enable: bool) -> int:
        self.params.set("FENCE_ENABLE", 1 if enable else 0)
        return ACCEPTED

    def _no_stream(self, mid: int, follow_up: FollowUps) -> None:
        # GCS_MAVLINK::set_message_interval
        follow_up.append(lambda: self.report(f"No ap_message for mavlink id ({mid})", M.MAV_SEVERITY_INFO))

    # --- failsafes -----------------------------------------------------------------------------
    def fence_action(self) -> int:
        if int(self.params.get("FENCE_ENABLE", 0)) == 0:
            return 0
        return int(self.params.get("FENCE_ACTION", 0))

    def fence_breach_action(self, action: int) -> None:
        mode = {1: "RTL", 2: "LAND", 3: "RTL", 4: "BRAKE", 5: "RTL", 6: "BRAKE"}.get(action)
        if mode is not None:
            self.set_mode(mode, reason="fence breach")

    def gcs_loss_params(self) -> tuple[int, float]:
        return int(self.params.get("FS_GCS_ENABLE", 0)), self.params.get("FS_GCS_TIMEOUT", 5.0)

    def report_gcs_failsafe(self) -> None:
        self.report("GCS Failsafe", M.MAV_SEVERITY_CRITICAL)

    def gcs_loss_action(self, action: int) -> None:
        mode = {1: "RTL", 2: "RTL", 3: "RTL", 4: "RTL", 5: "LAND", 6: "RTL", 7: "BRAKE"}.get(action)
        if mode is not None:
            self.set_mode(mode, reason="GCS failsafe")

    def report_gcs_regained(self) -> None:
        self.report("GCS Failsafe Cleared", M.MAV_SEVERITY_INFO)

    def is_gcs_heartbeat(self, msg: Any, src: tuple[int, int]) -> bool:
        return src[0] == int(self.params.get("SYSID_MYGCS", 255))

    def battery_is_low(self) -> bool:
        return self.battery.voltage_mv() / 1000.0 <= self.params.get("BATT_LOW_VOLT", 10.5)

    def report_battery_low(self) -> None:
        self.report("Battery 1 is low", M.MAV_SEVERITY_CRITICAL)

    def battery_action_param(self) -> int:
        return int(self.params.get("BATT_FS_LOW_ACT", 0))

    def battery_action(self, action: int) -> None:
        mode = {1: "LAND", 2: "RTL", 3: "RTL", 4: "RTL"}.get(action)
        if action == 5:
            self.disarm("battery failsafe terminate")
        elif mode is not None:
            self.set_mode(mode, reason="battery failsafe")

    def on_gps_glitch_edge(self, edge: str) -> None:
        # ArduCopter events.cpp gpsglitch_check
        self.report("GPS Glitch or Compass error" if edge == "start" else "Glitch cleared", M.MAV_SEVERITY_CRITICAL)

    def on_no_space(self, mission_type: int, count: int, capacity: int) -> None:
        # MissionItemProtocol.cpp
        self.report(f"Only {capacity} items are supported", M.MAV_SEVERITY_WARNING)
