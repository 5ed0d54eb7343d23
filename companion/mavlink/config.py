"""How the companion's link is opened (connection strings, ids, signing) and what it counts."""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.mavlink.errors import LinkError
from companion.mavlink.signing import FUTURE_LIMIT_S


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
    """How to open the link.

    ``signing_key`` (32 bytes) turns MAVLink 2 signing on: outgoing frames signed, incoming
    unsigned ones rejected except RADIO_STATUS. ``signing_state_path`` (only used with a key)
    names the file where the last signing timestamps are kept across restarts (a replay of an
    already accepted frame stays rejected after a restart); ``signing_future_s`` bounds how far
    ahead of our clock a signed timestamp may be (None: no bound; needs a correct clock).

    ``target_system`` / ``target_component`` choose the vehicle; None takes the first autopilot
    HEARTBEAT heard. Once chosen, the target never changes; for UDP only the address it was
    heard from is accepted afterwards.
    """

    url: str
    source_system: int | None = None
    source_component: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
    heartbeat_hz: float = 1.0
    signing_key: bytes | None = None
    link_id: int = 0
    target_system: int | None = None
    target_component: int | None = None
    signing_state_path: str | os.PathLike[str] | None = None
    signing_future_s: float | None = FUTURE_LIMIT_S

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
        if self.target_system is not None and not 1 <= self.target_system <= 255:
            raise LinkError(f"target system id {self.target_system} outside 1..255")
        if self.target_component is not None and not 1 <= self.target_component <= 255:
            raise LinkError(f"target component id {self.target_component} outside 1..255")
        if self.signing_future_s is not None and not (math.isfinite(self.signing_future_s) and self.signing_future_s > 0):
            raise LinkError(f"signing future bound {self.signing_future_s!r} s must be > 0 (or None)")


def signing_key_from_text(text: str) -> bytes:
    """A 64-hex-digit key as given on the command line; anything else is a passphrase hashed with
    SHA-256 (the MAVProxy ``signing setup`` convention)."""
    t = text.strip()
    if re.fullmatch(r"[0-9a-fA-F]{64}", t):
        return bytes.fromhex(t)
    return hashlib.sha256(t.encode()).digest()


@dataclass(slots=True)
class LinkCounters:
    """What went over the link.

    ``drops`` = sequence-number gaps (messages lost on the way), counted on every frame whose CRC
    (and signature, when signing) checks out, whether the dialect knows its id or not.
    ``unknown_ids`` counts such frames by message id (PX4's 8, 380, 410, 411, 436 …): not
    errors. ``unverified_frames``: ids no dialect knows, so their CRC cannot be checked
    (mostly line noise). ``signature_rejects`` is every frame refused by signing;
    ``signature_replays`` / ``signature_future`` the ones with a good signature refused for an
    old or a far-future timestamp. ``foreign_datagrams``: UDP datagrams from another address
    than the locked vehicle's; ``other_autopilot_heartbeats``: HEARTBEATs of autopilots other
    than the target. ``rx_overflow``: receive chunks dropped because the reader fell behind.
    """

    rx_messages: int = 0
    tx_messages: int = 0
    rx_bytes: int = 0
    tx_bytes: int = 0
    drops: int = 0
    crc_errors: int = 0
    bad_bytes: int = 0
    signature_rejects: int = 0
    signature_replays: int = 0
    signature_future: int = 0
    other_errors: int = 0
    unverified_frames: int = 0
    foreign_datagrams: int = 0
    other_autopilot_heartbeats: int = 0
    rx_overflow: int = 0
    unsent: int = 0
    by_type: dict[str, int] = field(default_factory=dict)
    unknown_ids: dict[int, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {k: getattr(self, k) for k in self.__slots__ if k not in ("by_type", "unknown_ids")}
        d["unknown_ids"] = {str(k): v for k, v in sorted(self.unknown_ids.items())}
        return d
