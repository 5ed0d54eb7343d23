"""The companion's MAVLink 2 endpoint: pymavlink's generated codec used sans-IO over asyncio transports.

``open_link(LinkConfig(url=...))`` opens one of the connection strings pymavlink's ``mavutil``
understands and yields a :class:`Link`:

- ``udpin:HOST:PORT`` (also ``udp:``) binds a UDP port and answers whoever talked to it last
  (ArduPilot SITL ``--out udp:127.0.0.1:14550``, PX4 SITL's onboard link to 14540);
- ``udpout:HOST:PORT`` sends to a UDP port and receives the replies on the same socket;
- ``tcp:HOST:PORT`` connects to a TCP server (ArduPilot SITL's 5760), ``tcpin:HOST:PORT`` listens for one;
- ``/dev/ttyUSB0[,BAUD]`` (or ``serial:/dev/ttyUSB0[:BAUD]``) opens a serial port with pyserial,
  which is optional and only needed for serial links.

The codec (``pymavlink.dialects.v20.ardupilotmega.MAVLink``) is fed bytes with ``parse_buffer``
and encodes with ``msg.pack``; no pymavlink I/O (``mavutil``) is used. Corrupt input never raises:
robust parsing turns it into ``MAVLink_bad_data`` which is counted (CRC errors, bad prefix bytes,
bad signatures) and dropped. Sequence gaps per (sysid, compid) are counted as drops.

The link owns two tasks in its own ``TaskGroup``: the reader (parses what the transport
delivered and dispatches each message) and the 1 Hz heartbeat sender (the companion's
HEARTBEAT: ``MAV_TYPE_ONBOARD_CONTROLLER``, ``MAV_AUTOPILOT_INVALID``, compid 191
``MAV_COMP_ID_ONBOARD_COMPUTER``). Both are cancelled when the ``async with`` block exits.

Identity: the companion shares the vehicle's system id (the MAVLink convention for components
on one vehicle). ``source_system=None`` (default) starts as 1 — the default of ArduPilot's
``SYSID_THISMAV`` and PX4's ``MAV_SYS_ID`` — and adopts the vehicle's sysid when its first
autopilot HEARTBEAT arrives. It never defaults to 255: that is the GCS id ArduPilot's
``SYSID_MYGCS`` watches, and a companion using it would mask the GCS failsafe.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import re
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.mavlink.errors import LinkError, LinkTimeout

log = logging.getLogger(__name__)

MAV = mavlink2
Message = mavlink2.MAVLink_message

#: MAVLink 2 signing timestamps count 10 µs units from 2015-01-01T00:00:00Z.
SIGNING_EPOCH_S = 1420070400
#: Messages accepted unsigned even when signing is on (radio modems cannot sign; MAVProxy does the same).
UNSIGNED_ALLOWED_IDS = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})

_NOT_AUTOPILOTS = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
        mavlink2.MAV_TYPE_CAMERA,
    }
)


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection string. ``kind`` is udpin, udpout, tcp, tcpin or serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200


def parse_connection(url: str) -> Endpoint:
    """Parse a pymavlink-style connection string; raise :class:`LinkError` naming what is wrong."""
    s = url.strip()
    if not s:
        raise LinkError("empty connection string")
    m = re.fullmatch(r"(udpin|udpout|udp|tcp|tcpin):(?://)?([^:]*):(\d+)", s)
    if m:
        kind, host, port = m.group(1), m.group(2), int(m.group(3))
        if kind == "udp":
            kind = "udpin"
        if not 0 <= port <= 65535:
            raise LinkError(f"connection string {url!r}: port {port} outside 0..65535")
        if not host:
            host = "0.0.0.0" if kind in ("udpin", "tcpin") else "127.0.0.1"
        return Endpoint(kind, host, port)
    m = re.fullmatch(r"serial:(?://)?([^:,]+)(?:[:,](\d+))?", s) or re.fullmatch(
        r"(/dev/[^,:]+|COM\d+)(?:,(\d+))?", s
    )
    if m:
        return Endpoint("serial", device=m.group(1), baud=int(m.group(2) or 115200))
    raise LinkError(
        f"connection string {url!r} not understood: use udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device /dev/ttyX[,BAUD]"
    )


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How to open the link. ``signing_key`` (32 bytes) turns MAVLink 2 signing on (outgoing signed,
    incoming unsigned rejected except RADIO_STATUS)."""

    url: str
    source_system: int | None = None
    source_component: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
    heartbeat_hz: float = 1.0
    signing_key: bytes | None = None
    link_id: int = 0

    def __post_init__(self) -> None:
        if self.source_system is not None and not 1 <= self.source_system <= 255:
            raise LinkError(f"source system id {self.source_system} outside 1..255")
        if not 1 <= self.source_component <= 255:
            raise LinkError(f"source component id {self.source_component} outside 1..255")
        if not (math.isfinite(self.heartbeat_hz) and self.heartbeat_hz >= 0):
            raise LinkError(f"heartbeat rate {self.heartbeat_hz!r} must be >= 0")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise LinkError(f"signing key must be 32 bytes, got {len(self.signing_key)}")
        if not 0 <= self.link_id <= 255:
            raise LinkError(f"signing link id {self.link_id} outside 0..255")


