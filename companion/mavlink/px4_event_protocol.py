"""PX4's events protocol on the receiving side: missed EVENTs asked for again, and CURRENT_MODE.

PX4 numbers its EVENT messages (410) per component and keeps the last ones; CURRENT_EVENT_SEQUENCE
(411, 0.5 Hz) carries the newest sequence. A receiver that sees a gap — an EVENT whose sequence
skips, or a CURRENT_EVENT_SEQUENCE ahead of the last EVENT it got — sends REQUEST_EVENT (412) for
the missing range and PX4 sends them again (mavlink_events.cpp ``handle_request_event``; an event
no longer kept is answered by RESPONSE_EVENT_ERROR, 413). So a failsafe that fired and ended
inside a link outage ("Failsafe activated: switching to RTL", then OFFBOARD again) is still
reported once the link is back. CURRENT_MODE (436, 0.5 Hz on PX4) carries the displayed mode and
the user's intended one: during a failsafe they differ.

pymavlink's ardupilotmega dialect defines none of 411/412/413 and 436, so they are packed and
parsed here (CRC_EXTRA from common.xml: REQUEST_EVENT 33). Pure bookkeeping; no I/O.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

CURRENT_EVENT_SEQUENCE_ID = 411
REQUEST_EVENT_ID = 412
CURRENT_MODE_ID = 436
_REQUEST_EVENT_CRC_EXTRA = 33
#: A jump in sequence larger than this is a restart of the sender, not lost events.
MAX_GAP = 64
#: The same range is asked for again only after this long (s).
REQUEST_AGAIN_S = 1.0


class RequestEvent(mav2.MAVLink_message):
    """REQUEST_EVENT (412): first_sequence u16, last_sequence u16, target_system u8, target_component u8."""

    def __init__(self, target_system: int, target_component: int, first: int, last: int) -> None:
        super().__init__(REQUEST_EVENT_ID, "REQUEST_EVENT")
        self._fieldnames: list[str] = []
        self.first_sequence, self.last_sequence = first & 0xFFFF, last & 0xFFFF
        self.target_system, self.target_component = target_system, target_component
        self._payload = struct.pack("<HHBB", self.first_sequence, self.last_sequence, target_system, target_component)

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, _REQUEST_EVENT_CRC_EXTRA, self._payload, force_mavlink1=False)


@dataclass(frozen=True, slots=True)
class CurrentMode:
    """CURRENT_MODE (436): the mode shown, the mode the user asked for, MAV_STANDARD_MODE."""

    custom_mode: int
    intended_custom_mode: int
    standard_mode: int
    src_system: int
    src_component: int


def decode_current_mode(payload: bytes, src_system: int, src_component: int) -> CurrentMode | None:
    if len(payload) > 9:
        return None
    custom, intended, std = struct.unpack("<IIB", bytes(payload).ljust(9, b"\0"))
    return CurrentMode(custom, intended, std, src_system, src_component)


def decode_current_event_sequence(payload: bytes) -> int | None:
    if len(payload) > 3:
        return None
    seq, _flags = struct.unpack("<HB", bytes(payload).ljust(3, b"\0"))
    return int(seq)


class EventSequence:
    """One sender's event sequence: which events were missed, and the ranges to ask for."""

    def __init__(self) -> None:
        self.last: int | None = None        # the newest sequence the sender is known to have sent
        self.missed = 0
        self.recovered = 0
        self._wanted: dict[int, float] = {}  # missing sequence -> when it was last asked for

    def on_event(self, seq: int, now_s: float) -> tuple[int, int] | None:
        """An EVENT arrived; the range (first, last) to ask for if it skipped some."""
        if seq in self._wanted:
            del self._wanted[seq]
            self.recovered += 1
            return None
        return self._newest(seq, (seq - 1) & 0xFFFF, now_s)

    def on_current(self, seq: int, now_s: float) -> tuple[int, int] | None:
        """CURRENT_EVENT_SEQUENCE: the sender's newest sequence. The range to ask for: events it
        sent that never came, or (every REQUEST_AGAIN_S) those asked for and still missing."""
        if self.last is None:
            self.last = seq  # what was sent before we listened is not ours to recover
            return None
        return self._newest(seq, seq, now_s) or self._again(now_s)

    def _newest(self, seq: int, end: int, now_s: float) -> tuple[int, int] | None:
        last = self.last
        if last is None:
            self.last = seq
            return None
        ahead = (seq - last) & 0xFFFF
        if ahead == 0 or ahead >= 0x8000:
            return None  # nothing new, or an old (re-sent) one
        self.last = seq
        if ahead > MAX_GAP:
            self._wanted.clear()  # the sender restarted: start again from here
            return None
        first = (last + 1) & 0xFFFF
        n = (end - first + 1) & 0xFFFF
        if n == 0 or n > MAX_GAP:
            return None
        for k in range(n):
            self._wanted[(first + k) & 0xFFFF] = now_s
        self.missed += n
        return first, end

    def _again(self, now_s: float) -> tuple[int, int] | None:
        due = sorted(q for q, t in self._wanted.items() if now_s - t >= REQUEST_AGAIN_S)
        if not due:
            return None
        if due[-1] - due[0] > MAX_GAP:  # the range wraps past 0xffff: ask for one at a time
            due = due[:1]
        for q in due:
            self._wanted[q] = now_s
        return due[0], due[-1]

    @property
    def missing(self) -> int:
        return len(self._wanted)
