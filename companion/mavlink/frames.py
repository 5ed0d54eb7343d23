"""Raw MAVLink frames the ardupilotmega codec does not know: header fields and CRC check.

pymavlink's ``decode`` returns ``MAVLink_unknown`` for a message id outside the dialect
*before* it checks the CRC (it cannot: the CRC includes a per-message "CRC extra" byte). PX4
sends several such ids on a companion link (8 LINK_NODE_STATUS, 380 TIME_ESTIMATE_TO_TARGET,
410 EVENT, 411 CURRENT_EVENT_SEQUENCE, 436 CURRENT_MODE). To tell them from line noise, the CRC
extra comes from :data:`EXTRA_CRC` (ids missing from pymavlink 2.4's dialects, values from the
MAVLink C headers) or from pymavlink's ``all`` dialect, imported on first need.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

#: CRC extra of messages PX4 sends that pymavlink's dialects (2.4.x) lack.
EXTRA_CRC: dict[int, int] = {
    8: 117,  # LINK_NODE_STATUS
    380: 232,  # TIME_ESTIMATE_TO_TARGET
    410: 160,  # EVENT
    411: 106,  # CURRENT_EVENT_SEQUENCE
    412: 33,  # REQUEST_EVENT
    413: 77,  # RESPONSE_EVENT_ERROR
}

_V2_HEADER = 10
_V1_HEADER = 6
_SIG_LEN = 13


@dataclass(frozen=True, slots=True)
class FrameHeader:
    """The header of one raw frame (MAVLink 1 or 2)."""

    msg_id: int
    seq: int
    src_system: int
    src_component: int
    signed: bool
    payload: bytes


def parse_header(msgbuf: bytes | bytearray) -> FrameHeader | None:
    """Header and payload of a whole frame, or None if it is too short to be one."""
    if len(msgbuf) >= _V2_HEADER + 2 and msgbuf[0] == mavlink2.PROTOCOL_MARKER_V2:
        signed = bool(msgbuf[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
        plen = msgbuf[1]
        if len(msgbuf) != _V2_HEADER + plen + 2 + (_SIG_LEN if signed else 0):
            return None
        msg_id = msgbuf[7] | (msgbuf[8] << 8) | (msgbuf[9] << 16)
        return FrameHeader(msg_id, msgbuf[4], msgbuf[5], msgbuf[6], signed, bytes(msgbuf[_V2_HEADER:_V2_HEADER + plen]))
    if len(msgbuf) >= _V1_HEADER + 2 and msgbuf[0] == mavlink2.PROTOCOL_MARKER_V1:
        plen = msgbuf[1]
        if len(msgbuf) != _V1_HEADER + plen + 2:
            return None
        return FrameHeader(msgbuf[5], msgbuf[2], msgbuf[3], msgbuf[4], False, bytes(msgbuf[_V1_HEADER:_V1_HEADER + plen]))
    return None


@functools.cache
def _all_dialect_crc() -> dict[int, int]:
    from pymavlink.dialects.v20 import all as all_dialect

    return {mid: cls.crc_extra for mid, cls in all_dialect.mavlink_map.items()}


def crc_extra(msg_id: int) -> int | None:
    """The CRC extra byte of ``msg_id``, or None if no known dialect defines it."""
    if msg_id in EXTRA_CRC:
        return EXTRA_CRC[msg_id]
    return _all_dialect_crc().get(msg_id)


def crc_ok(msgbuf: bytes | bytearray, header: FrameHeader) -> bool | None:
    """True/False if the frame's CRC is right/wrong; None if its message id is unknown everywhere."""
    extra = crc_extra(header.msg_id)
    if extra is None:
        return None
    hlen = _V2_HEADER if msgbuf[0] == mavlink2.PROTOCOL_MARKER_V2 else _V1_HEADER
    end = hlen + len(header.payload)
    crc = mavlink2.x25crc(bytes(msgbuf[1:end]))
    crc.accumulate(bytes([extra]))
    return crc.crc == (msgbuf[end] | (msgbuf[end + 1] << 8))
