"""Zone breaches as the vehicle reports them and as the measured track shows them (issue 9).

A flight is judged by the vehicle's truth, not by the companion's belief: :class:`BreachWatch`
counts

- the rise of FENCE_STATUS ``breach_count`` over its first value this flight (ArduPilot streams
  it; PX4 does not);
- breach reports in the vehicle's texts — ArduPilot's STATUSTEXT ("Fence Breached", "Polygon fence
  breached") and PX4's geofence EVENTs (``check_gf_violation_custom_gf`` "Geofence violation:
  approaching or outside geofence", and the maximum distance / altitude ones: PX4 sends STATUSTEXT
  only to ground stations) — counted once per report, since a report may come with or without
  FENCE_STATUS. A PX4 EVENT is judged by its id, never by its words;
- entries of the measured track into a raw (not inflated) zone or out of the operating area —
  only for positions the companion trusts (a GPS glitch moves the estimate, not the vehicle).

``count`` is the largest of the three (they describe the same breaches from different sides).
Any breach makes the flight's exit code :data:`~companion.flight.errors.EXIT_BREACH`.
"""

from __future__ import annotations

import logging
import re

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.mavlink.px4_events import GEOFENCE_BREACH_EVENTS

log = logging.getLogger(__name__)

_BREACH_TEXT = re.compile(r"(fence|geofence).*(breach|violat)|(breach|violat).*(fence|geofence)", re.IGNORECASE)


def is_breach_text(text: str) -> bool:
    """True for an autopilot's breach report (not for its "cleared" / "disabled" follow-ups)."""
    t = text.lower()
    return bool(_BREACH_TEXT.search(t)) and "clear" not in t and "disabl" not in t


def is_breach_report(vt) -> bool:
    """A :class:`~companion.mavlink.texts.VehicleText` that reports a breach: a PX4 EVENT by its id
    (:data:`~companion.mavlink.px4_events.GEOFENCE_BREACH_EVENTS`), a STATUSTEXT by its words."""
    if vt.event_id is not None:
        return vt.event_id in GEOFENCE_BREACH_EVENTS
    return is_breach_text(vt.text)


class BreachWatch:
    """Counts breaches of the raw zones ``raw`` (an :class:`ObstacleSet` with no margin)."""

    def __init__(self, raw: ObstacleSet, target: tuple[int, int] | None = None) -> None:
        self.raw = raw
        self.target = target
        self.fence_status_first: int | None = None
        self.fence_status_count = 0
        self.statustext_count = 0
        self.track_count = 0
        self.texts: list[str] = []
        self._inside = False
        self.first_track_breach_ne: tuple[float, float] | None = None

    @property
    def count(self) -> int:
        return max(self.fence_status_count, self.statustext_count, self.track_count)

    def on_message(self, m) -> None:
        """A link listener: FENCE_STATUS from the vehicle."""
        if self.target is not None and (m.get_srcSystem(), m.get_srcComponent()) != self.target:
            return
        if m.get_type() == "FENCE_STATUS":
            n = int(m.breach_count)
            if self.fence_status_first is None:
                self.fence_status_first = n
            self.fence_status_count = max(self.fence_status_count, n - self.fence_status_first)

    def on_text(self, vt) -> None:
        """A text listener (:class:`companion.mavlink.texts.VehicleText`: STATUSTEXT or PX4 EVENT)."""
        if self.target is not None and (vt.src_system, vt.src_component) != self.target:
            return
        if is_breach_report(vt):
            self.statustext_count += 1
            self.texts.append(vt.text)
            log.error("the vehicle reports a breach: %s", vt.text)

    def on_position(self, ne: np.ndarray) -> bool:
        """A trusted measured position (2,); True when it is a new entry into a raw zone."""
        p = np.asarray(ne, dtype=float).reshape(1, 2)
        inside = bool(self.raw.point_violations(p)[0] > 0)
        entered = inside and not self._inside
        self._inside = inside
        if entered:
            self.track_count += 1
            if self.first_track_breach_ne is None:
                self.first_track_breach_ne = (float(p[0, 0]), float(p[0, 1]))
            log.error("the measured track entered a zone at (%.1f, %.1f)", p[0, 0], p[0, 1])
        return entered

    def summary(self) -> dict:
        return {"breaches": self.count, "fence_status": self.fence_status_count,
                "statustext": self.statustext_count, "track": self.track_count}
