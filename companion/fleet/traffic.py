"""Crewed traffic from ADS-B: ADSB_VEHICLE messages (an autopilot forwards its receiver's
reports, ArduPilot from ADSB_TYPE) turned into moving obstacles of one member's world.

Each aircraft is a capsule from its reported position to where it will be ``traffic_lookahead_s``
later at its reported ground velocity, grown by ``traffic_radius_m`` — larger than a fleet
member's, as a crewed aircraft neither hears us nor stops. Reports without valid coordinates are
ignored, as are aircraft more than ``traffic_vertical_m`` above or below the vehicle and those not
heard for ``traffic_timeout_s`` (vehicle seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.fleet.config import FleetConfig
from companion.fleet.separation import Moving, capsule
from companion.geo.frames import LocalFrame


@dataclass(slots=True)
class Report:
    """The latest report of one aircraft: position (deg, m AMSL), ground velocity north/east (m/s),
    when it arrived (vehicle s)."""

    icao: int
    callsign: str
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_ne: tuple[float, float]
    t_s: float


class TrafficWatch:
    """Keeps the latest ADSB_VEHICLE per ICAO address; :meth:`obstacles` in a planning frame."""

    def __init__(self, cfg: FleetConfig) -> None:
        self.cfg = cfg
        self.reports: dict[int, Report] = {}
        self.received = 0

    def on_message(self, m, now_s: float) -> None:
        """Take one ADSB_VEHICLE (other messages are ignored)."""
        if m.get_type() != "ADSB_VEHICLE":
            return
        if not (m.flags & mav2.ADSB_FLAGS_VALID_COORDS):
            return
        speed = m.hor_velocity / 100.0 if m.flags & mav2.ADSB_FLAGS_VALID_VELOCITY else 0.0
        hdg = math.radians(m.heading / 100.0) if m.flags & mav2.ADSB_FLAGS_VALID_HEADING else 0.0
        alt = m.altitude / 1000.0 if m.flags & mav2.ADSB_FLAGS_VALID_ALTITUDE else math.nan
        cs = m.callsign.decode(errors="replace") if isinstance(m.callsign, bytes) else str(m.callsign)
        self.reports[int(m.ICAO_address)] = Report(int(m.ICAO_address), cs.strip("\x00 "), m.lat / 1e7, m.lon / 1e7, alt,
                                                   (speed * math.cos(hdg), speed * math.sin(hdg)), now_s)
        self.received += 1

    def obstacles(self, frame: LocalFrame, now_s: float, alt_amsl_m: float | None) -> list[Moving]:
        """Every aircraft heard within the timeout and (when both altitudes are known) within the
        vertical band, as a capsule in ``frame``."""
        cfg = self.cfg
        for k in [k for k, r in self.reports.items() if now_s - r.t_s > cfg.traffic_timeout_s]:
            del self.reports[k]
        out = []
        for r in sorted(self.reports.values(), key=lambda r: r.icao):
            if alt_amsl_m is not None and math.isfinite(r.alt_m) and abs(r.alt_m - alt_amsl_m) > cfg.traffic_vertical_m:
                continue
            p = frame.to_local(np.array([r.lat_deg]), np.array([r.lon_deg]))[0]
            # dead-reckoned to now, then stretched along its velocity
            v = np.asarray(r.vel_ne, dtype=float)
            p = p + v * max(0.0, now_s - r.t_s)
            shape, geom = capsule(p, p + v * cfg.traffic_lookahead_s, cfg.traffic_radius_m)
            out.append(Moving(f"traffic:{r.icao:06X}", shape, geom, "traffic"))
        return out