def signing_key_from_text(text: str) -> bytes:
    """A 64-hex-digit key as given on the command line; anything else is a passphrase hashed with
    SHA-256 (the MAVProxy ``signing setup`` convention)."""
    import hashlib

    t = text.strip()
    if re.fullmatch(r"[0-9a-fA-F]{64}", t):
        return bytes.fromhex(t)
    return hashlib.sha256(t.encode()).digest()


@dataclass(slots=True)
class LinkCounters:
    """What went over the link. ``drops`` = sequence-number gaps (messages lost on the way)."""

    rx_messages: int = 0
    tx_messages: int = 0
    rx_bytes: int = 0
    tx_bytes: int = 0
    drops: int = 0
    crc_errors: int = 0
    bad_bytes: int = 0
    signature_rejects: int = 0
    other_errors: int = 0
    unsent: int = 0
    by_type: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__slots__ if k != "by_type"}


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
    message. ``target`` is (sysid, compid) of the first autopilot HEARTBEAT seen.
    """

    def __init__(self, config: LinkConfig) -> None:
        self.config = config
        self.endpoint = parse_connection(config.url)
        self.counters = LinkCounters()
        self.mav = mavlink2.MAVLink(_Writer(self), srcSystem=config.source_system or 1, srcComponent=config.source_component)
        self.mav.robust_parsing = True
        if config.signing_key is not None:
            self._enable_signing(config.signing_key, config.link_id)
        self.target: tuple[int, int] | None = None
        self.target_heartbeat: Any = None
        self._target_found = asyncio.Event()
        self._listeners: list[Callable[[Any], None]] = []
        self._waiters: list[tuple[frozenset[str] | None, Callable[[Any], bool] | None, asyncio.Future]] = []
        self._rx: asyncio.Queue[tuple[bytes, bool]] = asyncio.Queue()
        self._last_seq: dict[tuple[int, int], int] = {}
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
        s.timestamp = int((time.time() - SIGNING_EPOCH_S) * 100_000)
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED_IDS

    @property
    def signing(self) -> bool:
        return self.mav.signing.secret_key is not None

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

    async def _pump_stream(self, reader: asyncio.StreamReader) -> None:
        while True:
            data = await reader.read(4096)
            if not data:
                log.info("tcp peer closed the connection")
                return
            self._rx.put_nowait((data, False))

    async def _pump_serial(self) -> None:
        ser = self._serial
        while True:
            data = await asyncio.to_thread(ser.read, 4096)
            if data:
                self._rx.put_nowait((bytes(data), False))

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.endpoint.kind == "udpin":
            self._peer = addr[:2]
        self._rx.put_nowait((data, True))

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

    def _close(self) -> None:
        self._closing = True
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
            data, is_datagram = await self._rx.get()
            self.feed(data, datagram=is_datagram)

    def feed(self, data: bytes, datagram: bool = False) -> list[Any]:
        """Parse ``data`` and dispatch the messages; corrupt input is counted, never raised.

        ``datagram``: the bytes are one UDP datagram, so a partial frame left at its end is dropped
        (MAVLink frames never span datagrams) instead of corrupting the next one.
        """
        self.counters.rx_bytes += len(data)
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
                self.counters.other_errors += 1
                continue
            good.append(m)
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

    def _dispatch(self, m: Any) -> None:
        c = self.counters
        c.rx_messages += 1
        t = m.get_type()
        c.by_type[t] = c.by_type.get(t, 0) + 1
        self.last_rx_monotonic = time.monotonic()
        src = (m.get_srcSystem(), m.get_srcComponent())
        seq = m.get_seq()
        last = self._last_seq.get(src)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a large "gap" is a restart or reordering, not loss
                c.drops += gap
        self._last_seq[src] = seq
        if t == "HEARTBEAT" and self.target is None:
            if m.autopilot != mavlink2.MAV_AUTOPILOT_INVALID and m.type not in _NOT_AUTOPILOTS:
                self.target = src
                self.target_heartbeat = m
                if self.config.source_system is None:
                    self.mav.srcSystem = src[0]
                self._target_found.set()
                log.info("vehicle found: sysid %d compid %d autopilot %d type %d", src[0], src[1], m.autopilot, m.type)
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

    # ---------------------------------------------------------------- API
    def add_listener(self, fn: Callable[[Any], None]) -> Callable[[], None]:
        """Call ``fn(msg)`` for every message; returns a function that removes it."""
        self._listeners.append(fn)

        def remove() -> None:
            with contextlib.suppress(ValueError):
                self._listeners.remove(fn)

        return remove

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
        """Wait for the first autopilot HEARTBEAT; returns its (sysid, compid)."""
        try:
            async with asyncio.timeout(timeout_s):
                await self._target_found.wait()
        except TimeoutError:
            raise LinkTimeout(f"autopilot HEARTBEAT on {self.config.url}", timeout_s) from None
        assert self.target is not None
        return self.target

    def send(self, msg: Any) -> None:
        """Encode (MAVLink 2, signed if a key is set) and send one message."""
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
