"""MAVLink 2 signing for the mock vehicle that a forged frame cannot switch off (issue 9).

pymavlink's ``MAVLink.check_signature`` stores the stream's timestamp *before* it compares the
signature, so one frame with a bad signature that names a legitimate (link_id, sysid, compid)
stream and a timestamp near 2^48 makes every later genuine frame of that stream "old".
:class:`SigningGuard` replaces that check on one codec instance (pymavlink stays the codec; only
the bound ``check_signature`` is shadowed) and accepts a signed frame only if, in this order:

1. the signature is right (SHA-256 of key + frame, first 6 bytes, constant-time compare);
2. its timestamp is at most ``max_future_s`` (default 60 s, MAX_FUTURE_S) ahead of the local clock:
   a genuine peer's clock is that close, a timestamp further ahead would let one frame push the
   stream (and our own timestamp) beyond every later frame;
3. it is strictly newer than the last accepted timestamp of its stream; a stream not seen before is
   accepted when it is at most one minute behind the local timestamp (the MAVLink 2 rule);

and only then updates the stream's timestamp and the local timestamp.

Persistence (MAVLink 2 spec: timestamps must keep increasing across restarts): with a state file,
the last accepted timestamp of every stream and the last local (sent/accepted) timestamp are kept
per key (keyed by a fingerprint, never the key). The file is rewritten atomically after every
accepted frame and, for the sent timestamp, at most once a second (``tick``) and on ``close``; a
restarted vehicle loads it, so a frame accepted before the restart is rejected after it. Without a
state file the protection lasts for the life of the process only.

Timestamps are MAVLink units: 10 µs since 2015-01-01 00:00:00 UTC.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import os
import struct
import time
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger(__name__)

SIGNING_EPOCH_S = 1420070400          # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000                 # MAVLink signing timestamp unit: 10 µs
MAX_FUTURE_S = 60.0                   # accept timestamps at most this far ahead of the local clock
NEW_STREAM_MAX_BEHIND_S = 60.0        # a new stream may be this far behind the local timestamp (spec)
MAX_STREAMS_PER_KEY = 256             # streams remembered per key (oldest forgotten first)
TX_SAVE_INTERVAL_S = 1.0              # wall seconds between saves of the sent timestamp
STATE_VERSION = 1
_SIG_LEN = 13                         # link_id (1) + timestamp (6) + signature (6)
_TS = struct.Struct("<IH")


class SigningStateError(ValueError):
    """The signing state file cannot be read or written."""


def now_ticks(clock: Callable[[], float] = time.time) -> int:
    """The local signing clock in MAVLink units."""
    return int((clock() - SIGNING_EPOCH_S) * TICKS_PER_S)


def key_fingerprint(key: bytes) -> str:
    """Identifies a key in the state file without revealing it."""
    return hashlib.sha256(b"beeline-sim-signing-state\0" + key).hexdigest()[:16]


def frame_timestamp(msgbuf: bytes | bytearray) -> tuple[int, int]:
    """(link_id, timestamp) of a signed MAVLink 2 frame."""
    lo, hi = _TS.unpack(bytes(msgbuf[-12:-6]))
    return msgbuf[-13], lo + (hi << 32)


class SigningGuard:
    """Signature check and per-stream replay state for one secret key (one vehicle)."""

    def __init__(self, key: bytes, state_path: str | Path | None = None, *, link_id: int = 0,
                 max_future_s: float = MAX_FUTURE_S, clock: Callable[[], float] = time.time,
                 monotonic: Callable[[], float] = time.monotonic):
        if not isinstance(key, (bytes, bytearray)) or len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        if not (max_future_s > 0):
            raise ValueError(f"max_future_s must be > 0, got {max_future_s!r}")
        self.key = bytes(key)
        self.link_id = int(link_id) & 0xFF
        self.max_future_ticks = int(max_future_s * TICKS_PER_S)
        self._clock = clock
        self._monotonic = monotonic
        self._fp = key_fingerprint(self.key)
        self.path = Path(state_path) if state_path is not None else None
        self.streams: dict[tuple[int, int, int], int] = {}
        self.timestamp = 0                 # highest timestamp sent or accepted
        self.restored_timestamp = 0        # from the state file (0 = none)
        self._other_keys: dict[str, Any] = {}
        self._tx_dirty = False
        self._last_save_wall = -1e18
        self.counts: dict[str, int] = {k: 0 for k in ("good", "bad_signature", "future", "replay",
                                                       "stale_new_stream", "short")}
        if self.path is not None:
            self._load()
        self.timestamp = max(self.timestamp, now_ticks(clock))

    # ------------------------------------------------------------------ codec integration
    def install(self, codec: Any, sign_outgoing: bool = False) -> None:
        """Make `codec` (a pymavlink MAVLink instance) verify with this guard (and sign, if asked)."""
        codec.signing.secret_key = self.key
        codec.signing.link_id = self.link_id
        codec.signing.timestamp = self.timestamp
        codec.signing.sign_outgoing = sign_outgoing
        codec.check_signature = self.check  # shadows pymavlink's method on this instance only

    def check(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's check_signature contract: True to accept the signed frame `msgbuf`."""
        if len(msgbuf) < _SIG_LEN + 12:
            self.counts["short"] += 1
            return False
        digest = hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self.counts["bad_signature"] += 1
            return False
        link_id, ts = frame_timestamp(msgbuf)
        now = now_ticks(self._clock)
        if ts > now + self.max_future_ticks:
            self.counts["future"] += 1
            log.info("signed frame from %d/%d rejected: timestamp %.0f s ahead of the local clock",
                     src_system, src_component, (ts - now) / TICKS_PER_S)
            return False
        stream = (int(link_id), int(src_system), int(src_component))
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                self.counts["replay"] += 1
                return False
        elif ts + int(NEW_STREAM_MAX_BEHIND_S * TICKS_PER_S) < max(self.timestamp, now):
            self.counts["stale_new_stream"] += 1
            return False
        self.streams[stream] = ts
        if len(self.streams) > MAX_STREAMS_PER_KEY:
            del self.streams[min(self.streams, key=self.streams.__getitem__)]
        self.timestamp = max(self.timestamp, ts)
        self.counts["good"] += 1
        if self.path is not None:
            self.save()
        return True

    def outgoing_timestamp(self, current: int) -> int:
        """The timestamp the encoder should sign its next frame with (never below anything seen)."""
        ts = max(int(current), now_ticks(self._clock), self.restored_timestamp + 1)
        if ts > self.timestamp:
            self.timestamp = ts
            self._tx_dirty = True
        return ts

    # ------------------------------------------------------------------ persistence
    def tick(self) -> None:
        """Save the sent timestamp now and then (call from a periodic task)."""
        if self.path is not None and self._tx_dirty and \
                self._monotonic() - self._last_save_wall >= TX_SAVE_INTERVAL_S:
            self.save()

    def close(self) -> None:
        if self.path is not None:
            self.save()

    def _load(self) -> None:
        assert self.path is not None
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningStateError(f"{self.path}: cannot read signing state ({exc})") from None
        try:
            data = json.loads(text)
            if not isinstance(data, dict) or data.get("version") != STATE_VERSION:
                raise ValueError(f"expected a version {STATE_VERSION} object")
            keys = data.get("keys", {})
            if not isinstance(keys, dict):
                raise ValueError("'keys' is not an object")
            mine = keys.pop(self._fp, None)
            self._other_keys = keys
            if mine is not None:
                ts = mine.get("timestamp", 0)
                if isinstance(ts, bool) or not isinstance(ts, int) or ts < 0:
                    raise ValueError("bad timestamp")
                self.timestamp = self.restored_timestamp = ts
                for name, value in dict(mine.get("streams", {})).items():
                    link, sysid, compid = (int(x) for x in str(name).split("/"))
                    if isinstance(value, bool) or not isinstance(value, int):
                        raise ValueError(f"bad stream timestamp for {name}")
                    self.streams[(link, sysid, compid)] = value
        except (ValueError, TypeError, AttributeError, RecursionError) as exc:
            raise SigningStateError(f"{self.path}: invalid signing state ({exc})") from None
        log.info("signing state restored from %s: %d streams", self.path, len(self.streams))

    def save(self) -> None:
        """Write the state file atomically (temporary file + rename)."""
        assert self.path is not None
        keys = dict(self._other_keys)
        keys[self._fp] = {"timestamp": self.timestamp,
                          "streams": {f"{l}/{s}/{c}": ts for (l, s, c), ts in self.streams.items()}}
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_text(json.dumps({"version": STATE_VERSION, "keys": keys}), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:
            log.warning("cannot save signing state to %s: %s", self.path, exc)
            return
        self._tx_dirty = False
        self._last_save_wall = self._monotonic()
