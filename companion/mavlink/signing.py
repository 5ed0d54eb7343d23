"""MAVLink 2 signature checks that a forged frame cannot subvert, and their persisted state.

pymavlink's ``MAVLink.check_signature`` records a stream's timestamp *before* it compares the
signature: one forged frame (no key, any signature) naming the vehicle's
(link_id, sysid, compid) stream with a timestamp near 2^48 makes every later genuine frame
"old", and the link drops the vehicle's traffic. :class:`SignatureVerifier` keeps pymavlink
as the codec (it is called from pymavlink's ``decode`` through an overridden
``check_signature``) but checks in the safe order:

1. the signature (SHA-256 of key + frame, constant-time compare) — a frame without the key
   never touches any state;
2. a timestamp more than ``future_limit_s`` (60 s by default) ahead of the local clock is
   rejected even with a good signature: a key holder with a broken clock (or a replayed
   capture from a peer whose clock was wrong) cannot push the stream to the end of time;
3. per stream (link_id, sysid, compid) the timestamp must increase; a stream not seen before
   may start at most 60 s behind our own timestamp (pymavlink's and the C library's rule);
4. only then the stream's timestamp is stored and our outgoing timestamp raised to it.

:class:`SigningStateFile` persists the last timestamp of every stream and our outgoing
timestamp per key, so that a restart neither reopens replays of frames already accepted nor
sends timestamps the vehicle has already seen (MAVLink 2 signing spec, "Timestamp handling":
store at least once a minute; start from the larger of the clock and the stored value). The
file is JSON, keyed by a fingerprint of the key (never the key itself), written atomically
(temporary file + ``os.replace``) and readable only by its owner.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import logging
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.mavlink.errors import LinkError

log = logging.getLogger(__name__)

#: MAVLink 2 signing timestamps count 10 µs units from 2015-01-01T00:00:00Z.
SIGNING_EPOCH_S = 1420070400
#: Signing timestamp units per second.
TICKS_PER_S = 100_000
#: A stream seen for the first time may start this far behind our own timestamp (pymavlink / C rule).
NEW_STREAM_BEHIND_S = 60.0
#: Default bound on how far ahead of the local clock a signed timestamp may be.
FUTURE_LIMIT_S = 60.0
#: The state file is rewritten at most this often while frames flow (and always on close).
SAVE_PERIOD_S = 2.0
#: MAVLink 2 header length, signature block length, incompat flag "signed".
_HEADER_LEN = 10
_SIG_LEN = 13
_IFLAG_SIGNED = 0x01
_FORMAT = "beeline-signing-state/1"
_MAX_STREAMS = 1024


def signing_now() -> int:
    """The local clock as a signing timestamp (10 µs units since 2015-01-01)."""
    return max(0, int((time.time() - SIGNING_EPOCH_S) * TICKS_PER_S))


def key_fingerprint(key: bytes) -> str:
    """A public name for a key in the state file: a domain-separated SHA-256, not reversible."""
    return hashlib.sha256(b"beeline signing state v1\x00" + bytes(key)).hexdigest()[:32]


class SigningStateError(LinkError):
    """The signing state file cannot be read or written."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"signing state file {path}: {reason}")


@dataclass(slots=True)
class SigningSnapshot:
    """What is persisted for one key: our outgoing timestamp and each stream's last timestamp."""

    tx_timestamp: int = 0
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    @property
    def highest(self) -> int:
        return max([self.tx_timestamp, *self.streams.values()])


