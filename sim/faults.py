"""Fault injection for the mock vehicle's link and sensors: loss, latency, outages, rejected arming, GPS glitch.

Pure state plus a seeded numpy Generator; the vehicle asks it, per datagram, whether to drop or delay.
Times are simulated seconds; latency is wall-clock milliseconds (it models the network).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GPS_GLITCH_DURATION_S = 10.0
GPS_GLITCH_OFFSET_NE_M = (15.0, 15.0)


@dataclass(slots=True)
class Faults:
    """Mutable fault settings (owned by one vehicle)."""

    loss: float = 0.0
    latency_ms: float = 0.0
    outages_s: list[tuple[float, float]] = field(default_factory=list)  # (start_s, end_s) simulated
    reject_arm: bool = False
    gps_glitch_at_s: float | None = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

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

    def gps_glitching(self, t_s: float) -> bool:
        return self.gps_offset_ne_m(t_s) != (0.0, 0.0)
