"""Signing an attacker cannot turn off: forged far-future frames, replays after a restart, state file."""

from __future__ import annotations

import json

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.mavlink.errors import LinkError
from companion.mavlink.link import LinkConfig, open_link
from companion.mavlink.signing import SigningSnapshot, SigningStateError, SigningStateFile, key_fingerprint
from .peers import KEY, Sender, event_payload, now_ts, udp_peer, until

pytestmark = pytest.mark.timeout(30)

NEAR_END_OF_TIME = (1 << 48) - 10
WRONG_KEY = bytes(32 * [0xA5])


def cfg(**kw) -> LinkConfig:
    return LinkConfig(url="udpin:127.0.0.1:0", signing_key=KEY, heartbeat_hz=0, **kw)


async def test_forged_far_future_frame_does_not_lock_out_the_vehicle():
    vehicle = Sender(1, 1, key=KEY)
    forger = Sender(1, 1, key=WRONG_KEY, timestamp=NEAR_END_OF_TIME)  # the vehicle's (link, sysid, compid) stream
    async with open_link(cfg()) as link:
        assert link.feed(vehicle.heartbeat()) != []
        assert link.feed(forger.heartbeat()) == []  # bad signature, timestamp near 2^48
        for _ in range(5):
            assert [m.get_type() for m in link.feed(vehicle.position())] == ["GLOBAL_POSITION_INT"]
        assert link.counters.signature_rejects == 1
        # the forged frame arriving first (a new stream) does not poison it either
    async with open_link(cfg()) as link:
        assert link.feed(forger.heartbeat()) == []
        assert link.feed(vehicle.heartbeat()) != []
        assert link.target == (1, 1)
        assert link.mav.signing.timestamp < NEAR_END_OF_TIME - 10  # our outgoing timestamp was not dragged along


async def test_forged_unknown_id_frame_does_not_poison_the_stream_either():
    vehicle = Sender(1, 1, key=KEY)
    forger = Sender(1, 1, key=WRONG_KEY, timestamp=NEAR_END_OF_TIME)
    async with open_link(cfg()) as link:
        link.feed(forger.raw(410, event_payload(0x01000001), 160))  # EVENT: not in the dialect, own code path
        assert link.counters.signature_rejects == 1 and not link.events
        assert link.feed(vehicle.heartbeat()) != []
        link.feed(vehicle.raw(410, event_payload(0x01000001), 160))
        assert len(link.events) == 1


async def test_a_genuine_far_future_timestamp_is_rejected_and_harmless():
    vehicle = Sender(1, 1, key=KEY)
    broken_clock = Sender(1, 1, key=KEY, timestamp=now_ts() + 3600 * 100_000)  # key holder, clock 1 h ahead
    async with open_link(cfg()) as link:
        assert link.feed(broken_clock.heartbeat()) == []
        assert link.counters.signature_future == 1
        assert link.feed(vehicle.heartbeat()) != []
    async with open_link(cfg(signing_future_s=None)) as link:  # the bound can be switched off
        assert link.feed(broken_clock.heartbeat()) != []


async def test_replay_is_rejected_in_one_session():
    vehicle = Sender(1, 1, key=KEY)
    async with open_link(cfg()) as link:
        hb = vehicle.heartbeat()
        assert link.feed(hb) != []
        assert link.feed(hb) == []
        assert link.counters.signature_replays == 1


async def test_replay_after_a_restart_is_rejected_with_persisted_state(tmp_path):
    path = tmp_path / "signing.json"
    vehicle = Sender(1, 1, key=KEY)
    captured = [vehicle.heartbeat(), vehicle.position()]
    async with open_link(cfg(signing_state_path=path)) as link:
        for f in captured:
            assert link.feed(f) != []
    text = path.read_text()
    assert KEY.hex() not in text and key_fingerprint(KEY) in text  # keyed by a hash, never the key
    assert [p.name for p in tmp_path.iterdir()] == ["signing.json"]  # no temporary file left behind
    async with open_link(cfg(signing_state_path=path)) as link:
        for f in captured:
            assert link.feed(f) == []
        assert link.counters.signature_replays == 2
        assert link.feed(vehicle.heartbeat()) != []  # the vehicle's next frames are fine
    # without the state file the same replay would have been accepted (a new stream within 60 s)
    async with open_link(cfg()) as link:
        assert link.feed(captured[0]) != []


