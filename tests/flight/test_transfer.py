"""Refused uploads (companion.flight.transfer): a typed error with the result, the count, the
capacity and the vehicle's STATUSTEXT; and fences fitted into the capacity on the second try."""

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
from companion.geo.formats import fence_items, fences_from_items, load_fences
from companion.mavlink.link import LinkConfig, open_link

from .fakes import FakeAutopilot

pytestmark = pytest.mark.timeout(30)
MAPS = Path(__file__).resolve().parents[2] / "geofences"
TARGET = (1, 1)


class SmallStorageAutopilot(FakeAutopilot):
    """Refuses a MISSION_COUNT above ``capacity`` items with MAV_MISSION_NO_SPACE, as ArduCopter
    does ("Only 70 items are supported", before the ACK) or PX4 (no text; ``text=None``).
    ``text_after_ack`` sends the text after the ACK instead."""

    def __init__(self, capacity: int = 70, text: str | None = "Only {n} items are supported",
                 text_after_ack: bool = False, refuse: int = mav2.MAV_MISSION_NO_SPACE) -> None:
        super().__init__()
        self.capacity = capacity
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
        super().handle(m)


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
    assert transfer.default_fence_capacity("ardupilot") == 70 and transfer.default_fence_capacity("px4") == 64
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


@pytest.mark.parametrize("autopilot, capacity, text", [("ardupilot", 70, "Only {n} items are supported"), ("px4", 64, None)])
async def test_upload_fences_fits_and_retries_once(autopilot, capacity, text):
    fences = load_fences(MAPS / "map1.geojson")
    fake = SmallStorageAutopilot(capacity, text=text)
    async with linked(fake) as link:
        up = await transfer.upload_fences(link, TARGET, fences, route_of(fences), autopilot=autopilot, timeout_s=0.5)
    assert fake.counts[0] == 84 and len(fake.counts) == 2 and fake.counts[1] <= capacity
    assert up.refusal is not None and up.refusal.count == 84
    assert up.report is not None and up.report.complete and up.report.capacity == capacity
    assert "21 of 21 zones uploaded" in up.summary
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
    assert len(fake.counts) == 2 and "after fitting 84 items into 70" in str(ei.value)
