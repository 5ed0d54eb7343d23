"""Vehicle side of the MAVLink mission protocol for MISSION, FENCE and RALLY lists.

Upload (MISSION_COUNT -> MISSION_REQUEST_INT ... -> MISSION_ACK) with per-item timeouts and retries,
download (MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT ...), clear. Sans-IO: the caller
feeds received messages and a wall clock to `tick`, and gets messages out through `send`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any, Callable

log = logging.getLogger(__name__)

MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_FENCE = 1
MAV_MISSION_TYPE_RALLY = 2
MAV_MISSION_TYPE_ALL = 255
MISSION_TYPES = (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID = 6  # MAV_MISSION_INVALID_PARAM1 (fence vertex count)
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15

_LOCAL_FRAMES = {1, 7, 8, 9, 20, 21}


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored item (INT encoding: x/y are degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7


@dataclass(slots=True)
class _Upload:
    mission_type: int
    count: int
    peer: tuple[int, int]
    items: list[MissionItem]
    last_send_s: float
    retries: int = 0


# A commit hook validates/applies a finished upload and returns a MAV_MISSION_RESULT.
CommitHook = Callable[[int, list[MissionItem]], int]
# Called when an upload is refused for size: (mission_type, count, capacity).
NoSpaceHook = Callable[[int, int, int], None]


class MissionServer:
    """Stores the three lists and runs the transfers (one upload per mission type at a time).

    capacity: the most items each mission type may hold (absent = unlimited); a MISSION_COUNT
    above it is answered MISSION_ACK NO_SPACE at once (ArduPilot: 70 fence items, PX4: 64), and
    on_no_space is told (ArduPilot follows with a STATUSTEXT).
    """

    def __init__(self, mav: Any, send: Callable[[Any], None], *, allow_float_requests: bool,
                 on_commit: CommitHook | None = None, timeout_s: float = 0.5, max_retries: int = 5,
                 capacity: dict[int, int] | None = None, on_no_space: NoSpaceHook | None = None):
        self._mav = mav
        self._send = send
        self._allow_float = allow_float_requests
        self._on_commit = on_commit
        self.capacity: dict[int, int] = dict(capacity or {})
        self._on_no_space = on_no_space
        self.timeout_s = timeout_s
        self.max_retries = max_retries
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        self._uploads: dict[int, _Upload] = {}
        self._completed: dict[int, tuple[tuple[int, int], int, int]] = {}  # type -> (peer, count, result)
        self.upload_counter = 0

    # ---- helpers -------------------------------------------------------------------------
    def _ack(self, peer: tuple[int, int], mission_type: int, result: int) -> None:
        self._send(self._mav.mission_ack_encode(peer[0], peer[1], result, mission_type))

    def _request(self, up: _Upload, now_s: float) -> None:
        up.last_send_s = now_s
        self._send(self._mav.mission_request_int_encode(up.peer[0], up.peer[1], len(up.items), up.mission_type))

    def set_list(self, mission_type: int, items: list[MissionItem]) -> None:
        self.lists[mission_type] = [replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]

    # ---- message handlers ----------------------------------------------------------------
    def handle(self, msg: Any, peer: tuple[int, int], now_s: float) -> bool:
        """Handle a mission-protocol message; returns False if it is not one."""
        t = msg.get_type()
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        if t == "MISSION_COUNT":
            self._on_count(msg, peer, mission_type, now_s)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, peer, mission_type, now_s, is_int=(t == "MISSION_ITEM_INT"))
        elif t == "MISSION_REQUEST_LIST":
            if mission_type not in self.lists:
                self._ack(peer, mission_type, MAV_MISSION_UNSUPPORTED)
                return True
            self._send(self._mav.mission_count_encode(peer[0], peer[1], len(self.lists[mission_type]), mission_type))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, peer, mission_type, is_int=(t == "MISSION_REQUEST_INT"))
        elif t == "MISSION_CLEAR_ALL":
            types = MISSION_TYPES if mission_type == MAV_MISSION_TYPE_ALL else (mission_type,)
            if any(tt not in self.lists for tt in types):
                self._ack(peer, mission_type, MAV_MISSION_UNSUPPORTED)
                return True
            for tt in types:
                self._uploads.pop(tt, None)
                result = self._commit(tt, [])
            self._ack(peer, mission_type, MAV_MISSION_ACCEPTED)
        elif t == "MISSION_ACK":
            pass  # end of a download (or a GCS cancelling): nothing to do
        else:
            return False
        return True

    def _on_count(self, msg: Any, peer: tuple[int, int], mission_type: int, now_s: float) -> None:
        if mission_type not in self.lists:
            self._ack(peer, mission_type, MAV_MISSION_UNSUPPORTED)
            return
        count = int(msg.count)
        self._completed.pop(mission_type, None)
        cap = self.capacity.get(mission_type)
        if cap is not None and count > cap:
            self._uploads.pop(mission_type, None)
            log.info("upload of %d items (type %d) refused: capacity %d", count, mission_type, cap)
            self._ack(peer, mission_type, MAV_MISSION_NO_SPACE)
            if self._on_no_space is not None:
                self._on_no_space(mission_type, count, cap)
            return
        if count == 0:
            self._uploads.pop(mission_type, None)
            result = self._commit(mission_type, [])
            self._ack(peer, mission_type, result)
            return
        up = _Upload(mission_type, count, peer, [], now_s)
        self._uploads[mission_type] = up
        self._request(up, now_s)

    def _on_item(self, msg: Any, peer: tuple[int, int], mission_type: int, now_s: float, is_int: bool) -> None:
        up = self._uploads.get(mission_type)
        if up is None:
            done = self._completed.get(mission_type)
            if done is not None and done[0] == peer and int(msg.seq) == done[1] - 1:
                self._ack(peer, mission_type, done[2])  # our final ACK was lost: repeat it
            return
        seq = int(msg.seq)
        if seq != len(up.items):
            self._request(up, now_s)  # duplicate or out of order: ask again for the one we need
            return
        frame = int(msg.frame)
        if is_int or frame in _LOCAL_FRAMES:
            x, y = int(msg.x), int(msg.y)
            if not is_int:
                x, y = int(round(msg.x * 1e4)), int(round(msg.y * 1e4))  # local float metres -> 1e-4 m
        else:
            x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
        up.items.append(MissionItem(seq, frame, int(msg.command), int(msg.current), int(msg.autocontinue),
                                    float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                                    x, y, float(msg.z), mission_type))
        up.retries = 0
        if len(up.items) < up.count:
            self._request(up, now_s)
            return
        del self._uploads[mission_type]
        result = self._commit(mission_type, up.items)
        self._completed[mission_type] = (peer, up.count, result)
        self._ack(peer, mission_type, result)

    def _commit(self, mission_type: int, items: list[MissionItem]) -> int:
        result = MAV_MISSION_ACCEPTED
        if self._on_commit is not None:
            result = self._on_commit(mission_type, items)
        if result == MAV_MISSION_ACCEPTED:
            self.lists[mission_type] = list(items)
            self.upload_counter += 1
        return result

    def _on_request(self, msg: Any, peer: tuple[int, int], mission_type: int, is_int: bool) -> None:
        if mission_type not in self.lists:
            self._ack(peer, mission_type, MAV_MISSION_UNSUPPORTED)
            return
        if not is_int and not self._allow_float:
            self._ack(peer, mission_type, MAV_MISSION_UNSUPPORTED)
            return
        items = self.lists[mission_type]
        seq = int(msg.seq)
        if not (0 <= seq < len(items)):
            self._ack(peer, mission_type, MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[seq]
        if is_int:
            self._send(self._mav.mission_item_int_encode(
                peer[0], peer[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type))
        else:
            scale = 1e4 if it.frame in _LOCAL_FRAMES else 1e7
            self._send(self._mav.mission_item_encode(
                peer[0], peer[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x / scale, it.y / scale, it.z, mission_type))

    # ---- timers ----------------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        """Resend requests of stalled uploads; cancel an upload after max_retries."""
        for mission_type, up in list(self._uploads.items()):
            if now_s - up.last_send_s < self.timeout_s:
                continue
            if up.retries >= self.max_retries:
                log.info("mission upload (type %d) timed out at item %d/%d", mission_type, len(up.items), up.count)
                del self._uploads[mission_type]
                self._ack(up.peer, mission_type, MAV_MISSION_OPERATION_CANCELLED)
                continue
            up.retries += 1
            self._request(up, now_s)

    @property
    def uploads_in_progress(self) -> int:
        return len(self._uploads)
