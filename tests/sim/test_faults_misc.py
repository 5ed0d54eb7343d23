"""Fault injection (outage, latency), SET_MODE, pilot mode switch, fence upload validation, asyncio API."""

from __future__ import annotations

import asyncio
import time

import pytest
from pymavlink import mavutil

from sim import MockVehicle, VehicleConfig

MAV = mavutil.mavlink


@pytest.mark.timeout(60)
def test_configured_outage_silences_both_directions(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, outage=(2.0, 4.0))
    c = client_factory(v.listen_address[1])
    v.wait_until_blocking(lambda s: 2.5 < s.time_s < 5.0, 10)
    c.drain()
    assert c.recv("HEARTBEAT", timeout_s=0.2) is None
    c.m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0)
    time.sleep(0.2)
    assert v.state.mode == "STABILIZE" and v.counters["dropped_by_outage"] > 0
    v.wait_until_blocking(lambda s: s.time_s > 6.2, 10)
    assert c.wait_heartbeat(3.0) is not None
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 5) == 0


@pytest.mark.timeout(60)
def test_latency_and_runtime_outage(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=2.0, latency_ms=150.0)
    c = client_factory(v.listen_address[1])
    t0 = time.monotonic()
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, 148, timeout_s=1.5) == 0
    assert time.monotonic() - t0 >= 0.29  # 150 ms each way
    v.set_faults(latency_ms=0.0)
    v.start_outage(2.0)
    time.sleep(0.2)
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, 148, retries=1, timeout_s=0.3) is None
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, 148, retries=10, timeout_s=0.5) == 0


@pytest.mark.timeout(60)
def test_set_mode_message_and_pilot_switch(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0)
    c = client_factory(v.listen_address[1])
    c.m.mav.set_mode_send(1, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    ack = c.recv("COMMAND_ACK", cond=lambda a: a.command == MAV.MAVLINK_MSG_ID_SET_MODE)
    assert ack is not None and ack.result == 0
    assert c.wait_heartbeat(cond=lambda h: h.custom_mode == 4) is not None
    v.pilot_set_mode("LOITER")
    assert c.wait_heartbeat(cond=lambda h: h.custom_mode == 5) is not None
    with pytest.raises(ValueError):
        v.pilot_set_mode("OFFBOARD")


@pytest.mark.timeout(60)
def test_bad_fence_upload_rejected_and_old_fence_kept(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=2.0)
    c = client_factory(v.listen_address[1])
    lat, lon = int(v.origin.lat_deg * 1e7), int(v.origin.lon_deg * 1e7)
    assert c.upload([dict(command=5004, param1=10.0, x=lat, y=lon)], MAV.MAV_MISSION_TYPE_FENCE) == 0
    bad = [dict(command=5002, param1=4, x=lat + i * 100, y=lon) for i in range(3)]  # says 4 vertices, sends 3
    assert c.upload(bad, MAV.MAV_MISSION_TYPE_FENCE) == MAV.MAV_MISSION_INVALID_PARAM1
    assert len(v.fence.zones) == 1 and not v.fence.zones[0].inclusion
    # an empty upload clears the fence
    assert c.upload([], MAV.MAV_MISSION_TYPE_FENCE) == 0
    assert v.fence.zones == []


@pytest.mark.timeout(60)
async def test_asyncio_api_and_two_vehicles_side_by_side():
    a_cfg = VehicleConfig(dialect="ardupilot", sysid=1, speedup=5.0, listen=("127.0.0.1", 0))
    b_cfg = VehicleConfig(dialect="px4", sysid=2, speedup=5.0, listen=("127.0.0.1", 0), reject_arm=True)
    async with MockVehicle(a_cfg) as a, MockVehicle(b_cfg) as b:
        assert a.listen_address != b.listen_address
        s = await a.wait_until(lambda s: s.time_s > 1.0, 5)
        assert s.mode == "STABILIZE" and not s.armed and s.landed
        assert (await b.wait_until(lambda s: s.time_s > 1.0, 5)).mode == "AUTO.LOITER"
        with pytest.raises(TimeoutError):
            await a.wait_until(lambda s: s.armed, 0.2)
        a.pilot_set_mode("GUIDED")
        await a.wait_until(lambda s: s.mode == "GUIDED", 2)
    assert a.link.transport.is_closing() and b._task is None
    await asyncio.sleep(0)


@pytest.mark.timeout(60)
def test_low_battery_failsafe_rtl(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, params={"BATT_FS_LOW_ACT": 2})
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == 0
    v.wait_until_blocking(lambda s: s.rel_alt_m > 4.7, 20)
    v.set_battery(12.0)
    v.wait_until_blocking(lambda s: s.mode == "RTL", 5)
    c.drain()
    st = c.recv("SYS_STATUS")
    assert st is not None and st.battery_remaining <= 12 and st.voltage_battery < 10500
    v.wait_until_blocking(lambda s: s.landed and not s.armed, 60)
