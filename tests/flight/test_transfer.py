"""Refused uploads (companion.flight.transfer): a typed error with the result, the count, the
capacity and the vehicle's STATUSTEXT; and fences fitted into the capacity (items, and bytes on
ArduCopter) on the second try."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
import shapely
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import transfer
from companion.flight.errors import EXIT_FENCES, FenceError, MissionTransferError
from companion.flight.transfer import FenceUploadRefused, MissionUploadRefused
from companion.geo.fence_fit import fit_fences
from companion.geo.fence_storage import ARDUCOPTER_SITL, PX4_FENCE, FenceCapacity, item_count, storage_bytes
from companion.geo.formats import fence_items, fences_from_items, load_fences
from companion.mavlink.link import LinkConfig, open_link

from .fakes import FakeAutopilot

pytestmark = pytest.mark.timeout(30)
MAPS = Path(__file__).resolve().parents[2] / "geofences"
TARGET = (1, 1)


class SmallStorageAutopilot(FakeAutopilot):
    """Refuses a MISSION_COUNT above ``capacity`` items with MAV_MISSION_NO_SPACE, as ArduCopter
    does ("Only 70 items are supported", before the ACK) or PX4 (no text; ``text=None``).
    ``text_after_ack`` sends the text after the ACK instead. With ``storage_b``, an upload whose
    items need more bytes (4 + 2 per polygon + 8 per vertex + 13 per circle) is refused after its
    last item: "Fence exceeds storage size", then MAV_MISSION_ERROR, as ArduPilot's write_fence."""

    def __init__(self, capacity: int = 70, text: str | None = "Only {n} items are supported",
                 text_after_ack: bool = False, refuse: int = mav2.MAV_MISSION_NO_SPACE,
                 storage_b: int | None = None) -> None:
        super().__init__()
        self.capacity = capacity
        self.storage_b = storage_b
        self.text = text
        self.text_after_ack = text_after_ack
        self.refuse = refuse
        self.counts: list[int] = []

    def handle(self, m):
        if m.get_type() == "MISSION_COUNT":
            self.counts.append(m.count)
            if m.count > self.capacity:
                ack = mav2.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), self.refuse, m.mission_type)
                text = None if self.text is None else mav2.MAVLink_statustext_message(
                    mav2.MAV_SEVERITY_WARNING, self.text.format(n=self.capacity).encode())
                for msg in ([ack, text] if self.text_after_ack else [text, ack]):
                    if msg is not None:
                        self.send(msg)
                return
        if m.get_type() == "MISSION_ITEM_INT" and self.storage_b is not None:
            count, items = self._upload[m.mission_type]
            if m.seq == count - 1 == len(items) and self._bytes(items + [m]) > self.storage_b:
                self.send(mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_WARNING, b"Fence exceeds storage size"))
                self.send(mav2.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(),
                                                           mav2.MAV_MISSION_ERROR, m.mission_type))
                return
        super().handle(m)

    @staticmethod
    def _bytes(items) -> int:
        total, left = 4, 0
        for it in items:
            if it.command in (5003, 5004):
                total += 13
                continue
            if left == 0:
                total, left = total + 2, int(it.param1)
            total, left = total + 8, left - 1
        return total


@contextlib.asynccontextmanager
async def linked(fake: FakeAutopilot):
    import asyncio

    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(lambda: fake, local_addr=("127.0.0.1", 0))
    try:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{fake.port}")) as link:
            yield link
    finally:
        transport.close()


def items_of(fences) -> list[transfer.MissionItem]:
    return [transfer.MissionItem.from_fence_item(i, fi) for i, fi in enumerate(fence_items(fences))]


