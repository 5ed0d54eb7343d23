"""Failsafes: fence breach, GCS / datalink loss, low battery, and each dialect's own (PX4's offboard loss).

`Failsafes` owns the latches (battery reported low, GCS failsafe active, the last GCS heartbeat)
and runs on the physics step (simulated seconds); it acts through its autopilot's mode changes,
disarm and texts, with the dialect's parameters (FENCE_ACTION / GF_ACTION, FS_GCS_* / NAV_DLL_ACT,
BATT_* / COM_LOW_BAT_ACT), which the autopilot's dialect class reads.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from .base import Autopilot

log = logging.getLogger(__name__)

M = mavlink


class Failsafes:
    """The failsafes of one autopilot."""

    def __init__(self, ap: Autopilot):
        self._ap = ap
        self._battery_low = False
        self._gcs_last_hb_s: float | None = None
        self._gcs_failsafe = False

    @property
    def gcs_failsafe(self) -> bool:
        return self._gcs_failsafe

    def clear_gcs(self) -> None:
        """Disarmed: a GCS failsafe is over."""
        self._gcs_failsafe = False

    def gcs_heard(self, t: float) -> None:
        """A ground station's heartbeat at t."""
        self._gcs_last_hb_s = t
        if self._gcs_failsafe:
            self._gcs_failsafe = False
            self._ap.report_gcs_regained()

    def reset_battery(self) -> None:
        self._battery_low = False

    def step(self, t: float) -> None:
        """All failsafes for the physics step at simulated time t."""
        ap = self._ap
        ap.dialect_failsafes(t)
        self.battery()
        # GCS / companion link loss
        if self._gcs_last_hb_s is None or not ap.armed or ap.host.body.on_ground:
            return
        action, timeout = ap.gcs_loss_params()
        if action == 0 or self._gcs_failsafe or t - self._gcs_last_hb_s <= timeout:
            return
        self._gcs_failsafe = True
        ap.report_gcs_failsafe()
        ap.host.log_event({"event": "gcs_failsafe", "t_s": t, "action": action})
        ap.gcs_loss_action(action)

    def battery(self) -> None:
        ap = self._ap
        if self._battery_low or not ap.battery_is_low():
            return
        self._battery_low = True
        ap.report_battery_low()
        ap.host.log_event({"event": "battery_low", "t_s": ap.host.time_s,
                           "remaining_pct": ap.battery.remaining_pct})
        if not ap.armed or ap.host.body.on_ground:
            return
        ap.battery_action(ap.battery_action_param())

    def on_breach(self, b: Any) -> None:
        ap = self._ap
        fence = ap.fence
        log.info("fence breach #%d at t=%.2f s (%.1f, %.1f) %s", fence.breach_count, b.time_s, b.north_m,
                 b.east_m, b.zone)
        ap.host.log_event({"event": "breach", "t_s": b.time_s, "north_m": b.north_m, "east_m": b.east_m,
                           "zone": b.zone, "kind": b.kind, "breach_count": fence.breach_count})
        ap.report(ap.FENCE_BREACH_TEXT, M.MAV_SEVERITY_CRITICAL)
        ap.host.send_message_id(M.MAVLINK_MSG_ID_FENCE_STATUS)
        if not ap.armed or ap.host.body.on_ground:
            return
        ap.fence_breach_action(ap.fence_action())
