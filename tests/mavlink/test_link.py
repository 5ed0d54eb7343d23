"""Link unit tests against a tiny pymavlink peer on loopback (no mock vehicle needed)."""

from __future__ import annotations

import asyncio
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.mavlink.errors import LinkError, LinkTimeout
from companion.mavlink.link import LinkConfig, open_link, parse_connection, signing_key_from_text

pytestmark = pytest.mark.timeout(30)

KEY = bytes(range(32))


class Peer(asyncio.DatagramProtocol):
    """A fake autopilot: sysid 1 compid 1, encodes with its own codec instance."""

    def __init__(self, sysid: int = 1, key: bytes | None = None) -> None:
        self.rx: list = []
        self.addr = None
        self.out = []
        self.mav = mav2.MAVLink(self, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        if key:
            import time

            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100000)
        self.transport = None

    def connection_made(self, transport):
        self.transport = transport

    def write(self, buf):  # codec output
        self.out.append(bytes(buf))

    def datagram_received(self, data, addr):
        self.addr = addr
        for m in self.mav.parse_buffer(data) or []:
            self.rx.append(m)

    def frame(self, msg) -> bytes:
        self.out.clear()
        self.mav.send(msg)
        return self.out[-1]

    def heartbeat(self) -> bytes:
        return self.frame(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 4, 3, 3))


async def make_peer(**kw):
    loop = asyncio.get_running_loop()
    transport, peer = await loop.create_datagram_endpoint(lambda: Peer(**kw), local_addr=("127.0.0.1", 0))
    return transport, peer


def test_parse_connection_strings():
    assert parse_connection("udpin:0.0.0.0:14550").kind == "udpin"
    assert parse_connection("udp:127.0.0.1:14550").kind == "udpin"
    e = parse_connection("udpout:127.0.0.1:14551")
    assert (e.kind, e.host, e.port) == ("udpout", "127.0.0.1", 14551)
    assert parse_connection("tcp:127.0.0.1:5760").kind == "tcp"
    assert parse_connection("tcpin:0.0.0.0:5760").kind == "tcpin"
    s = parse_connection("/dev/ttyUSB0,57600")
    assert (s.kind, s.device, s.baud) == ("serial", "/dev/ttyUSB0", 57600)
    for bad in ("", "http://x", "udpin:host", "udpin:1.2.3.4:99999"):
        with pytest.raises(LinkError):
            parse_connection(bad)


def test_signing_key_text():
    assert signing_key_from_text(KEY.hex()) == KEY
    assert len(signing_key_from_text("my passphrase")) == 32


async def test_discovery_and_heartbeat_identity():
    transport, peer = await make_peer(sysid=7)
    try:
        async with open_link(LinkConfig(url="udpin:127.0.0.1:0")) as link:
            port = link.local_address[1]
            transport.sendto(peer.heartbeat(), ("127.0.0.1", port))
            assert await link.wait_target(5) == (7, 1)
            assert link.mav.srcSystem == 7  # adopts the vehicle's sysid
            link.send_heartbeat()
            for _ in range(100):
                if any(m.get_type() == "HEARTBEAT" for m in peer.rx):
                    break
                await asyncio.sleep(0.01)
            hb = [m for m in peer.rx if m.get_type() == "HEARTBEAT"][0]
            assert hb.type == mav2.MAV_TYPE_ONBOARD_CONTROLLER
            assert hb.autopilot == mav2.MAV_AUTOPILOT_INVALID
            assert hb.get_srcComponent() == 191 and hb.get_srcSystem() == 7
    finally:
        transport.close()


async def test_gcs_heartbeat_is_not_a_target():
    _, peer = None, Peer()
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0)) as link:
        link.feed(peer.frame(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)))
        assert link.target is None
        with pytest.raises(LinkTimeout):
            await link.wait_target(0.1)