def test_capacity_is_read_from_the_refusal_text_or_the_autopilot_default():
    assert transfer.capacity_from_text("Only 70 items are supported") == 70
    assert transfer.capacity_from_text("only 64 fence points supported") == 64
    assert transfer.capacity_from_text("PreArm: Fence requires position") is None
    assert transfer.default_fence_capacity("ardupilot") == ARDUCOPTER_SITL == FenceCapacity(70, 560, "ArduCopter")
    assert transfer.default_fence_capacity("ardupilot", 672) == FenceCapacity(84, 672, "ArduCopter")
    assert transfer.default_fence_capacity("px4") == PX4_FENCE == FenceCapacity(64, None, "PX4")
    assert transfer.default_fence_capacity("other") is None


async def test_no_space_is_a_fence_error_with_capacity_count_and_statustext():
    fences = load_fences(MAPS / "map1.geojson")
    fake = SmallStorageAutopilot(70)
    async with linked(fake) as link:
        with pytest.raises(FenceUploadRefused) as ei:
            await transfer.upload(link, TARGET, items_of(fences), transfer.FENCE, timeout_s=0.5)
    e = ei.value
    assert isinstance(e, FenceError) and e.exit_code == EXIT_FENCES == 10
    assert e.result == mav2.MAV_MISSION_NO_SPACE and e.result_name == "MAV_MISSION_NO_SPACE"
    assert e.count == 84 and e.capacity == 70 and e.statustext == "Only 70 items are supported"
    assert "MAV_MISSION_NO_SPACE" in str(e) and "84 items" in str(e) and "Only 70 items" in str(e)


async def test_statustext_after_the_ack_and_the_caller_fallback_are_used():
    fences = load_fences(MAPS / "map1.geojson")
    async with linked(SmallStorageAutopilot(70, text_after_ack=True)) as link:
        with pytest.raises(FenceUploadRefused) as ei:
            await transfer.upload(link, TARGET, items_of(fences), transfer.FENCE, timeout_s=0.5)
    assert ei.value.capacity == 70
    async with linked(SmallStorageAutopilot(64, text=None)) as link:
        with pytest.raises(FenceUploadRefused) as ei:
            await transfer.upload(link, TARGET, items_of(fences), transfer.FENCE, timeout_s=0.5,
                                  statustext=lambda: "Only 64 items are supported")
    assert ei.value.capacity == 64


async def test_a_refused_mission_is_a_mission_transfer_error():
    fake = SmallStorageAutopilot(1, text=None, refuse=mav2.MAV_MISSION_INVALID_SEQUENCE)
    wp = [transfer.MissionItem(seq=i, frame=6, command=16, lat_e7=473977420, lon_e7=85455940, alt_m=10) for i in range(3)]
    async with linked(fake) as link:
        with pytest.raises(MissionUploadRefused) as ei:
            await transfer.upload(link, TARGET, wp, transfer.MISSION, timeout_s=0.5)
    e = ei.value
    assert isinstance(e, MissionTransferError) and not isinstance(e, FenceError)
    assert e.result_name == "MAV_MISSION_INVALID_SEQUENCE" and e.count == 3 and e.capacity is None


def route_of(fences) -> np.ndarray:
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.visibility import GoalGraph

    obs = ObstacleSet.from_fences(fences, margin_m=2.0)
    return GoalGraph.build(obs, fences.goal_ne, fences.bounds).path_to_goal(fences.start_ne)


@pytest.mark.parametrize("autopilot, capacity, storage_b, text",
                         [("ardupilot", 70, 560, "Only {n} items are supported"), ("px4", 64, None, None)])
async def test_upload_fences_fits_and_retries_once(autopilot, capacity, storage_b, text):
    fences = load_fences(MAPS / "map1.geojson")
    fake = SmallStorageAutopilot(capacity, text=text, storage_b=storage_b)
    async with linked(fake) as link:
        up = await transfer.upload_fences(link, TARGET, fences, route_of(fences), autopilot=autopilot, timeout_s=0.5)
    assert fake.counts[0] == 84 and len(fake.counts) == 2 and fake.counts[1] <= capacity
    assert up.refusal is not None and up.refusal.count == 84
    assert up.report is not None and up.report.complete and up.report.capacity.items == capacity
    assert up.report.capacity.storage_b == storage_b
    assert "21 of 21 zones uploaded" in up.summary and "(the vehicle refused 84 items, 718 B)" in up.summary
    if storage_b is not None:
        assert SmallStorageAutopilot._bytes(fake.uploaded[transfer.FENCE]) == up.report.bytes_after <= storage_b - 1
    # what the vehicle stored holds every original zone
    stored = fences_from_items([transfer.MissionItem.from_msg(m).to_fence_item() for m in fake.uploaded[transfer.FENCE]],
                               fences.frame)
    held = shapely.unary_union([z.to_shapely() for z in stored.exclusions]).buffer(0.05)  # degE7 rounding ≈ 1 cm
    assert all(held.covers(z.to_shapely()) for z in fences.exclusions)
    assert len(stored.zones) == len(up.fences.zones)