async def test_outgoing_timestamp_starts_above_the_persisted_one(tmp_path):
    path = tmp_path / "signing.json"
    ahead = now_ts() + 30 * 100_000  # we sent frames 30 s "ahead" before (e.g. following a vehicle's clock)
    SigningStateFile(path, KEY).save(SigningSnapshot(tx_timestamp=ahead))
    peer = await udp_peer()
    try:
        port = peer.address[1]
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{port}", signing_key=KEY, heartbeat_hz=0,
                                        signing_state_path=path)) as link:
            assert link.mav.signing.timestamp > ahead
            link.send_heartbeat()
            await until(lambda: peer.rx)
            ts = int.from_bytes(bytes(peer.rx[0]._msgbuf[-12:-6]), "little")
            assert ts > ahead
        doc = json.loads(path.read_text())
        assert doc["keys"][key_fingerprint(KEY)]["tx_timestamp"] > ahead
    finally:
        peer.transport.close()


async def test_state_file_keeps_other_keys_entries(tmp_path):
    path = tmp_path / "signing.json"
    SigningStateFile(path, WRONG_KEY).save(SigningSnapshot(tx_timestamp=123, streams={(0, 9, 1): 456}))
    async with open_link(cfg(signing_state_path=path)) as link:
        link.feed(Sender(1, 1, key=KEY).heartbeat())
    keys = json.loads(path.read_text())["keys"]
    assert set(keys) == {key_fingerprint(KEY), key_fingerprint(WRONG_KEY)}
    assert SigningStateFile(path, WRONG_KEY).load().streams == {(0, 9, 1): 456}


@pytest.mark.parametrize("content", ["{not json", '{"format": "other"}', '{"format": "beeline-signing-state/1", "keys": '
                                     '{"%s": {"tx_timestamp": -5}}}' % key_fingerprint(KEY)])
async def test_corrupt_state_file_is_a_link_error_before_connecting(tmp_path, content):
    path = tmp_path / "signing.json"
    path.write_text(content)
    with pytest.raises(SigningStateError) as ei:
        async with open_link(cfg(signing_state_path=path)):
            pass
    assert isinstance(ei.value, LinkError) and str(path) in str(ei.value)


async def test_state_file_in_a_missing_directory_is_refused(tmp_path):
    with pytest.raises(SigningStateError, match="does not exist"):
        async with open_link(cfg(signing_state_path=tmp_path / "missing" / "s.json")):
            pass
    assert not (tmp_path / "missing").exists()


async def test_signed_udp_link_survives_a_forger_on_the_wire():
    """Real UDP: a forger's far-future frame arrives first from another socket; the vehicle is still
    found, its traffic flows, and our replies go to the vehicle."""
    vehicle_sock, forger_sock = await udp_peer(), await udp_peer()
    vehicle = Sender(1, 1, key=KEY)
    forger = Sender(1, 1, key=WRONG_KEY, timestamp=NEAR_END_OF_TIME)
    try:
        async with open_link(LinkConfig(url="udpin:127.0.0.1:0", signing_key=KEY, heartbeat_hz=0)) as link:
            addr = ("127.0.0.1", link.local_address[1])
            forger_sock.transport.sendto(forger.heartbeat(), addr)
            await until(lambda: link.counters.signature_rejects == 1)
            got = []
            link.add_listener(got.append)
            vehicle_sock.transport.sendto(vehicle.heartbeat(), addr)
            assert await link.wait_target(5) == (1, 1)
            for _ in range(3):
                vehicle_sock.transport.sendto(vehicle.position(), addr)
            await until(lambda: sum(m.get_type() == "GLOBAL_POSITION_INT" for m in got) == 3)
            link.send_heartbeat()
            await until(lambda: vehicle_sock.rx)
            assert vehicle_sock.rx[0].get_type() == "HEARTBEAT" and not forger_sock.rx
    finally:
        vehicle_sock.transport.close()
        forger_sock.transport.close()


async def test_unsigned_vehicle_frames_still_counted_as_signed_by_codec_when_signing_off():
    """With signing off, a signing vehicle's frames decode and ``mav.signing.sig_count`` tells the
    flight layer the vehicle signs (its hint to pass --signing-key)."""
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0)) as link:
        assert link.feed(Sender(1, 1, key=KEY).heartbeat()) != []
        assert link.mav.signing.sig_count == 1
        assert link.feed(Sender(1, 1).frame(mav2.MAVLink_system_time_message(0, 0))) != []
