"""The link's receive path: parse what the transport delivered, count what is wrong, dispatch the rest.

Corrupt input never raises: robust parsing turns it into ``MAVLink_bad_data``, counted (CRC errors,
bad prefix bytes, bad signatures) and dropped. Frames of ids the dialect lacks (``MAVLink_unknown``;
PX4 sends several) are CRC-checked with :mod:`companion.mavlink.frames`, counted by id in
``counters.unknown_ids`` (not as errors), and PX4's EVENT among them is decoded
(:mod:`companion.mavlink.px4_events`). Sequence gaps per (sysid, compid) are counted as drops on
every frame that passed its checks, before it is dispatched: to the listeners, the
:meth:`LinkReceiver.recv_match` waiters, and (STATUSTEXT chunks joined, EVENTs) the text listeners.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.mavlink.config import LinkConfig
from companion.mavlink.errors import LinkTimeout
from companion.mavlink.frames import crc_ok, parse_header
from companion.mavlink.px4_event_protocol import (CURRENT_EVENT_SEQUENCE_ID, CURRENT_MODE_ID, CurrentMode,
                                                  EventSequence, RequestEvent, decode_current_event_sequence,
                                                  decode_current_mode)
from companion.mavlink.px4_events import EVENT_MSG_ID, GENERIC_REFUSAL_EVENTS, Px4Event, decode_event
from companion.mavlink.target_lock import LinkTargetLock
from companion.mavlink.texts import StatustextAssembler, VehicleText
from companion.mavlink.transport import _add

log = logging.getLogger("companion.mavlink.link")  # the link's log records keep their name

#: Bounds on what hostile traffic can make the link remember.
_MAX_SEQ_STREAMS = 4096
_MAX_UNKNOWN_IDS = 256
_TEXTS_KEPT = 64


#: Refusal texts that name no cause (PX4's STATUSTEXT twin of commander_arm_denied_resolve_failures).
_GENERIC_REFUSAL_TEXTS = ("Arming denied: Resolve system health failures first",)


def is_generic_refusal(vt: VehicleText) -> bool:
    """A refusal that only says "something failed" (the specific reason is another text)."""
    if vt.event_id is not None:
        return vt.event_id in GENERIC_REFUSAL_EVENTS
    return vt.text.strip() in _GENERIC_REFUSAL_TEXTS


class LinkReceiver(LinkTargetLock):
    """The receive half of :class:`~companion.mavlink.link.Link`."""

    def __init__(self, config: LinkConfig) -> None:
        super().__init__(config)
        self.texts: collections.deque[VehicleText] = collections.deque(maxlen=_TEXTS_KEPT)
        self.events: collections.deque[Px4Event] = collections.deque(maxlen=_TEXTS_KEPT)
        self._listeners: list[Callable[[Any], None]] = []
        self._text_listeners: list[Callable[[VehicleText], None]] = []
        self._event_listeners: list[Callable[[Px4Event], None]] = []
        self._mode_listeners: list[Callable[[CurrentMode], None]] = []
        #: PX4 event sequence per sender (companion/mavlink/px4_event_protocol.py): missed EVENTs are
        #: asked for again with REQUEST_EVENT.
        self.event_sequences: dict[tuple[int, int], EventSequence] = {}
        self._waiters: list[tuple[frozenset[str] | None, Callable[[Any], bool] | None, asyncio.Future]] = []
        self._last_seq: dict[tuple[int, int], int] = {}
        self._assembler = StatustextAssembler()
        self.last_rx_monotonic: float | None = None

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
        src = (h.src_system, h.src_component)
        if h.msg_id == EVENT_MSG_ID:
            ev = decode_event(h.payload, h.src_system, h.src_component)
            if ev is not None:
                self._on_event(ev)
                self._ask_again(src, lambda q: q.on_event(ev.sequence, time.monotonic()))
        elif h.msg_id == CURRENT_EVENT_SEQUENCE_ID:
            seq = decode_current_event_sequence(h.payload)
            if seq is not None:
                self._ask_again(src, lambda q: q.on_current(seq, time.monotonic()))
        elif h.msg_id == CURRENT_MODE_ID:
            cm = decode_current_mode(h.payload, h.src_system, h.src_component)
            if cm is not None:
                for fn in list(self._mode_listeners):
                    try:
                        fn(cm)
                    except Exception:
                        log.exception("mode listener %r failed", fn)

    def _ask_again(self, src: tuple[int, int], step: Callable[[EventSequence], tuple[int, int] | None]) -> None:
        """Track the target's event sequence; REQUEST_EVENT for the events it sent that never came."""
        if self.target is None or src != self.target:
            return
        q = self.event_sequences.setdefault(src, EventSequence())
        rng = step(q)
        if rng is not None:
            log.info("PX4 events %d..%d missed: asking for them again", *rng)
            self.send(RequestEvent(src[0], src[1], *rng))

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

    def add_listener(self, fn: Callable[[Any], None]) -> Callable[[], None]:
        """Call ``fn(msg)`` for every message; returns a function that removes it."""
        return _add(self._listeners, fn)

    def add_text_listener(self, fn: Callable[[VehicleText], None]) -> Callable[[], None]:
        """Call ``fn(text)`` for every whole STATUSTEXT and every PX4 EVENT (any sender); returns a remover."""
        return _add(self._text_listeners, fn)

    def add_mode_listener(self, fn: Callable[[CurrentMode], None]) -> Callable[[], None]:
        """Call ``fn(current_mode)`` for every CURRENT_MODE (436) the link decodes; returns a remover."""
        return _add(self._mode_listeners, fn)

    def add_event_listener(self, fn: Callable[[Px4Event], None]) -> Callable[[], None]:
        """Call ``fn(event)`` for every decoded PX4 EVENT; returns a remover."""
        return _add(self._event_listeners, fn)

    def latest_vehicle_text(self, since_monotonic: float = 0.0,
                            max_severity: int = mavlink2.MAV_SEVERITY_DEBUG) -> VehicleText | None:
        """The most informative text (STATUSTEXT or EVENT) of the target's system received at or after
        ``since_monotonic`` with severity <= ``max_severity``; None if none. For refusal reasons: the
        newest specific one — PX4 sends its generic "Arming denied: Resolve system health failures
        first" before or after the check that failed, and that check is the reason."""
        generic = None
        for vt in reversed(self.texts):
            if vt.monotonic_s < since_monotonic:
                break
            if vt.severity <= max_severity and (self.target is None or vt.src_system == self.target[0]):
                if not is_generic_refusal(vt):
                    return vt
                generic = generic or vt
        return generic

    def latest_text(self, since_monotonic: float = 0.0, max_severity: int = mavlink2.MAV_SEVERITY_DEBUG) -> str:
        """:meth:`latest_vehicle_text`'s text, "" if none."""
        vt = self.latest_vehicle_text(since_monotonic, max_severity)
        return "" if vt is None else vt.text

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