async def test_upload_fences_that_fit_are_sent_once_unchanged():
    fences = load_fences(MAPS / "map2.geojson")
    fake = SmallStorageAutopilot(70)
    async with linked(fake) as link:
        up = await transfer.upload_fences(link, TARGET, fences, route_of(fences), timeout_s=0.5)
    assert fake.counts == [56] and up.report is None and up.refusal is None and up.fences is fences
    assert up.summary == "all 14 zones uploaded"


async def test_a_second_refusal_is_reported_with_what_was_fitted():
    fences = load_fences(MAPS / "map1.geojson")
    fake = SmallStorageAutopilot(40, text="Only 70 items are supported")  # the text overstates the room
    async with linked(fake) as link:
        with pytest.raises(FenceUploadRefused) as ei:
            await transfer.upload_fences(link, TARGET, fences, route_of(fences), timeout_s=0.5)
    assert len(fake.counts) == 2 and "after fitting 84 of 70 items, 718 B of ArduCopter's 560 B" in str(ei.value)


async def test_an_upload_over_arducopters_storage_bytes_is_fitted_into_them():
    """68 items pass ArduCopter's 70-item check at MISSION_COUNT; their 590 B are refused after
    the last item (MAV_MISSION_ERROR, "Fence exceeds storage size"), then fitted into 560 B."""
    full = load_fences(MAPS / "map1.geojson")
    fences = fit_fences(full, FenceCapacity(70), route_of(full)).fences  # what the item-count fitter made
    assert item_count(fences.zones) <= 70 and storage_bytes(fences.zones) > 560
    fake = SmallStorageAutopilot(70, storage_b=560)
    async with linked(fake) as link:
        up = await transfer.upload_fences(link, TARGET, fences, route_of(full), timeout_s=0.5)
    assert up.refusal is not None and up.refusal.result == mav2.MAV_MISSION_ERROR and up.refusal.over_storage
    assert up.refusal.statustext == "Fence exceeds storage size"
    assert len(fake.counts) == 2 and SmallStorageAutopilot._bytes(fake.uploaded[transfer.FENCE]) <= 559
    assert up.report is not None and up.report.complete


async def test_a_storage_refusal_of_a_set_that_fits_the_assumed_bytes_names_the_sizes():
    fences = load_fences(MAPS / "map2.geojson")  # 56 items, 4 + 14 * 2 + 56 * 8 = 480 B
    fake = SmallStorageAutopilot(70, storage_b=400)
    async with linked(fake) as link:
        with pytest.raises(FenceUploadRefused) as ei:
            await transfer.upload_fences(link, TARGET, fences, route_of(fences), timeout_s=0.5)
    assert ei.value.result == mav2.MAV_MISSION_ERROR and len(fake.counts) == 1
    assert "the full set fits 56 of 70 items, 480 B of ArduCopter's 560 B fence storage" in str(ei.value)
    # told the real size, the same upload is fitted into it
    async with linked(SmallStorageAutopilot(70, storage_b=400)) as link:
        up = await transfer.upload_fences(link, TARGET, fences, route_of(fences), storage_b=400, timeout_s=0.5)
    assert up.report is not None and up.report.bytes_after <= 399 and up.report.capacity == FenceCapacity(50, 400, "ArduCopter")
