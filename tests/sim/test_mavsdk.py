"""MAVSDK (mavsdk 4 native, asyncio API) as the client: PX4 and ArduPilot dialects."""

from __future__ import annotations

import asyncio
import math

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.geofence import Circle, FenceType, GeofenceAsync, GeofenceData, Point, Polygon  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

from sim import MockVehicle, VehicleConfig  # noqa: E402

HOME = (47.3977, 8.5456, 488.0, 0.0)
SPEEDUP = 4.0  # MAVSDK streams setpoints at 20 Hz wall = 5 Hz simulated: well inside COM_OF_LOSS_T


async def _until(fn, timeout_s: float = 20.0, poll_s: float = 0.1):
    async with asyncio.timeout(timeout_s):
        while True:
            value = await fn()
            if value:
                return value
            await asyncio.sleep(poll_s)


def _ask_for_streams_like_mavproxy(port: int) -> None:
    """REQUEST_DATA_STREAM for every group at 4 Hz (MAVProxy's default streamrate) and the
    messages no group holds, from a second ground station on the vehicle's port."""
    from pymavlink import mavutil
    mav = mavutil.mavlink
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254)
    try:
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        gcs.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 4, 1)
        for mid, us in ((mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5), (mav.MAVLINK_MSG_ID_HOME_POSITION, 1e6)):
            gcs.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, us, 0, 0, 0, 0, 0)
        assert gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5) is not None
    finally:
        gcs.close()


async def _connect(m: Mavsdk, port: int):
    await m.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = await m.first_autopilot(timeout_s=10.0)
    assert system is not None, "MAVSDK found no autopilot"
    return system


@pytest.mark.timeout(120)
async def test_mavsdk_px4_offboard_flight_and_geofence():
    cfg = VehicleConfig(dialect="px4", speedup=SPEEDUP, listen=("127.0.0.1", 0), params={"GF_ACTION": 0})
    async with MockVehicle(cfg) as v, Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        system = await _connect(m, v.listen_address[1])
        tel, action, off, param = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system), ParamAsync(system)
        # ArduPilot streams nothing until asked (SRn_* default 0); MAVSDK asks only for what an app
        # sets a rate for, so beside it a ground station asks for the groups, as MAVProxy does
        await asyncio.to_thread(_ask_for_streams_like_mavproxy, v.listen_address[1])
        await _until(tel.health_all_ok)
        allp = await asyncio.wait_for(param.get_all_params(), 15)
        names = {p.name for p in allp.float_params} | {p.name for p in allp.int_params}
        assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MPC_XY_VEL_MAX", "NAV_DLL_ACT"} <= names
        assert await param.get_param_int("COM_OBL_RC_ACT") == 0

        await action.set_takeoff_altitude(6.0)
        assert await action.get_takeoff_altitude() == pytest.approx(6.0)
        await action.arm()
        await _until(tel.armed)
        await action.takeoff()
        await v.wait_until(lambda s: s.rel_alt_m > 5.7, 30)
        await v.wait_until(lambda s: s.mode == "AUTO.LOITER", 10)
        await _until(tel.in_air)

        await off.set_position_ned(PositionNedYaw(15.0, 5.0, -8.0, 0.0))
        await off.start()
        await v.wait_until(lambda s: s.mode == "OFFBOARD", 5)
        s = await v.wait_until(lambda s: math.dist((s.north_m, s.east_m, s.down_m), (15, 5, -8)) < 0.5, 40)
        pv = await tel.position_velocity_ned()
        assert abs(pv.position.north_m - 15) < 1.0 and abs(pv.position.east_m - 5) < 1.0
        assert await off.is_active()

        await action.land()
        await v.wait_until(lambda s: s.mode == "AUTO.LAND", 5)
        await v.wait_until(lambda s: s.landed and not s.armed, 40)
        await _until(lambda: _not(tel.armed), 10)

        # geofence upload (Geofence plugin) then download through MissionRaw
        lat0, lon0 = HOME[0], HOME[1]
        poly = Polygon([Point(lat0 + 0.0003, lon0 - 0.0003), Point(lat0 + 0.0003, lon0 + 0.0003),
                        Point(lat0 + 0.0006, lon0 + 0.0003), Point(lat0 + 0.0006, lon0 - 0.0003)], FenceType.EXCLUSION)
        circle = Circle(Point(lat0, lon0), 200.0, FenceType.INCLUSION)
        await GeofenceAsync(system).upload_geofence(GeofenceData([poly], [circle]))
        assert len(v.fence.zones) == 2 and sum(not z.inclusion for z in v.fence.zones) == 1
        items = await MissionRawAsync(system).download_geofence()
        assert [it.command for it in items] == [5002] * 4 + [5003]
        assert items[0].param1 == 4 and items[4].param1 == pytest.approx(200.0)
        assert items[1].x == int(round((lat0 + 0.0003) * 1e7)) or abs(items[1].x - (lat0 + 0.0003) * 1e7) <= 1


async def _not(fn):
    return not await fn()


