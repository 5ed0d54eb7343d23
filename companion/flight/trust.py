"""Whether the vehicle's position estimate may be planned from (issue 9: never plan from a glitch).

:class:`PositionTrust` is fed the autopilot's messages and the measured positions, and answers
:meth:`~PositionTrust.reason` — ``None`` when the estimate is healthy, else why it is not. The
signals are those real autopilots send when GPS or the EKF goes wrong; each rule names the
source it was checked against (ArduPilot 4.7.0-dev, PX4 main of March 2026) and what their SITLs
were seen to send:

- GPS_RAW_INT ``fix_type`` below a 3D fix (both send the receiver's fix: ArduPilot GCS_Common
  ``send_gps_raw``, PX4 mavlink/streams/GPS_RAW_INT.hpp; 3 or more in SITL once ready);
- SYS_STATUS: the GPS sensor present and enabled but not healthy (ArduPilot GCS_Common's
  health bits; PX4 SYS_STATUS.hpp fills the GPS bit from its health report);
- EKF_STATUS_REPORT (ArduPilot): no absolute horizontal position, constant-position mode, or the
  GPS-glitching flag. ArduPilot's EKF3 sets ``const_pos_mode`` only while it has no position or
  velocity aiding at all (``PV_AidingMode == AID_NONE``, AP_NavEKF3_Outputs.cpp
  ``getFilterStatus``): then the position is a frozen guess, never one to plan from;
- ESTIMATOR_STATUS (PX4, where sent): no absolute horizontal position or the GPS-glitch flag.
  **Not** CONST_POS_MODE: PX4's ekf2 (since July 2024, EKF/ekf_helper.cpp ``get_ekf_soln_status``)
  raises it for ``fake_pos || valid_fake_pos || vehicle_at_rest`` — at rest on the ground beside a
  good GPS position (flags 0x3ff on PX4 SIH while it prints "Ready for takeoff!"; it clears ~0.3 s
  after arming). A fake position has no global position, so ``pos_horiz_abs`` is clear then and
  the missing POS_HORIZ_ABS already says it;
- STATUSTEXT "GPS Glitch or Compass error" (ArduCopter events.cpp ``gpsglitch_check``; cleared by
  "Glitch cleared"; PX4 sends no such text, its glitch is the ESTIMATOR_STATUS flag) — held for at most
  ``text_hold_s`` since a lost "cleared" text must not ground the flight forever;
- a jump: a new position farther from where the last one and its reported velocity predict
  than the vehicle's acceleration can explain (``jump_slack_m`` + ½·a·dt²). A jump keeps the
  estimate untrusted for ``settle_s``, and restarts the prediction from the new position.

Every other reason, once it clears, keeps the estimate untrusted for ``settle_s`` more: the
messages that clear it (ArduCopter's "Glitch cleared", a healthy EKF report) may come before the
position has returned to the truth, and that sample must not be planned from or counted as a
breach (a loopback flight counted one, 1 run in 4, on the last glitched position).

Times are vehicle seconds (the caller's clock, so a sped-up mock vehicle is judged the same);
positions are local ``(north_m, east_m)``. Pure: no I/O, no asyncio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

GPS_SENSOR = mav2.MAV_SYS_STATUS_SENSOR_GPS
_EKF_BAD = mav2.EKF_CONST_POS_MODE | mav2.EKF_GPS_GLITCHING | mav2.EKF_UNINITIALIZED
#: PX4: the glitch flag only; its CONST_POS_MODE also means "at rest" (see the module doc).
_EST_BAD = mav2.ESTIMATOR_GPS_GLITCH


@dataclass(frozen=True, slots=True)
class TrustConfig:
    """Thresholds (vehicle seconds, metres). ``recover_s``: how long the companion holds waiting for a
    healthy estimate before it gives up (exit 9)."""

    accel_mps2: float = 12.0
    jump_slack_m: float = 3.0
    settle_s: float = 3.0
    text_hold_s: float = 15.0
    recover_s: float = 30.0
    #: Samples further apart than this are not compared (a link outage is not a jump).
    max_gap_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("accel_mps2", "jump_slack_m", "settle_s", "text_hold_s", "recover_s", "max_gap_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")


class PositionTrust:
    """The position-health judge. One writer: the vehicle's telemetry listener."""

    def __init__(self, cfg: TrustConfig | None = None) -> None:
        self.cfg = cfg or TrustConfig()
        self.fix_type: int | None = None
        self.gps_unhealthy = False
        self.ekf_bad = False
        self.estimator_bad = False
        self.text_glitch_at: float | None = None
        self.jump_until = -math.inf
        self.jumps = 0
        self.last_jump_m = 0.0
        self._last: tuple[float, float, float, float, float] | None = None  # t, n, e, vn, ve
        self._bad_at = -math.inf  # vehicle time an input last left a (non-jump) reason standing
        self._bad = ""

    # ------------------------------------------------------------------ inputs
    def on_message(self, m, now_s: float) -> None:
        """Update from one autopilot message (any type; unrelated ones are ignored)."""
        was = self._standing(now_s)
        self._on_message(m, now_s)
        self._note(now_s, was)

    def _on_message(self, m, now_s: float) -> None:
        t = m.get_type()
        if t == "GPS_RAW_INT":
            self.fix_type = int(m.fix_type)
        elif t == "SYS_STATUS":
            present = m.onboard_control_sensors_present & GPS_SENSOR
            enabled = m.onboard_control_sensors_enabled & GPS_SENSOR
            self.gps_unhealthy = bool(present and enabled and not (m.onboard_control_sensors_health & GPS_SENSOR))
        elif t == "EKF_STATUS_REPORT":
            flags = int(m.flags)
            self.ekf_bad = bool(flags & _EKF_BAD) or not flags & mav2.EKF_POS_HORIZ_ABS
        elif t == "ESTIMATOR_STATUS":
            flags = int(m.flags)
            self.estimator_bad = bool(flags & _EST_BAD) or not flags & mav2.ESTIMATOR_POS_HORIZ_ABS
        elif t == "STATUSTEXT":
            text = (m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")).lower()
            if "glitch" in text:
                self.text_glitch_at = None if "clear" in text else now_s

    def _note(self, now_s: float, was: str | None) -> None:
        """After an input: remember when a reason other than a jump last stood — up to this input
        when it was standing before it (the settle rule)."""
        raw = self._standing(now_s)
        if raw is not None or was is not None:
            self._bad_at, self._bad = now_s, raw or was or ""

    def on_position(self, north_m: float, east_m: float, vn_mps: float, ve_mps: float, now_s: float) -> None:
        """A new measured position and velocity; detects jumps the vehicle cannot have flown."""
        self._note(now_s, None)  # a position changes no flag: what stands now is what stood
        last = self._last
        self._last = (now_s, north_m, east_m, vn_mps, ve_mps)
        if last is None:
            return
        t0, n0, e0, vn0, ve0 = last
        dt = now_s - t0
        if not (0.0 < dt <= self.cfg.max_gap_s):
            return
        err = math.hypot(north_m - (n0 + vn0 * dt), east_m - (e0 + ve0 * dt))
        if err > self.cfg.jump_slack_m + 0.5 * self.cfg.accel_mps2 * dt * dt:
            self.jumps += 1
            self.last_jump_m = math.hypot(north_m - n0, east_m - e0)
            self.jump_until = now_s + self.cfg.settle_s

    # ------------------------------------------------------------------ verdict
    def reason(self, now_s: float) -> str | None:
        """Why the estimate must not be planned from now, or None when it is healthy."""
        raw = self._standing(now_s)
        if raw is not None:
            return raw
        if now_s < self.jump_until:
            return f"position jumped {self.last_jump_m:.1f} m, more than the vehicle can fly"
        if now_s - self._bad_at < self.cfg.settle_s:
            return f"settling for {self.cfg.settle_s:g} s after: {self._bad}"
        return None

    def _standing(self, now_s: float) -> str | None:
        """The reasons the inputs say now (all but the jump)."""
        if self.fix_type is not None and self.fix_type < mav2.GPS_FIX_TYPE_3D_FIX:
            return f"GPS fix lost (GPS_RAW_INT fix type {self.fix_type})"
        if self.gps_unhealthy:
            return "GPS reported unhealthy (SYS_STATUS)"
        if self.ekf_bad:
            return "EKF has no trustworthy horizontal position (EKF_STATUS_REPORT)"
        if self.estimator_bad:
            return "estimator has no trustworthy horizontal position (ESTIMATOR_STATUS)"
        if self.text_glitch_at is not None and now_s - self.text_glitch_at < self.cfg.text_hold_s:
            return "the vehicle reported a GPS glitch (STATUSTEXT)"
        return None
