"""Frame factories for link tests: a pymavlink codec per sender, raw frames of ids the dialect lacks."""

from __future__ import annotations

import asyncio
import struct
import time

from pymavlink.dialects.v20 import ardupilotmega as mav2

SIGNING_EPOCH_S = 1420070400
KEY = bytes(range(32))


def now_ts() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


class Sender:
    """One MAVLink sender (sysid, compid) with its own codec; ``key`` signs its frames."""

    def __init__(self, sysid: int = 1, compid: int = 1, key: bytes | None = None, timestamp: int | None = None,
                 link_id: int = 0) -> None:
        self.out: list[bytes] = []
        self.mav = mav2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = now_ts() if timestamp is None else timestamp

    def write(self, buf) -> None:  # codec output
        self.out.append(bytes(buf))

    def frame(self, msg) -> bytes:
        self.mav.send(msg)
        return self.out[-1]

    def heartbeat(self, mav_type: int = mav2.MAV_TYPE_QUADROTOR, autopilot: int = mav2.MAV_AUTOPILOT_ARDUPILOTMEGA) -> bytes:
        return self.frame(mav2.MAVLink_heartbeat_message(mav_type, autopilot, 1, 4, 3, 3))

    def position(self) -> bytes:
        return self.frame(mav2.MAVLink_global_position_int_message(0, 473977420, 85455940, 488000, 10000, 0, 0, 0, 0))

    def raw(self, msg_id: int, payload: bytes, crc_extra: int) -> bytes:
        """A frame of any message id (as PX4 sends ids the ardupilotmega dialect lacks)."""
        msg = mav2.MAVLink_message(msg_id, f"ID_{msg_id}")
        buf = msg._pack(self.mav, crc_extra, payload)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf


def event_payload(event_id: int, log_levels: int = 0x62, arguments: bytes = b"", sequence: int = 0) -> bytes:
    return struct.pack("<IIHBBB40s", event_id, 1234, sequence, 0, 0, log_levels, arguments)


class UdpPeer(asyncio.DatagramProtocol):
    """A UDP socket on loopback that records what it receives."""

    def __init__(self) -> None:
        self.rx: list = []
        self.transport: asyncio.DatagramTransport | None = None
        self.mav = mav2.MAVLink(None)
        self.mav.robust_parsing = True

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data, addr) -> None:
        self.rx.extend(self.mav.parse_buffer(data) or [])

    @property
    def address(self) -> tuple[str, int]:
        return self.transport.get_extra_info("sockname")[:2]


async def udp_peer() -> UdpPeer:
    loop = asyncio.get_running_loop()
    _, peer = await loop.create_datagram_endpoint(UdpPeer, local_addr=("127.0.0.1", 0))
    return peer


async def until(pred, timeout_s: float = 5.0) -> None:
    """Poll ``pred`` (no timing asserted: only a bound on how long to wait)."""
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.005)