class SigningStateFile:
    """The per-key signing state in a small JSON file (other keys' entries are kept as found)."""

    def __init__(self, path: str | os.PathLike[str], key: bytes) -> None:
        self.path = Path(path)
        self.key_id = key_fingerprint(key)
        self._others: dict[str, Any] = {}

    def load(self) -> SigningSnapshot:
        """Read the state for this key; a missing file is a first run. Raises :class:`SigningStateError`."""
        if not self.path.parent.is_dir():
            raise SigningStateError(self.path, f"directory {self.path.parent} does not exist")
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return SigningSnapshot()
        except OSError as exc:
            raise SigningStateError(self.path, f"cannot read: {exc.strerror or exc}") from exc
        try:
            doc = json.loads(text)
            if not isinstance(doc, dict) or doc.get("format") != _FORMAT or not isinstance(doc.get("keys"), dict):
                raise ValueError(f"not a {_FORMAT} file")
            keys = doc["keys"]
            self._others = {k: v for k, v in keys.items() if k != self.key_id}
            entry = keys.get(self.key_id)
            if entry is None:
                return SigningSnapshot()
            snap = SigningSnapshot(tx_timestamp=_ts(entry.get("tx_timestamp", 0)))
            for name, ts in dict(entry.get("streams", {})).items():
                link_id, sysid, compid = (int(x) for x in str(name).split(","))
                if not all(0 <= v <= 255 for v in (link_id, sysid, compid)):
                    raise ValueError(f"stream {name!r} out of range")
                snap.streams[(link_id, sysid, compid)] = _ts(ts)
            return snap
        except (ValueError, TypeError, AttributeError) as exc:
            raise SigningStateError(self.path, f"corrupt ({exc}); delete it only if no replay can reach the vehicle") from exc

    def save(self, snap: SigningSnapshot, durable: bool = False) -> None:
        """Write atomically (temporary file in the same directory, then ``os.replace``); ``durable`` fsyncs."""
        streams = dict(sorted(snap.streams.items(), key=lambda kv: kv[1])[-_MAX_STREAMS:])
        entry = {
            "tx_timestamp": int(snap.tx_timestamp),
            "streams": {f"{k[0]},{k[1]},{k[2]}": int(v) for k, v in sorted(streams.items())},
            "saved_unix_s": round(time.time(), 3),
        }
        doc = {"format": _FORMAT, "keys": {**self._others, self.key_id: entry}}
        data = json.dumps(doc, indent=1, sort_keys=True).encode()
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                if durable:
                    os.fsync(f.fileno())
            os.chmod(tmp, 0o600)
            os.replace(tmp, self.path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise


def _ts(v: Any) -> int:
    t = int(v)
    if not 0 <= t < 1 << 48:
        raise ValueError(f"timestamp {v!r} outside 0..2^48")
    return t


#: Rejection reasons passed to ``on_reject``.
REJECT_BAD_SIGNATURE = "bad_signature"
REJECT_FUTURE = "future"
REJECT_REPLAY = "replay"
REJECT_STALE_NEW_STREAM = "stale_new_stream"
REJECT_UNSIGNED = "unsigned"


class SignatureVerifier:
    """Checks signed MAVLink 2 frames in the safe order (see the module docstring).

    ``signing`` is pymavlink's ``MAVLinkSigning`` of the codec: its ``timestamp`` is our outgoing
    timestamp, raised here to the newest accepted one. ``clock`` returns the local signing time.
    ``on_reject(reason)`` is told why a frame was refused.
    """

    def __init__(
        self,
        key: bytes,
        signing: Any,
        future_limit_s: float | None = FUTURE_LIMIT_S,
        state_file: SigningStateFile | None = None,
        clock: Callable[[], int] = signing_now,
        on_reject: Callable[[str], None] | None = None,
    ) -> None:
        self.key = bytes(key)
        self.signing = signing
        self.future_limit = None if future_limit_s is None else int(future_limit_s * TICKS_PER_S)
        self.clock = clock
        self.on_reject = on_reject
        self.streams: dict[tuple[int, int, int], int] = {}
        self.state_file = state_file
        self._clock_floor = 0
        self._dirty = False
        self._last_save = -1e9
        self._save_failed = False
        if state_file is not None:
            snap = state_file.load()
            self.streams.update(snap.streams)
            # our clock can be wrong (no RTC); never below what this key has already seen
            self._clock_floor = snap.highest
            if snap.tx_timestamp:
                # frames sent after the last save: a few per 10 µs tick if our clock is sane, up to
                # a save period of clock time if it went backwards (a reboot without an RTC)
                sane = self.clock() >= snap.tx_timestamp
                margin_s = 0.1 if sane else SAVE_PERIOD_S + 1.0
                self.signing.timestamp = max(self.signing.timestamp, snap.tx_timestamp + int(margin_s * TICKS_PER_S))
        self.signing.timestamp = max(self.signing.timestamp, self.now())

    def now(self) -> int:
        """The local signing clock, never below the highest timestamp persisted for this key."""
        return max(self.clock(), self._clock_floor)

    def _reject(self, reason: str) -> bool:
        if self.on_reject is not None:
            self.on_reject(reason)
        return False

    def check(self, msgbuf: bytes | bytearray) -> bool:
        """True if ``msgbuf`` (one whole MAVLink 2 frame) is signed with our key and is fresh; then
        (and only then) the stream's timestamp is updated."""
        n = len(msgbuf)
        if n < _HEADER_LEN + 2 + _SIG_LEN or msgbuf[0] != 0xFD or not (msgbuf[2] & _IFLAG_SIGNED):
            return self._reject(REJECT_UNSIGNED)
        if n != _HEADER_LEN + msgbuf[1] + 2 + _SIG_LEN:
            return self._reject(REJECT_BAD_SIGNATURE)
        expected = hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            return self._reject(REJECT_BAD_SIGNATURE)
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        if self.future_limit is not None and timestamp > self.now() + self.future_limit:
            log.warning("signed frame from %d/%d %.0f s ahead of our clock: rejected (is either clock wrong?)",
                        msgbuf[5], msgbuf[6], (timestamp - self.now()) / TICKS_PER_S)
            return self._reject(REJECT_FUTURE)
        stream = (link_id, msgbuf[5], msgbuf[6])
        last = self.streams.get(stream)
        if last is not None:
            if timestamp <= last:
                return self._reject(REJECT_REPLAY)
        elif timestamp + int(NEW_STREAM_BEHIND_S * TICKS_PER_S) < self.signing.timestamp:
            return self._reject(REJECT_STALE_NEW_STREAM)
        self.streams[stream] = timestamp
        if timestamp > self.signing.timestamp:
            self.signing.timestamp = timestamp
        self._dirty = True
        self.maybe_save()
        return True

    def before_send(self) -> None:
        """Keep our outgoing timestamp at least at the local clock (pymavlink only adds 1 per frame)."""
        now = self.clock()
        if now > self.signing.timestamp:
            self.signing.timestamp = now
        self._dirty = True
        self.maybe_save()

    def snapshot(self) -> SigningSnapshot:
        return SigningSnapshot(tx_timestamp=int(self.signing.timestamp), streams=dict(self.streams))

    def maybe_save(self, force: bool = False) -> None:
        """Persist the state when it changed and ``SAVE_PERIOD_S`` has passed (or ``force``)."""
        if self.state_file is None or not (self._dirty or force):
            return
        t = time.monotonic()
        if not force and t - self._last_save < SAVE_PERIOD_S:
            return
        self._last_save = t
        try:
            self.state_file.save(self.snapshot(), durable=force)
            self._dirty = False
            self._save_failed = False
        except OSError as exc:
            if not self._save_failed:
                log.warning("cannot write signing state %s: %s", self.state_file.path, exc)
            self._save_failed = True
