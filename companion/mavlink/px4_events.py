"""PX4's EVENT messages (MAVLink id 410): decoding and a table of the reasons worth naming.

PX4 sends its refusal reasons ("Arming denied: Resolve system health failures first", "No
connection to the ground control station", ...) as EVENT, not STATUSTEXT, to a companion (it
sends STATUSTEXT only where it hears a MAV_TYPE_GCS heartbeat). pymavlink 2.4's dialects do
not define EVENT, so it arrives as ``MAVLink_unknown``; :func:`decode_event` parses its payload
(wire order: id u32, event_time_boot_ms u32, sequence u16, destination_component u8,
destination_system u8, log_levels u8, arguments u8[40]; MAVLink 2 trims trailing zeros).

An event id is PX4's ``events::ID(name)``: the low 24 bits of the 32-bit FNV-1a hash of the
event's name, with the component id 1 ("autopilot") in the top 8 bits (:func:`px4_event_id`).
The texts come from PX4's sources; extend :data:`EVENTS` with :func:`event_spec` lines. An id
not in the table reads "PX4 event 0x%08x" (the full texts live in the component metadata
PX4 serves over MAVLink FTP, which the companion does not download).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

#: MAVLink message id of EVENT.
EVENT_MSG_ID = 410
_EVENT_LEN = 53
_EVENT_STRUCT = struct.Struct("<IIHBBB40s")

#: PX4 / MAVLink event log levels (the external level is the low nibble of ``log_levels``);
#: 0-7 are the MAV_SEVERITY values.
LOG_LEVELS = ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug", "protocol", "disabled")


def px4_event_id(name: str) -> int:
    """PX4's ``events::ID(name)``: 24-bit FNV-1a of the name | (1 << 24) (the autopilot component)."""
    h = 2166136261
    for c in name.encode():
        h = ((h ^ c) * 16777619) & 0xFFFFFFFF
    return (h & 0xFFFFFF) | (1 << 24)


@dataclass(frozen=True, slots=True)
class EventSpec:
    """One known event: its PX4 name, text with ``{1}``, ``{2}`` … placeholders (PX4's syntax,
    optionally ``{1:.1m}``: one decimal, unit m), and the struct format of its arguments."""

    name: str
    text: str
    args: str = ""
    enums: dict[int, dict[int, str]] = field(default_factory=dict)

    @property
    def id(self) -> int:
        return px4_event_id(self.name)


#: PX4 navigation states (``navigation_mode_t`` in events), for the placeholders that carry one.
NAV_STATES = {
    0: "Manual", 1: "Altitude", 2: "Position", 3: "Mission", 4: "Hold", 5: "Return", 6: "Position Slow",
    10: "Acro", 12: "Descend", 13: "Termination", 14: "Offboard", 15: "Stabilized", 17: "Takeoff",
    18: "Land", 19: "Follow Target", 20: "Precision Land", 21: "Orbit", 22: "VTOL Takeoff",
}

_SPECS = (
    # arming refusals (Commander / health and arming checks)
    EventSpec("commander_arm_denied_resolve_failures", "Arming denied: Resolve system health failures first"),
    EventSpec("check_rc_dl_no_dllink", "No connection to the ground control station"),
    EventSpec("check_modes_offboard_signal", "No offboard signal"),
    EventSpec("check_modes_global_pos", "No valid global position estimate"),
    EventSpec("check_modes_local_pos", "No valid local position estimate"),
    EventSpec("check_modes_home_position", "Home position not set"),
    EventSpec("check_modes_mission", "No valid mission available"),
    EventSpec("check_modes_manual_control", "No manual control input"),
    EventSpec("commander_arm_denied_throttle_center", "Arming denied: throttle above center"),
    EventSpec("commander_arm_denied_calibrating", "Arming denied: calibrating"),
    EventSpec("commander_transition_denied", "Arming state transition denied: {1} to {2}", "<BB"),
    # mode changes
    EventSpec("commander_modeswitch_not_avail", "Switching to mode '{2}' is currently not possible", "<IB",
              {2: NAV_STATES}),
    EventSpec("commander_rc_override", "Pilot took over using sticks"),
    EventSpec("commander_failsafe_enter_generic_hold", "Failsafe activated: switching to action {2} in {3} s", "<IBH"),
    # flight
    EventSpec("commander_takeoff_detected", "Takeoff detected"),
    EventSpec("commander_landing_detected", "Landing detected"),
    EventSpec("navigator_takeoff_default_alt", "Using default takeoff altitude: {1:.2m}", "<f"),
    EventSpec("navigator_mis_no_pos_lock", "Not yet ready for mission, no position lock"),
    EventSpec("navigator_reposition_outside_geofence", "Reposition is outside geofence"),
)

