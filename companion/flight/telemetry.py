"""The vehicle's telemetry: the :class:`VehicleState` snapshot and what is measured from it.

The telemetry listener (:meth:`VehicleTelemetry._on_message`, a link listener) is the only writer of
:class:`VehicleState`; it takes positions, modes and reports only from the locked autopilot component.
Measured position: LOCAL_POSITION_NED (x, y) when the planning origin is the EKF origin, else
GLOBAL_POSITION_INT converted into the planning frame (:class:`~companion.geo.frames.LocalFrame`).

Proximity sensing (:meth:`VehicleTelemetry.attach_sensors`, only when a flight senses): the
planning-frame position (with its ``time_boot_ms``) and ATTITUDE's yaw go into a
:class:`~companion.sensing.pose.PoseHistory`, and OBSTACLE_DISTANCE / DISTANCE_SENSOR from the
autopilot (or the named components of its system: a companion computer) go to the sensing feed.
"""

from __future__ import annotations

import collections
import logging
import math
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.breach import is_breach_report
from companion.flight.dialects import ARDUPILOT, Dialect
from companion.flight.errors import NotReady
from companion.flight.target_ledger import TargetLedger
from companion.flight.trust import PositionTrust, TrustConfig
from companion.flight.wind_watch import tilt_ne_of, tilt_of
from companion.geo.frames import LocalFrame
from companion.mavlink.link import Link
from companion.mavlink.px4_events import FAILSAFE_EVENTS
from companion.sensing.pose import PoseHistory
from companion.sensing.sensed_world import FEED_TYPES

log = logging.getLogger("companion.flight.vehicle")  # the Vehicle's log records keep their name

LANDED_ON_GROUND = mav2.MAV_LANDED_STATE_ON_GROUND
#: A silence from the vehicle at least this long (vehicle seconds) is an outage: telemetry streams at
#: >= 10 Hz, so even 30 % loss leaves gaps well below it.
OUTAGE_GAP_S = 0.7
#: What autopilots say when a link-loss failsafe fires (PX4 "Failsafe: offboard signal lost" / "no
#: datalink", ArduPilot "GCS Failsafe"); "... Cleared" / "regained" are not matched.
FAILSAFE_TEXT = re.compile(r"failsafe(?!.*clear)|signal lost|no datalink", re.IGNORECASE)
#: PX4's failsafe EVENT names the action it takes ("Failsafe activated: switching to RTL",
#: commander_failsafe_enter_generic): the mode it switched to, for the mode history — a short RTL
#: inside a link outage shows in no HEARTBEAT and perhaps no CURRENT_MODE (0.5 Hz), only here.
FAILSAFE_ACTION = re.compile(r"switching to (\w+)")
FAILSAFE_ACTION_MODES = {"RTL": "AUTO.RTL", "Hold": "AUTO.LOITER", "Land": "AUTO.LAND"}


@dataclass(slots=True)
class VehicleState:
    """The latest telemetry. Written only by :meth:`VehicleTelemetry._on_message` (the Vehicle's listener)."""

    mode: str | None = None
    custom_mode: int | None = None
    #: The autopilot's own figure of its horizontal position error (m): PX4 ESTIMATOR_STATUS
    #: ``pos_horiz_accuracy``, ArduPilot GPS_RAW_INT ``h_acc``; None until one is heard.
    pos_accuracy_m: float | None = None
    armed: bool = False
    system_status: int | None = None
    heartbeat_monotonic: float | None = None
    heartbeats: int = 0
    rx_monotonic: float | None = None                        # any message from the autopilot
    #: The latest outage: (last message before it, first message after it), monotonic seconds.
    last_outage: tuple[float, float] | None = None
    #: The mode of the first HEARTBEAT after :attr:`last_outage` (None until it arrives).
    mode_after_outage: str | None = None
    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, from the position source
    #: The lean from the vertical (rad), from ATTITUDE's roll and pitch; None until one is heard.
    tilt_rad: float | None = None
    #: The lean as a vector over the ground (rad towards north, towards east): where the thrust pushes.
    tilt_ne_rad: tuple[float, float] | None = None
    attitude_monotonic: float | None = None
    local_ned: tuple[float, float, float] | None = None      # (north_m, east_m, down_m) from the EKF origin
    local_monotonic: float | None = None
    global_position: tuple[float, float, float, float] | None = None  # (lat_deg, lon_deg, alt_amsl_m, rel_alt_m)
    global_monotonic: float | None = None
    home: tuple[float, float, float] | None = None          # (lat_deg, lon_deg, alt_amsl_m)
    ekf_origin: tuple[float, float, float] | None = None    # (lat_deg, lon_deg, alt_amsl_m)
    landed_state: int | None = None
    fence_breaches: int | None = None
    statustexts: collections.deque = field(default_factory=lambda: collections.deque(maxlen=32))


