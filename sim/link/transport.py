"""The vehicle's MAVLink peer: one UDP socket, the codecs, signing, injected link faults, peers.

Sans-IO pymavlink codecs (`parse_buffer`, `*_encode`, `pack`), never mavutil: one encoder (owns
the sequence number and outgoing signing) and one robust decoder. Everything that comes off the
network is hostile: bytes that do not parse are counted (`rx_bad_crc`, `rx_truncated`, ...) and
dropped, whatever the strict mode. A message that parses is handed to `on_message(msg, src)`;
an exception there is the vehicle's own bug and goes to the ErrorTrap (sim/strict.py).
Datagrams go to the --out targets and to every live peer (a sender of valid MAVLink, capped).
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..config import Address, VehicleConfig
from ..autopilot.events import GcsPeers, raw_frame
from ..faults import Faults
from .peers import PeerTable
from .signing import SigningGuard
from ..strict import ErrorTrap

log = logging.getLogger(__name__)

M = mavlink
PEER_TIMEOUT_WALL_S = 10.0

# Messages whose unsigned copies are ignored with --require-signing.
PROTECTED_MSG_IDS = frozenset({
    M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_SET,
    M.MAVLINK_MSG_ID_MISSION_COUNT, M.MAVLINK_MSG_ID_MISSION_ITEM, M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
    M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, M.MAVLINK_MSG_ID_MISSION_SET_CURRENT, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_ACK,
    M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_MANUAL_CONTROL, M.MAVLINK_MSG_ID_SETUP_SIGNING,
})

MessageSink = Callable[[Any, tuple[int, int]], None]


#: Ids ardupilotmega lacks that the vehicle still answers (sim/autopilot/messages.py ``UNKNOWN_<id>``):
#: REQUEST_EVENT (412, PX4's events protocol).
RAW_HANDLED_IDS = frozenset({412})


class _Sink:
    """File-like object that keeps the last packed frame (the codec's `send` writes here)."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: "Link"):
        self._link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._link.on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.
        self._link.counters["tx_errors"] += 1


class Link:
    """UDP transport + codecs of one vehicle. `sim_time` gives simulated seconds (outage windows);
    `on_message` handles one parsed message, `after_batch` runs after a datagram's messages."""

    def __init__(self, config: VehicleConfig, faults: Faults, counters: dict[str, int], trap: ErrorTrap,
                 sim_time: Callable[[], float], on_message: MessageSink, after_batch: Callable[[], None]):
        self.config = config
        self.faults = faults
        self.counters = counters
        self._trap = trap
        self._sim_time = sim_time
        self._on_message = on_message
        self._after_batch = after_batch
        self._sink = _Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=config.sysid, srcComponent=config.compid)
        self.rx = mavlink.MAVLink(None, srcSystem=config.sysid, srcComponent=config.compid)
        self.rx.robust_parsing = True
        self.signer: SigningGuard | None = None
        if config.signing_key is not None:
            # pymavlink's own check records a stream's timestamp before the signature is verified;
            # the guard verifies first and persists the timestamps (sim/link/signing.py)
            self.signer = SigningGuard(config.signing_key, config.signing_state_path)
            self.signer.install(self.mav, sign_outgoing=True)
            self.signer.install(self.rx)
            self.rx.signing.allow_unsigned_callback = self._allow_unsigned
        self.gcs_peers = GcsPeers()
        self.peers = PeerTable(config.max_peers, PEER_TIMEOUT_WALL_S)  # only senders of valid MAVLink
        self.peer_ids: dict[Address, tuple[int, int]] = {}
        self.transport: asyncio.DatagramTransport | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._timers: set[asyncio.TimerHandle] = set()
        self.closed = False

    # --- lifecycle ---------------------------------------------------------------------------
    async def open(self, loop: asyncio.AbstractEventLoop) -> None:
        """Bind the socket: --listen, else an ephemeral port on loopback (all --out on loopback) or any."""
        self._loop = loop
        bind = self.config.listen
        if bind is None:
            outs = self.config.out_targets
            loopback = all(h.startswith("127.") or h == "localhost" for h, _ in outs)
            bind = ("127.0.0.1" if loopback else "0.0.0.0", 0)
        self.transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), local_addr=bind)

    def close(self) -> None:
        """Cancel pending (latency) timers, close the socket and the signing state (idempotent)."""
        self.closed = True
        for h in list(self._timers):
            h.cancel()
        self._timers.clear()
        if self.transport is not None:
            self.transport.close()
        if self.signer is not None:
            self.signer.close()

    @property
    def listen_address(self) -> Address:
        if self.transport is None:
            raise RuntimeError("vehicle not started")
        host, port = self.transport.get_extra_info("sockname")[:2]
        return (host, port)

    def tick(self, now_wall: float) -> None:
        """Expire silent peers, persist signing timestamps (called by the periodic work)."""
        for addr in self.peers.expire(now_wall):
            self.peer_ids.pop(addr, None)
        if self.signer is not None:
            self.signer.tick()

    # --- sending -----------------------------------------------------------------------------
    def _allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        return not (self.config.require_signing and msg_id in PROTECTED_MSG_IDS)

    def _targets(self) -> list[Address]:
        targets = list(self.config.out_targets)
        for a in self.peers:
            if a not in targets:
                targets.append(a)
        return targets

    def send(self, msg: Any, only: Callable[[Address], bool] | None = None) -> None:
        """Encode and send one message to every target (the --out targets and every live peer),
        or to those for which only(addr) holds (PX4's STATUSTEXT goes to ground stations only)."""
        self.send_many((msg,), only)

    def send_many(self, msgs: Any, only: Callable[[Address], bool] | None = None) -> None:
        """Encode several messages into ONE datagram (as the autopilots' UDP drivers batch their
        writes) and send it like `send` does; loss and latency apply to the datagram."""
        if self.transport is None or self.transport.is_closing():
            return
        frames = []
        for msg in msgs:
            if self.signer is not None:
                self.mav.signing.timestamp = self.signer.outgoing_timestamp(self.mav.signing.timestamp)
            self.mav.send(msg)
            frames.append(self._sink.data)
            self.counters["tx_messages"] += 1
        if not frames:
            return
        data = frames[0] if len(frames) == 1 else b"".join(frames)
        if self.faults.in_outage(self._sim_time()):
            self.counters["dropped_by_outage"] += 1
            return
        delay_s = self.faults.latency_ms / 1000.0
        for addr in self._targets():
            if only is not None and not only(addr):
                continue
            if self.faults.drop():
                self.counters["dropped_by_loss"] += 1
                continue
            if delay_s > 0:
                self._later(delay_s, self._sendto, data, addr)
            else:
                self._sendto(data, addr)

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        try:
            self.transport.sendto(data, addr)
            self.counters["tx_datagrams"] += 1
        except OSError:
            self.counters["tx_errors"] += 1

    def _later(self, delay_s: float, fn: Callable[..., None], *args: Any) -> None:
        assert self._loop is not None
        holder: list[asyncio.TimerHandle] = []

        def fire() -> None:
            self._timers.discard(holder[0])
            fn(*args)

        h = self._loop.call_later(delay_s, fire)
        holder.append(h)
        self._timers.add(h)

    # --- receiving ---------------------------------------------------------------------------
    def on_datagram(self, data: bytes, addr: Address) -> None:
        self.counters["rx_datagrams"] += 1
        self.counters["rx_bytes"] += len(data)
        if self.faults.in_outage(self._sim_time()):
            self.counters["dropped_by_outage"] += 1
            return
        if self.faults.drop():
            self.counters["dropped_by_loss"] += 1
            return
        delay_s = self.faults.latency_ms / 1000.0
        if delay_s > 0:
            self._later(delay_s, self._process_datagram, data, addr)
        else:
            self._process_datagram(data, addr)

    def _process_datagram(self, data: bytes, addr: Address) -> None:
        if self.closed or self._trap.failed:
            return
        rx = self.rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        rx.have_prefix_error = False
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception as exc:  # hostile input: the codec must never take the vehicle down
            log.debug("parser error from %s: %s", addr, exc)
            self.counters["rx_bad_other"] += 1
            msgs = []
        if rx.buf_len() > 0:
            self.counters["rx_truncated"] += 1
        for msg in msgs:
            try:
                self._classify_and_handle(msg, addr)
            except Exception as exc:  # a well-formed message broke a handler: the vehicle's bug
                self._trap.record(f"error handling {msg.get_type()} from {addr}", exc, "rx_handler_errors")
                if self._trap.failed:
                    return
        if msgs:
            self._after_batch()  # a state read after an ACK reflects the command

    def _classify_and_handle(self, msg: Any, addr: Address) -> None:
        if isinstance(msg, mavlink.MAVLink_bad_data):
            reason = str(getattr(msg, "reason", ""))
            if "Bad prefix" in reason or "invalid MAVLink prefix" in reason:
                self.counters["rx_garbage_bytes"] += len(msg.data)
            elif "CRC" in reason:
                self.counters["rx_bad_crc"] += 1
            elif "signature" in reason.lower():
                self.counters["rx_unsigned_rejected"] += 1
            elif "length" in reason:
                self.counters["rx_bad_length"] += 1
            else:
                self.counters["rx_bad_other"] += 1
            return
        raw = None
        if isinstance(msg, mavlink.MAVLink_unknown):
            self.counters["rx_unknown"] += 1
            raw = raw_frame(bytes(msg.data))
            if raw is None or raw[0] not in RAW_HANDLED_IDS:
                return
            msg.raw_payload = raw[1]
        src = raw[2] if raw is not None else (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == 0:
            self.counters["rx_bad_other"] += 1
            return
        self.counters["rx_messages"] += 1
        if msg.get_msgId() == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.gcs_peers.note_heartbeat(addr, msg.type)  # which links hear PX4's STATUSTEXT
        # a peer only after a valid message, capped; with --require-signing the codec has already
        # dropped every protected message that is not validly signed (sim/link/peers.py)
        if self.peers.heard(addr, time.monotonic()):
            self.peer_ids[addr] = src
        self._on_message(msg, src)

