"""Landing where told (issue 23): both autopilots' LAND descends from where the vehicle stops, so
a LAND commanded at speed touches down metres past the point (PX4 SITL: 2.2–5.8 m). The companion
holds the point until the vehicle is slow and within the radius (Vehicle.settle_at), then lands.
Flown against the mock vehicle on loopback (its LAND starts from its stopping point, like both)."""

from __future__ import annotations

import asyncio
import contextlib
import math

import numpy as np
import pytest

from companion.flight.vehicle import SettleRule

HOME = (47.3977, 8.5456, 488.0, 0.0)
SPEEDUP = 10.0


async def _land_at_speed(dialect: str, settle: bool) -> tuple[float, float]:
    """Fly north at cruise, then LAND at the point passed at full speed (settling first or not):
    (the speed when landing was asked for, the truth's touchdown distance from that point)."""
    from companion.flight.vehicle import Vehicle
    from companion.mavlink.link import LinkConfig, open_link
    from sim import MockVehicle, VehicleConfig

    vc = VehicleConfig(dialect=dialect, home=HOME, speedup=SPEEDUP, listen=("127.0.0.1", 0), ideal=True)
    async with MockVehicle(vc) as mock:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{mock.listen_address[1]}")) as link:
            veh = Vehicle(link)
            stream = None
            try:
                await veh.wait_ready(15)
                veh.time_scale = SPEEDUP
                stream = asyncio.create_task(veh.stream_setpoints(10.0 * SPEEDUP))
                await veh.takeoff(5.0, 60.0)
                veh.set_setpoint(np.array([60.0, 0.0]), 5.0)
                await veh.wait_until(lambda: math.hypot(*veh.state.velocity_ned[:2]) > 4.0, 30.0, "cruise")
                speed = math.hypot(*veh.state.velocity_ned[:2])
                point = veh.position_ne()
                if settle:
                    await veh.settle_at(point, SettleRule(radius_m=0.5, speed_mps=0.3))
                await veh.land(60.0)
            finally:
                if stream is not None:
                    stream.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await stream
                veh.close()
        n, e = mock.state.north_m, mock.state.east_m
    return speed, float(np.hypot(n - point[0], e - point[1]))


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_land_at_speed_touches_down_past_the_point(dialect):
    speed, off = await _land_at_speed(dialect, settle=False)
    assert speed > 4.0 and off > 2.0  # the mock lands where it stops, as the real ones do


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_settled_first_it_touches_down_within_a_metre(dialect):
    speed, off = await _land_at_speed(dialect, settle=True)
    assert speed > 4.0 and off <= 1.0
