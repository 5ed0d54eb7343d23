"""Vehicle facade and mission protocol against a scripted autopilot (tests/flight/fakes.py)."""

from __future__ import annotations

import asyncio
import contextlib

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import transfer
from companion.flight.dialects import ARDUPILOT, PX4, dialect_for_autopilot
from companion.flight.errors import CommandRejected, CommandTimeout, NotReady
from companion.flight.failsafes import FailsafeConfig, StuckDetector
from companion.flight.vehicle import Vehicle
from companion.mavlink.link import LinkConfig, open_link

from .fakes import start_fake

pytestmark = pytest.mark.timeout(30)


@contextlib.asynccontextmanager
async def connected(**kw):
    fake, transport, task = await start_fake(**kw)
    try:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{fake.port}")) as link:
            v = Vehicle(link, command_timeout_s=0.2, command_retries=2)
            try:
                yield fake, v
            finally:
                v.close()
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        transport.close()


def test_dialect_modes():
    assert dialect_for_autopilot(mav2.MAV_AUTOPILOT_PX4) is PX4
    assert PX4.decode_mode(6 << 16) == "OFFBOARD"
    assert PX4.decode_mode(4 << 16 | 3 << 24) == "AUTO.LOITER"
    assert PX4.set_mode_params("OFFBOARD") == (1.0, 6.0, 0.0)
    assert ARDUPILOT.decode_mode(4) == "GUIDED"
    assert ARDUPILOT.set_mode_params("LOITER")[1] == 5.0


async def test_wait_ready_uses_home_origin_and_global_setpoints():
    async with connected() as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.2)
        assert v.origin_source == "HOME_POSITION"
        assert v.setpoint_frame == "global"
        assert np.allclose(v.position_ne(), [0, 0], atol=0.01)
        intervals = [c for c in fake.commands if c.command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL]
        assert {int(c.param1) for c in intervals} >= {mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT}


async def test_refused_arm_reports_result_and_statustext():
    async with connected() as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.1)
        fake.results[mav2.MAV_CMD_COMPONENT_ARM_DISARM] = mav2.MAV_RESULT_DENIED
        fake.statustext[mav2.MAV_CMD_COMPONENT_ARM_DISARM] = "PreArm: Throttle below failsafe"
        with pytest.raises(CommandRejected) as ei:
            await v.arm()
        e = ei.value
        assert e.result == mav2.MAV_RESULT_DENIED and e.result_name == "MAV_RESULT_DENIED"
        assert "PreArm" in e.statustext and "COMPONENT_ARM_DISARM" in str(e)


async def test_unanswered_command_is_retried_then_times_out():
    async with connected() as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.1)
        fake.results[mav2.MAV_CMD_NAV_TAKEOFF] = None
        with pytest.raises(CommandTimeout):
            await v.command(mav2.MAV_CMD_NAV_TAKEOFF, p7=5)
        sent = [c for c in fake.commands if c.command == mav2.MAV_CMD_NAV_TAKEOFF]
        assert [c.confirmation for c in sent] == [0, 1, 2]


async def test_set_mode_waits_for_heartbeat():
    async with connected() as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.1)
        await v.set_mode("GUIDED")
        assert v.state.mode == "GUIDED"


async def test_a_mode_change_whose_ack_is_lost_is_not_sent_again_once_the_heartbeat_shows_it():
    """A slow link loses or delays the ACK: resending DO_SET_MODE after the vehicle already changed
    mode would make it change again later (after our next mode change, a duplicate BRAKE)."""
    async with connected() as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.1)
        answer = fake.handle

        def no_ack_for_modes(m):
            if m.get_type() == "COMMAND_LONG" and m.command == mav2.MAV_CMD_DO_SET_MODE:
                fake.commands.append(m)
                fake.custom_mode = int(m.param2)  # applied, and the ACK lost
                return
            answer(m)

        fake.handle = no_ack_for_modes
        await v.set_mode("GUIDED")
        assert v.state.mode == "GUIDED"
        assert len([c for c in fake.commands if c.command == mav2.MAV_CMD_DO_SET_MODE]) == 1


