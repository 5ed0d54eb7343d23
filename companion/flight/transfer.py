"""The MAVLink mission protocol (INT variant) for missions, fences and rally points: download
and upload with per-step timeouts and retries.

Download: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT(seq) → MISSION_ITEM_INT,
for seq 0..n−1, then our MISSION_ACK. Upload: MISSION_COUNT → the vehicle requests each item
(MISSION_REQUEST_INT, or the deprecated MISSION_REQUEST which we answer the same way) → our
MISSION_ITEM_INT → the vehicle's MISSION_ACK. A missing answer is re-asked up to ``retries``
times, ``timeout_s`` apart (MAVSDK uses 0.5 s x 5; we default to 1 s x 5 for slow radios).

A refused upload (any MISSION_ACK other than ACCEPTED) raises :class:`FenceUploadRefused` (fences,
exit 10) or :class:`MissionUploadRefused`, with the result name, the item count and the vehicle's
STATUSTEXT. Fence storage is small and no parameter tells its size (ArduPilot's FENCE_TOTAL is
the stored count): ArduCopter SITL holds 560 B — a polygon 2 + 8·n B, a circle 13 B, plus a 4 B
header (companion.geo.fence_storage) — and at most 560 / 8 = 70 items; PX4 holds 64 items. So
:func:`upload_fences` tries the full set and, when the vehicle refuses it for size (ArduPilot:
MAV_MISSION_NO_SPACE with "Only 70 items are supported" at MISSION_COUNT, or MAV_MISSION_ERROR
with "Fence exceeds storage size" after the last item; PX4: NO_SPACE), fits the zones into the
capacity (companion.geo.fence_fit) and retries once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.errors import FenceError, MissionTransferError
from companion.mavlink.link import Link

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    import numpy as np

    from companion.geo.fence_fit import FitConfig, FitReport
    from companion.geo.fence_storage import FenceCapacity
    from companion.geo.fences import FenceSet
    from companion.geo.formats import FenceItem

MISSION = mav2.MAV_MISSION_TYPE_MISSION
FENCE = mav2.MAV_MISSION_TYPE_FENCE
RALLY = mav2.MAV_MISSION_TYPE_RALLY
_TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}

_CAPACITY_RE = re.compile(r"only\s+(\d+)\s+(?:fence\s+)?(?:items|points)\s+(?:are\s+)?supported", re.IGNORECASE)
#: ArduPilot's refusal of a fence over its storage bytes (AC_PolyFence_loader::write_fence).
_STORAGE_RE = re.compile(r"fence exceeds storage size", re.IGNORECASE)
#: How long a refusal waits for the STATUSTEXT that often follows the MISSION_ACK.
STATUSTEXT_WAIT_S = 0.3


def capacity_from_text(text: str) -> int | None:
    """The item capacity an autopilot states in a refusal ("Only 70 items are supported"), or None."""
    m = _CAPACITY_RE.search(text or "")
    return int(m.group(1)) if m else None


def default_fence_capacity(autopilot: str, storage_b: int | None = None) -> "FenceCapacity | None":
    """The fence capacity to assume for ``autopilot`` (a ``Dialect.name``) when it does not say:
    ArduCopter SITL's 560 B / 70 items (``storage_b`` bytes and storage_b // 8 items when given),
    PX4's 64 items; None for an unknown autopilot. No autopilot reports it up front: ArduPilot's
    FENCE_TOTAL is the number of items stored, not the room, and PX4 has no parameter for it."""
    from companion.geo.fence_storage import ARDUCOPTER_SITL, PX4_FENCE, FenceCapacity

    if autopilot == "ardupilot":
        return ARDUCOPTER_SITL if storage_b is None else FenceCapacity.of_storage(storage_b)
    return PX4_FENCE if autopilot == "px4" else None


class _Refusal:
    """What a refused upload carries: ``result`` (MAV_MISSION_RESULT), ``result_name``, ``count``
    (items we tried), ``capacity`` (items the vehicle said it holds, None if it did not say),
    ``over_storage`` (ArduPilot said the fence exceeds its storage bytes) and ``statustext``
    (the vehicle's text, "" if none)."""

    def _init(self, what: str, result: int, count: int, statustext: str, detail: str = "") -> str:
        self.result = result
        self.result_name = _ack_name(result)
        self.count = count
        self.statustext = statustext
        self.capacity = capacity_from_text(statustext)
        self.over_storage = bool(_STORAGE_RE.search(statustext or ""))
        msg = f"{what} upload refused by the vehicle: {self.result_name} ({count} items"
        msg += f"; it holds {self.capacity})" if self.capacity is not None else ")"
        if statustext:
            msg += f' — "{statustext}"'
        return msg + (f"; {detail}" if detail else "")


class FenceUploadRefused(_Refusal, FenceError):
    """The vehicle answered a fence upload with a MAV_MISSION_RESULT other than ACCEPTED (exit 10)."""

    def __init__(self, result: int, count: int, statustext: str = "", detail: str = "") -> None:
        FenceError.__init__(self, self._init("fence", result, count, statustext, detail))


class MissionUploadRefused(_Refusal, MissionTransferError):
    """The vehicle answered a mission or rally upload with a result other than ACCEPTED."""

    def __init__(self, what: str, result: int, count: int, statustext: str = "") -> None:
        MissionTransferError.__init__(self, self._init(what, result, count, statustext))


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


@contextlib.contextmanager
def _statustexts(link: Link, target: tuple[int, int]):
    """Collect (monotonic time, text) of the target system's STATUSTEXT while the block runs."""
    got: list[tuple[float, str]] = []

    def on(m) -> None:
        if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == target[0]:
            text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
            got.append((time.monotonic(), text.rstrip("\x00")))

    remove = link.add_listener(on)
    try:
        yield got
    finally:
        remove()


async def _reason(got: list[tuple[float, str]], statustext: Callable[[], str] | None) -> str:
    """The vehicle's explanation of a refusal: a STATUSTEXT seen during the upload (waiting
    ``STATUSTEXT_WAIT_S`` for one that follows the ACK), preferring one that names a size limit;
    else what the caller's ``statustext()`` returns."""
    if not got:
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(STATUSTEXT_WAIT_S):
                while not got:
                    await asyncio.sleep(0.02)
    texts = [t for _, t in got]
    for t in reversed(texts):
        if capacity_from_text(t) is not None or _STORAGE_RE.search(t):
            return t
    if texts:
        return texts[-1]
    return statustext() if statustext is not None else ""


async def upload(
    link: Link, target: tuple[int, int], items: list[MissionItem], mission_type: int = MISSION,
    timeout_s: float = 1.0, retries: int = 5, statustext: Callable[[], str] | None = None,
) -> None:
    """Replace the vehicle's ``mission_type`` items with ``items`` (re-numbered 0..n−1).

    A MISSION_ACK other than ACCEPTED raises :class:`FenceUploadRefused` (fence uploads) or
    :class:`MissionUploadRefused`, carrying the vehicle's STATUSTEXT from during the upload, or
    ``statustext()`` (e.g. ``Vehicle.latest_statustext``) when none came."""
    what = _TYPE_NAMES.get(mission_type, str(mission_type))
    items = [
        MissionItem(**{**{k: getattr(it, k) for k in MissionItem.__slots__}, "seq": i, "mission_type": mission_type})
        for i, it in enumerate(items)
    ]
    count_msg = mav2.MAVLink_mission_count_message(target[0], target[1], len(items), mission_type)
    with _queue(link, {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, target, mission_type) as q, \
            _statustexts(link, target) as texts:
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
                    reason = await _reason(texts, statustext)
                    if mission_type == FENCE:
                        raise FenceUploadRefused(m.type, len(items), reason)
                    raise MissionUploadRefused(what, m.type, len(items), reason)
                continue
            seq = m.seq
            if not 0 <= seq < len(items):
                raise MissionTransferError(f"{what} upload: the vehicle asked for item {seq} of {len(items)}")
            link.send(items[seq].to_msg(target))
            last_sent = seq


@dataclass(frozen=True)
class FenceUpload:
    """The outcome of :func:`upload_fences`. ``fences``: what the vehicle now holds.
    ``planner_fences``: plan around these (the uploaded zones plus any left out), so the route
    stays out of every zone and out of the vehicle's own, possibly larger, fence. ``report`` is
    None when the whole set was accepted as it was; ``refusal`` is the first refusal then fitted."""

    fences: "FenceSet"
    planner_fences: "FenceSet"
    report: "FitReport | None" = None
    refusal: FenceUploadRefused | None = None

    @property
    def summary(self) -> str:
        """One line for the log and the flight summary."""
        if self.report is None:
            return f"all {len(self.fences.zones)} zones uploaded"
        if self.refusal is None:
            return self.report.summary()
        return (f"{self.report.summary()} (the vehicle refused {self.refusal.count} items, "
                f"{self.report.bytes_before} B)")


def _refused_for_size(e: FenceUploadRefused) -> bool:
    """NO_SPACE (over the item count), or ArduPilot's MAV_MISSION_ERROR with "Fence exceeds storage size"."""
    return e.result == mav2.MAV_MISSION_NO_SPACE or (e.result == mav2.MAV_MISSION_ERROR and e.over_storage)


def fence_capacity(refusal: FenceUploadRefused, autopilot: str, storage_b: int | None = None) -> "FenceCapacity | None":
    """The room to fit into after ``refusal``: :func:`default_fence_capacity` of ``autopilot``
    (``storage_b`` bytes of ArduPilot fence storage when given), with the item count the vehicle
    stated ("Only 84 items are supported"); on ArduPilot a stated N items also means a store of
    at least 8·N bytes (its item limit is the store's size / 8), taken when ``storage_b`` is not."""
    from dataclasses import replace

    cap = default_fence_capacity(autopilot, storage_b)
    if cap is None or refusal.capacity is None:
        return cap
    if cap.storage_b is not None and storage_b is None:
        from companion.geo.fence_storage import ITEM_B

        return replace(cap, items=refusal.capacity, storage_b=refusal.capacity * ITEM_B)
    return replace(cap, items=refusal.capacity)


async def upload_fences(
    link: Link, target: tuple[int, int], fences: "FenceSet", route_ne: "np.ndarray", autopilot: str = "ardupilot",
    fit: "FitConfig | None" = None, storage_b: int | None = None, statustext: Callable[[], str] | None = None,
    timeout_s: float = 1.0, retries: int = 5,
) -> FenceUpload:
    """Upload ``fences`` (in the vehicle's frame) as fence items; if the vehicle refuses them for
    size (:func:`_refused_for_size`), fit them into :func:`fence_capacity` around ``route_ne``
    (K, 2, local metres) and upload once more. ``storage_b``: ArduPilot's fence storage in bytes
    when it is not SITL copter's 560 (ignored for PX4, which counts items only).

    Raises :class:`FenceUploadRefused` (exit 10) for any other refusal, when no capacity can be
    known or the full set already fits it, or when the fitted set is refused too; ``FenceError``
    when nothing can fit."""
    from companion.geo.fence_fit import FenceFitError, fit_fences
    from companion.geo.fence_storage import item_count, storage_bytes
    from companion.geo.formats import fence_items

    def as_items(fs: "FenceSet") -> list[MissionItem]:
        return [MissionItem.from_fence_item(i, fi) for i, fi in enumerate(fence_items(fs))]

    try:
        await upload(link, target, as_items(fences), FENCE, timeout_s, retries, statustext)
        return FenceUpload(fences, fences)
    except FenceUploadRefused as e:
        if not _refused_for_size(e):
            raise
        first = e
    cap = fence_capacity(first, autopilot, storage_b)
    need = (item_count(fences.zones), storage_bytes(fences.zones))
    if cap is None or cap.fits(*need):
        detail = "no fence size is known for this autopilot" if cap is None else (
            f"the full set fits {cap.describe(*need)}: the vehicle holds less than assumed")
        raise FenceUploadRefused(first.result, first.count, first.statustext, detail) from first
    try:
        fitted = fit_fences(fences, cap, route_ne, fit)
    except FenceFitError as e:
        raise FenceError(f"{first}; {e}") from first
    log.warning("the vehicle refused %s: %s", cap.describe(*need), fitted.report.summary())
    try:
        await upload(link, target, as_items(fitted.fences), FENCE, timeout_s, retries, statustext)
    except FenceUploadRefused as e:
        raise FenceUploadRefused(e.result, e.count, e.statustext,
                                 f"after fitting {cap.describe(*need)}: {fitted.report.summary()}") from first
    return FenceUpload(fitted.fences, fitted.planner_fences, fitted.report, first)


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
