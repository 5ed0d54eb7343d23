"""The wind guard: one task of the flight that watches for a wind the vehicle cannot fly against,
and the landing that answers it.

Every ``poll_s`` of vehicle time it hands the vehicle's lean (ATTITUDE), velocity, position and
the target it is streaming to :class:`~companion.flight.wind_watch.WindWatch`. A strong wind is
told once (the flight log and the ground station: "Beeline: strong wind: leaning 22° of its
30° limit"). A wind the vehicle loses ground to at its tilt limit ends the flight: the guard
raises :class:`~companion.flight.errors.WindBeyondLimit` and :func:`land_in_wind` brings the
vehicle down where it is, before the drift takes it into a zone or out of the operating area.
Near the ground the wind is weaker (SITL's SIM_WIND_T profile scales it by √(alt / SIM_WIND_T_ALT)),
so the way down is taken fast: in the guided mode, holding the point where the wind won (the
autopilot leans into the wind towards it), down to ``WIND_DESCENT_FLOOR_M`` at the vehicle's own
descent limit (ArduCopter WPNAV_SPEED_DN, 1.5 m/s; PX4 MPC_Z_VEL_MAX_DN), then LAND. Both LANDs
alone are slow from a low cruise: ArduCopter descends at LAND_SPEED (0.5 m/s) below LAND_ALT_LOW
(10 m), PX4 at MPC_LAND_SPEED (0.7 m/s) — 20 s at the full wind from 10 m, against ~5 s.
The tilt limit is the vehicle's own (ANGLE_MAX, MPC_TILTMAX_AIR).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.errors import NotReady, WindBeyondLimit
from companion.flight.speed_setting import read_param
from companion.flight.wind_watch import WindWatch, WindWatchConfig

log = logging.getLogger("companion.flight.mission")

#: ATTITUDE at 10 Hz: the lean the watch needs (vehicle time).
ATTITUDE_INTERVAL_US = 100_000.0
#: The altitude above home (m) the guided descent out of a wind stops at, for LAND to take over:
#: low enough that the wind there is about half its speed at 10 m, high enough above a flat site's
#: ground for the descent's own stop (home-relative: the zones, the flight and both autopilots'
#: LAND_ALT_LOW / MPC_LAND_ALT* are home-relative too).
WIND_DESCENT_FLOOR_M = 3.0
#: At the floor the vehicle is given up to ``BACK_OVER_WAIT_S`` (vehicle s) to get back within
#: ``BACK_OVER_M`` of the point where the wind won before LAND.
BACK_OVER_M = 1.0
BACK_OVER_WAIT_S = 10.0
#: The tilt parameter (name, scale to degrees, default degrees) of each dialect.
TILT_PARAMS = {"ardupilot": ("ANGLE_MAX", 0.01, 30.0), "px4": ("MPC_TILTMAX_AIR", 1.0, 45.0)}


async def read_tilt_limit_rad(vehicle, timeout_s: float) -> float:
    """The vehicle's tilt limit (rad), its documented default when it does not answer."""
    name, scale, default = TILT_PARAMS["px4" if vehicle.dialect.is_px4 else "ardupilot"]
    value = await read_param(vehicle, name, timeout_s)
    deg = value * scale if value is not None and 3.0 <= value * scale <= 85.0 else default
    return math.radians(deg)