async def test_no_vehicle_is_not_ready():
    async with open_link(LinkConfig(url="udpin:127.0.0.1:0")) as link:
        v = Vehicle(link)
        with pytest.raises(NotReady):
            await v.wait_ready(0.3)


async def test_mission_download_with_a_lost_request_and_upload():
    async with connected(drop_first_requests=1) as (fake, v):
        await v.wait_ready(5, origin_wait_s=0.1)
        items = [transfer.MissionItem(seq=i, frame=0, command=5002, param1=4, lat_e7=473977420 + i * 100,
                                      lon_e7=85455940, mission_type=transfer.FENCE) for i in range(4)]
        fake.mission[transfer.FENCE] = items
        got = await transfer.download(v.link, v.target, transfer.FENCE, timeout_s=0.2)
        assert [g.lat_e7 for g in got] == [i.lat_e7 for i in items]
        await v.upload(items[:3], transfer.MISSION)
        assert [m.seq for m in fake.uploaded[transfer.MISSION]] == [0, 1, 2]


def test_stuck_detector():
    t = [0.0]
    d = StuckDetector(FailsafeConfig(stuck_s=10, progress_m=1, infeasible_s=3), clock=lambda: t[0])
    d.feasible(100)
    t[0] = 5
    d.feasible(98)
    t[0] = 14
    assert d.stuck_reason() is None
    d.observe(97.5)
    t[0] = 16
    assert "no progress" in d.stuck_reason()
    d.reset()
    # infeasible cycles count in (vehicle) seconds, not cycles: many quick cycles are not stuck yet
    for _ in range(50):
        d.infeasible_step()
    assert d.stuck_reason() is None
    t[0] = 18.9
    assert d.stuck_reason() is None
    t[0] = 19.0
    assert "no feasible step for 3.0 s" in d.stuck_reason()
    d.feasible(90)
    assert d.stuck_reason() is None


def test_stuck_detector_measures_progress_afresh_when_the_route_changes():
    """A discovered wall lengthens the route: the distance to go rises, which is not 'no progress'."""
    t = [0.0]
    d = StuckDetector(FailsafeConfig(stuck_s=10, progress_m=1, infeasible_s=3), clock=lambda: t[0])
    d.feasible(50)
    t[0] = 8
    d.route_changed()
    d.feasible(70)  # the new route is longer
    t[0] = 15
    assert d.stuck_reason() is None  # 15 s since the first observation, but 7 s on this route
    t[0] = 19
    assert "no progress" in d.stuck_reason()
    d.infeasible_step()
    d.route_changed()  # the infeasible count is kept: a world that changes does not hide it
    t[0] = 22
    assert "no feasible step" in d.stuck_reason()


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_the_companion_asks_for_every_message_it_reads(dialect):
    """ArduCopter streams nothing until asked (SRn_* default 0, as the mock now does): after
    wait_ready the position trust has the GPS fix (GPS_RAW_INT) and the EKF/estimator report, the
    fence watch its FENCE_STATUS (ArduPilot, fence enabled)."""
    from companion.mavlink.link import LinkConfig, open_link
    from sim import MockVehicle, VehicleConfig

    # FENCE_STATUS comes only while the fence is enabled (GCS_MAVLINK::send_fence_status)
    vc = VehicleConfig(dialect=dialect, home=(47.3977, 8.5456, 488.0, 0.0), speedup=10.0, listen=("127.0.0.1", 0),
                       params={"FENCE_ENABLE": 1} if dialect == "ardupilot" else {})
    async with MockVehicle(vc) as mock:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{mock.listen_address[1]}")) as link:
            seen: set[str] = set()
            remove = link.add_listener(lambda m: seen.add(m.get_type()))
            v = Vehicle(link)
            try:
                await v.wait_ready(10)
                want = {"SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED"}
                want |= {"ESTIMATOR_STATUS"} if dialect == "px4" else {"EKF_STATUS_REPORT", "FENCE_STATUS"}
                async with asyncio.timeout(10):
                    while not want <= seen:
                        await asyncio.sleep(0.05)
                assert v.trust.fix_type is not None and v.trust.fix_type >= 3
                if dialect == "ardupilot":
                    assert v.state.fence_breaches == 0
            finally:
                remove()
                v.close()
