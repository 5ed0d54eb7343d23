"""What the vehicle says in words: STATUSTEXT (chunks joined) and PX4 EVENT, as one record type.

A STATUSTEXT carries at most 50 characters; MAVLink 2 senders split longer texts into chunks
with the same non-zero ``id`` and ``chunk_seq`` 0, 1, …; a chunk shorter than 50 characters
ends the text. :class:`StatustextAssembler` joins them per sender (a missing chunk reads "…";
a text left unfinished is flushed when the sender starts another one or after
``STALE_S``). ``id == 0`` is a whole text.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: Characters per STATUSTEXT chunk.
CHUNK_LEN = 50
#: An unfinished chunked text is flushed after this long without its next chunk.
STALE_S = 2.0


@dataclass(frozen=True, slots=True)
class VehicleText:
    """One thing the vehicle said. ``severity`` is MAV_SEVERITY (0 emergency … 7 debug);
    ``source`` is "STATUSTEXT" or "EVENT" (then ``event_id`` is PX4's event id)."""

    monotonic_s: float
    severity: int
    text: str
    src_system: int
    src_component: int
    source: str = "STATUSTEXT"
    event_id: int | None = None


def _text_of(m: Any) -> str:
    t = m.text
    if isinstance(t, (bytes, bytearray)):
        t = bytes(t).decode("utf-8", "replace")
    return str(t).split("\x00", 1)[0]


class StatustextAssembler:
    """Joins chunked STATUSTEXT per (sysid, compid); :meth:`add` returns finished texts."""

    def __init__(self) -> None:
        # (sysid, compid) -> (text id, severity, first chunk time, {chunk_seq: text})
        self._pending: dict[tuple[int, int], tuple[int, int, float, dict[int, str]]] = {}

    def add(self, m: Any, now_s: float) -> list[VehicleText]:
        src = (m.get_srcSystem(), m.get_srcComponent())
        text = _text_of(m)
        tid = int(getattr(m, "id", 0) or 0)
        seq = int(getattr(m, "chunk_seq", 0) or 0)
        out = self.flush_stale(now_s)
        pend = self._pending.get(src)
        if pend is not None and pend[0] != tid:
            out.append(self._finish(src, self._pending.pop(src)))
            pend = None
        if tid == 0:
            out.append(VehicleText(now_s, int(m.severity), text, *src))
            return out
        if pend is None:
            pend = (tid, int(m.severity), now_s, {})
            self._pending[src] = pend
        if len(pend[3]) < 64:  # 64 chunks = 3 200 characters: more is not a status text
            pend[3][seq] = text
        if len(text) < CHUNK_LEN:
            out.append(self._finish(src, self._pending.pop(src)))
        return out

    def flush_stale(self, now_s: float) -> list[VehicleText]:
        stale = [src for src, p in self._pending.items() if now_s - p[2] > STALE_S]
        return [self._finish(src, self._pending.pop(src)) for src in stale]

    @staticmethod
    def _finish(src: tuple[int, int], pend: tuple[int, int, float, dict[int, str]]) -> VehicleText:
        _tid, severity, t0, chunks = pend
        parts = [chunks.get(i, "…") for i in range(max(chunks) + 1)] if chunks else []
        return VehicleText(t0, severity, "".join(parts), *src)
