"""The MAVLink mission protocol (INT variant) for missions, fences and rally points: download
and upload with per-step timeouts and retries.

Download: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT(seq) → MISSION_ITEM_INT,
for seq 0..n−1, then our MISSION_ACK. Upload: MISSION_COUNT → the vehicle requests each item
(MISSION_REQUEST_INT, or the deprecated MISSION_REQUEST which we answer the same way) → our
MISSION_ITEM_INT → the vehicle's MISSION_ACK. A missing answer is re-asked up to ``retries``
times, ``timeout_s`` apart (MAVSDK uses 0.5 s x 5; we default to 1 s x 5 for slow radios).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.errors import MissionTransferError
from companion.mavlink.link import Link

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from companion.geo.formats import FenceItem

MISSION = mav2.MAV_MISSION_TYPE_MISSION
FENCE = mav2.MAV_MISSION_TYPE_FENCE
RALLY = mav2.MAV_MISSION_TYPE_RALLY
_TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MISSION_ITEM_INT. ``lat_e7``/``lon_e7`` are degrees x 1e7 (``x``/``y``), ``alt_m`` is ``z``."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_e7: int = 0
    lon_e7: int = 0
    alt_m: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION

    @classmethod
    def from_msg(cls, m) -> "MissionItem":
        return cls(
            seq=m.seq, frame=m.frame, command=m.command, param1=m.param1, param2=m.param2, param3=m.param3,
            param4=m.param4, lat_e7=m.x, lon_e7=m.y, alt_m=m.z, current=m.current, autocontinue=m.autocontinue,
            mission_type=getattr(m, "mission_type", MISSION),
        )

    @classmethod
    def from_fence_item(cls, seq: int, fi: "FenceItem") -> "MissionItem":
        """A fence item (5001–5004) as item ``seq`` of a MAV_MISSION_TYPE_FENCE upload."""
        return cls(seq=seq, frame=fi.frame, command=fi.command, param1=fi.param1, param2=fi.param2, param3=fi.param3,
                   param4=fi.param4, lat_e7=fi.lat_e7, lon_e7=fi.lon_e7, alt_m=fi.alt_m, current=int(seq == 0),
                   autocontinue=0, mission_type=FENCE)

    def to_fence_item(self) -> "FenceItem":
        from companion.geo.formats import FenceItem

        return FenceItem(self.command, self.param1, self.param2, self.param3, self.param4, self.lat_e7, self.lon_e7,
                         self.alt_m, self.frame)

    def to_msg(self, target: tuple[int, int]):
        return mav2.MAVLink_mission_item_int_message(
            target[0], target[1], self.seq, self.frame, self.command, self.current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, int(self.lat_e7), int(self.lon_e7), float(self.alt_m),
            self.mission_type,
        )


@contextlib.contextmanager
def _queue(link: Link, types: set[str], target: tuple[int, int], mission_type: int):
    q: asyncio.Queue = asyncio.Queue()

    def on(m) -> None:
        if m.get_type() in types and m.get_srcSystem() == target[0]:
            if getattr(m, "mission_type", mission_type) == mission_type:
                q.put_nowait(m)

    remove = link.add_listener(on)
    try:
        yield q
    finally:
        remove()


async def _get(q: asyncio.Queue, timeout_s: float):
    try:
        async with asyncio.timeout(timeout_s):
            return await q.get()
    except TimeoutError:
        return None


def _ack_name(t: int) -> str:
    e = mav2.enums["MAV_MISSION_RESULT"].get(t)
    return e.name if e else str(t)


async def download(
    link: Link, target: tuple[int, int], mission_type: int = MISSION, timeout_s: float = 1.0, retries: int = 5
) -> list[MissionItem]:
    """All items of ``mission_type`` held by the vehicle, in sequence order."""
    what = _TYPE_NAMES.get(mission_type, str(mission_type))
    with _queue(link, {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK"}, target, mission_type) as q:
        count = None
        for _attempt in range(retries + 1):
            link.send(mav2.MAVLink_mission_request_list_message(target[0], target[1], mission_type))
            while (m := await _get(q, timeout_s)) is not None:
                if m.get_type() == "MISSION_COUNT":
                    count = m.count
                    break
                if m.get_type() == "MISSION_ACK" and m.type != mav2.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"{what} download refused by the vehicle: {_ack_name(m.type)}")
            if count is not None:
                break
        if count is None:
            raise MissionTransferError(f"{what} download: no MISSION_COUNT after {retries + 1} requests")
        items: list[MissionItem] = []
        for seq in range(count):
            item = None
            for _attempt in range(retries + 1):
                link.send(mav2.MAVLink_mission_request_int_message(target[0], target[1], seq, mission_type))
                while (m := await _get(q, timeout_s)) is not None:
                    if m.get_type() == "MISSION_ITEM_INT" and m.seq == seq:
                        item = MissionItem.from_msg(m)
                        break
                    if m.get_type() == "MISSION_ACK" and m.type != mav2.MAV_MISSION_ACCEPTED:
                        raise MissionTransferError(f"{what} download aborted by the vehicle at item {seq}: {_ack_name(m.type)}")
                if item is not None:
                    break
            if item is None:
                raise MissionTransferError(f"{what} download: item {seq} of {count} never arrived ({retries + 1} requests)")
            items.append(item)
        link.send(mav2.MAVLink_mission_ack_message(target[0], target[1], mav2.MAV_MISSION_ACCEPTED, mission_type))
    log.info("downloaded %d %s items", len(items), what)
    return items


async def upload(
    link: Link, target: tuple[int, int], items: list[MissionItem], mission_type: int = MISSION,
    timeout_s: float = 1.0, retries: int = 5,
) -> None:
    """Replace the vehicle's ``mission_type`` items with ``items`` (re-numbered 0..n−1)."""
    what = _TYPE_NAMES.get(mission_type, str(mission_type))
    items = [
        MissionItem(**{**{k: getattr(it, k) for k in MissionItem.__slots__}, "seq": i, "mission_type": mission_type})
        for i, it in enumerate(items)
    ]
    count_msg = mav2.MAVLink_mission_count_message(target[0], target[1], len(items), mission_type)
    with _queue(link, {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, target, mission_type) as q:
        link.send(count_msg)
        last_sent: int | None = None
        misses = 0
        while True:
            m = await _get(q, timeout_s)
            if m is None:
                misses += 1
                if misses > retries:
                    raise MissionTransferError(f"{what} upload: the vehicle stopped answering ({retries + 1} timeouts)")
                if last_sent is None:
                    link.send(count_msg)
                else:
                    link.send(items[last_sent].to_msg(target))
                continue
            misses = 0
            if m.get_type() == "MISSION_ACK":
                if m.type == mav2.MAV_MISSION_ACCEPTED and (last_sent == len(items) - 1 or not items):
                    log.info("uploaded %d %s items", len(items), what)
                    return
                if m.type != mav2.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"{what} upload refused by the vehicle: {_ack_name(m.type)}")
                continue
            seq = m.seq
            if not 0 <= seq < len(items):
                raise MissionTransferError(f"{what} upload: the vehicle asked for item {seq} of {len(items)}")
            link.send(items[seq].to_msg(target))
            last_sent = seq


async def clear(link: Link, target: tuple[int, int], mission_type: int = MISSION, timeout_s: float = 1.0, retries: int = 5) -> None:
    """MISSION_CLEAR_ALL, answered by MISSION_ACK."""
    what = _TYPE_NAMES.get(mission_type, str(mission_type))
    with _queue(link, {"MISSION_ACK"}, target, mission_type) as q:
        for _ in range(retries + 1):
            link.send(mav2.MAVLink_mission_clear_all_message(target[0], target[1], mission_type))
            m = await _get(q, timeout_s)
            if m is not None:
                if m.type != mav2.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"{what} clear refused: {_ack_name(m.type)}")
                return
    raise MissionTransferError(f"{what} clear: no MISSION_ACK")
