"""PX4: its modes, arming checks, texts and EVENTs, failsafes (offboard loss), setpoints and commands."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..link.hardening import position_problem
from ..physics import point_mass as dyn
from ..physics.position_control import PX4_NAVIGATOR_REACTION_S, PX4Gains
from ..physics.shaper import stopping_point
from ..state import Target
from .base import ACCEPTED, DENIED, TEMPORARILY_REJECTED, Autopilot
from .dialects import GUIDED, PX4 as PX4_DIALECT
from .events import FAILSAFE_ACTION_WORD, Px4Extras, events_for_statustext
from .params import PX4_DEFAULTS
from .px4_failsafe import FailsafeInputs, Px4Failsafe
from .setpoints import BODY_NED_POSITION

M = mavlink


class PX4(Autopilot):
    """PX4 main (SIH) as it was seen flying without RC."""

    DIALECT = PX4_DIALECT
    DEFAULT_PARAMS = PX4_DEFAULTS
    SYSID_PARAM = "MAV_SYS_ID"
    ALLOWS_FLOAT_MISSION_REQUESTS = False
    REFUSED = DENIED
    ARM_REFUSED = TEMPORARILY_REJECTED
    COMMAND_LONG_FRAME = M.MAV_FRAME_GLOBAL
    FENCE_BREACH_TEXT = "Geofence violation: approaching or outside geofence"
    ARMED_TEXT = "Armed by external command"
    LOCAL_FRAMES = frozenset({BODY_NED_POSITION})
    UNSUPPORTED_IDS = frozenset({M.MAVLINK_MSG_ID_FENCE_STATUS})  # PX4 sends no FENCE_STATUS

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._offboard_sp: Target | None = None  # the last offboard setpoint (proof of life)
        self.events = Px4Extras()
        self.offboard_failsafe = Px4Failsafe(
            set_mode=lambda m, r: self.set_mode(m, reason=r), disarm=lambda r: self._disarm_quietly(r),
            notify=lambda report: self.report("Failsafe activated", M.MAV_SEVERITY_CRITICAL, report))

    def _disarm_quietly(self, reason: str) -> None:
        self.disarm(reason)

    # --- reporting: STATUSTEXT to ground stations only, EVENTs to all ---------------------------
    def report(self, text: str, severity: int, report: str | None = None) -> None:
        """STATUSTEXT to ground-station links only, plus the EVENTs PX4 sends with it to all
        (sim/autopilot/events.py REPORTS[``report`` or ``text``])."""
        self._log_text(text)
        self.host.send(self._statustext(text, severity), only=self.host.is_gcs)
        for spec in events_for_statustext(report or text):
            self.host.send(self.events.event(spec, self.boot_ms(), self.dialect.custom_mode(self._mode)))

    def intended_mode(self) -> str:
        return self.offboard_failsafe.intended_mode(self._mode)

    def last_event_sequence(self) -> int:
        seq = self.events.sequence  # PX4 starts at 0 with nothing sent
        return (seq - 1) & 0xFFFF if seq else 0

    def extras_due(self, t: float) -> list[int]:
        return self.events.due(t)

    def on_request_event(self, msg: Any, src: tuple[int, int]) -> None:
        """Send the requested events again (or RESPONSE_EVENT_ERROR)."""
        for out in self.events.answer_request(msg.raw_payload, src):
            self.host.send(out)

    # --- modes and arming ----------------------------------------------------------------------
    def _guided_entry_target(self) -> Target | None:
        return self._offboard_sp

    def _shape_mode_command(self, cmd: dyn.Command) -> dyn.Command:
        # the AUTO modes fly the navigator's target through the flight task's smoothing; OFFBOARD
        # setpoints reach the position controller as they are
        if isinstance(cmd, (dyn.GoTo, dyn.Land)) and self._armed and self.dialect.behaviour(self._mode) != GUIDED:
            return replace(cmd, smooth=True)
        return cmd

    def _horizontal_stopping_point(self, pm: dyn.PointMass) -> tuple[float, float]:
        # the navigator's hold / land point: where its smoothed stop ends (fitted, sim/physics)
        g = PX4Gains.from_params(self.params)
        return stopping_point(pm.north_m, pm.east_m, pm.vn_mps, pm.ve_mps, g.accel_mps2, g.jerk_mps3,
                              PX4_NAVIGATOR_REACTION_S)

    def _rtl_altitude_param_m(self) -> float:
        return self.params.get("RTL_RETURN_ALT", 30.0)

    def _mode_changed(self, mode: str, reason: str) -> None:
        self.offboard_failsafe.on_mode_change(mode, reason)

    def _refuse_mode(self, behaviour: str) -> int | None:
        if behaviour == GUIDED and not self.setpoints_fresh(0.5):
            self.report("Switching to mode 'Offboard' is currently not possible", M.MAV_SEVERITY_CRITICAL)
            return TEMPORARILY_REJECTED
        return None

    def _takeoff_complete(self) -> None:
        if self._mode == "AUTO.TAKEOFF":
            self.set_mode("AUTO.LOITER", reason="takeoff complete")

    def _disarm_delay_s(self, behaviour: str) -> float | None:
        tg = self._target
        if behaviour == GUIDED and tg is not None and tg.kind == "pos" and tg.d < -0.5:
            return None  # offboard setpoint above ground: about to take off
        return self.params.get("COM_DISARM_LAND" if self._flew_since_arm else "COM_DISARM_PRFLT", 2.0)

    def _prearm_failure(self) -> str | None:
        # the injected fault is what PX4 SITL refused a companion with no GCS heartbeat for
        if self.faults.reject_arm:
            return "Preflight Fail: No connection to the GCS"
        if self.faults.gps_glitching(self.host.time_s):
            return "Preflight Fail: GPS Horizontal Position Error too high"
        if not self.dialect.allows_arming(self._mode):
            return "Preflight Fail: Mode not suitable for arming"
        if self._mode == "OFFBOARD" and not self.setpoints_fresh(0.5):
            return "Preflight Fail: No offboard signal"
        return None

    def _report_arm_refusal(self, reason: str) -> None:
        self.report(reason, M.MAV_SEVERITY_CRITICAL)
        # Commander.cpp: the refusal after the failing check
        self.report("Arming denied: Resolve system health failures first", M.MAV_SEVERITY_CRITICAL)

    def _disarmed_text(self, reason: str) -> str:
        """PX4's arm_disarm_reason_t word for why the mock disarmed."""
        if reason == "command":
            word = "external command"
        elif reason.startswith("auto disarm"):
            word = "landing" if "landing" in reason else "preflight inaction"
        else:
            word = "failsafe"
        return f"Disarmed by {word}"

    # --- guidance ------------------------------------------------------------------------------
    def _limit_params(self) -> tuple[float, float, float, float, float]:
        p = self.params
        return (p.get("MPC_XY_VEL_MAX", 5.0), p.get("MPC_Z_VEL_MAX_UP", 2.5), p.get("MPC_Z_VEL_MAX_DN", 1.5),
                p.get("MPC_ACC_HOR", 2.5), p.get("MPC_LAND_SPEED", 1.5))

    def _speed_override_applies(self) -> bool:
        # PX4's navigator and flight tasks take DO_CHANGE_SPEED (and ACK it) for missions, while
        # OFFBOARD setpoints go straight to the position controller, bounded by MPC_XY_VEL_MAX alone
        return self.dialect.behaviour(self._mode) != GUIDED

    # --- setpoints and commands ----------------------------------------------------------------
    def _accept_setpoint(self, tg: Target, use_pos: bool) -> None:
        self._last_setpoint_s = tg.t_s
        self._offboard_sp = tg
        if self._mode == "OFFBOARD":
            self._target = tg

    def takeoff_command(self, p7: float, frame: int) -> int:
        if math.isfinite(p7):
            alt = p7 - self.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else p7
        else:
            alt = self.params.get("MIS_TAKEOFF_ALT", 2.5)
        # PX4 accepts NAV_TAKEOFF while disarmed: the user's intended mode becomes AUTO.TAKEOFF
        # (Commander.cpp, VEHICLE_CMD_NAV_TAKEOFF) and the vehicle climbs once armed.
        if alt <= 0:
            return DENIED
        if position_problem(0.0, 0.0, -alt) is not None:
            self.refuse_target("takeoff altitude out of range")
            return DENIED
        if self._mode != "AUTO.TAKEOFF":
            self.set_mode("AUTO.TAKEOFF", reason="NAV_TAKEOFF")
        self.capture_hold()
        self._takeoff_alt_m = max(alt, -self.host.body.down_m)
        return ACCEPTED

    def _reposition_to(self, n: float, e: float, d: float, yaw: float | None, flags: float) -> int:
        self.set_mode("AUTO.LOITER", reason="DO_REPOSITION")
        self.hold_at(n, e, d)
        return ACCEPTED

    # --- failsafes -----------------------------------------------------------------------------
    def fence_action(self) -> int:
        return int(self.params.get("GF_ACTION", 0))

    def dialect_failsafes(self, t: float) -> None:
        # offboard loss -> AUTO.RTL -> back to OFFBOARD (sim/autopilot/px4_failsafe.py)
        self.offboard_failsafe.step(FailsafeInputs(t, self._mode, self._armed, self.host.body.on_ground,
                                                   self._last_setpoint_s, self.params.get("COM_OF_LOSS_T", 1.0),
                                                   int(self.params.get("COM_OBL_RC_ACT", 0))))

    def fence_breach_action(self, action: int) -> None:
        mode = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}.get(action)
        if mode is not None:  # failsafe/framework.cpp: geofence is a generic cause
            self.report("Failsafe activated", M.MAV_SEVERITY_CRITICAL, f"geofence: {FAILSAFE_ACTION_WORD[mode]}")
        elif action == 1:  # GF_ACTION 1 (warning): PX4 SIH sent commander_failsafe_enter_generic_warn
            self.report("Failsafe warning:", M.MAV_SEVERITY_WARNING)
        if action == 4:
            self.disarm("geofence terminate")
        if mode is not None:
            self.set_mode(mode, reason="fence breach")

    def gcs_loss_params(self) -> tuple[int, float]:
        return int(self.params.get("NAV_DLL_ACT", 0)), self.params.get("COM_DL_LOSS_T", 10.0)

    def report_gcs_failsafe(self) -> None:
        self.report("Failsafe activated", M.MAV_SEVERITY_CRITICAL, "GCS connection loss: switching to RTL")

    def gcs_loss_action(self, action: int) -> None:
        mode = {1: "AUTO.LOITER", 2: "AUTO.RTL", 3: "AUTO.LAND"}.get(action)
        if action in (5, 6):
            self.disarm("datalink loss")
        elif mode is not None:
            self.set_mode(mode, reason="GCS failsafe")

    def report_gcs_regained(self) -> None:
        self.report("GCS connection regained", M.MAV_SEVERITY_INFO)

    def is_gcs_heartbeat(self, msg: Any, src: tuple[int, int]) -> bool:
        return msg.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER) or msg.autopilot == M.MAV_AUTOPILOT_INVALID

    def battery_is_low(self) -> bool:
        return self.battery.remaining_pct / 100.0 <= self.params.get("BAT_LOW_THR", 0.15)

    def report_battery_low(self) -> None:
        self.report("Low battery level, return advised", M.MAV_SEVERITY_CRITICAL)

    def battery_action_param(self) -> int:
        return int(self.params.get("COM_LOW_BAT_ACT", 0))

    def battery_action(self, action: int) -> None:
        mode = {1: "AUTO.RTL", 2: "AUTO.LAND", 3: "AUTO.RTL"}.get(action)
        if mode is not None:
            self.set_mode(mode, reason="battery failsafe")

    def on_gps_glitch_edge(self, edge: str) -> None:
        # PX4's estimator check (a 25 m accuracy is over EKF2_REQ_EPH); it sends no "cleared" text
        if edge == "start":
            self.report("GPS Horizontal Position Error too high", M.MAV_SEVERITY_CRITICAL)
