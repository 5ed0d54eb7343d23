"""PX4's EVENT messages (MAVLink id 410): decoding and a table of the reasons worth naming.

PX4 sends its refusal reasons ("Arming denied: Resolve system health failures first", "No
connection to the ground control station", ...) as EVENT, not STATUSTEXT, to a companion (it
sends STATUSTEXT only where it hears a MAV_TYPE_GCS heartbeat). pymavlink 2.4's dialects do
not define EVENT, so it arrives as ``MAVLink_unknown``; :func:`decode_event` parses its payload
(wire order: id u32, event_time_boot_ms u32, sequence u16, destination_component u8,
destination_system u8, log_levels u8, arguments u8[40]; MAVLink 2 trims trailing zeros).

An event id is PX4's ``events::ID(name)``: the low 24 bits of the 32-bit FNV-1a hash of the
event's name, with the component id 1 ("autopilot") in the top 8 bits (:func:`px4_event_id`).
Texts and argument types come from PX4's own event metadata
(:mod:`companion.mavlink.px4_event_catalog`: every event PX4 main defines, 388 of them); an id
not in it reads "PX4 event 0x%08x".
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from companion.mavlink.px4_event_catalog import default_catalog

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


#: PX4's geofence violation reports (commander/HealthAndArmingChecks/checks/geofenceCheck.cpp): sent
#: as health reports while the vehicle is outside (or, with GF_PREDICT, about to leave) its fence.
GEOFENCE_BREACH_EVENTS = frozenset(
    px4_event_id(n) for n in ("check_gf_violation_custom_gf", "check_gf_violation_max_hor_dist",
                              "check_gf_violation_max_alt"))

#: PX4's failsafe reports (commander/failsafe/framework.cpp): the autopilot switched mode by itself.
FAILSAFE_EVENTS = frozenset(
    px4_event_id(n) for n in ("commander_failsafe_enter_generic", "commander_failsafe_enter",
                              "commander_failsafe_enter_generic_hold", "commander_failsafe_enter_hold",
                              "commander_failsafe_enter_autopilot_disengaged"))

#: PX4's generic arming refusal ("Arming denied: Resolve system health failures first"): the specific
#: reason is the health or arming check event sent beside it.
GENERIC_REFUSAL_EVENTS = frozenset(px4_event_id(n) for n in ("commander_arm_denied_resolve_failures",))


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
        spec = default_catalog().get(self.id)
        return spec.name if spec else None


def event_text(event_id: int, arguments: bytes) -> str:
    """The user text of an event (PX4's metadata, arguments filled in), else "PX4 event 0x%08x"."""
    return default_catalog().text(event_id, arguments)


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
