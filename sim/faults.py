"""Fault injection for the mock vehicle's link and sensors: loss, latency, outages, rejected arming, GPS glitch.

Pure state plus a seeded numpy Generator; the vehicle asks it, per datagram, whether to drop or delay.
Times are simulated seconds; latency is wall-clock milliseconds (it models the network).

A GPS glitch shows the signals a real autopilot shows (issue 9), for GPS_GLITCH_DURATION_S: the
reported position is offset by GPS_GLITCH_OFFSET_NE_M; GPS_RAW_INT degrades to a 2D fix with
HDOP 5 and 5 satellites (`gps_fix`); the EKF report (`ekf_status`: ArduPilot EKF_STATUS_REPORT,
PX4 ESTIMATOR_STATUS) loses its absolute horizontal position, raises the GPS-glitch flag and shows
test ratios above 1 and a 25 m horizontal accuracy; `glitch_edge` tells the vehicle when to send
ArduCopter's "GPS Glitch or Compass error" / "Glitch cleared" STATUSTEXTs (events.cpp gpsglitch_check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GPS_GLITCH_DURATION_S = 10.0
GPS_GLITCH_OFFSET_NE_M = (15.0, 15.0)

# EKF_STATUS_FLAGS / ESTIMATOR_STATUS_FLAGS share these bit values (common.xml / ardupilotmega.xml).
EST_ATTITUDE, EST_VELOCITY_HORIZ, EST_VELOCITY_VERT = 1, 2, 4
EST_POS_HORIZ_REL, EST_POS_HORIZ_ABS, EST_POS_VERT_ABS = 8, 16, 32
EST_CONST_POS_MODE, EST_PRED_POS_HORIZ_REL, EST_PRED_POS_HORIZ_ABS = 128, 256, 512
EKF_GPS_GLITCHING = 32768        # EKF_STATUS_FLAGS (ArduPilot)
ESTIMATOR_GPS_GLITCH = 1024      # ESTIMATOR_STATUS_FLAGS (PX4)
EST_POS_VERT_AGL = 64
EST_HEALTHY = (EST_ATTITUDE | EST_VELOCITY_HORIZ | EST_VELOCITY_VERT | EST_POS_HORIZ_REL | EST_POS_HORIZ_ABS
               | EST_POS_VERT_ABS | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS)  # 831, what ArduCopter SITL reports
#: PX4 ekf2 adds a valid terrain estimate (POS_VERT_AGL) and, at rest, CONST_POS_MODE: ekf2's
#: ``get_ekf_soln_status`` sets const_pos_mode for ``vehicle_at_rest`` too. PX4 SIH reports 0x3ff on
#: the ground and 0x37f in flight; the bit clears ~0.34 s after arming.
PX4_EXTRA_FLAGS = EST_POS_VERT_AGL
PX4_AT_REST_CLEARS_AFTER_ARM_S = 0.34


@dataclass(frozen=True, slots=True)
class GpsFix:
    """GPS_RAW_INT quality fields."""

    fix_type: int          # GPS_FIX_TYPE: 3 = 3D, 2 = 2D
    eph_cm: int            # HDOP * 100
    epv_cm: int            # VDOP * 100
    satellites: int


@dataclass(frozen=True, slots=True)
class EstimatorHealth:
    """What the EKF reports: flags (EKF_STATUS_FLAGS bits) plus test ratios / accuracies."""

    flags: int             # without the dialect's glitch bit (see ekf_flags / estimator_flags)
    glitching: bool
    velocity_ratio: float
    pos_horiz_ratio: float
    pos_vert_ratio: float
    mag_ratio: float
    pos_horiz_accuracy_m: float
    pos_vert_accuracy_m: float

    @property
    def ekf_flags(self) -> int:
        """EKF_STATUS_REPORT.flags (ArduPilot)."""
        return self.flags | (EKF_GPS_GLITCHING if self.glitching else 0)

    def estimator_flags(self, at_rest: bool) -> int:
        """ESTIMATOR_STATUS.flags (PX4 ekf2): CONST_POS_MODE while the vehicle is at rest."""
        return (self.flags | PX4_EXTRA_FLAGS | (ESTIMATOR_GPS_GLITCH if self.glitching else 0)
                | (EST_CONST_POS_MODE if at_rest else 0))


GPS_OK = GpsFix(fix_type=3, eph_cm=80, epv_cm=120, satellites=14)
GPS_GLITCHED = GpsFix(fix_type=2, eph_cm=500, epv_cm=800, satellites=5)
EKF_OK = EstimatorHealth(EST_HEALTHY, False, 0.05, 0.03, 0.04, 0.02, 0.5, 0.8)
EKF_GLITCHED = EstimatorHealth(EST_HEALTHY & ~(EST_POS_HORIZ_ABS | EST_PRED_POS_HORIZ_ABS), True,
                               0.6, 1.5, 0.1, 0.02, 25.0, 1.0)


@dataclass(slots=True)
class Faults:
    """Mutable fault settings (owned by one vehicle)."""

    loss: float = 0.0
    latency_ms: float = 0.0
    outages_s: list[tuple[float, float]] = field(default_factory=list)  # (start_s, end_s) simulated
    reject_arm: bool = False
    gps_glitch_at_s: float | None = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    _glitch_was: bool = False

    def set(self, loss: float | None = None, latency_ms: float | None = None) -> None:
        if loss is not None:
            if not (0.0 <= loss <= 1.0):
                raise ValueError(f"loss must be in [0, 1], got {loss}")
            self.loss = float(loss)
        if latency_ms is not None:
            if not (math.isfinite(latency_ms) and latency_ms >= 0.0):
                raise ValueError(f"latency_ms must be >= 0, got {latency_ms}")
            self.latency_ms = float(latency_ms)

    def drop(self) -> bool:
        """True if this datagram is lost."""
        return self.loss > 0.0 and float(self.rng.random()) < self.loss

    def in_outage(self, t_s: float) -> bool:
        return any(start <= t_s < end for start, end in self.outages_s)

    def add_outage(self, start_s: float, duration_s: float) -> None:
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"outage duration must be > 0, got {duration_s}")
        self.outages_s.append((float(start_s), float(start_s) + float(duration_s)))

    def gps_offset_ne_m(self, t_s: float) -> tuple[float, float]:
        """Error added to the reported (not the true) position during a GPS glitch."""
        t0 = self.gps_glitch_at_s
        if t0 is not None and t0 <= t_s < t0 + GPS_GLITCH_DURATION_S:
            return GPS_GLITCH_OFFSET_NE_M
        return (0.0, 0.0)

    def start_gps_glitch(self, t_s: float) -> None:
        """(Re)start the GPS glitch at simulated time t_s (one glitch at a time)."""
        if not (math.isfinite(t_s) and t_s >= 0):
            raise ValueError(f"glitch start must be >= 0, got {t_s}")
        self.gps_glitch_at_s = float(t_s)

    def gps_glitching(self, t_s: float) -> bool:
        return self.gps_offset_ne_m(t_s) != (0.0, 0.0)

    def gps_fix(self, t_s: float) -> GpsFix:
        """GPS_RAW_INT quality at simulated time t_s."""
        return GPS_GLITCHED if self.gps_glitching(t_s) else GPS_OK

    def estimator_health(self, t_s: float) -> EstimatorHealth:
        """EKF health at simulated time t_s (EKF_STATUS_REPORT / ESTIMATOR_STATUS)."""
        return EKF_GLITCHED if self.gps_glitching(t_s) else EKF_OK

    def glitch_edge(self, t_s: float) -> str | None:
        """"start" when a glitch began since the last call, "end" when it cleared, else None."""
        now = self.gps_glitching(t_s)
        if now == self._glitch_was:
            return None
        self._glitch_was = now
        return "start" if now else "end"
