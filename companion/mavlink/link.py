"""The companion's MAVLink 2 endpoint: pymavlink's generated codec used sans-IO over asyncio transports.

``open_link(LinkConfig(url=...))`` opens one of the connection strings pymavlink's ``mavutil``
understands and yields a :class:`Link`:

- ``udpin:HOST:PORT`` (also ``udp:``) binds a UDP port and answers the sender of the last valid
  frame until the vehicle is chosen, then only the vehicle's address (ArduPilot SITL
  ``--out udp:127.0.0.1:14550``, PX4 SITL's onboard link to 14540);
- ``udpout:HOST:PORT`` sends to a UDP port and receives the replies on the same socket;
- ``tcp:HOST:PORT`` connects to a TCP server (ArduPilot SITL's 5760), ``tcpin:HOST:PORT`` listens for one;
- ``/dev/ttyUSB0[,BAUD]`` (or ``serial:/dev/ttyUSB0[:BAUD]``) opens a serial port with pyserial,
  which is optional and only needed for serial links.

The codec (``pymavlink.dialects.v20.ardupilotmega.MAVLink``) is fed bytes with ``parse_buffer``
and encodes with ``msg.pack``; no pymavlink I/O (``mavutil``) is used. Corrupt input never raises:
robust parsing turns it into ``MAVLink_bad_data`` which is counted (CRC errors, bad prefix bytes,
bad signatures) and dropped. Frames of ids the dialect lacks (``MAVLink_unknown``; PX4 sends
several) are CRC-checked with :mod:`companion.mavlink.frames`, counted by id in
``counters.unknown_ids`` (not as errors), and PX4's EVENT among them is decoded
(:mod:`companion.mavlink.px4_events`). Sequence gaps per (sysid, compid) are counted as drops
on every frame that passed its checks, known id or not, before it is dispatched.

Signing (``LinkConfig.signing_key``): pymavlink's own check stores a stream's timestamp before
it verifies the signature, so one forged frame could make all later genuine ones "old"; the
codec here delegates the check to :class:`companion.mavlink.signing.SignatureVerifier`, which
verifies first, rejects far-future timestamps and persists its state
(``LinkConfig.signing_state_path``).

Target lock: ``target`` is the (sysid, compid) of the first autopilot HEARTBEAT that matches
``LinkConfig.target_system`` / ``target_component`` (any, if they are None). It is chosen once and
never replaced: HEARTBEATs of other autopilots are counted, warned about once, and listed in
``other_autopilots``; on UDP, datagrams from any address but the one the target was heard from are
dropped and counted (``foreign_datagrams``). Listeners still see messages of other components;
:meth:`Link.is_from_target` tells the flight layer which ones come from the locked component.

What the vehicle says: STATUSTEXT (chunks joined, :mod:`companion.mavlink.texts`) and PX4 EVENTs
are kept in ``texts`` (the last 64) and passed to :meth:`Link.add_text_listener` listeners;
decoded events also in ``events`` and to :meth:`Link.add_event_listener` listeners.

Frame taps (:meth:`Link.add_frame_tap`) see the raw bytes of every frame sent and every received
frame that passed its checks: the flight's ``.tlog`` (:mod:`companion.flight.tlog`).

The link owns two tasks in its own ``TaskGroup``: the reader (parses what the transport
delivered and dispatches each message) and the 1 Hz heartbeat sender (the companion's
HEARTBEAT: ``MAV_TYPE_ONBOARD_CONTROLLER``, ``MAV_AUTOPILOT_INVALID``, compid 191
``MAV_COMP_ID_ONBOARD_COMPUTER``). Both are cancelled when the ``async with`` block exits.

Identity: the companion shares the vehicle's system id (the MAVLink convention for components
on one vehicle). ``source_system=None`` (default) starts as 1 — the default of ArduPilot's
``SYSID_THISMAV`` and PX4's ``MAV_SYS_ID`` — and adopts the vehicle's sysid when its
autopilot HEARTBEAT is chosen. It never defaults to 255: that is the GCS id ArduPilot's
``SYSID_MYGCS`` watches, and a companion using it would mask the GCS failsafe.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.mavlink.config import Endpoint, LinkConfig, LinkCounters, parse_connection, signing_key_from_text
from companion.mavlink.errors import LinkError, LinkTimeout
from companion.mavlink.frames import crc_ok, parse_header
from companion.mavlink.px4_events import EVENT_MSG_ID, Px4Event, decode_event
from companion.mavlink.signing import (
    REJECT_FUTURE,
    REJECT_REPLAY,
    SIGNING_EPOCH_S,
    SignatureVerifier,
    SigningStateFile,
)
from companion.mavlink.texts import StatustextAssembler, VehicleText

__all__ = [
    "Endpoint", "Link", "LinkConfig", "LinkCounters", "LinkError", "LinkTimeout", "MAV", "Message", "Px4Event",
    "SIGNING_EPOCH_S", "UNSIGNED_ALLOWED_IDS", "VehicleText", "open_link", "parse_connection", "signing_key_from_text",
]

log = logging.getLogger(__name__)

MAV = mavlink2
Message = mavlink2.MAVLink_message

#: Messages accepted unsigned even when signing is on (radio modems cannot sign; MAVProxy does the same).
UNSIGNED_ALLOWED_IDS = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})

#: HEARTBEAT types that are never the vehicle to fly, whatever their ``autopilot`` field says.
NOT_AUTOPILOT_TYPES = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
        mavlink2.MAV_TYPE_CAMERA,
        mavlink2.MAV_TYPE_ANTENNA_TRACKER,
        mavlink2.MAV_TYPE_CHARGING_STATION,
        mavlink2.MAV_TYPE_FLARM,
        mavlink2.MAV_TYPE_SERVO,
        mavlink2.MAV_TYPE_ODID,
        mavlink2.MAV_TYPE_BATTERY,
        mavlink2.MAV_TYPE_PARACHUTE,
        mavlink2.MAV_TYPE_LOG,
        mavlink2.MAV_TYPE_OSD,
        mavlink2.MAV_TYPE_IMU,
        mavlink2.MAV_TYPE_GPS,
        mavlink2.MAV_TYPE_WINCH,
        mavlink2.MAV_TYPE_GRIPPER,
        mavlink2.MAV_TYPE_ILLUMINATOR,
    }
)
_NOT_AUTOPILOTS = NOT_AUTOPILOT_TYPES  # former private name

#: Bounds on what hostile traffic can make the link remember.
_MAX_SEQ_STREAMS = 4096
_MAX_UNKNOWN_IDS = 256
_MAX_LISTED = 32
_RX_QUEUE_MAX = 20_000
_RX_QUEUE_MAX_BYTES = 8 << 20
_TEXTS_KEPT = 64


class _Codec(mavlink2.MAVLink):
    """pymavlink's codec with its signature check replaced by a :class:`SignatureVerifier`
    (pymavlink's ``decode`` calls ``check_signature`` for every signed frame when a key is set)."""

    verifier: SignatureVerifier | None = None

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803
        return self.verifier is not None and self.verifier.check(msgbuf)


class _Writer:
    """The file-like object the codec writes to (only used by ``MAVLink.send``)."""

    def __init__(self, link: "Link") -> None:
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link._write(bytes(buf))


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, link: "Link") -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable and friends
        log.debug("udp error: %s", exc)