async def test_udpout_sends_first():
    transport, peer = await make_peer()
    try:
        port = transport.get_extra_info("sockname")[1]
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{port}", source_system=42)):
            for _ in range(200):
                if peer.rx:
                    break
                await asyncio.sleep(0.01)
            assert peer.rx and peer.rx[0].get_srcSystem() == 42
    finally:
        transport.close()


async def test_corrupt_bytes_are_counted_not_raised():
    peer = Peer()
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0)) as link:
        good = peer.heartbeat()
        bad_crc = bytearray(peer.heartbeat())
        bad_crc[-1] ^= 0xFF
        garbage = bytes([0x00, 0x11, 0x22, 0x33])
        got = link.feed(garbage + bytes(bad_crc) + good)
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        assert link.counters.crc_errors == 1
        assert link.counters.bad_bytes == 4
        # a truncated frame at the end of a datagram is dropped, and does not poison the next one
        link.feed(good[:7], datagram=True)
        assert [m.get_type() for m in link.feed(peer.heartbeat(), datagram=True)] == ["HEARTBEAT"]
        # random junk of every length never raises
        import random

        rnd = random.Random(1)
        for _ in range(300):
            link.feed(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 300))), datagram=True)
        assert [m.get_type() for m in link.feed(peer.heartbeat(), datagram=True)] == ["HEARTBEAT"]


async def test_sequence_gaps_are_counted_as_drops():
    peer = Peer()
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0)) as link:
        link.feed(peer.heartbeat())
        peer.heartbeat()
        peer.heartbeat()  # two frames lost on the way
        link.feed(peer.heartbeat())
        assert link.counters.drops == 2
        assert link.counters.rx_messages == 2


async def test_signing_both_ends():
    transport, peer = await make_peer(key=KEY)
    try:
        async with open_link(LinkConfig(url="udpin:127.0.0.1:0", signing_key=KEY)) as link:
            transport.sendto(peer.heartbeat(), ("127.0.0.1", link.local_address[1]))
            await link.wait_target(5)
            link.send_heartbeat()
            for _ in range(200):
                if peer.rx:
                    break
                await asyncio.sleep(0.01)
            assert peer.rx, "the signed peer accepted our signed heartbeat"
            assert peer.mav.signing.goodsig_count >= 1
    finally:
        transport.close()


async def test_signing_rejects_unsigned_and_wrong_key():
    unsigned, wrong = Peer(), Peer(key=bytes(32 * [9]))
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", signing_key=KEY, heartbeat_hz=0)) as link:
        assert link.feed(unsigned.heartbeat()) == []
        assert link.feed(wrong.heartbeat()) == []
        assert link.counters.signature_rejects == 2
        assert link.target is None
        # RADIO_STATUS from a modem is accepted unsigned
        got = link.feed(unsigned.frame(mav2.MAVLink_radio_status_message(1, 2, 3, 4, 5, 6, 7)))
        assert [m.get_type() for m in got] == ["RADIO_STATUS"]


async def test_recv_match_timeout():
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0)) as link:
        with pytest.raises(LinkTimeout):
            await link.recv_match("COMMAND_ACK", timeout_s=0.05)
        assert not link._waiters


async def test_tcp_client_and_server():
    async with open_link(LinkConfig(url="tcpin:127.0.0.1:0", heartbeat_hz=0)) as server:
        port = server.local_address[1]
        async with open_link(LinkConfig(url=f"tcp:127.0.0.1:{port}", source_system=3, heartbeat_hz=0)) as client:
            peer = Peer()
            client._write(peer.heartbeat())
            await server.wait_target(5)
            assert server.target == (1, 1)
            server.send_heartbeat()
            m = await client.recv_match("HEARTBEAT", timeout_s=5)
            assert m.get_srcComponent() == 191


async def test_unreachable_port_is_a_link_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(LinkError):
        async with open_link(LinkConfig(url=f"tcp:127.0.0.1:{port}")):
            pass