@pytest.mark.timeout(90)
async def test_mavsdk_px4_offboard_refused_without_stream_and_left_after_stop():
    cfg = VehicleConfig(dialect="px4", speedup=SPEEDUP, listen=("127.0.0.1", 0))
    async with MockVehicle(cfg) as v, Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        system = await _connect(m, v.listen_address[1])
        tel, action, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await _until(tel.health_all_ok)
        await action.arm()
        await action.takeoff()
        await v.wait_until(lambda s: s.mode == "AUTO.LOITER" and s.rel_alt_m > 2.0, 30)
        v_mode_before = v.state.mode
        with pytest.raises(OffboardError):
            await off.start()  # MAVSDK refuses locally (no setpoint set); the vehicle-side refusal is in test_px4.py
        assert v.state.mode == v_mode_before
        await off.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await asyncio.sleep(0.3)
        await off.start()
        await v.wait_until(lambda s: s.mode == "OFFBOARD", 5)
        # the link drops for 3 simulated seconds: the setpoint stream stops -> COM_OF_LOSS_T + failsafe delay ->
        # AUTO.RTL (no RC: PX4's position fallback ends in Return); MAVSDK's stream resumes -> OFFBOARD again
        v.start_outage(3.0)
        s = await v.wait_until(lambda s: s.mode != "OFFBOARD", 10)
        assert s.mode == "AUTO.RTL" and s.armed and not s.landed
        s = await v.wait_until(lambda s: s.mode == "OFFBOARD", 10)
        assert s.armed and not s.landed


@pytest.mark.timeout(120)
async def test_mavsdk_ardupilot_guided_flight():
    cfg = VehicleConfig(dialect="ardupilot", speedup=SPEEDUP, listen=("127.0.0.1", 0))
    async with MockVehicle(cfg) as v, Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        system = await _connect(m, v.listen_address[1])
        tel, action, off, param = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system), ParamAsync(system)
        # ArduPilot streams nothing until asked (SRn_* default 0); MAVSDK asks only for what an app
        # sets a rate for, so beside it a ground station asks for the groups, as MAVProxy does
        await asyncio.to_thread(_ask_for_streams_like_mavproxy, v.listen_address[1])
        await _until(tel.health_all_ok)
        allp = await asyncio.wait_for(param.get_all_params(), 15)
        assert any(p.name == "WPNAV_SPEED" for p in allp.float_params)
        await param.set_param_int("FENCE_ENABLE", 0)
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        await action.takeoff()  # MAVSDK switches to GUIDED first
        await v.wait_until(lambda s: s.rel_alt_m > 4.7, 30)
        assert v.state.mode == "GUIDED"
        await off.set_position_ned(PositionNedYaw(10.0, -5.0, -6.0, 0.0))
        await off.start()
        await v.wait_until(lambda s: math.dist((s.north_m, s.east_m, s.down_m), (10, -5, -6)) < 0.5, 40)
        await action.land()
        await v.wait_until(lambda s: s.landed and not s.armed, 40)
        assert v.state.mode == "LAND"
        lat0, lon0 = HOME[0], HOME[1]
        poly = Polygon([Point(lat0 + 0.0003, lon0 - 0.0003), Point(lat0 + 0.0003, lon0 + 0.0003),
                        Point(lat0 + 0.0006, lon0 + 0.0003)], FenceType.EXCLUSION)
        await GeofenceAsync(system).upload_geofence(GeofenceData([poly], []))
        assert len(v.fence.zones) == 1
        items = await MissionRawAsync(system).download_geofence()
        assert [it.command for it in items] == [5002] * 3


@pytest.mark.timeout(120)
async def test_mavsdk_px4_mission_raw_upload_and_fly():
    from mavsdk.asyncio.plugins.mission_raw import MissionItem
    cfg = VehicleConfig(dialect="px4", speedup=SPEEDUP * 2, listen=("127.0.0.1", 0))
    async with MockVehicle(cfg) as v, Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        system = await _connect(m, v.listen_address[1])
        tel, action, mr = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)
        await _until(tel.health_all_ok)
        lat, lon = v.origin.to_latlon(12.0, 0.0)
        items = [MissionItem(0, 6, 22, 1, 1, 0.0, 0.0, 0.0, float("nan"), 0, 0, 5.0, 0),
                 MissionItem(1, 6, 16, 0, 1, 0.0, 0.0, 0.0, float("nan"), int(round(lat * 1e7)),
                             int(round(lon * 1e7)), 5.0, 0),
                 MissionItem(2, 6, 21, 0, 1, 0.0, 0.0, 0.0, float("nan"), 0, 0, 0.0, 0)]
        await mr.upload_mission(items)
        down = await mr.download_mission()
        assert [d.command for d in down] == [22, 16, 21] and math.isnan(down[1].param4)
        await action.arm()
        await mr.start_mission()
        await v.wait_until(lambda s: s.mode == "AUTO.MISSION", 5)
        await v.wait_until(lambda s: s.north_m > 11.0 and s.rel_alt_m > 4.5, 40)
        await v.wait_until(lambda s: s.landed and not s.armed, 40)


@pytest.mark.timeout(60)
async def test_mavsdk_udpin_with_vehicle_out_like_sitl():
    from sim import free_udp_port
    port = free_udp_port()
    cfg = VehicleConfig(dialect="px4", speedup=SPEEDUP, out=("127.0.0.1", port))
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        async with MockVehicle(cfg) as v:
            system = await m.first_autopilot(timeout_s=10.0)
            assert system is not None
            tel, action = TelemetryAsync(system), ActionAsync(system)
            await _until(tel.health_all_ok)
            await action.arm()  # MAVSDK answers from its udpin port to the vehicle's sending socket
            await v.wait_until(lambda s: s.armed, 5)
            assert v.listen_address[1] != port and len(v.peers) == 1