async def wind_guard(vehicle, on_event: Callable[..., None], time_scale: float = 1.0, poll_s: float = 0.1) -> None:
    """The task: reads the tilt limit; when the wind wins, raises :class:`WindBeyondLimit` (the
    flight then calls :func:`land_in_wind`); runs until cancelled."""
    limit = await read_tilt_limit_rad(vehicle, max(1.0 / time_scale, 0.5))
    # the lean comes in ATTITUDE, which ArduCopter streams on a link only at its SRn_EXTRA1 rate
    # (SITL's companion port sent none): ask for it at 10 Hz; a vehicle that refuses is logged
    await vehicle.set_message_interval(mav2.MAVLINK_MSG_ID_ATTITUDE, ATTITUDE_INTERVAL_US)
    watch = WindWatch(WindWatchConfig(tilt_limit_rad=limit))
    period = poll_s / time_scale
    while True:
        await asyncio.sleep(period)
        s = vehicle.state
        if s.tilt_rad is None or s.local_ned is None and s.global_position is None or not vehicle.commanding:
            watch.update(vehicle.vehicle_time_s(), 0.0, np.zeros(2), np.zeros(2), None)
            continue
        target = vehicle.control.target_ne
        vn, ve, _ = s.velocity_ned
        verdict = watch.update(vehicle.vehicle_time_s(), s.tilt_rad, np.array([vn, ve]), vehicle.position_ne(),
                               None if target is None else np.asarray(target, dtype=float), s.tilt_ne_rad)
        if verdict is None:
            continue
        fields = dict(tilt_deg=round(verdict.tilt_deg, 1), limit_deg=round(verdict.limit_deg, 1),
                      drift_mps=round(verdict.drift_mps, 2), drift_towards_deg=round(verdict.drift_towards_deg))
        if verdict.kind == "strong":
            log.warning("%s", verdict.describe())
            on_event("wind_strong", **fields)
            continue
        on_event("wind_beyond_limit", **fields)
        log.error("%s: landing where it is", verdict.describe())
        raise WindBeyondLimit(f"{verdict.describe()}: landing where it is")


async def land_in_wind(vehicle, on_event: Callable[..., None], rate_hz: float, time_scale: float = 1.0,
                       floor_m: float = WIND_DESCENT_FLOOR_M) -> None:
    """Bring the vehicle down where it is after :class:`WindBeyondLimit` (the flight's tasks have
    ended): while the companion still commands the guided mode above ``floor_m`` + 1 m, stream the
    point it is at, at ``floor_m`` above home, until it is down there (or as long as that descent
    takes at 0.5 m/s, plus 5 s) and back over the point (``BACK_OVER_WAIT_S`` at most); then LAND,
    switched while the stream still runs (so PX4 leaves OFFBOARD for LAND, not for its
    offboard-loss failsafe), and wait for the touchdown. Bounded by the caller's timeout."""
    guided = vehicle.dialect.guided_mode
    alt = vehicle.altitude_m()
    if not (vehicle.commanding and vehicle.state.mode == guided and alt > floor_m + 1.0):
        await vehicle.land()
        return
    here = vehicle.position_ne()
    vehicle.set_setpoint(here, floor_m)
    on_event("wind_descent", from_alt_m=round(alt, 1), to_alt_m=floor_m, at_ne=[round(float(x), 2) for x in here])
    log.warning("descending to %.0f m out of the wind, holding (%.1f, %.1f), then LAND", floor_m, *here)
    async with asyncio.TaskGroup() as tg:
        stream = tg.create_task(vehicle.stream_setpoints(rate_hz), name="setpoint-streamer: wind descent")
        try:
            try:
                await vehicle.wait_until(
                    lambda: vehicle.altitude_m() <= floor_m + 0.5 or not vehicle.commanding
                    or vehicle.state.mode != guided, ((alt - floor_m) / 0.5 + 5.0) / time_scale,
                    f"descent to {floor_m:g} m")
                # near the ground the wind is weaker: back over the point, so LAND (which lands
                # where it is switched) does not touch down where the descent drifted to
                await vehicle.wait_until(
                    lambda: float(np.hypot(*(vehicle.position_ne() - here))) <= BACK_OVER_M or not vehicle.commanding
                    or vehicle.state.mode != guided, BACK_OVER_WAIT_S / time_scale, "back over the landing point")
            except NotReady as exc:
                log.warning("%s: landing from %.1f m, %.1f m off the point", exc, vehicle.altitude_m(),
                            float(np.hypot(*(vehicle.position_ne() - here))))
            await vehicle.land()
        finally:
            stream.cancel()
