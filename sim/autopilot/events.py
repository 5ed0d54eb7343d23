"""PX4's onboard-link extras: EVENT (410) messages, the ids ardupilotmega lacks, GCS-only STATUSTEXT.

Real PX4 sends STATUSTEXT on a link only while it hears a MAV_TYPE_GCS heartbeat there; its
refusal reasons arrive as EVENT messages (id 410) on every link, and the onboard link also
carries LINK_NODE_STATUS (8), TIME_ESTIMATE_TO_TARGET (380), CURRENT_EVENT_SEQUENCE (411) and
CURRENT_MODE (436) — about 2.8 messages/s that pymavlink's ardupilotmega dialect does not know.

pymavlink 2.4 defines none of 8/380/410/411 (development.xml has 436 only), so the frames are
packed here by hand through pymavlink's own framing (`MAVLink_message._pack`: MAVLink 2 header,
zero-trimmed payload, X.25 CRC with the message's CRC_EXTRA, signing if enabled). The CRC_EXTRA
values are those of mavgen for the common.xml / development.xml definitions (EVENT 160,
CURRENT_EVENT_SEQUENCE 106, LINK_NODE_STATUS 117, TIME_ESTIMATE_TO_TARGET 232, CURRENT_MODE 193).

Event ids follow PX4's scheme, (namespace << 24) | (FNV-1a-32(name) & 0xFFFFFF) with the px4
namespace 1. The mock sends only events PX4 main sends, under PX4's names (:data:`REPORTS`); their
texts are those of PX4's event metadata, listed in docs/sim.md.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import x25crc

MSG_ID_LINK_NODE_STATUS = 8
MSG_ID_TIME_ESTIMATE_TO_TARGET = 380
MSG_ID_EVENT = 410
MSG_ID_CURRENT_EVENT_SEQUENCE = 411
MSG_ID_CURRENT_MODE = 436

CRC_EXTRA: dict[int, int] = {
    MSG_ID_LINK_NODE_STATUS: 117,
    MSG_ID_TIME_ESTIMATE_TO_TARGET: 232,
    MSG_ID_EVENT: 160,
    MSG_ID_CURRENT_EVENT_SEQUENCE: 106,
    MSG_ID_CURRENT_MODE: 193,
    413: 77,  # RESPONSE_EVENT_ERROR
}

# Stream rates (Hz, simulated) of the extra messages: 1 + 1 + 0.5 + 0.5 = 3 per second (PX4
# mavlink_main.cpp configures CURRENT_MODE at 0.5 Hz on the onboard link).
EXTRA_RATES_HZ: dict[int, float] = {
    MSG_ID_LINK_NODE_STATUS: 1.0,
    MSG_ID_TIME_ESTIMATE_TO_TARGET: 1.0,
    MSG_ID_CURRENT_EVENT_SEQUENCE: 0.5,
    MSG_ID_CURRENT_MODE: 0.5,
}
MSG_ID_REQUEST_EVENT = 412
MSG_ID_RESPONSE_EVENT_ERROR = 413
#: Events kept for REQUEST_EVENT (PX4's mavlink_events.h keeps a small ring of recent events).
EVENTS_KEPT = 20
MAV_EVENT_ERROR_REASON_UNAVAILABLE = 0

# Log levels (external = low nibble, internal = high nibble) as in libevents.
LEVEL_CRITICAL, LEVEL_ERROR, LEVEL_WARNING, LEVEL_NOTICE, LEVEL_INFO = 2, 3, 4, 5, 6
PX4_NAMESPACE = 1


def fnv1a_32(text: str) -> int:
    """32-bit FNV-1a hash of the UTF-8 text."""
    h = 0x811C9DC5
    for b in text.encode("utf-8"):
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def event_id(name: str, namespace: int = PX4_NAMESPACE) -> int:
    """PX4-style event id: namespace in the top byte, a 24-bit hash of the event name below."""
    return (namespace & 0xFF) << 24 | (fnv1a_32(name) & 0xFFFFFF)


#: PX4's arguments as the mock fills them: every mode (navigation_mode_group_t), the "system" health
#: component index (health reports carry both first), and the enums' values it uses.
ALL_MODES = 0xFFFFFFFF
OFFBOARD_MODES = 16384   # navigation_mode_group_t bit of Offboard, as PX4 SIH sent it
HEALTH_SYSTEM = 20       # health_component_t index of "system" (PX4 SIH: check_gf_violation_custom_gf [.., 20])
ACTION_HOLD, ACTION_RTL, ACTION_LAND = 5, 6, 7          # failsafe_action_t
CAUSE_GCS_LOSS = 2                                       # failsafe_cause_t
BY_EXTERNAL_COMMAND, BY_LANDING, BY_PREFLIGHT_INACTION, BY_FAILSAFE = 4, 6, 7, 14  # arm_disarm_reason_t
#: failsafe_action_t's words for the modes PX4's failsafes switch to.
FAILSAFE_ACTION_WORD = {"AUTO.LOITER": "Hold", "AUTO.RTL": "RTL", "AUTO.LAND": "Land"}
NAV_OFFBOARD = 7                                         # navigation_mode_t
MODE = "mode"  # an argument the vehicle fills with its custom mode (the user's intended mode)


@dataclass(frozen=True, slots=True)
class EventSpec:
    """One PX4 event the mock sends: PX4's name (hashed into the id), the text of PX4's event metadata,
    the log level, and the arguments (struct format, values; :data:`MODE` is the vehicle's custom mode)."""

    name: str
    text: str
    level: int
    args_format: str = ""
    args: tuple[Any, ...] = ()

    @property
    def id(self) -> int:
        return event_id(self.name)


def _check(name: str, text: str, modes: int = ALL_MODES) -> EventSpec:
    """A health / arming check report (modes, health component index first, as PX4's Report sends)."""
    return EventSpec(name, text, LEVEL_ERROR, "<IB", (modes, HEALTH_SYSTEM))


_GENERIC_REFUSAL = EventSpec("commander_arm_denied_resolve_failures",
                             "Arming denied: Resolve system health failures first", LEVEL_CRITICAL)


def _failsafe(action: int) -> EventSpec:
    return EventSpec("commander_failsafe_enter_generic", "Failsafe activated: switching to {2}", LEVEL_CRITICAL,
                     "<IB", (MODE, action))


#: What PX4 sends as EVENTs beside each STATUSTEXT the mock's PX4 dialect says (PX4 sends the text
#: to ground-station links only, the events to every link). Names and texts are PX4 main's
#: (commander/Commander.cpp, commander/failsafe/framework.cpp, commander/HealthAndArmingChecks/
#: checks/*.cpp); a refusal sends the specific check first, then the generic refusal — as PX4 does
#: when the health report precedes the "Arming denied" event. Checked against PX4's metadata in
#: tests/sim/test_px4_events.py.
REPORTS: dict[str, tuple[EventSpec, ...]] = {
    "Preflight Fail: No connection to the GCS": (
        _check("check_rc_dl_no_dllink", "No connection to the ground control station"), _GENERIC_REFUSAL),
    "Preflight Fail: GPS Horizontal Position Error too high": (
        _check("check_estimator_gps_hor_pos_err_too_high", "GPS Horizontal Position Error too high"),
        _GENERIC_REFUSAL),
    "Preflight Fail: Mode not suitable for arming": (
        _check("check_modes_cannot_takeoff", "Mode not suitable for arming"), _GENERIC_REFUSAL),
    "Preflight Fail: No offboard signal": (
        _check("check_modes_offboard_signal", "No offboard signal"), _GENERIC_REFUSAL),
    "Switching to mode 'Offboard' is currently not possible": (
        EventSpec("commander_modeswitch_not_avail", "Switching to mode '{2}' is currently not possible",
                  LEVEL_CRITICAL, "<IB", (MODE, NAV_OFFBOARD)),),
    "Disarming denied: not landed": (
        EventSpec("commander_disarm_denied_not_landed", "Disarming denied: not landed", LEVEL_CRITICAL),),
    # a failsafe: STATUSTEXT "Failsafe activated", the EVENT names the action; an offboard loss (PX4
    # SIH offboard_loss_3s) reports the failing check first
    **{f"offboard loss: {w}": (_check("check_modes_offboard_signal", "No offboard signal", OFFBOARD_MODES),
                               _failsafe(a)) for w, a in (("RTL", ACTION_RTL), ("Hold", ACTION_HOLD), ("Land", ACTION_LAND))},
    **{f"geofence: {w}": (_failsafe(a),) for w, a in (("RTL", ACTION_RTL), ("Hold", ACTION_HOLD), ("Land", ACTION_LAND))},
    "Failsafe warning:": (EventSpec("commander_failsafe_enter_generic_warn", "Failsafe warning:", LEVEL_WARNING,
                                    "<I", (MODE,)),),
    "GCS connection loss: switching to RTL": (
        EventSpec("commander_failsafe_enter", "{3}: switching to {2}", LEVEL_CRITICAL, "<IBB",
                  (MODE, ACTION_RTL, CAUSE_GCS_LOSS)),),
    "GCS connection regained": (EventSpec("commander_dl_regained", "GCS connection regained", LEVEL_INFO),),
    "Geofence violation: approaching or outside geofence": (
        _check("check_gf_violation_custom_gf", "Geofence violation: approaching or outside geofence"),),
    "Low battery level, return advised": (
        EventSpec("commander_failsafe_enter_low_bat", "Low battery level, return advised", LEVEL_WARNING),),
    "GPS Horizontal Position Error too high": (
        _check("check_estimator_gps_hor_pos_err_too_high", "GPS Horizontal Position Error too high"),),
    "Armed by external command": (
        EventSpec("commander_armed_by", "Armed by {1}", LEVEL_INFO, "<B", (BY_EXTERNAL_COMMAND,)),),
    "Disarmed by landing": (EventSpec("commander_disarmed_by", "Disarmed by {1}", LEVEL_INFO, "<B", (BY_LANDING,)),),
    "Disarmed by preflight inaction": (
        EventSpec("commander_disarmed_by", "Disarmed by {1}", LEVEL_INFO, "<B", (BY_PREFLIGHT_INACTION,)),),
    "Disarmed by failsafe": (EventSpec("commander_disarmed_by", "Disarmed by {1}", LEVEL_INFO, "<B", (BY_FAILSAFE,)),),
    "Disarmed by external command": (
        EventSpec("commander_disarmed_by", "Disarmed by {1}", LEVEL_INFO, "<B", (BY_EXTERNAL_COMMAND,)),),
}

#: Every event the mock can send (for docs/sim.md and the metadata check).
EVENTS: tuple[EventSpec, ...] = tuple({s.name: s for specs in REPORTS.values() for s in specs}.values())


def events_for_statustext(text: str) -> tuple[EventSpec, ...]:
    """The EVENTs PX4 sends with one of its STATUSTEXTs (none for a text it sends alone)."""
    return REPORTS.get(text, ())


#: CRC_EXTRA of the ids the vehicle reads raw (common.xml): REQUEST_EVENT.
RX_CRC_EXTRA: dict[int, int] = {MSG_ID_REQUEST_EVENT: 33}


def raw_frame(frame: bytes) -> tuple[int, bytes, tuple[int, int]] | None:
    """(message id, payload, (sysid, compid)) of a MAVLink 2 frame the ardupilotmega codec does not
    know, if it is one of :data:`RX_CRC_EXTRA` with a good checksum; None otherwise."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return None
    n = frame[1]
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    extra = RX_CRC_EXTRA.get(msg_id)
    if extra is None or len(frame) < 12 + n:
        return None
    crc = x25crc(frame[1:10 + n])
    crc.accumulate(bytes([extra]))
    if crc.crc != (frame[10 + n] | frame[11 + n] << 8):
        return None
    return msg_id, bytes(frame[10:10 + n]), (frame[5], frame[6])


class RawMessage(mavlink.MAVLink_message):
    """A message the ardupilotmega codec does not define, framed by pymavlink from a ready payload."""

    def __init__(self, msg_id: int, name: str, payload: bytes):
        super().__init__(msg_id, name)
        self._raw_payload = bytes(payload)
        self._fieldnames: list[str] = []
        self._crc_extra = CRC_EXTRA[msg_id]

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self._crc_extra, self._raw_payload, force_mavlink1=False)


def pack_event(spec: EventSpec, sequence: int, time_boot_ms: int, custom_mode: int = 0,
               destination: tuple[int, int] = (0, 0)) -> RawMessage:
    """EVENT (410): id, event_time_boot_ms, sequence, destination_component, destination_system,
    log_levels, arguments[40] (wire order)."""
    args = tuple(custom_mode if a == MODE else a for a in spec.args)
    arg_bytes = struct.pack(spec.args_format, *args) if spec.args_format else b""
    arg_bytes = arg_bytes[:40].ljust(40, b"\0")
    levels = (spec.level << 4) | spec.level
    payload = struct.pack("<IIHBBB", spec.id, time_boot_ms & 0xFFFFFFFF, sequence & 0xFFFF,
                          destination[1], destination[0], levels) + arg_bytes
    return RawMessage(MSG_ID_EVENT, "EVENT", payload)


def pack_current_event_sequence(sequence: int, flags: int = 0) -> RawMessage:
    return RawMessage(MSG_ID_CURRENT_EVENT_SEQUENCE, "CURRENT_EVENT_SEQUENCE",
                      struct.pack("<HB", sequence & 0xFFFF, flags))


def pack_link_node_status(time_us: int, sent: int, received: int) -> RawMessage:
    """LINK_NODE_STATUS (8): timestamp, tx_rate, rx_rate, messages_sent, messages_received, messages_lost,
    rx_parse_err, tx_overflows, rx_overflows, tx_buf, rx_buf."""
    payload = struct.pack("<QIIIIIHHHBB", time_us, 0, 0, sent & 0xFFFFFFFF, received & 0xFFFFFFFF, 0, 0, 0, 0, 0, 0)
    return RawMessage(MSG_ID_LINK_NODE_STATUS, "LINK_NODE_STATUS", payload)


def pack_time_estimate_to_target(safe_return_s: int = -1, land_s: int = -1) -> RawMessage:
    """TIME_ESTIMATE_TO_TARGET (380): safe_return, land, mission_next_item, mission_end, commanded_action."""
    return RawMessage(MSG_ID_TIME_ESTIMATE_TO_TARGET, "TIME_ESTIMATE_TO_TARGET",
                      struct.pack("<iiiii", safe_return_s, land_s, -1, -1, -1))


def pack_current_mode(custom_mode: int, intended_custom_mode: int, standard_mode: int = 0) -> RawMessage:
    """CURRENT_MODE (436): custom_mode, intended_custom_mode, standard_mode."""
    return RawMessage(MSG_ID_CURRENT_MODE, "CURRENT_MODE",
                      struct.pack("<IIB", custom_mode & 0xFFFFFFFF, intended_custom_mode & 0xFFFFFFFF, standard_mode))


class GcsPeers:
    """Which peer addresses have identified as a ground station (MAV_TYPE_GCS heartbeat)."""

    def __init__(self) -> None:
        self._types: dict[Any, int] = {}

    def note_heartbeat(self, addr: Any, mav_type: int) -> None:
        self._types[addr] = int(mav_type)

    def is_gcs(self, addr: Any) -> bool:
        return self._types.get(addr) == mavlink.MAV_TYPE_GCS


class Px4Extras:
    """EVENT sequence numbering and the schedule of PX4's extra streams (simulated time)."""

    def __init__(self) -> None:
        self.sequence = 0
        self._next_due: dict[int, float] = {mid: 0.0 for mid in EXTRA_RATES_HZ}
        self.sent: dict[int, int] = {mid: 0 for mid in CRC_EXTRA}
        self._kept: dict[int, RawMessage] = {}
        self.resent = 0

    def event(self, spec: EventSpec, time_boot_ms: int, custom_mode: int = 0) -> RawMessage:
        msg = pack_event(spec, self.sequence, time_boot_ms, custom_mode)
        self._kept[self.sequence] = msg
        self._kept.pop((self.sequence - EVENTS_KEPT) & 0xFFFF, None)
        self.sequence = (self.sequence + 1) & 0xFFFF
        self.sent[MSG_ID_EVENT] += 1
        return msg

    def answer_request(self, payload: bytes, requester: tuple[int, int]) -> list[RawMessage]:
        """REQUEST_EVENT (412: first_sequence, last_sequence, target_system, target_component): the
        kept events again, or RESPONSE_EVENT_ERROR for one no longer kept (mavlink_events.cpp)."""
        first, last, _ts, _tc = struct.unpack("<HHBB", bytes(payload).ljust(6, b"\0")[:6])
        n = ((last - first) & 0xFFFF) + 1
        out: list[RawMessage] = []
        for k in range(min(n, EVENTS_KEPT)):
            q = (first + k) & 0xFFFF
            msg = self._kept.get(q)
            if msg is not None:
                out.append(msg)
                self.resent += 1
            else:
                oldest = min(self._kept, default=self.sequence)
                out.append(RawMessage(MSG_ID_RESPONSE_EVENT_ERROR, "RESPONSE_EVENT_ERROR",
                                      struct.pack("<HHBBB", q, oldest, requester[0], requester[1],
                                                  MAV_EVENT_ERROR_REASON_UNAVAILABLE)))
        return out

    def due(self, t_s: float) -> list[int]:
        """Ids of the extra streams due at simulated time t_s (each rescheduled one period on)."""
        out = []
        for mid, hz in EXTRA_RATES_HZ.items():
            if t_s + 1e-9 >= self._next_due[mid]:
                period = 1.0 / hz
                nxt = self._next_due[mid] + period
                self._next_due[mid] = nxt if nxt > t_s else t_s + period
                self.sent[mid] += 1
                out.append(mid)
        return out

    def current_event_sequence(self) -> RawMessage:
        # the sequence of the last event sent (PX4 starts at 0 with nothing sent)
        return pack_current_event_sequence((self.sequence - 1) & 0xFFFF if self.sequence else 0)