class Link:
    """One MAVLink 2 connection. Use through :func:`open_link`.

    Receivers: ``add_listener(fn)`` calls ``fn(msg)`` for every decoded message (in the reader
    task, so listeners must be quick and must not block); ``await recv_match(...)`` waits for one
    message. ``target`` is (sysid, compid) of the chosen autopilot (see the module docstring).
    """

    def __init__(self, config: LinkConfig) -> None:
        self.config = config
        self.endpoint = parse_connection(config.url)
        self.counters = LinkCounters()
        self.mav = _Codec(_Writer(self), srcSystem=config.source_system or 1, srcComponent=config.source_component)
        self.mav.robust_parsing = True
        self._verifier: SignatureVerifier | None = None
        if config.signing_key is not None:
            self._enable_signing(config.signing_key, config.link_id)
        self.target: tuple[int, int] | None = None
        self.target_heartbeat: Any = None
        self.target_address: tuple[str, int] | None = None
        self.other_autopilots: list[tuple[int, int]] = []
        self.texts: collections.deque[VehicleText] = collections.deque(maxlen=_TEXTS_KEPT)
        self.events: collections.deque[Px4Event] = collections.deque(maxlen=_TEXTS_KEPT)
        self._target_found = asyncio.Event()
        self._listeners: list[Callable[[Any], None]] = []
        self._text_listeners: list[Callable[[VehicleText], None]] = []
        self._event_listeners: list[Callable[[Px4Event], None]] = []
        self._frame_taps: list[Callable[[bytes, bool], None]] = []
        self._waiters: list[tuple[frozenset[str] | None, Callable[[Any], bool] | None, asyncio.Future]] = []
        self._rx: asyncio.Queue[tuple[bytes, bool, tuple[str, int] | None]] = asyncio.Queue(maxsize=_RX_QUEUE_MAX)
        self._rx_queued_bytes = 0
        self._last_seq: dict[tuple[int, int], int] = {}
        self._assembler = StatustextAssembler()
        self._rx_addr: tuple[str, int] | None = None
        self._foreign_seen: set[tuple[str, int]] = set()
        self._udp: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._tcp_writer: asyncio.StreamWriter | None = None
        self._tcp_server: asyncio.base_events.Server | None = None
        self._serial: Any = None
        self._closing = False
        self.local_address: tuple[str, int] | None = None
        self.last_rx_monotonic: float | None = None

    # ---------------------------------------------------------------- signing
    def _enable_signing(self, key: bytes, link_id: int) -> None:
        s = self.mav.signing
        s.secret_key = bytes(key)
        s.link_id = link_id
        s.sign_outgoing = True
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED_IDS
        path = self.config.signing_state_path
        state = SigningStateFile(path, key) if path is not None else None
        self._verifier = SignatureVerifier(key, s, future_limit_s=self.config.signing_future_s, state_file=state,
                                           on_reject=self._on_signature_reject)
        self.mav.verifier = self._verifier

    def _on_signature_reject(self, reason: str) -> None:
        if reason == REJECT_REPLAY:
            self.counters.signature_replays += 1
        elif reason == REJECT_FUTURE:
            self.counters.signature_future += 1

    @property
    def signing(self) -> bool:
        return self.mav.signing.secret_key is not None

    def save_signing_state(self) -> None:
        """Write the signing state file now (it is also written every few seconds and on close)."""
        if self._verifier is not None:
            self._verifier.maybe_save(force=True)

    # ---------------------------------------------------------------- transport
    async def _open(self) -> None:
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        try:
            if ep.kind in ("udpin", "udpout"):
                if ep.kind == "udpin":
                    transport, _ = await loop.create_datagram_endpoint(lambda: _Datagrams(self), local_addr=(ep.host, ep.port))
                else:
                    transport, _ = await loop.create_datagram_endpoint(lambda: _Datagrams(self), local_addr=("0.0.0.0", 0))
                    self._peer = (ep.host, ep.port)
                self._udp = transport
                self.local_address = transport.get_extra_info("sockname")[:2]
            elif ep.kind == "tcp":
                reader, writer = await asyncio.wait_for(asyncio.open_connection(ep.host, ep.port), 10.0)
                self._tcp_writer = writer
                self._tcp_reader_task_input = reader
                self.local_address = writer.get_extra_info("sockname")[:2]
            elif ep.kind == "tcpin":
                self._tcp_connected = asyncio.Event()

                async def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
                    if self._tcp_writer is not None:  # one client at a time
                        writer.close()
                        return
                    self._tcp_writer = writer
                    self._tcp_reader_task_input = reader
                    self._tcp_connected.set()  # the pump task in the link's TaskGroup takes it from here

                self._tcp_server = await asyncio.start_server(on_client, ep.host, ep.port)
                self.local_address = self._tcp_server.sockets[0].getsockname()[:2]
            elif ep.kind == "serial":
                self._open_serial(ep)
        except (OSError, asyncio.TimeoutError) as exc:
            raise LinkError(f"cannot open {self.config.url!r}: {exc}") from exc

    def _open_serial(self, ep: Endpoint) -> None:
        try:
            import serial  # type: ignore[import-not-found]
        except ImportError as exc:
            raise LinkError("serial links need pyserial: pip install pyserial") from exc
        try:
            self._serial = serial.Serial(ep.device, ep.baud, timeout=0.1)
        except Exception as exc:  # serial.SerialException is an OSError subclass on most platforms
            raise LinkError(f"cannot open serial port {ep.device}: {exc}") from exc

    def _enqueue(self, data: bytes, is_datagram: bool, addr: tuple[str, int] | None) -> None:
        """Hand received bytes to the reader task; bounded in chunks and bytes so a flood cannot
        exhaust memory (what does not fit is dropped and counted)."""
        if self._rx_queued_bytes + len(data) > _RX_QUEUE_MAX_BYTES:
            self.counters.rx_overflow += 1
            return
        try:
            self._rx.put_nowait((data, is_datagram, addr))
        except asyncio.QueueFull:
            self.counters.rx_overflow += 1
            return
        self._rx_queued_bytes += len(data)

    async def _pump_stream(self, reader: asyncio.StreamReader) -> None:
        while True:
            data = await reader.read(4096)
            if not data:
                log.info("tcp peer closed the connection")
                return
            self._enqueue(data, False, None)

    async def _pump_serial(self) -> None:
        ser = self._serial
        while True:
            data = await asyncio.to_thread(ser.read, 4096)
            if data:
                self._enqueue(bytes(data), False, None)

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        src = (addr[0], addr[1])
        if self.target_address is not None and src != self.target_address:
            self.counters.rx_bytes += len(data)
            self._count_foreign(src)  # dropped before it can fill the queue
            return
        self._enqueue(data, True, src)

    def _write(self, buf: bytes) -> None:
        if self._closing:
            return
        if self._udp is not None:
            if self._peer is None:
                self.counters.unsent += 1
                return
            self._udp.sendto(buf, self._peer)
        elif self._tcp_writer is not None:
            self._tcp_writer.write(buf)
        elif self._serial is not None:
            self._serial.write(buf)
        else:
            self.counters.unsent += 1
            return
        self.counters.tx_bytes += len(buf)
        if self._frame_taps:
            self._tap(buf, True)

    def _close(self) -> None:
        self._closing = True
        self.save_signing_state()
        if self._udp is not None:
            self._udp.close()
        if self._tcp_writer is not None:
            self._tcp_writer.close()
        if self._tcp_server is not None:
            self._tcp_server.close()
        if self._serial is not None:
            self._serial.close()

    # ---------------------------------------------------------------- receive
    async def _read_loop(self) -> None:
        """The reader task: parse delivered bytes and dispatch each message."""
        while True:
            data, is_datagram, addr = await self._rx.get()
            self._rx_queued_bytes -= len(data)
            self.feed(data, datagram=is_datagram, addr=addr)

    def feed(self, data: bytes, datagram: bool = False, addr: tuple[str, int] | None = None) -> list[Any]:
        """Parse ``data`` and dispatch the messages; corrupt input is counted, never raised.

        ``datagram``: the bytes are one UDP datagram, so a partial frame left at its end is dropped
        (MAVLink frames never span datagrams) instead of corrupting the next one. ``addr``: the
        datagram's sender; once the target is locked, other senders' datagrams are dropped.
        Returns the decoded messages of the dialect that were dispatched.
        """
        self.counters.rx_bytes += len(data)
        if addr is not None:
            addr = (addr[0], addr[1])
            if self.target_address is not None and addr != self.target_address:
                self._count_foreign(addr)
                return []
        self._rx_addr = addr
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # robust parsing should not raise; never let hostile bytes crash us
            log.debug("parser error: %s", exc)
            self.counters.other_errors += 1
            self._reset_parser()
            msgs = []
        if datagram and self.mav.buf_len() > 0:
            self.counters.other_errors += 1
            self._reset_parser()
        good = []
        for m in msgs:
            if isinstance(m, mavlink2.MAVLink_bad_data):
                self._count_bad(m)
                continue
            if isinstance(m, mavlink2.MAVLink_unknown):
                self._on_unknown(m)
                continue
            self._count_seq(m.get_srcSystem(), m.get_srcComponent(), m.get_seq())
            self._note_sender()
            good.append(m)
            if self._frame_taps:
                self._tap(bytes(m.get_msgbuf()), False)
            self._dispatch(m)
        return good

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def _count_bad(self, m: Any) -> None:
        reason = str(getattr(m, "reason", ""))
        if "CRC" in reason:
            self.counters.crc_errors += 1
        elif "signature" in reason:
            self.counters.signature_rejects += 1
        elif "prefix" in reason:
            self.counters.bad_bytes += len(m.data)
        else:
            self.counters.other_errors += 1

    def _count_foreign(self, addr: tuple[str, int]) -> None:
        self.counters.foreign_datagrams += 1
        if addr not in self._foreign_seen and len(self._foreign_seen) < _MAX_LISTED:
            self._foreign_seen.add(addr)
            log.warning("ignoring datagrams from %s:%d: the link is locked to the vehicle at %s:%d",
                        addr[0], addr[1], *self.target_address)  # type: ignore[misc]

    def _count_seq(self, sysid: int, compid: int, seq: int) -> None:
        src = (sysid, compid)
        last = self._last_seq.get(src)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a large "gap" is a restart or reordering, not loss
                self.counters.drops += gap
        elif len(self._last_seq) >= _MAX_SEQ_STREAMS:
            return
        self._last_seq[src] = seq

    def _note_sender(self) -> None:
        """Before the target is locked, a udpin link answers whoever sent the last valid frame."""
        if self.target_address is None and self._rx_addr is not None and self.endpoint.kind == "udpin":
            self._peer = self._rx_addr

    def _on_unknown(self, m: Any) -> None:
        """A frame of an id the ardupilotmega dialect lacks: check it, count it, decode EVENT."""
        c = self.counters
        buf = bytes(m._msgbuf)
        h = parse_header(buf)
        if h is None:
            c.other_errors += 1
            return
        ok = crc_ok(buf, h)
        if ok is False:
            c.crc_errors += 1
            return
        authenticated = False
        if self._verifier is not None:
            if not self._verifier.check(buf):
                c.signature_rejects += 1
                return
            authenticated = True
        if ok is None and not authenticated:
            # no dialect knows this id, so its CRC cannot be checked: most likely line noise;
            # its sequence number still counts on a stream already known from checked frames
            c.unverified_frames += 1
            if (h.src_system, h.src_component) in self._last_seq:
                self._count_seq(h.src_system, h.src_component, h.seq)
            return
        self._count_seq(h.src_system, h.src_component, h.seq)
        self._note_sender()
        if self._frame_taps:
            self._tap(buf, False)
        self.last_rx_monotonic = time.monotonic()
        if h.msg_id in c.unknown_ids or len(c.unknown_ids) < _MAX_UNKNOWN_IDS:
            c.unknown_ids[h.msg_id] = c.unknown_ids.get(h.msg_id, 0) + 1
        if h.msg_id == EVENT_MSG_ID:
            ev = decode_event(h.payload, h.src_system, h.src_component)
            if ev is not None:
                self._on_event(ev)

    def _is_autopilot(self, m: Any) -> bool:
        return m.autopilot != mavlink2.MAV_AUTOPILOT_INVALID and m.type not in NOT_AUTOPILOT_TYPES

    def _wanted(self, src: tuple[int, int]) -> bool:
        cfg = self.config
        return (cfg.target_system is None or src[0] == cfg.target_system) and (
            cfg.target_component is None or src[1] == cfg.target_component
        )

    def _on_autopilot_heartbeat(self, m: Any, src: tuple[int, int]) -> None:
        if self.target is None and self._wanted(src):
            self.target = src
            self.target_heartbeat = m
            if self.config.source_system is None:
                self.mav.srcSystem = src[0]
            if self._udp is not None and self._rx_addr is not None:
                self.target_address = self._rx_addr
                if self.endpoint.kind == "udpin":
                    self._peer = self._rx_addr
            self._target_found.set()
            where = f" at {self._rx_addr[0]}:{self._rx_addr[1]}" if self.target_address else ""
            log.info("vehicle found: sysid %d compid %d autopilot %d type %d%s", src[0], src[1], m.autopilot, m.type, where)
        elif src != self.target:
            self.counters.other_autopilot_heartbeats += 1
            if src not in self.other_autopilots and len(self.other_autopilots) < _MAX_LISTED:
                self.other_autopilots.append(src)
                if self.target is None:
                    log.warning("ignoring autopilot sysid %d compid %d: waiting for --target-system %s --target-component %s",
                                src[0], src[1], self.config.target_system, self.config.target_component)
                else:
                    log.warning("a second autopilot on the link (sysid %d compid %d) is ignored: the vehicle is sysid %d compid %d",
                                src[0], src[1], *self.target)

    def _dispatch(self, m: Any) -> None:
        c = self.counters
        c.rx_messages += 1
        t = m.get_type()
        c.by_type[t] = c.by_type.get(t, 0) + 1
        now = time.monotonic()
        self.last_rx_monotonic = now
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t == "HEARTBEAT":
            if self._is_autopilot(m):
                self._on_autopilot_heartbeat(m, src)
            for vt in self._assembler.flush_stale(now):
                self._emit_text(vt)
        for fn in list(self._listeners):
            try:
                fn(m)
            except Exception:  # a listener bug must not kill the link
                log.exception("listener %r failed on %s", fn, t)
        if self._waiters:
            keep = []
            for types, cond, fut in self._waiters:
                if fut.done():
                    continue
                if (types is None or t in types) and (cond is None or cond(m)):
                    fut.set_result(m)
                else:
                    keep.append((types, cond, fut))
            self._waiters = keep
        if t == "STATUSTEXT":
            for vt in self._assembler.add(m, now):
                self._emit_text(vt)

    def _on_event(self, ev: Px4Event) -> None:
        self.events.append(ev)
        log.info("vehicle event (sysid %d): %s", ev.src_system, ev.text)
        for fn in list(self._event_listeners):
            try:
                fn(ev)
            except Exception:
                log.exception("event listener %r failed", fn)
        if ev.external_level <= mavlink2.MAV_SEVERITY_DEBUG:
            self._emit_text(VehicleText(time.monotonic(), ev.external_level, ev.text, ev.src_system, ev.src_component,
                                        "EVENT", ev.id))

    def _emit_text(self, vt: VehicleText) -> None:
        self.texts.append(vt)
        for fn in list(self._text_listeners):
            try:
                fn(vt)
            except Exception:
                log.exception("text listener %r failed", fn)

    # ---------------------------------------------------------------- API
    def is_from_target(self, msg: Any) -> bool:
        """True if ``msg`` comes from the locked vehicle component (sysid AND compid). Positions,
        modes and arming state must only be taken from such messages."""
        return self.target is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == self.target

    def add_listener(self, fn: Callable[[Any], None]) -> Callable[[], None]:
        """Call ``fn(msg)`` for every message; returns a function that removes it."""
        return _add(self._listeners, fn)

    def add_text_listener(self, fn: Callable[[VehicleText], None]) -> Callable[[], None]:
        """Call ``fn(text)`` for every whole STATUSTEXT and every PX4 EVENT (any sender); returns a remover."""
        return _add(self._text_listeners, fn)

    def add_event_listener(self, fn: Callable[[Px4Event], None]) -> Callable[[], None]:
        """Call ``fn(event)`` for every decoded PX4 EVENT; returns a remover."""
        return _add(self._event_listeners, fn)

    def add_frame_tap(self, fn: Callable[[bytes, bool], None]) -> Callable[[], None]:
        """Call ``fn(frame, outgoing)`` with the raw bytes of every frame written to the transport
        (``outgoing`` True) and of every received frame that passed its checks (False): the
        ``.tlog`` writer (:mod:`companion.flight.tlog`). Returns a remover."""
        return _add(self._frame_taps, fn)

    def _tap(self, buf: bytes, outgoing: bool) -> None:
        for fn in list(self._frame_taps):
            try:
                fn(buf, outgoing)
            except Exception:  # a log that cannot be written must not stop the flight
                log.exception("frame tap %r failed", fn)

    def latest_text(self, since_monotonic: float = 0.0, max_severity: int = mavlink2.MAV_SEVERITY_DEBUG) -> str:
        """The newest text (STATUSTEXT or EVENT) of the target's system received at or after
        ``since_monotonic`` with severity <= ``max_severity``; "" if none. For refusal reasons."""
        for vt in reversed(self.texts):
            if vt.monotonic_s < since_monotonic:
                break
            if vt.severity <= max_severity and (self.target is None or vt.src_system == self.target[0]):
                return vt.text
        return ""

    async def recv_match(
        self, types: str | tuple[str, ...] | None = None, cond: Callable[[Any], bool] | None = None, timeout_s: float = 5.0
    ) -> Any:
        """Wait for the next message of ``types`` satisfying ``cond``; :class:`LinkTimeout` after ``timeout_s``."""
        tset = None if types is None else frozenset((types,) if isinstance(types, str) else types)
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        entry = (tset, cond, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        except TimeoutError:
            raise LinkTimeout(", ".join(sorted(tset)) if tset else "message", timeout_s) from None
        finally:
            if not fut.done():
                fut.cancel()
            with contextlib.suppress(ValueError):
                self._waiters.remove(entry)

    async def wait_target(self, timeout_s: float = 10.0) -> tuple[int, int]:
        """Wait for the vehicle's autopilot HEARTBEAT; returns its (sysid, compid)."""
        try:
            async with asyncio.timeout(timeout_s):
                await self._target_found.wait()
        except TimeoutError:
            want = ""
            if self.config.target_system is not None or self.config.target_component is not None:
                want = f" from sysid {self.config.target_system or 'any'} compid {self.config.target_component or 'any'}"
                if self.other_autopilots:
                    want += " (heard only " + ", ".join(f"{s}/{c}" for s, c in self.other_autopilots) + ")"
            raise LinkTimeout(f"autopilot HEARTBEAT{want} on {self.config.url}", timeout_s) from None
        assert self.target is not None
        return self.target

    def send(self, msg: Any) -> None:
        """Encode (MAVLink 2, signed if a key is set) and send one message."""
        if self._verifier is not None:
            self._verifier.before_send()
        self.mav.send(msg)
        self.counters.tx_messages += 1

    def send_heartbeat(self) -> None:
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3
            )
        )

    async def _heartbeat_loop(self) -> None:
        if self.config.heartbeat_hz <= 0:
            return
        period = 1.0 / self.config.heartbeat_hz
        while True:
            self.send_heartbeat()
            await asyncio.sleep(period)

    async def _pump_tcp_server(self) -> None:
        await self._tcp_connected.wait()
        await self._pump_stream(self._tcp_reader_task_input)


def _add(listeners: list, fn: Callable) -> Callable[[], None]:
    listeners.append(fn)

    def remove() -> None:
        with contextlib.suppress(ValueError):
            listeners.remove(fn)

    return remove


@contextlib.asynccontextmanager
async def open_link(config: LinkConfig | str) -> AsyncIterator[Link]:
    """Open the link, run its reader and heartbeat tasks, and close everything on exit."""
    if isinstance(config, str):
        config = LinkConfig(url=config)
    link = Link(config)
    await link._open()
    try:
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(link._read_loop(), name="link-reader")]
            if link.endpoint.kind == "tcp":
                tasks.append(tg.create_task(link._pump_stream(link._tcp_reader_task_input), name="link-tcp"))
            elif link.endpoint.kind == "tcpin":
                tasks.append(tg.create_task(link._pump_tcp_server(), name="link-tcpin"))
            elif link.endpoint.kind == "serial":
                tasks.append(tg.create_task(link._pump_serial(), name="link-serial"))
            tasks.append(tg.create_task(link._heartbeat_loop(), name="link-heartbeat"))
            try:
                yield link
            finally:
                for t in tasks:
                    t.cancel()
    finally:
        link._close()
        await asyncio.sleep(0)
