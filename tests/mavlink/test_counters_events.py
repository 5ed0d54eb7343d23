"""Honest counters (unknown ids are not errors and keep their sequence numbers), PX4 EVENT and STATUSTEXT chunks."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.mavlink import px4_events as pe
from companion.mavlink.link import LinkConfig, open_link

from .peers import KEY, Sender, event_payload

pytestmark = pytest.mark.timeout(30)

#: (id, CRC extra, payload length) of what real PX4 sends on the onboard link beyond ardupilotmega
PX4_EXTRA = [(8, 117, 36), (380, 232, 20), (410, 160, 53), (411, 106, 3), (436, 193, 9)]


def cfg(**kw) -> LinkConfig:
    return LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0, **kw)


def px4_stream(s: Sender, rounds: int) -> list[bytes]:
    frames = []
    for r in range(rounds):
        frames.append(s.heartbeat(autopilot=mav2.MAV_AUTOPILOT_PX4))
        for mid, extra, n in PX4_EXTRA:
            frames.append(s.raw(mid, bytes([r + 1]) * n, extra))
        frames.append(s.position())
    return frames


async def test_lossless_px4_stream_with_unknown_ids_reads_zero_drops():
    s = Sender(1, 1)
    async with open_link(cfg()) as link:
        for f in px4_stream(s, 40):  # 280 frames: the sequence number wraps once
            link.feed(f, datagram=True)
        c = link.counters
        assert c.drops == 0
        assert c.other_errors == 0 and c.crc_errors == 0 and c.unverified_frames == 0
        assert c.unknown_ids == {8: 40, 380: 40, 410: 40, 411: 40, 436: 40}
        assert c.rx_messages == 80  # HEARTBEAT + GLOBAL_POSITION_INT
        assert c.as_dict()["unknown_ids"]["410"] == 40


async def test_a_lost_unknown_id_frame_is_a_drop():
    s = Sender(1, 1)
    async with open_link(cfg()) as link:
        link.feed(s.heartbeat())
        s.raw(411, b"\x01\x00\x00", 106)  # lost on the way
        link.feed(s.raw(411, b"\x02\x00\x00", 106))
        link.feed(s.position())
        assert link.counters.drops == 1


async def test_unknown_id_with_bad_crc_is_a_crc_error_and_keeps_out_of_the_sequence():
    s = Sender(1, 1)
    async with open_link(cfg()) as link:
        link.feed(s.heartbeat())
        bad = bytearray(s.raw(410, event_payload(0x01000001), 160))
        bad[-1] ^= 0x55
        link.feed(bytes(bad))
        assert link.counters.crc_errors == 1 and not link.events and not link.counters.unknown_ids
        link.feed(s.position())
        assert link.counters.drops == 1  # the corrupted frame was lost, as far as the data goes


async def test_id_unknown_to_every_dialect_counts_its_sequence_on_a_known_stream():
    s = Sender(1, 1)
    async with open_link(cfg()) as link:
        link.feed(s.raw(60100, b"\x07" * 10, 99))  # stream not known yet: noise or not, ignored
        assert link.counters.unverified_frames == 1 and link.counters.drops == 0
        link.feed(s.heartbeat())
        link.feed(s.raw(60100, b"\x07" * 10, 99))
        link.feed(s.position())
        assert link.counters.drops == 0 and link.counters.unverified_frames == 2


def test_px4_event_ids_match_px4s_hash():
    # events::ID(name) = (FNV-1a 32 & 0xFFFFFF) | 1 << 24
    assert pe.px4_event_id("check_rc_dl_no_dllink") & 0xFFFFFF == 6801787
    assert pe.px4_event_id("commander_arm_denied_resolve_failures") >> 24 == 1
    assert pe.px4_event_id("check_gf_violation_custom_gf") == 0x01022EAB  # as PX4 main sent it


def test_event_texts_and_arguments():
    nid = pe.px4_event_id("navigator_takeoff_default_alt")
    assert pe.event_text(nid, struct.pack("<f", 2.5)) == "Using default takeoff altitude: 2.50 m"
    mid = pe.px4_event_id("commander_modeswitch_not_avail")
    # navigation_mode_t (PX4's events enum, not vehicle_status' nav_state): 7 is Offboard
    assert pe.event_text(mid, struct.pack("<IB", 0x060000, 7)) == "Switching to mode 'Offboard' is currently not possible"
    assert pe.event_text(0x01022EAB, b"") == "Geofence violation: approaching or outside geofence"
    fid = pe.px4_event_id("commander_failsafe_enter")
    assert pe.event_text(fid, struct.pack("<IBB", 0, 6, 2)) == "GCS connection loss: switching to RTL"
    assert pe.event_text(0x0100ABCD, b"") == "PX4 event 0x0100abcd"
    ev = pe.decode_event(pe.encode_event_payload(nid, 77, 5, 0x62, struct.pack("<f", 1.0)).rstrip(b"\0"))
    assert (ev.id, ev.event_time_boot_ms, ev.sequence, ev.external_level, ev.internal_level) == (nid, 77, 5, 2, 6)
    assert ev.name == "navigator_takeoff_default_alt"
    assert pe.decode_event(b"\x00" * 54) is None


async def test_px4_event_is_decoded_kept_and_passed_on():
    s = Sender(1, 1)
    reason_id = pe.px4_event_id("commander_arm_denied_resolve_failures")
    async with open_link(cfg()) as link:
        events, texts = [], []
        link.add_event_listener(events.append)
        remove = link.add_text_listener(texts.append)
        link.feed(s.heartbeat(autopilot=mav2.MAV_AUTOPILOT_PX4))
        link.feed(s.raw(410, event_payload(reason_id, log_levels=0x62, sequence=3), 160))
        assert [e.text for e in events] == ["Arming denied: Resolve system health failures first"]
        assert events[0].sequence == 3 and events[0].src_system == 1
        assert texts[0].source == "EVENT" and texts[0].severity == mav2.MAV_SEVERITY_CRITICAL
        assert link.latest_text() == "Arming denied: Resolve system health failures first"
        assert link.latest_text(since_monotonic=texts[0].monotonic_s + 1.0) == ""
        link.feed(s.raw(410, event_payload(0x01000042, log_levels=0x68), 160))  # protocol level: not a text
        assert len(link.events) == 2 and len(texts) == 1
        assert link.events[-1].text == "PX4 event 0x01000042"
        remove()
        link.feed(s.raw(410, event_payload(reason_id), 160))
        assert len(texts) == 1


async def test_event_from_another_system_is_not_the_vehicles_reason():
    async with open_link(cfg()) as link:
        link.feed(Sender(1, 1).heartbeat())
        link.feed(Sender(2, 1).raw(410, event_payload(pe.px4_event_id("check_rc_dl_no_dllink")), 160))
        assert len(link.events) == 1 and link.latest_text() == ""


async def test_unsigned_event_is_rejected_when_signing():
    async with open_link(cfg(signing_key=KEY)) as link:
        link.feed(Sender(1, 1).raw(410, event_payload(0x01000001), 160))
        assert link.counters.signature_rejects == 1 and not link.events
        link.feed(Sender(1, 1, key=KEY).raw(410, event_payload(0x01000001), 160))
        assert len(link.events) == 1 and link.counters.unknown_ids == {410: 1}


async def test_statustext_chunks_are_joined():
    s = Sender(1, 1)
    long = "PreArm: " + "x" * 100 + " end"  # 112 characters: three chunks
    chunks = [long[i:i + 50] for i in range(0, len(long), 50)]
    async with open_link(cfg()) as link:
        link.feed(s.heartbeat())
        for i, c in enumerate(chunks):
            link.feed(s.frame(mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, c.encode(), 7, i)))
        link.feed(s.frame(mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_INFO, b"Short and whole", 0, 0)))
        assert [t.text for t in link.texts] == [long, "Short and whole"]
        assert link.latest_text(max_severity=mav2.MAV_SEVERITY_WARNING) == long
        # a text of exactly 50 characters with more chunks lost: flushed when the next text starts
        link.feed(s.frame(mav2.MAVLink_statustext_message(4, b"y" * 50, 8, 0)))
        link.feed(s.frame(mav2.MAVLink_statustext_message(4, b"z" * 10, 9, 1)))  # chunk 0 of text 9 lost
        link.feed(s.frame(mav2.MAVLink_statustext_message(4, b"next", 0, 0)))
        assert [t.text for t in link.texts][-3:] == ["y" * 50, "…" + "z" * 10, "next"]


async def test_hostile_frames_never_raise_and_what_the_link_remembers_is_bounded():
    import numpy as np

    rng = np.random.default_rng(7)
    for key in (None, KEY):
        async with open_link(cfg(signing_key=key)) as link:
            for _ in range(3000):  # MAVLink 2 frames with random ids, ids, lengths and signed flags
                n = int(rng.integers(0, 60))
                head = bytes([0xFD, n, int(rng.integers(0, 2)), 0, *rng.integers(0, 256, 6).tolist()])
                body = rng.integers(0, 256, n + 2 + (13 if head[2] else 0)).astype(np.uint8).tobytes()
                link.feed(head + body, datagram=True)
            c = link.counters
            assert len(c.unknown_ids) <= 256 and len(link._last_seq) <= 4096
            assert link.target is None and not link.events
            assert [m.get_type() for m in link.feed(Sender(1, 1, key=key).heartbeat(), datagram=True)] == ["HEARTBEAT"]


async def test_a_datagram_flood_is_bounded_in_bytes():
    async with open_link(cfg()) as link:
        for _ in range(400):  # 24 MB offered faster than the reader runs
            link._on_datagram(b"\xfd" * 60_000, ("127.0.0.1", 9))
        assert link.counters.rx_overflow > 0
        assert link._rx_queued_bytes <= 8 << 20



async def test_the_refusal_reason_is_the_specific_check_not_the_latest_generic_refusal():
    """PX4 sends the failing check and "Arming denied: Resolve system health failures first" (in
    either order): the reason is the check, and the generic one only when nothing better came."""
    from companion.mavlink.receive import is_generic_refusal

    s = Sender(1, 1)
    specific, generic = pe.px4_event_id("check_rc_dl_no_dllink"), pe.px4_event_id("commander_arm_denied_resolve_failures")
    async with open_link(cfg()) as link:
        link.feed(s.heartbeat(autopilot=mav2.MAV_AUTOPILOT_PX4))
        link.feed(s.raw(410, event_payload(generic, log_levels=0x62), 160))
        assert link.latest_text() == "Arming denied: Resolve system health failures first"  # nothing better yet
        link.feed(s.raw(410, event_payload(specific, log_levels=0x63), 160))
        link.feed(s.raw(410, event_payload(generic, log_levels=0x62), 160))
        assert link.latest_text() == "No connection to the ground control station"
        vt = link.latest_vehicle_text()
        assert vt is not None and vt.event_id == specific and not is_generic_refusal(vt)