class VehicleTelemetry:
    """The telemetry half of :class:`~companion.flight.vehicle.Vehicle`: the listener and the measurements."""

    def __init__(self, link: Link, trust: TrustConfig | None = None) -> None:
        self.link = link
        self.state = VehicleState()
        self.dialect: Dialect = ARDUPILOT
        self.target: tuple[int, int] | None = None
        self.frame: LocalFrame | None = None
        self.origin_source: str | None = None
        self.time_scale = 1.0  # vehicle seconds per wall second (the mock's speedup)
        #: Whether the position estimate may be planned from (GPS/EKF health, jumps).
        self.trust = PositionTrust(trust)
        self._await_hb_after_outage = False
        #: When the vehicle last said one of its link-loss failsafes fired ("Failsafe: offboard signal
        #: lost", "GCS Failsafe" ...), monotonic s — its own word that a mode change is the link's doing.
        self.last_failsafe_text: float | None = None
        #: The vehicle's latest breach report (monotonic s, its text): a mode change right after it is
        #: the autopilot's geofence action (PX4 GF_ACTION, ArduPilot FENCE_ACTION), not a pilot.
        self.last_breach_report: tuple[float, str] | None = None
        #: Proximity sensing (attach_sensors): the pose history, the readings' sink, and the other
        #: components of the vehicle's system whose sensor messages are accepted.
        self.pose: PoseHistory | None = None
        self.sensor_sink: Callable[[Any, float], None] | None = None
        self.sensor_components: frozenset[int] = frozenset()
        #: The targets sent that the vehicle may still be flying to (companion/flight/target_ledger.py).
        self.targets = TargetLedger()
        self._remove = link.add_listener(self._on_message)
        self._remove_text = link.add_text_listener(self._on_text)
        self._remove_mode = link.add_mode_listener(self._on_current_mode)
        #: What the autopilot said of its mode, in order: (monotonic s, mode, intended mode, source)
        #: from HEARTBEAT, CURRENT_MODE (PX4: the mode shown and the user's intended one — they
        #: differ during a failsafe) and failsafe EVENTs (re-requested after an outage, so an
        #: excursion that began and ended inside it is still seen). ``on_mode_note`` is told of each.
        self.mode_history: collections.deque[tuple[float, str | None, str | None, str]] = collections.deque(maxlen=256)
        self.on_mode_note: Callable[[dict], None] | None = None

    def vehicle_time_s(self, monotonic_s: float | None = None) -> float:
        """Vehicle seconds (wall seconds times the mock's speedup) of a monotonic time (default now)."""
        return (time.monotonic() if monotonic_s is None else monotonic_s) * self.time_scale

    def attach_sensors(self, pose: PoseHistory, sink: Callable[[Any, float], None], components=()) -> None:
        """Record the pose history and hand sensor messages (and their arrival, vehicle seconds) to ``sink``."""
        self.pose, self.sensor_sink, self.sensor_components = pose, sink, frozenset(components)

    def detach_sensors(self) -> None:
        self.pose, self.sensor_sink, self.sensor_components = None, None, frozenset()

    def _on_message(self, m) -> None:
        if self.sensor_sink is not None and self.target is not None and m.get_type() in FEED_TYPES:
            # Readings from the autopilot, or from a named component of the same system (a companion
            # sending OBSTACLE_DISTANCE): a stranger on the link cannot clear what the sensors see.
            src = (m.get_srcSystem(), m.get_srcComponent())
            if src == self.target or (src[0] == self.target[0] and src[1] in self.sensor_components):
                self.sensor_sink(m, time.monotonic() * self.time_scale)
        # Positions, modes and reports only from the locked autopilot component (sysid AND compid):
        # another component or system on the link can neither move our idea of the vehicle nor its mode.
        if self.target is None or (m.get_srcSystem(), m.get_srcComponent()) != self.target:
            return
        t = m.get_type()
        s = self.state
        now = time.monotonic()
        if s.rx_monotonic is not None and (now - s.rx_monotonic) * self.time_scale >= OUTAGE_GAP_S:
            s.last_outage = (s.rx_monotonic, now)
            s.mode_after_outage = None
            self._await_hb_after_outage = True
        s.rx_monotonic = now
        now_v = now * self.time_scale
        self.trust.on_message(m, now_v)
        if t == "HEARTBEAT":
            s.heartbeat_monotonic = now
            s.heartbeats += 1
            s.custom_mode = m.custom_mode
            s.mode = self.dialect.decode_mode(m.custom_mode) if m.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
            s.armed = bool(m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
            last = self.mode_history[-1] if self.mode_history else None
            if last is None or last[1] != s.mode:
                self._note_mode(s.mode, last[2] if last is not None and last[3] == "CURRENT_MODE" else s.mode,
                                "HEARTBEAT")
            s.system_status = m.system_status
            if self._await_hb_after_outage:
                s.mode_after_outage = s.mode
                self._await_hb_after_outage = False
        elif t == "LOCAL_POSITION_NED":
            s.local_ned = (m.x, m.y, m.z)
            s.local_monotonic = now
            if self.origin_source == "GPS_GLOBAL_ORIGIN":
                s.velocity_ned = (m.vx, m.vy, m.vz)
                self.trust.on_position(m.x, m.y, m.vx, m.vy, now_v)
                if self.pose is not None:
                    self.pose.add_position(m.time_boot_ms * 1e-3, m.x, m.y, m.vx, m.vy)
        elif t == "GLOBAL_POSITION_INT":
            s.global_position = (m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.relative_alt / 1000.0)
            s.global_monotonic = now
            if self.frame is not None and self.origin_source != "GPS_GLOBAL_ORIGIN":
                vn, ve = m.vx / 100.0, m.vy / 100.0
                s.velocity_ned = (vn, ve, m.vz / 100.0)
                ne = self.frame.to_local(np.array([m.lat / 1e7]), np.array([m.lon / 1e7]))[0]
                self.trust.on_position(float(ne[0]), float(ne[1]), vn, ve, now_v)
                if self.pose is not None:
                    self.pose.add_position(m.time_boot_ms * 1e-3, float(ne[0]), float(ne[1]), vn, ve)
        elif t == "ATTITUDE":
            s.tilt_rad = tilt_of(float(m.roll), float(m.pitch))
            s.tilt_ne_rad = tilt_ne_of(float(m.roll), float(m.pitch), float(m.yaw))
            s.attitude_monotonic = now
            if self.pose is not None:
                self.pose.add_yaw(m.time_boot_ms * 1e-3, m.yaw)
        elif t == "HOME_POSITION":
            s.home = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        elif t == "GPS_GLOBAL_ORIGIN":
            s.ekf_origin = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        elif t == "EXTENDED_SYS_STATE":
            s.landed_state = m.landed_state
        elif t == "ESTIMATOR_STATUS":
            acc = float(m.pos_horiz_accuracy)
            if math.isfinite(acc) and acc > 0:
                s.pos_accuracy_m = acc
        elif t == "GPS_RAW_INT" and not self.dialect.is_px4:
            h_acc = int(getattr(m, "h_acc", 0) or 0)  # MAVLink 2 extension, mm; 0 = not known
            if h_acc > 0:
                s.pos_accuracy_m = h_acc / 1000.0
        elif t == "FENCE_STATUS":
            s.fence_breaches = m.breach_count
        elif t in ("POSITION_TARGET_LOCAL_NED", "POSITION_TARGET_GLOBAL_INT"):
            self._on_target_report(m, t, now_v)
        elif t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
            s.statustexts.append((now, m.severity, text.rstrip("\x00")))
            log.info("vehicle: %s", text)

    def _on_target_report(self, m, t: str, now_v: float) -> None:
        """The target the vehicle applies (its position bits, planning frame) retires the ones sent before it."""
        if m.type_mask & 0x7:  # position ignored: a velocity or acceleration target
            return
        if t == "POSITION_TARGET_LOCAL_NED":
            if self.origin_source != "GPS_GLOBAL_ORIGIN":
                return  # LOCAL_NED is relative to the EKF origin, which is then not the planning origin
            ne = np.array([m.x, m.y], dtype=float)
        else:
            if self.frame is None:
                return
            ne = self.frame.to_local(np.array([m.lat_int / 1e7]), np.array([m.lon_int / 1e7]))[0]
        self.targets.reported(ne, now_v)

    def _on_text(self, vt) -> None:
        if self.target is not None and (vt.src_system, vt.src_component) != self.target:
            return
        if vt.source == "EVENT" and vt.event_id in FAILSAFE_EVENTS:
            action = FAILSAFE_ACTION.search(vt.text)
            mode = FAILSAFE_ACTION_MODES.get(action.group(1)) if action else None
            self._note_mode(mode, mode, "EVENT", vt.text)
        if is_breach_report(vt):
            self.last_breach_report = (vt.monotonic_s, vt.text)
        elif FAILSAFE_TEXT.search(vt.text) and not self._breach_recent(vt.monotonic_s):
            self.last_failsafe_text = vt.monotonic_s

    def _breach_recent(self, now_monotonic: float, window_s: float = 5.0) -> bool:
        """A breach report within ``window_s`` vehicle seconds: PX4's "Failsafe activated: switching to
        Hold" after it is its geofence action, not a link-loss failsafe."""
        b = self.last_breach_report
        return b is not None and now_monotonic - b[0] <= window_s / max(self.time_scale, 1e-9)

    def latest_statustext(self, since_monotonic: float = 0.0) -> str:
        """The newest reason the vehicle gave since ``since_monotonic``: a STATUSTEXT or, from PX4 (which
        sends STATUSTEXT only to ground stations), a decoded EVENT; "" if none."""
        text = self.link.latest_text(since_monotonic, max_severity=mav2.MAV_SEVERITY_WARNING)
        if text:
            return text
        for t, _sev, text in reversed(self.state.statustexts):
            if t >= since_monotonic:
                return text
        return ""

    def heartbeat_age_s(self) -> float:
        hb = self.state.heartbeat_monotonic
        return math.inf if hb is None else time.monotonic() - hb

    def link_age_s(self) -> float:
        """Seconds since anything (heartbeat or telemetry) arrived from the autopilot."""
        t = self.state.rx_monotonic
        return math.inf if t is None else time.monotonic() - t

    def _choose_origin(self) -> None:
        s = self.state
        if s.ekf_origin is not None:
            self.frame = LocalFrame(*s.ekf_origin)
            self.origin_source = "GPS_GLOBAL_ORIGIN"
        else:
            assert s.home is not None
            self.frame = LocalFrame(*s.home)
            self.origin_source = "HOME_POSITION"
        log.info("local origin %s: %.7f %.7f %.1f m", self.origin_source, self.frame.lat_deg, self.frame.lon_deg, self.frame.alt_m)

    def position_ne(self) -> np.ndarray:
        """Measured horizontal position (2,) ``[north_m, east_m]`` in the planning frame."""
        s = self.state
        if self.origin_source == "GPS_GLOBAL_ORIGIN" and s.local_ned is not None:
            return np.array(s.local_ned[:2], dtype=float)
        if s.global_position is None or self.frame is None:
            raise NotReady("no position yet")
        return self.frame.to_local(np.array([s.global_position[0]]), np.array([s.global_position[1]]))[0]

    def altitude_m(self) -> float:
        """Measured altitude above home (m)."""
        s = self.state
        if s.global_position is not None:
            return s.global_position[3]
        if s.local_ned is not None:
            return -s.local_ned[2]
        return 0.0

    def position_age_s(self) -> float:
        t = self.state.local_monotonic if self.origin_source == "GPS_GLOBAL_ORIGIN" else self.state.global_monotonic
        return math.inf if t is None else time.monotonic() - t

    def is_landed(self) -> bool:
        s = self.state
        return (s.landed_state == LANDED_ON_GROUND) or (not s.armed and self.altitude_m() < 0.5)

    def close(self) -> None:
        self._remove()
        self._remove_text()
        self._remove_mode()

    def _note_mode(self, mode: str | None, intended: str | None, source: str, text: str = "") -> None:
        last = self.mode_history[-1] if self.mode_history else None
        if not text and last is not None and (last[1], last[2]) == (mode, intended):
            return
        self.mode_history.append((time.monotonic(), mode, intended, source))
        if self.on_mode_note is not None:
            note = {"mode": mode, "intended": intended, "source": source, **({"text": text} if text else {})}
            try:
                self.on_mode_note(note)
            except Exception:
                log.exception("mode note failed")

    def _on_current_mode(self, cm) -> None:
        """CURRENT_MODE (436) from the locked autopilot: the mode shown and the one the user intends."""
        if self.target is None or (cm.src_system, cm.src_component) != self.target:
            return
        self._note_mode(self.dialect.decode_mode(cm.custom_mode), self.dialect.decode_mode(cm.intended_custom_mode),
                        "CURRENT_MODE")
