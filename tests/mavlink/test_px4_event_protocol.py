"""PX4's events protocol on the companion's side: a gap in the EVENT sequence is asked for again
(REQUEST_EVENT), and the mock answers as PX4 does (the kept events again, else RESPONSE_EVENT_ERROR)."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.mavlink.px4_event_protocol import REQUEST_AGAIN_S, EventSequence, RequestEvent, decode_current_mode


def test_a_skipped_event_is_asked_for_once_then_again_until_it_comes():
    q = EventSequence()
    assert q.on_event(4, 0.0) is None            # the first one heard
    assert q.on_event(5, 0.1) is None
    assert q.on_event(8, 0.2) == (6, 7)          # 6 and 7 never came
    assert q.missed == 2 and q.missing == 2
    assert q.on_current(8, 0.5) is None          # asked for just now
    assert q.on_event(6, 0.6) is None and q.recovered == 1
    assert q.on_current(8, 0.2 + REQUEST_AGAIN_S) == (7, 7)   # 7 is still missing
    assert q.on_event(7, 1.3) is None and q.missing == 0


def test_current_event_sequence_ahead_of_the_last_event_means_events_were_lost():
    q = EventSequence()
    assert q.on_current(10, 0.0) is None          # before we listened: not ours to recover
    assert q.on_current(12, 1.0) == (11, 12)      # sent during an outage
    assert q.on_event(11, 1.1) is None and q.on_event(12, 1.1) is None and q.missing == 0


def test_wrap_and_restart():
    q = EventSequence()
    q.on_event(0xFFFE, 0.0)
    assert q.on_event(1, 0.1) == (0xFFFF, 0)      # across the wrap
    q2 = EventSequence()
    q2.on_event(500, 0.0)
    assert q2.on_event(3, 0.1) is None            # far back: the sender restarted
    assert q2.on_event(4, 0.2) is None


def test_request_event_frame_and_the_mocks_answer():
    from sim.autopilot.events import EVENTS, Px4Extras, raw_frame

    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
    frame = RequestEvent(1, 1, 0, 2).pack(mav)
    msg_id, payload, src = raw_frame(frame)
    assert (msg_id, src) == (412, (255, 191)) and struct.unpack("<HHBB", payload) == (0, 2, 1, 1)
    bad = bytearray(frame)
    bad[11] ^= 0xFF
    assert raw_frame(bytes(bad)) is None            # a broken checksum is not a request
    px = Px4Extras()
    sent = [px.event(EVENTS[0], 1000), px.event(EVENTS[1], 1100)]
    out = px.answer_request(payload, src)
    assert out[:2] == sent and out[2]._raw_payload[:2] == struct.pack("<H", 2)  # 2 was never sent: an error
    assert [m.get_msgId() for m in out] == [410, 410, 413]


def test_current_mode_decodes_shown_and_intended():
    cm = decode_current_mode(struct.pack("<IIB", 4 << 16 | 5 << 24, 6 << 16, 0), 1, 1)
    assert cm is not None and cm.custom_mode != cm.intended_custom_mode