#: Names the mock vehicle (sim/events.py) uses where PX4's own are not modelled one to one: the
#: same hash scheme, so loopback flights show the mock's reasons. Kept apart from PX4's names.
_MOCK_SPECS = (
    EventSpec("arming_denied_health", "Arming denied: Resolve system health failures first"),
    EventSpec("arming_denied_gps_jump", "Arming denied: GPS position jump"),
    EventSpec("arming_denied_mode", "Arming denied: mode {1} not armable", "<I"),
    EventSpec("arming_denied_no_offboard", "Arming denied: no offboard setpoints"),
    EventSpec("offboard_not_available", "Switching to Offboard is currently not available"),
    EventSpec("takeoff_denied_disarmed", "Takeoff denied: disarmed"),
    EventSpec("disarming_denied_not_landed", "Disarming denied: not landed"),
    EventSpec("failsafe_offboard_lost", "Failsafe: offboard signal lost"),
    EventSpec("failsafe_datalink_lost", "Failsafe: no datalink"),
    EventSpec("datalink_regained", "Data link regained"),
    EventSpec("geofence_violated", "Geofence violated"),
    EventSpec("battery_low", "Low battery level!"),
    EventSpec("preflight_gps_jump", "Preflight Fail: GPS position jump"),
    EventSpec("armed_by_command", "Armed by external command"),
    EventSpec("disarmed", "Disarmed"),
)

#: Known events by id. Extend with ``EVENTS[spec.id] = spec``.
EVENTS: dict[int, EventSpec] = {s.id: s for s in (*_SPECS, *_MOCK_SPECS)}


@dataclass(frozen=True, slots=True)
class Px4Event:
    """One decoded EVENT. ``text`` is the table's text (arguments filled in) or "PX4 event 0x…"."""

    id: int
    event_time_boot_ms: int
    sequence: int
    log_levels: int
    arguments: bytes
    text: str
    src_system: int = 0
    src_component: int = 0
    destination_system: int = 0
    destination_component: int = 0

    @property
    def external_level(self) -> int:
        """Log level shown to the user (0 emergency … 7 debug, 8 protocol, 9 disabled)."""
        return self.log_levels & 0x0F

    @property
    def internal_level(self) -> int:
        return self.log_levels >> 4

    @property
    def name(self) -> str | None:
        spec = EVENTS.get(self.id)
        return spec.name if spec else None


_PLACEHOLDER = re.compile(r"\{(\d+)(?::([^}]*))?\}")


def event_text(event_id: int, arguments: bytes) -> str:
    """The user text of an event: the table's, with its arguments, else "PX4 event 0x%08x"."""
    spec = EVENTS.get(event_id)
    if spec is None:
        return f"PX4 event 0x{event_id:08x}"
    if not spec.args:
        return spec.text
    try:
        values = struct.unpack_from(spec.args, arguments.ljust(40, b"\0"))
    except struct.error:
        return spec.text

    def fill(m: re.Match[str]) -> str:
        i = int(m.group(1))
        if not 1 <= i <= len(values):
            return m.group(0)
        v = values[i - 1]
        if i in spec.enums:
            return spec.enums[i].get(v, str(v))
        fmt = m.group(2) or ""
        fm = re.fullmatch(r"\.(\d)(.*)", fmt)
        if fm and isinstance(v, (int, float)):
            unit = fm.group(2)
            return f"{v:.{fm.group(1)}f}" + (f" {unit}" if unit else "")
        return str(v)

    return _PLACEHOLDER.sub(fill, spec.text)


def decode_event(payload: bytes, src_system: int = 0, src_component: int = 0) -> Px4Event | None:
    """Decode an EVENT payload (trailing zeros trimmed by MAVLink 2 are restored); None if too long."""
    if len(payload) > _EVENT_LEN:
        return None
    eid, t_ms, seq, dcomp, dsys, levels, args = _EVENT_STRUCT.unpack(bytes(payload).ljust(_EVENT_LEN, b"\0"))
    return Px4Event(
        id=eid, event_time_boot_ms=t_ms, sequence=seq, log_levels=levels, arguments=args,
        text=event_text(eid, args), src_system=src_system, src_component=src_component,
        destination_system=dsys, destination_component=dcomp,
    )


def encode_event_payload(event_id: int, event_time_boot_ms: int = 0, sequence: int = 0, log_levels: int = 0x66,
                         arguments: bytes = b"", destination_system: int = 0, destination_component: int = 0) -> bytes:
    """The 53-byte EVENT payload (for tests and tools; the sender trims trailing zeros)."""
    return _EVENT_STRUCT.pack(event_id, event_time_boot_ms, sequence, destination_component, destination_system,
                              log_levels, bytes(arguments)[:40])
